"""Lock-step outputs that are not lost to a subscriber still being matched.

A reliable, volatile writer delivers a message only to the readers it has matched when it writes it. At startup
the sim sees every node of the loop in the graph before each writer has matched its reader, so the first frame's
floor confidence, crops or command could go to nobody, and the loop then waits for the sim's re-send
(``resend_after_s``, 30 s). A node publishes its lock-step answer through :class:`MatchedPublisher` instead: it
goes out at once when the writer has a matched subscriber, else it is held (the latest one) and sent from a short
timer as soon as one matches.
"""

from __future__ import annotations

from time import monotonic
from typing import Any
from weakref import WeakKeyDictionary

from rclpy.node import Node
from rclpy.publisher import Publisher

from semantic_exploration.ros import qos

HOLD_CHECK_S = 0.005
"""How often a held message's publisher is checked for a matched subscriber."""


COUNT_MAX_AGE_S = 0.05
"""How long :func:`subscriber_count` trusts a count it read from the middleware."""

_counts: WeakKeyDictionary[Publisher, tuple[int, float]] = WeakKeyDictionary()  # publisher -> (count, read at)


def subscriber_count(publisher: Publisher, fresh: bool = False) -> int:
    """``publisher.get_subscription_count()``, read from the middleware at most every COUNT_MAX_AGE_S (or now,
    with ``fresh``). In the lock-step loop every step asks it about a dozen times, and after a step's network
    work each call runs cold, ~10 us (measured in the composed graph: ~1.5 % of a step, more than the whole
    intra-process delivery); subscribers come and go on a scale of seconds, and a new one is served within
    COUNT_MAX_AGE_S."""
    now = monotonic()
    cached = _counts.get(publisher)
    if fresh or cached is None or now - cached[1] >= COUNT_MAX_AGE_S:
        cached = _counts[publisher] = (publisher.get_subscription_count(), now)
    return cached[0]


class MatchedPublisher:
    """``publisher``'s ``publish``, holding a message until the publisher has matched a subscriber."""

    def __init__(self, node: Node, publisher: Publisher) -> None:
        self.publisher = publisher
        self.held: Any = None
        self.timer = node.create_timer(HOLD_CHECK_S, self._release)
        self.timer.cancel()  # runs only while a message is held

    def publish(self, msg: Any) -> None:
        """Publish ``msg`` now if a subscriber is matched, else hold it (replacing an older held one)."""
        # A zero is read again: the first frame's answer must not wait a stale count out.
        if subscriber_count(self.publisher) > 0 or subscriber_count(self.publisher, fresh=True) > 0:
            self.held = None
            self.publisher.publish(msg)
            return
        self.held = msg
        self.timer.reset()

    def _release(self) -> None:
        if self.held is None or subscriber_count(self.publisher, fresh=True) == 0:
            return
        msg, self.held = self.held, None
        self.timer.cancel()
        self.publisher.publish(msg)


def create_lockstep_publisher(node: Node, msg_type: type, topic: str) -> MatchedPublisher:
    """The publisher of a lock-step answer on ``topic`` (``qos.LOCKSTEP``), holding it until matched."""
    return MatchedPublisher(node, node.create_publisher(msg_type, topic, qos.LOCKSTEP))
