"""BagWriter output: round trips through our reader, rosbag2's file layout, and independent readers."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, Twist
from mcap.reader import make_reader
from nav_msgs.msg import OccupancyGrid, Odometry
from nav_msgs.msg import Path as PathMsg
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header

from bag_tools.metadata import parse_metadata
from bag_tools.qos import (
    adapt_offer_to_recorded_offers,
    adapt_request_to_offers,
    dump_qos_profiles,
    parse_qos_profiles,
)
from bag_tools.reader import BagReader
from bag_tools.schema import (
    DELIMITER_LINE,
    clear_definition_caches,
    import_message_type,
    message_definition,
    type_description_hash,
)
from bag_tools.writer import BagWriter

STAMP = Time(sec=1_700_000_000, nanosec=123_456_789)
T0_NS = 1_700_000_000_000_000_000
SRC = Path(__file__).resolve().parents[2] / "src" / "bag_tools"
PROJECT_MSGS = Path(__file__).resolve().parents[2] / "msgs" / "msg"


def _image(encoding: str, channels: int, dtype: type) -> Image:
    rng = np.random.default_rng(0)
    pixels = (rng.random((5, 7, channels)) * 255).astype(dtype)
    data = pixels.tobytes()
    return Image(
        header=Header(stamp=STAMP, frame_id="camera_optical_frame"),
        height=5,
        width=7,
        encoding=encoding,
        is_bigendian=0,
        step=len(data) // 5,
        data=data,
    )


def _odometry() -> Odometry:
    message = Odometry(header=Header(stamp=STAMP, frame_id="odom"), child_frame_id="base_link")
    message.pose.pose.position.x = 1.5
    message.pose.pose.orientation.w = 1.0
    message.pose.covariance[0] = 0.25
    message.twist.twist.angular.z = -0.5
    return message


def _grid() -> OccupancyGrid:
    message = OccupancyGrid(header=Header(stamp=STAMP, frame_id="odom"))
    message.info.width, message.info.height, message.info.resolution = 4, 3, 0.25
    message.data = [-1, 0, 100, 50] * 3
    return message


def _path() -> PathMsg:
    poses = [PoseStamped(header=Header(stamp=STAMP, frame_id="odom")) for _ in range(3)]
    for index, pose in enumerate(poses):
        pose.pose.position.y = float(index)
    return PathMsg(header=Header(stamp=STAMP, frame_id="odom"), poses=poses)


def _camera_info() -> CameraInfo:
    return CameraInfo(
        header=Header(stamp=STAMP, frame_id="camera_optical_frame"),
        height=5,
        width=7,
        distortion_model="plumb_bob",
        d=[0.0] * 5,
        k=[3.0, 0, 3, 0, 3.0, 2, 0, 0, 1],
    )


def _exploration(type_name: str, **fields: Any) -> Any:
    try:
        message_type = import_message_type(type_name)
    except ImportError as error:
        pytest.skip(f"{type_name} is not importable (exploration_msgs not built/installed here): {error}")
    return message_type(header=Header(stamp=STAMP, frame_id="odom"), **fields)


SAMPLES = {
    "image_rgb8": ("sensor_msgs/msg/Image", lambda: _image("rgb8", 3, np.uint8)),
    "image_32FC1": ("sensor_msgs/msg/Image", lambda: _image("32FC1", 1, np.float32)),
    "image_mono8": ("sensor_msgs/msg/Image", lambda: _image("mono8", 1, np.uint8)),
    "camera_info": ("sensor_msgs/msg/CameraInfo", _camera_info),
    "odometry": ("nav_msgs/msg/Odometry", _odometry),
    "occupancy_grid": ("nav_msgs/msg/OccupancyGrid", _grid),
    "path": ("nav_msgs/msg/Path", _path),
    "twist": ("geometry_msgs/msg/Twist", lambda: Twist()),
    "header": ("std_msgs/msg/Header", lambda: Header(stamp=STAMP, frame_id="map")),
    "pose_stamped": ("geometry_msgs/msg/PoseStamped", lambda: PoseStamped(header=Header(stamp=STAMP))),
    "clock": ("rosgraph_msgs/msg/Clock", lambda: Clock(clock=STAMP)),
    "exploration_status": (
        "exploration_msgs/msg/ExplorationStatus",
        lambda: _exploration("exploration_msgs/msg/ExplorationStatus", episode=2, step=7),
    ),
    "move_feedback": (
        "exploration_msgs/msg/MoveFeedback",
        lambda: _exploration("exploration_msgs/msg/MoveFeedback", episode=2, collided=True),
    ),
}
QOS_YAML = dump_qos_profiles([QoSProfile(depth=5)])
WRITTEN: dict[Path, list[bytes]] = {}
"""The serialized messages of each sample bag, as handed to the writer."""


def _write_bag(path: Path, type_name: str, message: Any, count: int = 3, chunk_size: int = 1024) -> list[bytes]:
    serialized = [serialize_message(message) for _ in range(count)]
    with BagWriter(path, chunk_size=chunk_size) as writer:
        writer.add_topic("/sample", type_name, QOS_YAML, type_description_hash(type_name))
        for index, data in enumerate(serialized):
            writer.write("/sample", data, T0_NS + index * 1_000_000)
    return serialized


@pytest.fixture(params=list(SAMPLES), scope="module")
def sample_bag(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> tuple[str, Any, Path]:
    """A bag of three identical messages of one sample type, shared by the tests of that type."""
    type_name, make = SAMPLES[request.param]
    message = make()
    path = tmp_path_factory.mktemp("bags") / request.param
    WRITTEN[path] = _write_bag(path, type_name, message)
    return type_name, message, path


def test_round_trip_through_our_reader(sample_bag: tuple[str, Any, Path]) -> None:
    type_name, message, path = sample_bag
    reader = BagReader(path)
    assert reader.error is None and reader.complete
    messages = list(reader)
    assert [(topic, kind, time) for topic, kind, _, time in messages] == [
        ("/sample", type_name, T0_NS + index * 1_000_000) for index in range(3)
    ]
    message_type = import_message_type(type_name)
    # Compare with the bytes written: CDR alignment padding is not zeroed, so serializing again may differ.
    assert [data for _, _, data, _ in messages] == WRITTEN[path]
    assert all(deserialize_message(data, message_type) == message for _, _, data, _ in messages)
    (topic,) = reader.topics()
    assert (topic.message_count, topic.offered_qos_profiles, topic.type_description_hash) == (
        3,
        QOS_YAML,
        type_description_hash(type_name),
    )
    assert topic.definition == message_definition(type_name)


def test_rosbags_reads_our_bag_with_our_schema_text(sample_bag: tuple[str, Any, Path]) -> None:
    from rosbags.highlevel import AnyReader

    type_name, message, path = sample_bag
    # AnyReader builds its types from the embedded definitions only, and checks them against the RIHS01 hash.
    with AnyReader([path]) as reader:
        decoded = [reader.deserialize(raw, connection.msgtype) for connection, _, raw in reader.messages()]
        assert [connection.msgtype for connection in reader.connections] == [type_name]
        assert reader.connections[0].ext.offered_qos_profiles[0].depth == 5
    assert len(decoded) == 3
    assert decoded[0].__msgtype__ == type_name
    if hasattr(message, "header"):
        assert decoded[0].header.stamp.sec == STAMP.sec and decoded[0].header.frame_id == message.header.frame_id


def _same(ours: Any, theirs: Any) -> bool:
    """Field-by-field equality of an rclpy message and a message decoded by another library."""
    if hasattr(ours, "get_fields_and_field_types"):
        return all(_same(getattr(ours, field), getattr(theirs, field)) for field in ours.get_fields_and_field_types())
    if isinstance(ours, str | bytes) or not hasattr(ours, "__len__"):
        return ours == theirs
    return len(ours) == len(theirs) and all(_same(a, b) for a, b in zip(ours, theirs, strict=True))


def test_mcap_ros2_decodes_with_our_schema_text(sample_bag: tuple[str, Any, Path]) -> None:
    from mcap_ros2.decoder import DecoderFactory

    type_name, message, path = sample_bag
    with open(next(path.glob("*.mcap")), "rb") as file:
        decoded = list(make_reader(file, decoder_factories=[DecoderFactory()]).iter_decoded_messages())
    assert len(decoded) == 3 and decoded[0].schema.name == type_name
    assert all(_same(message, item.decoded_message) for item in decoded)


def test_file_layout_matches_rosbag2(tmp_path: Path) -> None:
    type_name, make = SAMPLES["odometry"]
    path = tmp_path / "episode"
    _write_bag(path, type_name, make())
    assert sorted(entry.name for entry in path.iterdir()) == ["episode_0.mcap", "metadata.yaml"]
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap" and info["ros_distro"] == "jazzy"
    assert info["duration"] == {"nanoseconds": 2_000_000}
    assert info["starting_time"] == {"nanoseconds_since_epoch": T0_NS}
    assert info["message_count"] == 3 and info["relative_file_paths"] == ["episode_0.mcap"]
    assert (info["compression_format"], info["compression_mode"], info["custom_data"]) == ("", "", None)
    assert info["files"] == [
        {
            "path": "episode_0.mcap",
            "starting_time": {"nanoseconds_since_epoch": T0_NS},
            "duration": {"nanoseconds": 2_000_000},
            "message_count": 3,
        }
    ]
    (topic,) = info["topics_with_message_count"]
    assert topic["message_count"] == 3
    assert topic["topic_metadata"] == {
        "name": "/sample",
        "type": "nav_msgs/msg/Odometry",
        "serialization_format": "cdr",
        "offered_qos_profiles": yaml.safe_load(QOS_YAML),
        "type_description_hash": "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0",
    }
    assert parse_metadata((path / "metadata.yaml").read_text()).topics[0][1] == 3

    with open(path / "episode_0.mcap", "rb") as file:
        reader = make_reader(file)
        header, summary = reader.get_header(), reader.get_summary()
        assert header.profile == "ros2" and header.library
        (schema,) = summary.schemas.values()
        assert (schema.name, schema.encoding) == ("nav_msgs/msg/Odometry", "ros2msg")
        (channel,) = summary.channels.values()
        assert channel.message_encoding == "cdr"
        assert channel.metadata == {
            "offered_qos_profiles": QOS_YAML,
            "topic_type_hash": type_description_hash(type_name),
        }
        assert summary.statistics.chunk_count >= 2
        messages = [message for _, _, message in reader.iter_messages()]
        assert [message.sequence for message in messages] == [1, 2, 3]
        assert all(message.publish_time == message.log_time for message in messages)
        (metadata,) = list(reader.iter_metadata())
        assert metadata.name == "rosbag2" and "serialized_metadata" in metadata.metadata


def test_schema_text_is_rosbag2s_concatenation() -> None:
    definition = message_definition("nav_msgs/msg/Odometry")
    share = Path(sys.prefix) / "share"
    root_text = (share / "nav_msgs" / "msg" / "Odometry.msg").read_text()
    assert definition.encoding == "ros2msg" and definition.text.startswith(root_text)
    parts = definition.text[len(root_text) :].split("\n" + DELIMITER_LINE)
    assert parts[0] == ""
    names = [part.split("\n", 1)[0] for part in parts[1:]]
    # Depth first, dependencies of each definition in sorted order, each one once.
    assert names == [
        "MSG: geometry_msgs/PoseWithCovariance",
        "MSG: geometry_msgs/Pose",
        "MSG: geometry_msgs/Point",
        "MSG: geometry_msgs/Quaternion",
        "MSG: geometry_msgs/TwistWithCovariance",
        "MSG: geometry_msgs/Twist",
        "MSG: geometry_msgs/Vector3",
        "MSG: std_msgs/Header",
        "MSG: builtin_interfaces/Time",
    ]
    header_part = next(part for part in parts if part.startswith("MSG: std_msgs/Header\n"))
    assert header_part.split("\n", 1)[1] == (share / "std_msgs" / "msg" / "Header.msg").read_text()
    assert message_definition("builtin_interfaces/msg/Time").text.count(DELIMITER_LINE) == 0


def test_qos_profiles_round_trip_and_adapt() -> None:
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    best_effort = QoSProfile(depth=3, reliability=ReliabilityPolicy.BEST_EFFORT)
    (parsed,) = parse_qos_profiles(dump_qos_profiles([latched]))
    assert (parsed.depth, parsed.durability, parsed.reliability) == (1, latched.durability, latched.reliability)
    assert parse_qos_profiles(yaml.safe_load(dump_qos_profiles([latched])))[0].durability == latched.durability
    request = adapt_request_to_offers([latched, latched])
    assert (request.durability, request.reliability) == (DurabilityPolicy.TRANSIENT_LOCAL, ReliabilityPolicy.RELIABLE)
    request = adapt_request_to_offers([latched, best_effort])
    assert (request.durability, request.reliability) == (DurabilityPolicy.VOLATILE, ReliabilityPolicy.BEST_EFFORT)
    offer = adapt_offer_to_recorded_offers([latched])
    assert (offer.depth, offer.durability) == (1, DurabilityPolicy.TRANSIENT_LOCAL)
    # Profiles of remote publishers come with an unknown history and depth 0: replay with the default depth.
    remote = parse_qos_profiles("- history: unknown\n  depth: 0\n  reliability: reliable\n  durability: volatile")
    assert adapt_offer_to_recorded_offers(remote).depth == 10


@pytest.mark.parametrize("compression", ["lz4", "zstd"])
def test_compressed_chunks_are_read_by_us_and_rosbags(tmp_path: Path, compression: str) -> None:
    from rosbags.highlevel import AnyReader

    type_name, make = SAMPLES["image_rgb8"]
    message = make()
    with BagWriter(tmp_path / compression, chunk_size=500, compression=compression) as writer:
        writer.add_topic("/camera/image_raw", type_name, QOS_YAML, type_description_hash(type_name))
        for index in range(5):
            writer.write("/camera/image_raw", serialize_message(message), T0_NS + index)
    reader = BagReader(tmp_path / compression)
    assert reader.error is None and reader.message_count == 5
    assert all(deserialize_message(data, Image) == message for _, _, data, _ in reader)
    with AnyReader([tmp_path / compression]) as any_reader:
        decoded = [any_reader.deserialize(raw, connection.msgtype) for connection, _, raw in any_reader.messages()]
    assert len(decoded) == 5 and bytes(decoded[0].data) == bytes(message.data)


def test_provisional_metadata_until_close(tmp_path: Path) -> None:
    # As rosbag2 does, the directory is a bag from the start; close() replaces the provisional metadata atomically.
    writer = BagWriter(tmp_path / "bag")
    provisional = parse_metadata((tmp_path / "bag" / "metadata.yaml").read_text())
    assert (provisional.message_count, provisional.topics, provisional.version) == (0, [], 9)
    assert [entry.path for entry in provisional.files] == ["bag_0.mcap"]
    writer.add_topic("/sample", "std_msgs/msg/String")
    writer.write("/sample", b"\x00\x01\x00\x00\x01\x00\x00\x00\x00", T0_NS)
    writer.close()
    final = parse_metadata((tmp_path / "bag" / "metadata.yaml").read_text())
    assert final.message_count == 1 and final.topics[0][1] == 1
    assert sorted(entry.name for entry in (tmp_path / "bag").iterdir()) == ["bag_0.mcap", "metadata.yaml"]


def test_writer_refuses_existing_bag_and_unknown_topic(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "bag") as writer, pytest.raises(KeyError):
        writer.write("/never_added", b"", 0)
    with pytest.raises(FileExistsError):
        BagWriter(tmp_path / "bag")


def test_full_disk_keeps_written_chunks(tmp_path: Path) -> None:
    # A real write error: the file size limit makes write(2) fail with EFBIG once the file would outgrow it.
    script = textwrap.dedent(f"""
        import resource, signal, sys
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        from bag_tools.writer import BagWriter
        writer = BagWriter({str(tmp_path / "bag")!r}, chunk_size=10_000)
        writer.add_topic("/blob", "std_msgs/msg/String")
        resource.setrlimit(resource.RLIMIT_FSIZE, (100_000, 100_000))
        try:
            for index in range(100):
                writer.write("/blob", bytes(4000), index)
        except OSError as error:
            print("stopped at", index, error.errno)
        writer.close()
    """)
    result = subprocess.run(
        [sys.executable, "-c", script],
        capture_output=True,
        text=True,
        timeout=30,
        env={"PYTHONPATH": str(SRC), "PATH": "/usr/bin:/bin"},
    )
    assert result.returncode == 0, result.stderr
    assert "stopped at" in result.stdout and "failed" in result.stderr
    reader = BagReader(tmp_path / "bag")
    assert reader.truncated and 10 <= reader.message_count < 100
    recorded = parse_metadata((tmp_path / "bag" / "metadata.yaml").read_text())
    assert recorded.message_count == reader.message_count


@pytest.fixture
def exploration_msgs_share(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """The project's .msg files installed in a throw-away prefix on AMENT_PREFIX_PATH (no Python module needed)."""
    sources = sorted(PROJECT_MSGS.glob("*.msg"))
    if not sources:
        pytest.skip(f"no project message definitions in {PROJECT_MSGS}")
    share = tmp_path / "prefix" / "share" / "exploration_msgs" / "msg"
    share.mkdir(parents=True)
    for source in sources:
        (share / source.name).write_text(source.read_text())
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path / "prefix"))
    clear_definition_caches()
    yield share
    clear_definition_caches()


@pytest.mark.parametrize("name", ["ExplorationStatus", "MoveFeedback"])
def test_project_message_schemas_decode_in_independent_readers(
    exploration_msgs_share: Path, tmp_path: Path, name: str
) -> None:
    from mcap_ros2._dynamic import serialize_dynamic
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader

    type_name = f"exploration_msgs/msg/{name}"
    if not (exploration_msgs_share / f"{name}.msg").exists():
        pytest.skip(f"{name}.msg is not among the project's messages")
    definition = message_definition(type_name)
    assert "MSG: std_msgs/Header" in definition.text and "MSG: builtin_interfaces/Time" in definition.text
    fields = {"header": {"stamp": {"sec": 12, "nanosec": 34}, "frame_id": "odom"}, "episode": 3}
    # mcap_ros2 serializes from our schema text alone; rosbags and mcap_ros2 then decode from it independently.
    serialized = serialize_dynamic(type_name, definition.text)[type_name](fields)
    with BagWriter(tmp_path / "project") as writer:
        writer.add_topic("/project", type_name, QOS_YAML)
        writer.write("/project", serialized, T0_NS)
    with AnyReader([tmp_path / "project"]) as reader:
        (decoded,) = [reader.deserialize(raw, connection.msgtype) for connection, _, raw in reader.messages()]
    assert (decoded.episode, decoded.header.stamp.nanosec, decoded.header.frame_id) == (3, 34, "odom")
    with open(next((tmp_path / "project").glob("*.mcap")), "rb") as file:
        (item,) = make_reader(file, decoder_factories=[DecoderFactory()]).iter_decoded_messages()
    assert (item.decoded_message.episode, item.decoded_message.header.stamp.sec) == (3, 12)
