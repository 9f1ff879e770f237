"""An rclpy node that republishes a recorded bag's serialized messages with their original timing."""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Iterable
from typing import Any

from builtin_interfaces.msg import Time
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock

from bag_tools.qos import adapt_offer_to_recorded_offers, parse_qos_profiles
from bag_tools.reader import BagReader
from bag_tools.schema import import_message_type

CLOCK_TOPIC = "/clock"
_NS_PER_S = 1_000_000_000


class Player(Node):
    """Replays ``bag`` (a directory or .mcap file, damaged ones up to the damage) on its recorded topics.

    Each topic is republished with the QoS its publishers offered (transient local stays transient local, with
    their reliability and depth). Messages keep their recorded spacing divided by ``rate``, starting
    ``start_offset_s`` into the bag; ``loop`` repeats forever (until ``stop()``); ``clock_hz`` also publishes the
    bag time on /clock at that rate. ``play()`` blocks, ``start()`` plays on a background thread. The node keeps
    its publishers after playing, so late subscribers of transient local topics still get the latched messages.
    """

    def __init__(
        self,
        bag: str | os.PathLike[str],
        *,
        rate: float = 1.0,
        loop: bool = False,
        topics: Iterable[str] | None = None,
        start_offset_s: float = 0.0,
        clock_hz: float | None = None,
        node_name: str = "bag_player",
        **node_kwargs: Any,
    ) -> None:
        if rate <= 0:
            raise ValueError(f"rate must be positive, not {rate}")
        if clock_hz is not None and clock_hz <= 0:
            raise ValueError(f"clock_hz must be positive, not {clock_hz}")
        super().__init__(node_name, **node_kwargs)
        self.reader = BagReader(bag)
        if self.reader.error:
            self.get_logger().warning(
                f"playing only the readable part: {self.reader.error}; `explore-bag reindex {self.reader.path}` "
                "rebuilds the bag from it for other tools"
            )
        self.rate = rate
        self.loop = loop
        self.clock_hz = clock_hz
        self._start_offset_ns = int(start_offset_s * _NS_PER_S)
        wanted = set(topics) if topics is not None else None
        self.publishers_by_topic: dict[str, Publisher] = {}
        for topic in self.reader.topics():
            if wanted is not None and topic.name not in wanted:
                continue
            try:
                message_type = import_message_type(topic.type)
            except (ImportError, ValueError) as error:
                self.get_logger().error(f"skipping {topic.name}: type {topic.type} is not importable ({error})")
                continue
            qos = adapt_offer_to_recorded_offers(parse_qos_profiles(topic.offered_qos_profiles))
            self.publishers_by_topic[topic.name] = self.create_publisher(message_type, topic.name, qos)
        self._clock_publisher = self.create_publisher(Clock, CLOCK_TOPIC, QoSProfile(depth=1)) if clock_hz else None
        self._stop_requested = threading.Event()
        self._thread: threading.Thread | None = None
        self.published_count = 0

    def wait_for_subscribers(self, count: int = 1, timeout_s: float = 5.0) -> bool:
        """Wait until every publisher (/clock included) has ``count`` matched subscriptions; False on timeout."""
        publishers = list(self.publishers_by_topic.values())
        if self._clock_publisher is not None:
            publishers.append(self._clock_publisher)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if all(publisher.get_subscription_count() >= count for publisher in publishers):
                return True
            time.sleep(0.01)
        return False

    def _publish_clock(self, bag_time_ns: int) -> None:
        assert self._clock_publisher is not None
        seconds, nanoseconds = divmod(bag_time_ns, _NS_PER_S)
        self._clock_publisher.publish(Clock(clock=Time(sec=seconds, nanosec=nanoseconds)))

    def _wait_until(
        self, wall_target_ns: int, bag_target_ns: int, wall_start_ns: int, bag_start_ns: int, next_clock_ns: int
    ) -> int:
        """Sleep until ``wall_target_ns`` (monotonic), publishing /clock ticks on the way; returns the next tick.

        A tick never shows a time past ``bag_target_ns``, the message about to be published: when playback runs
        late, /clock waits for the data instead of running ahead of it.
        """
        period_ns = int(_NS_PER_S / self.clock_hz) if self.clock_hz else 0
        while not self._stop_requested.is_set():
            now = time.monotonic_ns()
            if period_ns and next_clock_ns <= now:
                self._publish_clock(min(bag_start_ns + int((now - wall_start_ns) * self.rate), bag_target_ns))
                next_clock_ns += period_ns * max(1, (now - next_clock_ns) // period_ns + 1)
                continue
            if now >= wall_target_ns:
                break
            wake = min(wall_target_ns, next_clock_ns) if period_ns else wall_target_ns
            self._stop_requested.wait((wake - now) / _NS_PER_S)
        return next_clock_ns

    def play(self) -> int:
        """Publish the bag (repeatedly with ``loop``) in the calling thread; returns the messages published."""
        if self.reader.start_time_ns is None:
            self.get_logger().warning(f"{self.reader.path} holds no readable message")
            return 0
        bag_start_ns = self.reader.start_time_ns + self._start_offset_ns
        topics = list(self.publishers_by_topic)
        while not self._stop_requested.is_set():
            wall_start_ns = time.monotonic_ns()
            next_clock_ns = wall_start_ns
            for message in self.reader.messages(topics, start_time_ns=bag_start_ns):
                wall_target_ns = wall_start_ns + int((message.log_time_ns - bag_start_ns) / self.rate)
                next_clock_ns = self._wait_until(
                    wall_target_ns, message.log_time_ns, wall_start_ns, bag_start_ns, next_clock_ns
                )
                if self._stop_requested.is_set():
                    break
                self.publishers_by_topic[message.topic].publish(message.data)
                self.published_count += 1
            if not self.loop:
                break
        return self.published_count

    def start(self) -> None:
        """Play on a background thread (see ``wait()`` and ``stop()``)."""
        if self._thread is not None and self._thread.is_alive():
            raise RuntimeError("already playing")
        self._stop_requested.clear()
        self._thread = threading.Thread(target=self.play, name=f"{self.get_name()}_play", daemon=True)
        self._thread.start()

    def wait(self, timeout_s: float | None = None) -> bool:
        """Wait for background playback to end; True when it has."""
        if self._thread is None:
            return True
        self._thread.join(timeout_s)
        return not self._thread.is_alive()

    def stop(self) -> None:
        """End playback (at the next message or clock tick) and wait for the background thread."""
        self._stop_requested.set()
        self.wait()

    def destroy_node(self) -> None:
        """Stop playing, then destroy the node."""
        self.stop()
        super().destroy_node()
