"""The Foxglove bridge, through a WebSocket client speaking the Foxglove protocol: topics advertised with their
ros2msg schemas, /map and /tf forwarded and decoded, ROS subscriptions only while clients want them, and
malformed or unknown client requests answered or dropped without harm."""

from __future__ import annotations

import contextlib
import json
import signal
import socket
import struct
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import TransformStamped
from nav_msgs.msg import OccupancyGrid
from rclpy.serialization import deserialize_message, serialize_message
from ros_harness import Harness
from tf2_msgs.msg import TFMessage
from ws_client import BINARY, TEXT, ConnectionClosed, WebSocketClient

from bag_tools.schema import message_definition
from semantic_exploration.ros import convert, qos, topics
from semantic_exploration.ros.foxglove_bridge import FoxgloveBridge
from semantic_exploration.ros.launch import BRIDGE, build_commands, parse_args

pytestmark = pytest.mark.ros

SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")
MESSAGE_DATA = 0x01
"""Binary opcode of a forwarded message: u8 opcode, u32 subscription id, u64 log time (little endian), payload."""


class FoxgloveClient:
    """A Foxglove WebSocket client: keeps the advertised channels and the forwarded messages per subscription."""

    def __init__(self, ros: Harness, port: int) -> None:
        self.ros = ros
        self.ws = WebSocketClient("127.0.0.1", port, SUBPROTOCOLS)
        self.channels: dict[str, dict] = {}
        self.messages: dict[int, list[bytes]] = {}
        self.status: list[dict] = []
        self.server_info: dict | None = None

    def pump(self) -> None:
        while (message := self.ws.receive(0.01)) is not None:
            opcode, data = message
            if opcode == TEXT:
                body = json.loads(data)
                if body["op"] == "serverInfo":
                    self.server_info = body
                elif body["op"] == "advertise":
                    self.channels.update({channel["topic"]: channel for channel in body["channels"]})
                elif body["op"] == "unadvertise":
                    gone = set(body["channelIds"])
                    self.channels = {t: c for t, c in self.channels.items() if c["id"] not in gone}
                elif body["op"] == "status":
                    self.status.append(body)
            elif opcode == BINARY and data[0] == MESSAGE_DATA:
                (subscription,) = struct.unpack_from("<I", data, 1)
                self.messages.setdefault(subscription, []).append(data[13:])

    def until(self, done: Callable[[], bool], timeout_s: float = 10.0, also: tuple[FoxgloveClient, ...] = ()) -> bool:
        """Spin ROS and read this client (and ``also`` those) until ``done()``."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.ros.spin_for(0.02)
            for client in (self, *also):
                client.pump()
            if done():
                return True
        return done()

    def subscribe(self, subscription: int, topic: str) -> None:
        request = {"op": "subscribe", "subscriptions": [{"id": subscription, "channelId": self.channels[topic]["id"]}]}
        self.ws.send(json.dumps(request))

    def unsubscribe(self, subscription: int) -> None:
        self.ws.send(json.dumps({"op": "unsubscribe", "subscriptionIds": [subscription]}))


def a_map(value: int) -> OccupancyGrid:
    data = np.full((4, 5), -1, dtype=np.int8)
    data[1:3, 1:4] = value
    return convert.occupancy_grid_msg(data, 0.1, (-1.0, 2.0, 0.0), convert.header(convert.stamp_of_ns(value), "odom"))


def a_transform(x: float) -> TFMessage:
    transform = TransformStamped(header=convert.header(convert.stamp_of_ns(5), topics.ODOM_FRAME))
    transform.child_frame_id, transform.transform.translation.x = topics.BASE_FRAME, x
    return TFMessage(transforms=[transform])


def assert_forwarded(payload: bytes, sent: object) -> None:
    """The client's payload decodes to the message as published (as the middleware carries it: float32 fields
    rounded; the CDR padding bytes are not compared, the middleware leaves them undefined)."""
    as_carried = deserialize_message(serialize_message(sent), type(sent))
    assert deserialize_message(payload, type(sent)) == as_carried


@pytest.fixture
def bridge(ros: Harness) -> FoxgloveBridge:
    return ros.add(FoxgloveBridge(cli_args=["--ros-args", "-p", "port:=0", "-p", "discovery_period_s:=0.1"]))


def test_the_map_and_tf_are_forwarded_with_their_schemas_and_decode(ros: Harness, bridge: FoxgloveBridge) -> None:
    map_pub = ros.probe.create_publisher(OccupancyGrid, "/map", qos.LATCHED_MAP)
    tf_pub = ros.probe.create_publisher(TFMessage, topics.TF, qos.TF)
    map_pub.publish(a_map(0))  # before any client: the latched map must still reach the first one
    client = FoxgloveClient(ros, bridge.port)
    assert client.until(lambda: {"/map", topics.TF} <= set(client.channels)), client.channels
    assert client.server_info is not None and client.server_info["supportedEncodings"] == ["cdr"]
    for topic, type_name in (("/map", "nav_msgs/msg/OccupancyGrid"), (topics.TF, "tf2_msgs/msg/TFMessage")):
        channel = client.channels[topic]
        assert (channel["encoding"], channel["schemaName"], channel["schemaEncoding"]) == ("cdr", type_name, "ros2msg")
        assert channel["schema"] == message_definition(type_name).text  # what Foxglove decodes with

    client.subscribe(1, "/map")
    client.subscribe(2, topics.TF)
    assert client.until(lambda: len(client.messages.get(1, [])) == 1)
    assert_forwarded(client.messages[1][0], a_map(0))
    ros.spin_until(lambda: tf_pub.get_subscription_count() == 1)
    map_pub.publish(a_map(100))
    tf_pub.publish(a_transform(1.5))
    assert client.until(lambda: len(client.messages.get(1, [])) == 2 and len(client.messages.get(2, [])) == 1)
    assert_forwarded(client.messages[1][1], a_map(100))
    assert_forwarded(client.messages[2][0], a_transform(1.5))
    client.ws.close()


def test_ros_subscriptions_exist_only_while_a_client_subscribes(ros: Harness, bridge: FoxgloveBridge) -> None:
    map_pub = ros.probe.create_publisher(OccupancyGrid, "/map", qos.LATCHED_MAP)
    first, second = FoxgloveClient(ros, bridge.port), FoxgloveClient(ros, bridge.port)
    assert first.until(lambda: "/map" in first.channels and "/map" in second.channels, also=(second,))
    assert map_pub.get_subscription_count() == 0  # advertised, not subscribed in ROS
    first.subscribe(1, "/map")
    second.subscribe(1, "/map")
    assert first.until(lambda: map_pub.get_subscription_count() == 1, also=(second,))  # one for both clients
    first.unsubscribe(1)
    first.until(lambda: False, 0.3, also=(second,))
    assert map_pub.get_subscription_count() == 1  # the second client still wants it
    second.ws.close()  # a disconnect counts as unsubscribing
    assert first.until(lambda: map_pub.get_subscription_count() == 0)
    first.ws.close()


@pytest.mark.parametrize(
    "request_bytes",
    [
        b"not json at all",
        json.dumps({"op": "no such op"}).encode(),
        json.dumps({"op": "subscribe", "subscriptions": [{"id": 3, "channelId": 999999}]}).encode(),
        json.dumps({"op": "subscribe", "subscriptions": "every channel"}).encode(),
        json.dumps({"op": "unsubscribe", "subscriptionIds": [123456]}).encode(),
        json.dumps({"op": "getParameters", "parameterNames": ["x"]}).encode(),
        json.dumps({"op": "advertise", "channels": [{"id": 1, "topic": "/cmd_vel", "encoding": "cdr"}]}).encode(),
        json.dumps([1, 2, 3]).encode(),
        "\u00e9\u00e9".encode("latin-1"),  # not UTF-8
    ],
    ids=["not-json", "unknown-op", "unknown-channel", "bad-field", "unknown-subscription", "no-capability",
         "client-advertise", "not-an-object", "not-utf8"],
)  # fmt: skip
def test_malformed_and_unknown_requests_never_break_the_bridge(
    ros: Harness, bridge: FoxgloveBridge, request_bytes: bytes
) -> None:
    map_pub = ros.probe.create_publisher(OccupancyGrid, "/map", qos.LATCHED_MAP)
    rogue = FoxgloveClient(ros, bridge.port)
    assert rogue.until(lambda: "/map" in rogue.channels)
    # Answered with a status message, or disconnected (then sending fails too): either is fine.
    with contextlib.suppress(ConnectionClosed, OSError):
        rogue.ws.send(request_bytes, TEXT)
        rogue.ws.send(b"\x07\x00\x01garbage", BINARY)  # an unknown binary opcode
        rogue.until(lambda: bool(rogue.status), 1.0)
        rogue.ws.send_raw(b"\x81\xff")  # a truncated frame header, then gone
    rogue.ws.sock.close()

    client = FoxgloveClient(ros, bridge.port)  # the bridge still serves
    assert client.until(lambda: "/map" in client.channels)
    client.subscribe(9, "/map")
    ros.spin_until(lambda: map_pub.get_subscription_count() == 1)
    map_pub.publish(a_map(100))
    assert client.until(lambda: len(client.messages.get(9, [])) >= 1)
    assert_forwarded(client.messages[9][-1], a_map(100))
    client.ws.close()


def test_a_malformed_ros_message_is_forwarded_as_it_is(ros: Harness, bridge: FoxgloveBridge) -> None:
    """The bridge never decodes: a message no node would accept (a grid whose data does not fit its size)
    reaches the client unchanged, and the next good one follows."""
    map_pub = ros.probe.create_publisher(OccupancyGrid, "/map", qos.LATCHED_MAP)
    client = FoxgloveClient(ros, bridge.port)
    assert client.until(lambda: "/map" in client.channels)
    client.subscribe(1, "/map")
    assert ros.spin_until(lambda: map_pub.get_subscription_count() == 1)
    bad = a_map(100)
    bad.info.width = 1000
    # One at a time: a keep-last-1 writer may replace a message its reader has not taken yet.
    map_pub.publish(bad)
    assert client.until(lambda: len(client.messages.get(1, [])) == 1)
    map_pub.publish(a_map(0))
    assert client.until(lambda: len(client.messages.get(1, [])) == 2)
    assert_forwarded(client.messages[1][0], bad)
    assert_forwarded(client.messages[1][1], a_map(0))
    client.ws.close()


def test_the_bridge_listens_on_loopback_by_default_and_a_busy_port_stops_it_with_one_line(
    ros: Harness, bridge: FoxgloveBridge
) -> None:
    assert bridge.get_parameter("host").value == "127.0.0.1"
    with pytest.raises(ValueError, match=f"cannot listen on 127.0.0.1:{bridge.port}"):
        FoxgloveBridge(cli_args=["--ros-args", "-p", f"port:={bridge.port}", "-r", "__node:=second_bridge"])


def test_explore_launch_foxglove_starts_the_bridge_next_to_the_graph(tmp_path: Path) -> None:
    commands = dict(build_commands(parse_args(["--foxglove", "--foxglove-port", "8800"])))
    assert "-m" in commands[BRIDGE] and "semantic_exploration.ros.foxglove_bridge" in commands[BRIDGE]
    assert "foxglove_bridge:port:=8800" in commands[BRIDGE]
    assert {"sim_node", "sem_seg_node", "mapper_node", "policy_node"} <= set(commands)
    assert BRIDGE not in dict(build_commands(parse_args([])))


def test_a_client_sees_the_launched_graphs_map_live(ros: Harness) -> None:
    with socket.socket() as probe_socket:  # a free port for this test's bridge
        probe_socket.bind(("127.0.0.1", 0))
        port = probe_socket.getsockname()[1]
    # An episode far longer than the test: the graph must still run when the client has found /map and
    # subscribed (a 300-step episode can end first on a fast machine, and the launcher takes the bridge down with
    # the graph); the test stops it as Ctrl-C does.
    launcher = subprocess.Popen(
        [str(Path(sys.executable).parent / "explore-launch"), "--foxglove", "--foxglove-port", str(port),
         "-p", "train.episode_steps:=100000", "--timeout", "300"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        client = None
        while client is None and time.monotonic() < deadline:
            try:
                client = FoxgloveClient(ros, port)
            except OSError:
                time.sleep(0.2)  # the bridge is not listening yet
        assert client is not None, "the bridge never listened"
        assert client.until(lambda: "/map" in client.channels, 60), sorted(client.channels)
        client.subscribe(1, "/map")
        assert client.until(lambda: bool(client.messages.get(1)), 60)
        grid = deserialize_message(client.messages[1][-1], OccupancyGrid)
        assert grid.header.frame_id == topics.ODOM_FRAME and len(grid.data) == grid.info.width * grid.info.height > 0
        # The bridge advertises topics as it discovers them: /tf_static's latched writer may come a moment later.
        expected = {"/camera/image_raw", "/floor_confidence", "/trajectory", topics.TF_STATIC}
        assert client.until(lambda: expected <= set(client.channels), 30), sorted(expected - set(client.channels))
        client.ws.close()
    finally:
        launcher.send_signal(signal.SIGINT)
        output = launcher.communicate(timeout=60)[0].decode()
    assert launcher.returncode == 128 + signal.SIGINT, output[-3000:]
