"""The sample bag shipped in bags/ is complete and every independent reader decodes all of it."""

from pathlib import Path

import pytest
import yaml

from bag_tools.reader import BagReader

SAMPLE = Path(__file__).resolve().parents[2] / "bags" / "sample_episode"


def test_sample_bag_is_complete_and_matches_its_metadata() -> None:
    reader = BagReader(SAMPLE)
    assert reader.complete and not reader.problems
    info = yaml.safe_load((SAMPLE / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap" and info["ros_distro"] == "jazzy"
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    assert counts == {t.name: t.message_count for t in reader.topics()}
    assert counts["/camera/image_raw"] == counts["/map"] == counts["/cmd_vel"] + 1  # lock-step: one final frame


def test_independent_readers_decode_every_message() -> None:
    highlevel = pytest.importorskip("rosbags.highlevel")
    typesys = pytest.importorskip("rosbags.typesys")
    mcap_reader = pytest.importorskip("mcap_ros2.reader")
    store = typesys.get_typestore(typesys.Stores.ROS2_JAZZY)
    with highlevel.AnyReader([SAMPLE], default_typestore=store) as reader:
        decoded = sum(1 for c, _, raw in reader.messages() if reader.deserialize(raw, c.msgtype) is not None)
    files = sorted(SAMPLE.glob("*.mcap"))
    via_mcap_ros2 = sum(1 for f in files for _ in mcap_reader.read_ros2_messages(str(f)))
    assert decoded == via_mcap_ros2 == BagReader(SAMPLE).message_count
