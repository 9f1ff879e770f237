"""Intra-process delivery between nodes of one process, the rclpy counterpart of rclcpp's intra-process
communication in a component container (rclpy has none of its own).

A message published on a topic that a node of the same process subscribes to (same name and type) is handed to
that subscription's callback as it is, from a queue that the process's spin loop drains, so the middleware
neither serialises it nor wakes a reader for it. Everything else stays as it was: every publisher and
subscription still exists in the middleware (``ros2 topic info``, counts and QoS matching are unchanged), a
message also goes through the middleware whenever a subscriber outside the process listens. On a
transient-local (latched, depth 1) topic that nobody outside listens to, the latest message is held back and
handed to the middleware at the first turn of the spin loop after an outside subscriber matched, so a late
subscriber still gets the latched message without every message being serialised for nobody. The middleware's
copy of a message reaches the local subscriptions too and is dropped there (they had it already); messages
from publishers in other processes are delivered as usual.

Messages are shared, not copied (as rclcpp passes a shared pointer to const): subscribers treat them as
read-only, and a publisher does not change a message after publishing it.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy
from rclpy.subscription import Subscription

from semantic_exploration.ros.lockstep import subscriber_count

TURN_S = 0.02
"""Longest run of local deliveries between two turns of the executor, so that timers and middleware messages keep
being served while a lock-step loop keeps the queue full. Time, not a count of deliveries: a turn costs about
0.1 ms even with nothing to do, so it comes once every few steps of lite rather than every step."""


ECHOES_KEPT = 100
"""Messages per local subscription whose middleware copy may still come (more than any reader's history)."""


class LocalDelivery:
    """Routes the messages between ``nodes`` in-process; :meth:`deliver` runs the queued callbacks."""

    def __init__(self, nodes: Sequence[Node]) -> None:
        self.queue: deque[tuple[Callable[[Any], None], Any]] = deque()
        self.local_topics: list[str] = []
        self.held: dict[Publisher, Callable[[], bool]] = {}  # latched publisher -> hands its held message on
        subscriptions: dict[tuple[str, object], list[Subscription]] = {}  # by (topic, message class)
        for node in nodes:
            for subscription in node.subscriptions:
                if not subscription.raw:
                    subscriptions.setdefault((subscription.topic_name, subscription.msg_type), []).append(subscription)
        for node in nodes:
            for publisher in node.publishers:
                local = subscriptions.get((publisher.topic_name, publisher.msg_type), [])
                if local:
                    self._route(publisher, local)
                    self.local_topics.append(publisher.topic_name)

    def _route(self, publisher: Publisher, local: list[Subscription]) -> None:
        middleware_publish = publisher.publish
        callbacks = [subscription.callback for subscription in local]
        echoes: list[deque[Any]] = []  # per local subscription: our messages the middleware will also hand it
        for subscription, callback in zip(local, callbacks, strict=True):
            pending: deque[Any] = deque()
            echoes.append(pending)
            subscription.callback = self._from_middleware(callback, pending)
        latched = publisher.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
        queue, held = self.queue, self.held

        def to_middleware(msg: Any) -> None:
            for pending in echoes:
                pending.append(msg)
                if len(pending) > ECHOES_KEPT:
                    pending.popleft()
            middleware_publish(msg)

        def publish(msg: Any) -> None:
            for callback in callbacks:
                queue.append((callback, msg))
            if subscriber_count(publisher) > len(local):
                held.pop(publisher, None)
                to_middleware(msg)
            elif latched:
                held[publisher] = lambda: release(msg)

        def release(msg: Any) -> bool:
            """Hand the held message to the middleware once someone outside listens; whether it went."""
            if subscriber_count(publisher) <= len(local):
                return False
            to_middleware(msg)
            return True

        publisher.publish = publish  # type: ignore[method-assign]

    @staticmethod
    def _from_middleware(callback: Callable[[Any], None], echoes: deque[Any]) -> Callable[[Any], None]:
        """The callback for what the middleware delivers: a copy of a message delivered locally is dropped."""

        def receive(msg: Any) -> None:
            # Echoes come in publish order, but a keep-last reader may have dropped some: the ones before a
            # match will never come.
            for index, sent in enumerate(echoes):
                if sent == msg:
                    for _ in range(index + 1):
                        echoes.popleft()
                    return
            callback(msg)

        return receive

    def deliver(self) -> bool:
        """Run queued callbacks in publish order for up to TURN_S; whether more are waiting. Also hands held
        latched messages to the middleware once an outside subscriber has matched."""
        for publisher, release in list(self.held.items()):
            if release():
                del self.held[publisher]
        queue, deadline = self.queue, time.perf_counter() + TURN_S
        while queue:
            callback, msg = queue.popleft()
            callback(msg)
            if time.perf_counter() >= deadline:
                break
        return bool(queue)
