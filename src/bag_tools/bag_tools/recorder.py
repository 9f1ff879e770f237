"""An rclpy node that records serialized messages of live topics into a rosbag2 bag."""

from __future__ import annotations

import os
from collections.abc import Iterable
from functools import partial
from typing import Any

from rclpy.node import Node
from rclpy.subscription import Subscription

from bag_tools.qos import adapt_request_to_offers, dump_qos_profiles
from bag_tools.schema import import_message_type, normalize_type_name, type_description_hash
from bag_tools.writer import DEFAULT_CHUNK_SIZE, BagWriter

DEFAULT_SUBSCRIPTION_DEPTH = 100
"""Keep-last depth of the recording subscriptions: history does not affect QoS compatibility, and a deep queue
absorbs bursts (a camera frame arriving while a chunk is written) instead of dropping messages."""


def _is_hidden(topic: str) -> bool:
    return any(part.startswith("_") for part in topic.split("/"))


class Recorder(Node):
    """Subscribes (raw, serialized) to ``topics`` or, with ``all_topics``, to every visible topic and records them.

    Topics are (re)discovered every ``discovery_period_s`` so topics that appear later are picked up; each is
    subscribed once it has publishers, with QoS adapted to their offers as rosbag2 does (transient local when all
    publishers are). Messages are stamped with the node clock at reception. ``flush_period_s`` bounds how much a
    killed recorder can lose by closing the current chunk at least that often (None: only when it is full).
    ``stop()`` (also called by ``destroy_node``) closes the bag: summary, footer, metadata.yaml. A write error
    (e.g. a full disk) stops recording, keeps what is on disk and is logged.
    """

    def __init__(
        self,
        output: str | os.PathLike[str],
        topics: Iterable[str] = (),
        *,
        all_topics: bool = False,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        compression: str = "none",
        discovery_period_s: float = 0.5,
        flush_period_s: float | None = 1.0,
        subscription_depth: int = DEFAULT_SUBSCRIPTION_DEPTH,
        node_name: str = "bag_recorder",
        **node_kwargs: Any,
    ) -> None:
        super().__init__(node_name, **node_kwargs)
        self._wanted = {topic if topic.startswith("/") else f"/{topic}" for topic in topics}
        if not self._wanted and not all_topics:
            raise ValueError("give topics to record or all_topics=True")
        self._all_topics = all_topics
        self._subscription_depth = subscription_depth
        self.writer = BagWriter(output, chunk_size=chunk_size, compression=compression)
        self._recording: dict[str, Subscription] = {}
        self._unrecordable: set[str] = set()
        self._stopped = False
        self._discover()
        self._timers = [self.create_timer(discovery_period_s, self._discover)]
        if flush_period_s:
            self._timers.append(self.create_timer(flush_period_s, self._flush))
        self.get_logger().info(f"recording into {self.writer.path}")

    @property
    def recorded_topics(self) -> list[str]:
        """Topics subscribed so far."""
        return list(self._recording)

    @property
    def message_count(self) -> int:
        """Messages recorded so far."""
        return self.writer.message_count

    @property
    def stopped(self) -> bool:
        """Whether recording has ended (``stop()`` or a write error)."""
        return self._stopped

    def _wants(self, topic: str) -> bool:
        if topic in self._recording or topic in self._unrecordable:
            return False
        return topic in self._wanted or (self._all_topics and not _is_hidden(topic))

    def _discover(self) -> None:
        if self._stopped:
            return
        for topic, _ in self.get_topic_names_and_types():
            if self._wants(topic):
                publishers = self.get_publishers_info_by_topic(topic)
                # Offers are needed to choose a compatible QoS; wait for a publisher.
                if publishers:
                    self._subscribe(topic, publishers)

    def _subscribe(self, topic: str, publishers: list[Any]) -> None:
        type_name = publishers[0].topic_type
        if any(info.topic_type != type_name for info in publishers):
            self.get_logger().warning(f"topic {topic} is published with several types; recording {type_name}")
        try:
            message_type = import_message_type(type_name)
            type_name = normalize_type_name(type_name)
        except (ImportError, ValueError) as error:
            self.get_logger().error(f"cannot record {topic}: type {type_name} is not importable ({error})")
            self._unrecordable.add(topic)
            return
        offers = [info.qos_profile for info in publishers]
        type_hash = str(publishers[0].topic_type_hash)
        if type_hash == "INVALID":
            type_hash = type_description_hash(type_name)
        try:
            self.writer.add_topic(topic, type_name, dump_qos_profiles(offers), type_hash)
        except OSError:
            self._stop_after_write_error()
            return
        qos = adapt_request_to_offers(offers, depth=self._subscription_depth)
        self._recording[topic] = self.create_subscription(
            message_type, topic, partial(self._on_message, topic), qos, raw=True
        )
        self.get_logger().info(
            f"subscribed to {topic} ({type_name}, {qos.reliability.name.lower()}, {qos.durability.name.lower()})"
        )

    def _on_message(self, topic: str, serialized: bytes) -> None:
        if self._stopped:
            return
        try:
            self.writer.write(topic, serialized, self.get_clock().now().nanoseconds)
        except OSError:
            self._stop_after_write_error()

    def _flush(self) -> None:
        if self._stopped:
            return
        try:
            self.writer.flush()
        except OSError:
            self._stop_after_write_error()

    def _stop_after_write_error(self) -> None:
        self.get_logger().error(
            f"writing {self.writer.mcap_path} failed ({self.writer.failure}); recording stopped, the bag keeps "
            "every chunk written before the error"
        )
        self.stop()

    def stop(self) -> None:
        """Stop recording and close the bag (idempotent)."""
        if self._stopped and self.writer.closed:
            return
        self._stopped = True
        for timer in self._timers:
            self.destroy_timer(timer)
        self._timers.clear()
        for subscription in self._recording.values():
            self.destroy_subscription(subscription)
        self.writer.close()
        counts = ", ".join(f"{topic}: {count}" for topic, count in self.writer.topic_message_counts.items())
        self.get_logger().info(f"recorded {self.writer.message_count} messages into {self.writer.path} ({counts})")

    def destroy_node(self) -> None:
        """Close the bag, then destroy the node."""
        self.stop()
        super().destroy_node()
