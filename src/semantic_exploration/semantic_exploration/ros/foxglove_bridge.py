"""foxglove_bridge: the graph live in Foxglove (open ``ws://localhost:8765``), on the Foxglove WebSocket protocol
(foxglove-sdk), with no ROS desktop install. ``explore-launch --foxglove`` starts it next to the graph.

Every ROS topic whose type's message definition is installed becomes a channel: ``cdr`` messages with the
``ros2msg`` schema that rosbag2 stores (bag_tools.schema), so Foxglove decodes map, camera, floor confidence,
trajectory, /tf and the rest as it decodes our bags. A topic is subscribed in ROS when the first Foxglove client
subscribes to it (QoS adapted to its publishers, as the recorder does, so latched maps arrive) and
unsubscribed after the last; its messages are forwarded as received, serialised, never decoded here, so a
malformed message reaches the client as it is and cannot break the bridge. The protocol itself (requests,
malformed or unknown ones included) is served by the SDK's server. Bound to 127.0.0.1 unless ``host`` says
otherwise: the protocol has no authentication.

Usage: python -m semantic_exploration.ros.foxglove_bridge [--ros-args -p port:=8765 -p host:=127.0.0.1]
"""

from __future__ import annotations

import queue
import sys
from typing import Any

import foxglove
import rclpy
from foxglove.websocket import ChannelView, Client, ServerListener
from rclpy.node import Node
from rclpy.subscription import Subscription

from bag_tools.qos import adapt_request_to_offers
from bag_tools.schema import MessageDefinitionNotFoundError, import_message_type, message_definition
from semantic_exploration.ros.node_main import spin
from semantic_exploration.ros.parameters import declare, declare_float, declare_int

EXCLUDED_TOPICS = frozenset({"/parameter_events"})
"""Topics not offered to clients (every node's parameter changes: noise in a viewer)."""
SUBSCRIPTION_DEPTH = 10
"""History of the bridge's own subscriptions: what a slow forward may fall behind by before keep-last drops."""


def _hidden(topic: str) -> bool:
    return any(part.startswith("_") for part in topic.split("/"))


class SubscriptionRequests(ServerListener):
    """The SDK's server listener. Its callbacks run on the server's threads: they only queue the change, which
    the node applies on its own thread (rclpy entities are made and destroyed there), and never raise."""

    def __init__(self) -> None:
        self.changes: queue.SimpleQueue[tuple[int, str, int]] = queue.SimpleQueue()  # (+1 | -1, topic, client id)

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        self.changes.put((1, str(channel.topic), int(client.id)))

    def on_unsubscribe(self, client: Client, channel: ChannelView) -> None:
        self.changes.put((-1, str(channel.topic), int(client.id)))


class ForwardedTopic:
    """One ROS topic offered as a Foxglove channel, and its ROS subscription while clients want it."""

    def __init__(self, topic: str, type_name: str, msg_type: Any, channel: foxglove.Channel) -> None:
        self.topic, self.type_name, self.msg_type, self.channel = topic, type_name, msg_type, channel
        self.clients: set[int] = set()
        self.subscription: Subscription | None = None
        self.forwarded = 0


class FoxgloveBridge(Node):
    """Offers the graph's topics to Foxglove clients and forwards the ones they subscribe to."""

    def __init__(self, **node_options: Any) -> None:
        super().__init__("foxglove_bridge", **node_options)
        host = str(declare(self, "host", "127.0.0.1", "Address to listen on (the protocol has no authentication)."))
        port = declare_int(self, "port", 8765, "WebSocket port (0 = any free port).")
        period = declare_float(self, "discovery_period_s", 0.5, "How often new and vanished topics are looked for.")
        self.requests = SubscriptionRequests()
        self.foxglove_context = foxglove.Context()
        try:
            self.server = foxglove.start_server(
                name="semantic_exploration",
                host=host,
                port=port,
                context=self.foxglove_context,
                server_listener=self.requests,
                supported_encodings=["cdr"],
            )
        except Exception as error:  # the SDK raises its own error types for a busy port or a bad address
            raise ValueError(f"cannot listen on {host}:{port}: {error}") from error
        self.port = int(self.server.port)
        self.topics: dict[str, ForwardedTopic] = {}
        self.unusable: dict[str, str] = {}  # topic -> type that could not be offered (warned once)
        self.create_timer(period, self.discover)
        self.create_timer(0.02, self.apply_requests)
        self.get_logger().info(f"Foxglove WebSocket server on ws://{host}:{self.port}")
        self.discover()

    # -- topics -------------------------------------------------------------------------------------
    def discover(self) -> None:
        """Offer new topics, withdraw vanished ones."""
        present: dict[str, str] = {}
        for topic, types in self.get_topic_names_and_types():
            if topic in EXCLUDED_TOPICS or _hidden(topic) or len(types) != 1:
                continue
            present[topic] = types[0]
        for topic in [t for t, forwarded in self.topics.items() if present.get(t) != forwarded.type_name]:
            self.withdraw(topic)
        for topic, type_name in present.items():
            if topic not in self.topics and self.unusable.get(topic) != type_name:
                self.offer(topic, type_name)

    def offer(self, topic: str, type_name: str) -> None:
        try:
            msg_type = import_message_type(type_name)
            definition = message_definition(type_name)
        except (ImportError, ValueError, MessageDefinitionNotFoundError) as error:
            self.unusable[topic] = type_name
            self.get_logger().warning(f"{topic} ({type_name}) is not offered to Foxglove: {error}")
            return
        schema = foxglove.Schema(name=type_name, encoding=definition.encoding, data=definition.text.encode())
        channel = foxglove.Channel(topic, schema=schema, message_encoding="cdr", context=self.foxglove_context)
        self.topics[topic] = ForwardedTopic(topic, type_name, msg_type, channel)

    def withdraw(self, topic: str) -> None:
        forwarded = self.topics.pop(topic)
        self.unsubscribe(forwarded)
        forwarded.channel.close()

    # -- client subscriptions -----------------------------------------------------------------------
    def apply_requests(self) -> None:
        """Subscribe and unsubscribe in ROS as clients come and go."""
        while True:
            try:
                change, topic, client = self.requests.changes.get_nowait()
            except queue.Empty:
                return
            forwarded = self.topics.get(topic)
            if forwarded is None:
                continue  # withdrawn meanwhile
            if change > 0:
                forwarded.clients.add(client)
                if forwarded.subscription is None:
                    self.subscribe(forwarded)
            else:
                forwarded.clients.discard(client)
                if not forwarded.clients:
                    self.unsubscribe(forwarded)

    def subscribe(self, forwarded: ForwardedTopic) -> None:
        offers = [info.qos_profile for info in self.get_publishers_info_by_topic(forwarded.topic)]
        profile = adapt_request_to_offers(offers, depth=SUBSCRIPTION_DEPTH)
        channel = forwarded.channel

        def forward(data: bytes) -> None:
            channel.log(data, log_time=self.get_clock().now().nanoseconds)
            forwarded.forwarded += 1

        forwarded.subscription = self.create_subscription(
            forwarded.msg_type, forwarded.topic, forward, profile, raw=True
        )

    def unsubscribe(self, forwarded: ForwardedTopic) -> None:
        if forwarded.subscription is not None:
            self.destroy_subscription(forwarded.subscription)
            forwarded.subscription = None

    def destroy_node(self) -> None:
        self.server.stop()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    rclpy.init(args=args)
    try:
        bridge = FoxgloveBridge()
    except ValueError as error:
        print(f"[FATAL] {error}", file=sys.stderr)
        rclpy.try_shutdown()
        sys.exit(2)
    spin(bridge)


if __name__ == "__main__":
    main()
