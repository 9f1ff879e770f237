"""Recording live DDS topics and replaying them, in process and through the CLI (real rclpy, own domain)."""

from __future__ import annotations

import signal
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import yaml
from bag_cli import start_cli
from rclpy.qos import DurabilityPolicy, QoSProfile
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from bag_tools import BagReader, BagWriter, Player, Recorder

pytestmark = pytest.mark.ros
LATCHED_QOS = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
MESSAGES = 20


class Received:
    """Raw messages taken by subscriptions, in arrival order, with their arrival times (monotonic ns)."""

    def __init__(self) -> None:
        self.messages: list[tuple[str, bytes, int]] = []

    def callback(self, topic: str) -> Callable[[bytes], None]:
        """A raw subscription callback that files messages under ``topic``."""
        return lambda data: self.messages.append((topic, data, time.monotonic_ns()))

    def data(self, topic: str) -> list[bytes]:
        """The serialized messages received on ``topic``."""
        return [data for name, data, _ in self.messages if name == topic]


def _counts(bag: Path) -> dict[str, int]:
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    return {entry["topic_metadata"]["name"]: entry["message_count"] for entry in info["topics_with_message_count"]}


def test_record_then_play_reproduces_bytes_and_latching(spinner, wait_for: Callable[..., bool], tmp_path: Path) -> None:
    talker = spinner.node("talker")
    chatter = talker.create_publisher(String, "/bag_live/chatter", 10)
    latched = talker.create_publisher(String, "/bag_live/latched", LATCHED_QOS)
    latched.publish(String(data="map before recording"))  # only a transient local subscription gets this

    recorder = spinner.add(
        Recorder(
            tmp_path / "bag",
            ["/bag_live/chatter", "/bag_live/latched"],
            discovery_period_s=0.1,
            context=spinner.context,
        )
    )
    assert wait_for(lambda: chatter.get_subscription_count() >= 1 and latched.get_subscription_count() >= 1)
    for index in range(MESSAGES):
        chatter.publish(String(data=f"hello {index}"))
        time.sleep(0.005)
    latched.publish(String(data="map update"))
    assert wait_for(lambda: recorder.message_count == MESSAGES + 2)
    spinner.remove(recorder)  # destroy_node closes the bag
    assert _counts(tmp_path / "bag") == {"/bag_live/chatter": MESSAGES, "/bag_live/latched": 2}
    recorded = [(topic, data) for topic, _, data, _ in BagReader(tmp_path / "bag")]
    chatter_recorded = [data for topic, data in recorded if topic == "/bag_live/chatter"]
    assert [deserialize_message(data, String).data for data in chatter_recorded] == [
        f"hello {index}" for index in range(MESSAGES)
    ]
    spinner.remove(talker)

    listener = spinner.node("listener")
    # The talker's latched publisher must be gone, or it could deliver its own copy to the new subscription.
    assert wait_for(lambda: listener.count_publishers("/bag_live/latched") == 0)
    received = Received()
    for topic, qos in (("/bag_live/chatter", QoSProfile(depth=100)), ("/bag_live/latched", LATCHED_QOS)):
        listener.create_subscription(String, topic, received.callback(topic), qos, raw=True)
    player = spinner.add(Player(tmp_path / "bag", rate=4.0, context=spinner.context))
    assert player.wait_for_subscribers(1)
    assert player.play() == MESSAGES + 2
    assert wait_for(lambda: len(received.messages) == MESSAGES + 2)
    for topic in ("/bag_live/chatter", "/bag_live/latched"):
        assert received.data(topic) == [data for name, data in recorded if name == topic]

    late_listener = spinner.node("late_listener")
    late = Received()
    late_listener.create_subscription(
        String, "/bag_live/latched", late.callback("/bag_live/latched"), LATCHED_QOS, raw=True
    )
    assert wait_for(lambda: late.messages, timeout_s=5.0)
    assert deserialize_message(late.data("/bag_live/latched")[-1], String).data == "map update"


def test_replay_timing_and_clock(spinner, wait_for: Callable[..., bool], tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    gaps_ns = rng.integers(5_000_000, 40_000_000, size=29)
    times_ns = np.concatenate([[0], np.cumsum(gaps_ns)]) + 1_700_000_000_000_000_000
    with BagWriter(tmp_path / "timed") as writer:
        writer.add_topic("/bag_timing/tick", "std_msgs/msg/String", "", "")
        for index, time_ns in enumerate(times_ns):
            writer.write("/bag_timing/tick", serialize_message(String(data=str(index))), int(time_ns))

    listener = spinner.node("timing_listener")
    received = Received()
    listener.create_subscription(
        String, "/bag_timing/tick", received.callback("/bag_timing/tick"), QoSProfile(depth=100), raw=True
    )
    clock_times: list[int] = []
    listener.create_subscription(
        Clock,
        "/clock",
        lambda message: clock_times.append(message.clock.sec * 1_000_000_000 + message.clock.nanosec),
        QoSProfile(depth=100),
    )
    rate = 2.0
    player = spinner.add(Player(tmp_path / "timed", rate=rate, clock_hz=100.0, context=spinner.context))
    assert player.wait_for_subscribers(1)
    play_start_ns = time.monotonic_ns()
    player.play()
    assert wait_for(lambda: len(received.messages) == len(times_ns))

    assert [deserialize_message(data, String).data for data in received.data("/bag_timing/tick")] == [
        str(index) for index in range(len(times_ns))
    ]
    arrivals = np.array([arrival for _, _, arrival in received.messages])
    lateness_ms = (arrivals - play_start_ns - (times_ns - times_ns[0]) / rate) / 1e6
    # Never early: that is the player's doing alone. Lateness adds DDS delivery, the executor and, on this shared
    # 2-core machine, CPU starvation, so only the typical case is bounded tightly (the benchmark reports the tail).
    assert lateness_ms.min() > -1.0, lateness_ms
    # Never early (above), and on schedule: a player ignoring the rate would be hundreds of ms late. The bound
    # is loose because a loaded 2-core machine delays threads; timing precision lives in benchmarks/bag.py.
    assert np.median(lateness_ms) < 50.0, lateness_ms
    assert len(clock_times) >= 10 and clock_times == sorted(clock_times)
    assert times_ns[0] <= clock_times[0] and clock_times[-1] <= times_ns[-1]

    offset_s = (times_ns[10] - times_ns[0]) / 1e9
    offset_player = spinner.add(
        Player(
            tmp_path / "timed", rate=50.0, start_offset_s=offset_s, node_name="offset_player", context=spinner.context
        )
    )
    assert offset_player.play() == len(times_ns) - 10


@pytest.mark.parametrize("stop_signal", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL])
def test_cli_recorder_discovers_late_topics_and_survives_signals(
    spinner, wait_for: Callable[..., bool], tmp_path: Path, stop_signal: int
) -> None:
    bag = tmp_path / "cli"
    process = start_cli(["record", "-o", str(bag), "-a"])
    try:
        talker = spinner.node("cli_talker")
        assert wait_for(lambda: "bag_recorder" in talker.get_node_names(), timeout_s=20.0)
        # Published only now: the recorder must find it by rediscovery.
        publisher = talker.create_publisher(String, "/bag_cli/late", LATCHED_QOS)
        assert wait_for(lambda: publisher.get_subscription_count() >= 1)
        for index in range(MESSAGES):
            publisher.publish(String(data=f"late {index}"))
            time.sleep(0.005)
        time.sleep(1.5)  # the recorder closes a chunk every second, so a SIGKILL loses nothing older
        process.send_signal(stop_signal)
        output, _ = process.communicate(timeout=20)
    finally:
        if process.poll() is None:
            process.kill()
    reader = BagReader(bag)
    late = [data for topic, _, data, _ in reader if topic == "/bag_cli/late"]
    assert [deserialize_message(data, String).data for data in late] == [f"late {index}" for index in range(MESSAGES)]
    if stop_signal != signal.SIGKILL:
        assert process.returncode == 0, output
        assert "recorded" in output and "context is invalid" not in output, output
        assert _counts(bag)["/bag_cli/late"] == MESSAGES and reader.complete and not reader.truncated
        offered = yaml.safe_load(next(t for t in reader.topics() if t.name == "/bag_cli/late").offered_qos_profiles)
        assert offered[0]["durability"] == "transient_local"
    else:
        assert _counts(bag) == {} and reader.truncated  # the provisional metadata.yaml of the start
