"""Damaged bags: truncated, corrupted, killed recorders. Everything before the damage stays readable."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from bag_tools.cli import main
from bag_tools.metadata import parse_metadata
from bag_tools.reader import BagError, BagReader
from bag_tools.writer import BagWriter

SRC = Path(__file__).resolve().parents[2] / "src" / "bag_tools"
MESSAGE_COUNT = 60
PAYLOAD = 500


def _payload(index: int) -> bytes:
    return index.to_bytes(4, "little") * (PAYLOAD // 4)


@pytest.fixture(scope="module")
def intact_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A bag of 60 messages in chunks of about 5 messages each."""
    path = tmp_path_factory.mktemp("damage") / "intact"
    with BagWriter(path, chunk_size=2_000) as writer:
        writer.add_topic("/blob", "std_msgs/msg/String")
        for index in range(MESSAGE_COUNT):
            writer.write("/blob", _payload(index), 1_000_000_000 + index * 1_000_000)
    return path


def _copy_truncated(intact: Path, destination: Path, size: int) -> Path:
    destination.mkdir()
    source = next(intact.glob("*.mcap"))
    with open(source, "rb") as file:
        data = file.read(size)
    (destination / source.name).write_bytes(data)
    return destination


@pytest.mark.parametrize("fraction", [0.02, 0.2, 0.5, 0.77, 0.95, 0.999])
def test_truncated_bag_reads_complete_chunks_and_names_the_offset(
    intact_bag: Path, tmp_path: Path, fraction: float
) -> None:
    mcap_path = next(intact_bag.glob("*.mcap"))
    with open(mcap_path, "rb") as file:
        summary = make_reader(file).get_summary()
    chunks = sorted(summary.chunk_indexes, key=lambda chunk: chunk.chunk_start_offset)
    size = int(mcap_path.stat().st_size * fraction)
    # Messages of every chunk that ends before the cut must come back, and none of a cut chunk.
    complete = [chunk for chunk in chunks if chunk.chunk_start_offset + chunk.chunk_length <= size]
    expected_messages = 0
    with open(mcap_path, "rb") as file:
        for _, _, message in make_reader(file).iter_messages():
            if any(chunk.message_start_time <= message.log_time <= chunk.message_end_time for chunk in complete):
                expected_messages += 1
    bag = _copy_truncated(intact_bag, tmp_path / "cut", size)  # no metadata.yaml: as after a crash

    reader = BagReader(bag)
    messages = list(reader)
    assert len(messages) == expected_messages == reader.message_count
    assert [data for _, _, data, _ in messages] == [_payload(index) for index in range(expected_messages)]
    (problem,) = reader.problems
    assert reader.truncated and str(problem.offset) in reader.error
    assert problem.offset <= size and problem.complete_chunks == len(complete)
    if complete:
        assert problem.offset >= complete[-1].chunk_start_offset + complete[-1].chunk_length
        assert problem.last_good_time_ns == complete[-1].message_end_time
        assert "readable up to chunk" in str(problem)


def test_corrupted_chunk_stops_before_it(intact_bag: Path, tmp_path: Path) -> None:
    mcap_path = next(intact_bag.glob("*.mcap"))
    with open(mcap_path, "rb") as file:
        chunks = sorted(make_reader(file).get_summary().chunk_indexes, key=lambda chunk: chunk.chunk_start_offset)
    data = bytearray(mcap_path.read_bytes())
    third = chunks[2]
    data[third.chunk_start_offset + third.chunk_length - 10] ^= 0xFF  # a flipped bit inside the records
    bag = tmp_path / "corrupt"
    shutil.copytree(intact_bag, bag)
    next(bag.glob("*.mcap")).write_bytes(bytes(data))

    reader = BagReader(bag)
    before = sum(1 for _ in reader)
    (problem,) = reader.problems
    assert problem.offset == third.chunk_start_offset and "CRC" in problem.reason
    assert before == reader.message_count and before < MESSAGE_COUNT
    assert problem.complete_chunks == 2


def test_info_and_play_of_damaged_bags_give_clear_errors(
    intact_bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    size = next(intact_bag.glob("*.mcap")).stat().st_size
    bag = _copy_truncated(intact_bag, tmp_path / "cut", size // 2)
    assert main(["info", str(bag)]) == 0
    report = capsys.readouterr().out
    assert "Damaged:" in report and "unreadable from byte" in report and "Topic: /blob" in report
    assert "no metadata.yaml" in report

    not_mcap = tmp_path / "garbage"
    not_mcap.mkdir()
    (not_mcap / "garbage_0.mcap").write_bytes(b"this is not an mcap file")
    assert main(["info", str(not_mcap)]) == 2
    assert "bad magic" in capsys.readouterr().err
    assert main(["play", str(tmp_path / "missing")]) == 2
    assert "no bag at" in capsys.readouterr().err
    with pytest.raises(BagError):
        BagReader(tmp_path / "missing")


def test_sigkill_during_recording_leaves_complete_chunks(tmp_path: Path) -> None:
    # A writer process killed mid-recording: no footer, no summary, no metadata.yaml.
    script = textwrap.dedent(f"""
        import sys, time
        from bag_tools.writer import BagWriter
        writer = BagWriter({str(tmp_path / "killed")!r}, chunk_size=4_000)
        writer.add_topic("/blob", "std_msgs/msg/String")
        for index in range(1_000_000):
            writer.write("/blob", index.to_bytes(4, "little") * 100, 1_000 + index)
            if index == 50:
                print("recording", flush=True)
            time.sleep(0.0005)
    """)
    process = subprocess.Popen(
        [sys.executable, "-c", script], stdout=subprocess.PIPE, text=True, env={**os.environ, "PYTHONPATH": str(SRC)}
    )
    assert process.stdout is not None and process.stdout.readline().strip() == "recording"
    time.sleep(0.3)
    os.kill(process.pid, signal.SIGKILL)
    process.wait(timeout=10)
    # Only the provisional metadata.yaml of the start is there, which lists no message.
    assert parse_metadata((tmp_path / "killed" / "metadata.yaml").read_text()).message_count == 0

    reader = BagReader(tmp_path / "killed")
    messages = list(reader)
    assert len(messages) >= 50 and reader.truncated and reader.problems[0].complete_chunks >= 5
    assert [data for _, _, data, _ in messages] == [index.to_bytes(4, "little") * 100 for index in range(len(messages))]
    assert reader.problems[0].last_good_time_ns == messages[-1].log_time_ns
    assert reader.metadata_problem == f"metadata.yaml lists 0 messages, {len(messages)} are readable"


def test_truncated_unchunked_file_keeps_messages_before_the_cut(tmp_path: Path) -> None:
    # rosbag2's "fastwrite" preset writes messages outside chunks; a cut file keeps all complete records.
    bag = tmp_path / "fastwrite"
    bag.mkdir()
    mcap_path = bag / "fastwrite_0.mcap"
    with open(mcap_path, "wb") as file:
        writer = Writer(file, use_chunking=False)
        writer.start(profile="ros2", library="test")
        schema = writer.register_schema("std_msgs/msg/String", "ros2msg", b"string data")
        channel = writer.register_channel("/blob", "cdr", schema, {"offered_qos_profiles": ""})
        for index in range(MESSAGE_COUNT):
            writer.add_message(channel, 1_000 + index, _payload(index), 1_000 + index)
        writer.finish()
    data = mcap_path.read_bytes()
    mcap_path.write_bytes(data[: len(data) // 2])

    reader = BagReader(bag)
    messages = list(reader)
    assert 0 < len(messages) < MESSAGE_COUNT
    assert [payload for _, _, payload, _ in messages] == [_payload(index) for index in range(len(messages))]
    assert reader.problems[0].last_good_time_ns == messages[-1].log_time_ns
    assert "readable up to the message at" in reader.error


@pytest.mark.parametrize("compression", ["none", "zstd", "lz4"])
def test_random_damage_never_raises(tmp_path: Path, compression: str) -> None:
    bag = tmp_path / "fuzzed"
    with BagWriter(bag, chunk_size=1_500, compression=compression) as writer:
        writer.add_topic("/blob", "std_msgs/msg/String")
        for index in range(60):
            writer.write("/blob", _payload(index)[: 20 + index * 5], index)
    mcap_path = next(bag.glob("*.mcap"))
    intact = mcap_path.read_bytes()
    rng = np.random.default_rng(7)
    for _ in range(40):
        damaged = bytearray(intact)
        for position in rng.integers(0, len(damaged), size=rng.integers(1, 4)):
            damaged[position] = int(rng.integers(0, 256))
        if rng.random() < 0.3:
            damaged = damaged[: int(rng.integers(0, len(damaged)))]
        mcap_path.write_bytes(bytes(damaged))
        try:
            reader = BagReader(bag)
        except BagError:
            continue  # nothing readable at all (e.g. the magic bytes were hit): a clear error, not a crash
        assert sum(1 for _ in reader) == reader.message_count
