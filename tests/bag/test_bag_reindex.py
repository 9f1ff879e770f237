"""explore-bag reindex: killed recordings and cut files become complete bags that independent readers open."""

from __future__ import annotations

import os
import shutil
import signal
import struct
import subprocess
import sys
import textwrap
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import yaml
from bag_cli import start_cli
from mcap.reader import make_reader
from rclpy.qos import DurabilityPolicy, QoSProfile
from rclpy.serialization import deserialize_message
from std_msgs.msg import String

from bag_tools.cli import main
from bag_tools.qos import dump_qos_profiles
from bag_tools.reader import BagError, BagReader
from bag_tools.reindex import reindex
from bag_tools.schema import type_description_hash
from bag_tools.writer import BagWriter

SRC = Path(__file__).resolve().parents[2] / "src" / "bag_tools"
SAMPLE = Path(__file__).resolve().parents[2] / "bags" / "sample_episode"
QOS_YAML = dump_qos_profiles([QoSProfile(depth=5, durability=DurabilityPolicy.TRANSIENT_LOCAL)])
MESSAGE_COUNT = 60
# Fractions of the file at which the cut tests cut it: drawn once from a fixed seed, so every run cuts the same.
CUT_FRACTIONS = [round(float(value), 4) for value in np.random.default_rng(18).random(10)]
# Cuts inside the magic bytes, the header record and right after it.
CUT_OFFSETS = [0, 5, 8, 12, 40]


def _payload(index: int) -> bytes:
    return index.to_bytes(4, "little") * (10 + index % 7)


def _write_bag(path: Path, compression: str, chunk_size: int = 1_000) -> list[bytes]:
    """A bag of 60 messages on one topic (and one topic without messages), closed cleanly; returns the payloads."""
    with BagWriter(path, chunk_size=chunk_size, compression=compression, custom_data={"robot": "lite"}) as writer:
        writer.add_topic("/blob", "std_msgs/msg/String", QOS_YAML, type_description_hash("std_msgs/msg/String"))
        writer.add_topic("/silent", "std_msgs/msg/String")
        for index in range(MESSAGE_COUNT):
            writer.write("/blob", _payload(index), 1_700_000_000_000_000_000 + index * 10_000_000)
            if index % 25 == 24:
                writer.flush()  # as the recorder's timer does: chunks also end before they are full
    return [_payload(index) for index in range(MESSAGE_COUNT)]


@pytest.fixture(scope="module", params=["none", "zstd", "lz4"])
def intact(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[bytes]]:
    path = tmp_path_factory.mktemp("reindex") / f"intact_{request.param}"
    return path, _write_bag(path, request.param)


def _contents(bag: Path) -> dict[str, bytes]:
    return {path.name: path.read_bytes() for path in sorted(bag.iterdir())}


def _cut_copy(bag: Path, destination: Path, size: int, tail: bytes = b"") -> Path:
    """``bag``'s MCAP file cut to ``size`` bytes (then ``tail``) in a new directory without metadata.yaml."""
    destination.mkdir()
    source = next(bag.glob("*.mcap"))
    (destination / source.name).write_bytes(source.read_bytes()[:size] + tail)
    return destination


def _assert_complete(bag: Path) -> list[bytes]:
    """Check ``bag`` against our reader, mcap's summary-based reader and rosbags; returns its message payloads."""
    from rosbags.highlevel import AnyReader

    reader = BagReader(bag)
    assert reader.complete and not reader.problems and reader.metadata_problem is None, reader.error
    ours = [data for _, _, data, _ in reader]
    with open(next(bag.glob("*.mcap")), "rb") as file:
        mcap = make_reader(file)
        summary = mcap.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == len(ours)
        assert [message.data for _, _, message in mcap.iter_messages(log_time_order=False)] == ours
    with AnyReader([bag]) as any_reader:
        assert [raw for _, _, raw in any_reader.messages()] == ours
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["message_count"] == len(ours)
    return ours


def _message_ends(intact_mcap: Path) -> list[tuple[int, int]]:
    """(file offset where its record ends, chunk number) of each message of an uncompressed chunked file."""
    data = intact_mcap.read_bytes()
    with open(intact_mcap, "rb") as file:
        chunks = sorted(make_reader(file).get_summary().chunk_indexes, key=lambda chunk: chunk.chunk_start_offset)
    ends = []
    for number, chunk in enumerate(chunks):
        # Record header (9), times/size/CRC (28), compression "" (4), records length (8), then the records.
        position = chunk.chunk_start_offset + 9 + 28 + 4 + 8
        stop = chunk.chunk_start_offset + chunk.chunk_length
        while position < stop:
            opcode, length = struct.unpack_from("<BQ", data, position)
            position += 9 + length
            if opcode == 0x05:  # MESSAGE
                ends.append((position, number))
    return ends


def _header_end(mcap_path: Path) -> int:
    """Offset just past the MCAP header record (magic, opcode, length, body)."""
    (length,) = struct.unpack_from("<Q", mcap_path.read_bytes(), 9)
    return 8 + 9 + length


def _rosbag2_record_end(mcap_path: Path) -> int:
    with open(mcap_path, "rb") as file:
        (index,) = make_reader(file).get_summary().metadata_indexes
    return index.offset + index.length


@pytest.mark.parametrize("cut", [*CUT_OFFSETS, *CUT_FRACTIONS])
def test_cut_bag_reindexes_or_fails_with_one_clear_line(
    intact: tuple[Path, list[bytes]], tmp_path: Path, cut: float, capsys: pytest.CaptureFixture[str]
) -> None:
    bag, payloads = intact
    mcap_path = next(bag.glob("*.mcap"))
    size = cut if isinstance(cut, int) else int(mcap_path.stat().st_size * cut)
    damaged = _cut_copy(bag, tmp_path / "cut", size)
    damaged_bytes = _contents(damaged)
    try:
        in_complete_chunks = BagReader(damaged).message_count
    except BagError:
        in_complete_chunks = 0

    status = main(["reindex", str(damaged)])
    output = capsys.readouterr()
    assert "Traceback" not in output.err + output.out
    if status != 0:
        # Only a file without a readable MCAP header is beyond repair; it is left as it was.
        assert status == 2 and size < _header_end(mcap_path), output
        (line,) = output.err.strip().splitlines()
        assert line.startswith("explore-bag reindex: ") and "nothing to reindex" in line
        assert _contents(damaged) == damaged_bytes
        return
    assert output.out.startswith(f"reindexed {damaged} in place")
    recovered = _assert_complete(damaged)
    # Every message of the complete chunks, then those of the partial chunk whose records the cut left whole.
    assert len(recovered) >= in_complete_chunks and recovered == payloads[: len(recovered)]
    if mcap_path.name.endswith("none_0.mcap"):
        assert len(recovered) == sum(end <= size for end, _ in _message_ends(mcap_path))
    info = yaml.safe_load((damaged / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    # The cut copy has no metadata.yaml: custom data survives only where the file's rosbag2 record does.
    kept_record = _rosbag2_record_end(mcap_path) <= size
    assert info["custom_data"] == ({"robot": "lite"} if kept_record else None)
    if recovered:
        (blob,) = [t for t in info["topics_with_message_count"] if t["topic_metadata"]["name"] == "/blob"]
        assert blob["message_count"] == len(recovered)
        assert blob["topic_metadata"]["offered_qos_profiles"] == yaml.safe_load(QOS_YAML)
        assert info["duration"]["nanoseconds"] == (len(recovered) - 1) * 10_000_000


def test_drop_partial_keeps_only_complete_chunks(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    payloads = _write_bag(tmp_path / "intact", "none")
    ends = _message_ends(next((tmp_path / "intact").glob("*.mcap")))
    # Just after message 41's record, inside the same chunk as the next message: a cut in the middle of a chunk.
    last = next(index for index in range(35, MESSAGE_COUNT - 1) if ends[index][1] == ends[index + 1][1]) + 1
    size = ends[last - 1][0] + 3
    salvaged = _cut_copy(tmp_path / "intact", tmp_path / "salvaged", size)
    dropped = _cut_copy(tmp_path / "intact", tmp_path / "dropped", size)
    in_complete_chunks = BagReader(dropped).message_count
    assert 0 < in_complete_chunks < last

    assert main(["reindex", str(salvaged)]) == 0
    assert f"salvaged {last - in_complete_chunks} complete messages" in capsys.readouterr().out
    assert _assert_complete(salvaged) == payloads[:last]
    assert main(["reindex", "--drop-partial", str(dropped)]) == 0
    report = capsys.readouterr().out
    assert f"dropped it with its {last - in_complete_chunks} complete messages" in report
    assert _assert_complete(dropped) == payloads[:in_complete_chunks]


def test_partial_zstd_chunk_is_salvaged_block_by_block(tmp_path: Path) -> None:
    # zstd decompresses a cut frame up to its last complete block (128 KiB): a big chunk keeps most of its messages.
    rng = np.random.default_rng(0)
    payloads = [rng.bytes(5_000) for _ in range(100)]  # incompressible, so that blocks end early in the file
    with BagWriter(tmp_path / "big", chunk_size=10_000_000, compression="zstd") as writer:
        writer.add_topic("/camera", "std_msgs/msg/String")
        for index, payload in enumerate(payloads):
            writer.write("/camera", payload, index)
    size = next((tmp_path / "big").glob("*.mcap")).stat().st_size
    damaged = _cut_copy(tmp_path / "big", tmp_path / "cut", int(size * 0.7))
    assert BagReader(damaged).message_count == 0  # the single chunk is cut

    report = reindex(damaged)
    (file_report,) = report.files
    assert file_report.partial is not None and file_report.partial.kept
    recovered = _assert_complete(damaged)
    assert 40 <= len(recovered) <= 70 and recovered == payloads[: len(recovered)]


@pytest.mark.parametrize("bag_kind", ["none", "zstd", "lz4", "sample_episode"])
def test_reindexing_an_intact_bag_changes_nothing(tmp_path: Path, bag_kind: str) -> None:
    bag = tmp_path / "bag"
    if bag_kind == "sample_episode":
        shutil.copytree(SAMPLE, bag)  # recorded by the graph's recorder
    else:
        _write_bag(bag, bag_kind)
    before = _contents(bag)
    for _ in range(2):
        report = reindex(bag)
        assert all(file.problem is None and file.partial is None for file in report.files)
        assert _contents(bag) == before  # no byte changed, and no temporary file left behind


def test_output_directory_leaves_the_original(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    payloads = _write_bag(tmp_path / "intact", "zstd")
    size = next((tmp_path / "intact").glob("*.mcap")).stat().st_size
    damaged = _cut_copy(tmp_path / "intact", tmp_path / "damaged", size // 2)
    damaged_bytes = _contents(damaged)

    assert main(["reindex", str(damaged), "--output", str(tmp_path / "rebuilt")]) == 0
    assert f"into {tmp_path / 'rebuilt'}" in capsys.readouterr().out
    assert _contents(damaged) == damaged_bytes
    assert sorted(path.name for path in (tmp_path / "rebuilt").iterdir()) == ["metadata.yaml", "rebuilt_0.mcap"]
    recovered = _assert_complete(tmp_path / "rebuilt")
    assert 0 < len(recovered) < MESSAGE_COUNT and recovered == payloads[: len(recovered)]

    assert main(["reindex", str(damaged), "-o", str(tmp_path / "rebuilt")]) == 2
    assert "already exists" in capsys.readouterr().err
    lone_file = next(damaged.glob("*.mcap"))
    assert main(["reindex", str(lone_file)]) == 2
    assert "--output" in capsys.readouterr().err
    assert main(["reindex", str(lone_file), "-o", str(tmp_path / "from_file")]) == 0
    assert _assert_complete(tmp_path / "from_file") == recovered
    assert main(["reindex", str(tmp_path / "missing")]) == 2
    assert "no bag at" in capsys.readouterr().err


def test_corruption_followed_by_data_is_refused_in_place(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    payloads = _write_bag(tmp_path / "intact", "zstd")
    mcap_path = next((tmp_path / "intact").glob("*.mcap"))
    with open(mcap_path, "rb") as file:
        chunks = sorted(make_reader(file).get_summary().chunk_indexes, key=lambda chunk: chunk.chunk_start_offset)
    data = bytearray(mcap_path.read_bytes())
    data[chunks[2].chunk_start_offset + chunks[2].chunk_length - 5] ^= 0xFF  # inside the third chunk's records
    bag = tmp_path / "corrupt"
    bag.mkdir()
    (bag / mcap_path.name).write_bytes(bytes(data))

    assert main(["reindex", str(bag)]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "would be lost in place" in line and "--output" in line
    assert (bag / mcap_path.name).read_bytes() == bytes(data) and not (bag / "metadata.yaml").exists()

    report = reindex(bag, tmp_path / "readable")
    assert report.files[0].unread_bytes == len(data) - chunks[2].chunk_start_offset
    assert "were not read" in str(report) and report.files[0].complete_chunks == 2
    recovered = _assert_complete(tmp_path / "readable")
    assert recovered == payloads[: len(recovered)] and len(recovered) == BagReader(bag).message_count > 0


def test_write_error_leaves_the_original_untouched(tmp_path: Path) -> None:
    # A real write error (EFBIG once a file would outgrow the size limit) while the new file is being written.
    _write_bag(tmp_path / "intact", "none")
    size = next((tmp_path / "intact").glob("*.mcap")).stat().st_size
    damaged = _cut_copy(tmp_path / "intact", tmp_path / "damaged", size * 3 // 4)
    before = _contents(damaged)
    script = textwrap.dedent(f"""
        import resource, signal, sys
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        from bag_tools.cli import main
        resource.setrlimit(resource.RLIMIT_FSIZE, ({size // 4}, {size // 4}))
        sys.exit(main(["reindex", {str(damaged)!r}]))
    """)
    result = subprocess.run(
        [sys.executable, "-c", script],
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "PYTHONPATH": str(SRC)},
    )
    assert result.returncode == 2, result.stderr
    (line,) = result.stderr.strip().splitlines()
    assert line.startswith("explore-bag reindex: ") and "File too large" in line
    assert _contents(damaged) == before  # no temporary file left, the cut file as it was


def test_zero_filled_tail_counts_as_a_cut(tmp_path: Path) -> None:
    # After a power loss a file can end in blocks that were allocated but never written: zeros.
    payloads = _write_bag(tmp_path / "intact", "lz4")
    size = next((tmp_path / "intact").glob("*.mcap")).stat().st_size
    bag = _cut_copy(tmp_path / "intact", tmp_path / "zeros", size // 2, tail=bytes(4096))
    assert "reserved opcode" in BagReader(bag).error
    reindex(bag)
    recovered = _assert_complete(bag)
    assert len(recovered) > 0 and recovered == payloads[: len(recovered)]


def test_two_file_bag_gets_per_file_entries(tmp_path: Path) -> None:
    first = _write_bag(tmp_path / "a", "zstd")
    second = _write_bag(tmp_path / "b", "none")
    bag = tmp_path / "split"
    bag.mkdir()
    shutil.copy(tmp_path / "a" / "a_0.mcap", bag / "split_0.mcap")
    data = (tmp_path / "b" / "b_0.mcap").read_bytes()
    (bag / "split_1.mcap").write_bytes(data[: len(data) // 2])

    report = reindex(bag)
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as any_reader:
        recovered = [raw for _, _, raw in any_reader.messages()]
    assert recovered[:MESSAGE_COUNT] == first
    assert recovered[MESSAGE_COUNT:] == second[: len(recovered) - MESSAGE_COUNT]
    files = [(entry.path, entry.message_count) for entry in report.metadata.files]
    assert files == [("split_0.mcap", MESSAGE_COUNT), ("split_1.mcap", len(recovered) - MESSAGE_COUNT)]
    assert report.metadata.message_count == len(recovered) and BagReader(bag).complete


def test_info_suggests_reindex_for_damaged_bags_only(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _write_bag(tmp_path / "intact", "zstd")
    assert main(["info", str(tmp_path / "intact")]) == 0
    assert "Repair" not in capsys.readouterr().out
    size = next((tmp_path / "intact").glob("*.mcap")).stat().st_size
    damaged = _cut_copy(tmp_path / "intact", tmp_path / "damaged", size // 2)
    assert main(["info", str(damaged)]) == 0
    assert f"explore-bag reindex {damaged}" in capsys.readouterr().out


@pytest.mark.ros
def test_killed_recorder_reindexes_into_a_bag_every_reader_opens(
    spinner, wait_for: Callable[..., bool], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader

    bag = tmp_path / "killed"
    process = start_cli(["record", "-o", str(bag), "-a", "--compression", "zstd", "--chunk-size", "4000"])
    published = [f"frame {index} " + "x" * 200 for index in range(400)]
    try:
        talker = spinner.node("reindex_talker")
        publisher = talker.create_publisher(String, "/bag_reindex/frames", 10)
        assert wait_for(lambda: publisher.get_subscription_count() >= 1, timeout_s=20.0)
        for index, text in enumerate(published):
            publisher.publish(String(data=text))
            time.sleep(0.004)
            if index == 300:
                process.send_signal(signal.SIGKILL)  # mid-run, with messages still arriving
        output, _ = process.communicate(timeout=20)
    finally:
        if process.poll() is None:
            process.kill()
    provisional = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert provisional["message_count"] == 0 and provisional["relative_file_paths"] == ["killed_0.mcap"]
    damaged = BagReader(bag)
    assert damaged.truncated and "lists 0 messages" in (damaged.metadata_problem or "")
    in_complete_chunks = [data for topic, _, data, _ in damaged if topic == "/bag_reindex/frames"]
    assert len(in_complete_chunks) >= 100, output

    assert main(["reindex", str(bag)]) == 0
    assert "reindexed" in capsys.readouterr().out
    recovered = [data for topic, _, data, _ in BagReader(bag) if topic == "/bag_reindex/frames"]
    # Everything of the complete chunks, byte for byte and in order, and only what was published, in order.
    assert recovered[: len(in_complete_chunks)] == in_complete_chunks
    texts = [deserialize_message(data, String).data for data in recovered]
    assert texts == published[: len(texts)]

    with AnyReader([bag]) as reader:
        connection = next(c for c in reader.connections if c.topic == "/bag_reindex/frames")
        assert reader.connections and connection.ext.offered_qos_profiles[0].reliability.name.lower() == "reliable"
        via_rosbags = [raw for _, _, raw in reader.messages(connections=[connection])]
        assert [reader.deserialize(raw, connection.msgtype).data for raw in via_rosbags] == texts
    assert via_rosbags == recovered
    with open(bag / "killed_0.mcap", "rb") as file:
        mcap = make_reader(file, decoder_factories=[DecoderFactory()])
        assert mcap.get_summary().statistics.message_count == BagReader(bag).message_count
        decoded = [
            message.decoded_message.data
            for message in mcap.iter_decoded_messages(topics=["/bag_reindex/frames"], log_time_order=False)
        ]
    assert decoded == texts
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    (frames,) = [t for t in info["topics_with_message_count"] if t["topic_metadata"]["name"] == "/bag_reindex/frames"]
    assert frames["message_count"] == len(recovered)
    assert frames["topic_metadata"]["offered_qos_profiles"][0]["reliability"] == "reliable"
    assert main(["info", str(bag)]) == 0
    report = capsys.readouterr().out
    assert "Damaged" not in report and "Repair" not in report


@pytest.mark.ros
def test_play_of_a_damaged_bag_suggests_reindex(tmp_path: Path) -> None:
    _write_bag(tmp_path / "intact", "zstd")
    size = next((tmp_path / "intact").glob("*.mcap")).stat().st_size
    damaged = _cut_copy(tmp_path / "intact", tmp_path / "damaged", size // 2)
    result = subprocess.run(
        [sys.executable, "-m", "bag_tools.cli", "play", str(damaged), "--rate", "100"],
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "PYTHONPATH": str(SRC)},
    )
    assert result.returncode == 0, result.stderr
    assert f"explore-bag reindex {damaged}" in result.stdout + result.stderr
