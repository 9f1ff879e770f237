"""``explore-bag reindex``: rebuild a complete rosbag2 bag from what a damaged one still holds (``ros2 bag reindex``).

A recorder that is killed (SIGKILL, OOM, power loss) leaves an MCAP file without summary, indexes or footer and a
provisional metadata.yaml (or none); readers that rely on either refuse the bag. Reindexing rewrites each file from
its readable records with the ``mcap`` writer:

* every chunk that checks out (CRC) becomes one output chunk with the same records in the same order and the file's
  compression, so an intact bag written by this package comes out byte for byte the same;
* the chunk a cut file ends in is *salvaged message by message*: its bytes are decompressed as far as the file
  goes and each complete message of a known channel inside the chunk's recorded time range is kept, in order
  (the chunk's CRC covers all of it, so these messages are the only ones not checked by a CRC); with
  ``salvage=False`` the partial chunk is dropped instead. The report says which happened and how many;
* the summary, chunk and message indexes, the ``rosbag2`` metadata record and the footer are written anew, and
  metadata.yaml (version 9) gets the true counts and times and the offered QoS stored in the channels.

In place, each new file is written beside the old one, synced and renamed over it only once complete, then
metadata.yaml; until then the original is untouched. Damage followed by more of the file (corrupt bytes rather
than a cut) is refused in place, since what follows it would be lost: ``output`` writes the readable part to a
new bag and leaves the original as it is.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import struct
from dataclasses import dataclass, field
from pathlib import Path

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, DataEnd, Header, McapRecord, Message, Metadata, Schema
from mcap.writer import CompressionType, Writer

from bag_tools.metadata import (
    MCAP_METADATA_NAME,
    METADATA_FILENAME,
    ROS_DISTRO,
    BagMetadata,
    FileInformation,
    MetadataError,
    TopicMetadata,
    parse_serialized_metadata,
    write_metadata_file,
)
from bag_tools.reader import (
    _DECODE_ERRORS,
    _RECORD_HEADER,
    BagError,
    BagProblem,
    TopicInfo,
    _BytesReader,
    _FileScan,
    bag_files,
    topic_info,
)

_COMPRESSION_TYPES = {"": CompressionType.NONE, "zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4}
# Output chunks end where the input's did (an explicit flush per input chunk), never because of their size.
_UNLIMITED_CHUNK_SIZE = 1 << 62
# A chunk record's body: message start and end time, uncompressed size and CRC, then the compression name and the
# length of the (compressed) records.
_CHUNK_TIMES_SIZE_CRC = struct.Struct("<QQQI")
_STRING_LENGTH = struct.Struct("<I")
_RECORDS_LENGTH = struct.Struct("<Q")
_MESSAGE_FIXED_FIELDS = 2 + 4 + 8 + 8  # channel id, sequence, log time, publish time
_READ_BLOCK = 1 << 20


class ReindexError(BagError):
    """Nothing to reindex, or reindexing in place would lose data; the bag was left as it was."""


@dataclass(frozen=True)
class PartialChunk:
    """The chunk a cut file ends in: where it starts and what of it was readable."""

    offset: int
    complete_messages: int
    """Messages whose records lie wholly in the part of the chunk the file still holds."""
    kept: bool
    """True when those messages were salvaged into the new file, False when the chunk was dropped."""


@dataclass
class FileReport:
    """What reindexing did with one MCAP file of the bag."""

    source: Path
    output: Path
    messages: int
    complete_chunks: int
    problem: BagProblem | None
    partial: PartialChunk | None
    unread_bytes: int
    """Bytes after the damage that could not be read (0 for an intact file or one that is merely cut short)."""

    def __str__(self) -> str:
        chunks = f"{self.complete_chunks} complete chunk{'' if self.complete_chunks == 1 else 's'}"
        text = f"{self.output.name}: {self.messages} messages"
        if self.problem is None:
            return f"{text} in {chunks}; the file was intact"
        problem = self.problem
        text = f"{text}; {self.source.name} holds {chunks}, then is unreadable from byte {problem.offset}"
        text = f"{text}: {problem.reason}"
        if self.partial is not None:
            what = (
                f"salvaged {self.partial.complete_messages} complete messages from it (not covered by a CRC: the "
                "chunk's CRC needs all of it)"
                if self.partial.kept
                else f"dropped it with its {self.partial.complete_messages} complete messages (--drop-partial)"
            )
            text = f"{text}; the partial chunk at byte {self.partial.offset}: {what}"
        if self.unread_bytes:
            text = f"{text}; the {self.unread_bytes} bytes from the damage on were not read"
        return text


@dataclass
class ReindexReport:
    """The outcome of ``reindex``: the bag written, its metadata and one report per file."""

    source: Path
    output: Path
    metadata: BagMetadata
    files: list[FileReport] = field(default_factory=list)

    def __str__(self) -> str:
        seconds = self.metadata.duration_ns / 1e9
        where = "in place" if self.output == self.source else f"into {self.output}"
        lines = [
            f"reindexed {self.source} {where}: {self.metadata.message_count} messages on "
            f"{len(self.metadata.topics)} topics over {seconds:.3f} s"
        ]
        lines += [f"  {report}" for report in self.files]
        written = ", ".join(report.output.name for report in self.files)
        lines.append(f"wrote {written} (summary, indexes, footer) and {METADATA_FILENAME} (version 9)")
        return "\n".join(lines)


@dataclass
class _FilePlan:
    """What one pass over a file found, and so how its new version is to be written."""

    source: Path
    header: Header | None = None
    chunked: bool | None = None
    """Whether the file keeps its messages in chunks (None until a chunk or a message says)."""
    compression: str = ""
    """The first chunk's compression ('' for none), which the new file uses for all its chunks."""
    problem: BagProblem | None = None
    complete_chunks: int = 0
    partial: PartialChunk | None = None
    salvaged: list[McapRecord] = field(default_factory=list)
    unread_bytes: int = 0
    topic_counts: dict[str, int] = field(default_factory=dict)
    start_ns: int | None = None
    end_ns: int | None = None
    serialized_metadata: BagMetadata | None = None
    """The file's own ``rosbag2`` metadata record, if it holds a readable one."""

    @property
    def message_count(self) -> int:
        return sum(self.topic_counts.values())

    def count(self, topic: str, log_time_ns: int) -> None:
        self.topic_counts[topic] = self.topic_counts.get(topic, 0) + 1
        self.start_ns = log_time_ns if self.start_ns is None else min(self.start_ns, log_time_ns)
        self.end_ns = log_time_ns if self.end_ns is None else max(self.end_ns, log_time_ns)


class _Catalog:
    """Schemas, channels and topics of one file as its records arrive, counting the messages of known channels."""

    def __init__(self, plan: _FilePlan, topics: dict[str, TopicInfo], recorded: BagMetadata | None) -> None:
        self.plan = plan
        self.topics = topics
        self.recorded = {topic.name: topic for topic, _ in recorded.topics} if recorded is not None else {}
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}

    def add(self, record: McapRecord) -> bool:
        """File ``record``; False for a message of no known channel, which no reader can place."""
        if isinstance(record, Schema):
            self.schemas.setdefault(record.id, record)
        elif isinstance(record, Channel):
            if record.id not in self.channels:
                self.channels[record.id] = record
                if record.topic not in self.topics:
                    schema = self.schemas.get(record.schema_id)
                    self.topics[record.topic] = topic_info(record, schema, self.recorded.get(record.topic))
                self.plan.topic_counts.setdefault(record.topic, 0)
        elif isinstance(record, Message):
            channel = self.channels.get(record.channel_id)
            if channel is None:
                return False
            self.topics[channel.topic].message_count += 1
            self.plan.count(channel.topic, record.log_time)
        return True


def _decompressed_prefix(compression: str, data: bytes, size: int) -> bytes:
    """As much of a cut chunk's records as its compressed prefix yields (complete compressed blocks).

    Nothing when the codec is not installed or rejects the bytes: then no message of the chunk can be salvaged.
    """
    try:
        if compression == "zstd":
            import zstandard

            return zstandard.ZstdDecompressor().decompressobj().decompress(data)[:size]
        if compression == "lz4":
            import lz4.frame

            return lz4.frame.LZ4FrameDecompressor().decompress(data)[:size]
    except _DECODE_ERRORS:  # ImportError included
        return b""
    return data[:size]


def _read_tail(path: Path, offset: int) -> bytes:
    with open(path, "rb") as file:
        file.seek(offset)
        return file.read()


def _zeros_from(path: Path, offset: int) -> bool:
    """Whether the file holds only zero bytes from ``offset`` on (blocks allocated but never written, as a power
    loss leaves them): nothing was written there, so the file effectively ends at ``offset``."""
    with open(path, "rb") as file:
        file.seek(offset)
        while block := file.read(_READ_BLOCK):
            if block.count(0) != len(block):
                return False
    return True


def _partial_chunk_records(
    path: Path, offset: int, channels: dict[int, Channel]
) -> tuple[bool, list[McapRecord] | None, int]:
    """The complete records of the record cut short at ``offset``, if it is a chunk.

    Returns whether it is believably cut short by the end of the file (for a chunk: its declared length agrees with
    its own records' length), the chunk's complete records in order (None when the record is no chunk) and how many
    of them are messages. A message of an unknown channel, or logged outside the chunk's recorded time range, ends
    the salvage: the bytes from there on are not what the recorder wrote.
    """
    tail = _read_tail(path, offset)
    opcode, length = _RECORD_HEADER.unpack_from(tail)
    body = tail[_RECORD_HEADER.size :]
    if opcode != Opcode.CHUNK:
        return True, None, 0
    fixed = _CHUNK_TIMES_SIZE_CRC.size
    if len(body) < fixed + _STRING_LENGTH.size:
        return True, [], 0
    start_ns, end_ns, uncompressed_size, _ = _CHUNK_TIMES_SIZE_CRC.unpack_from(body)
    (name_length,) = _STRING_LENGTH.unpack_from(body, fixed)
    records_at = fixed + _STRING_LENGTH.size + name_length + _RECORDS_LENGTH.size
    if len(body) < records_at:
        return True, [], 0
    compression = body[fixed + _STRING_LENGTH.size : records_at - _RECORDS_LENGTH.size].decode("utf-8", "replace")
    (records_length,) = _RECORDS_LENGTH.unpack_from(body, records_at - _RECORDS_LENGTH.size)
    if records_at + records_length != length or compression not in _COMPRESSION_TYPES or start_ns > end_ns:
        return False, [], 0
    data = _decompressed_prefix(compression, body[records_at:], uncompressed_size)
    known = dict(channels)
    records: list[McapRecord] = []
    messages = 0
    position = 0
    while position + _RECORD_HEADER.size <= len(data):
        opcode, length = _RECORD_HEADER.unpack_from(data, position)
        start = position + _RECORD_HEADER.size
        if start + length > len(data):
            break  # the record the file stops in
        # mcap annotates ReadDataStream's stream IO[bytes]; it only calls read().
        stream = ReadDataStream(_BytesReader(data[start : start + length]))  # type: ignore[arg-type]
        position = start + length
        try:
            if opcode == Opcode.SCHEMA:
                records.append(Schema.read(stream))
            elif opcode == Opcode.CHANNEL:
                channel = Channel.read(stream)
                known.setdefault(channel.id, channel)
                records.append(channel)
            elif opcode == Opcode.MESSAGE and length >= _MESSAGE_FIXED_FIELDS:
                message = Message.read(stream, length)
                if message.channel_id not in known or not start_ns <= message.log_time <= end_ns:
                    break
                records.append(message)
                messages += 1
            # Other records inside chunks are skipped, as every reader does.
        except _DECODE_ERRORS:
            break
    return True, records, messages


def _plan(path: Path, topics: dict[str, TopicInfo], recorded: BagMetadata | None, salvage: bool) -> _FilePlan:
    """One pass over ``path``: what is readable, where it stops and what of the partial chunk can be kept."""
    plan = _FilePlan(path)
    catalog = _Catalog(plan, topics, recorded)
    scan = _FileScan(path)
    for record in scan.records():
        if isinstance(record, Header):
            plan.header = record
        elif isinstance(record, Chunk):
            if plan.chunked is None:
                plan.chunked, plan.compression = True, record.compression
        elif isinstance(record, Metadata):
            # The counts are rebuilt anyway; only custom data and the distro are taken from the record.
            if record.name == MCAP_METADATA_NAME and plan.serialized_metadata is None:
                with contextlib.suppress(MetadataError):
                    plan.serialized_metadata = parse_serialized_metadata(record.metadata.get("serialized_metadata", ""))
        elif not isinstance(record, DataEnd):
            if isinstance(record, Message) and plan.chunked is None:
                plan.chunked = False  # a message before any chunk: rosbag2's unchunked "fastwrite" layout
            catalog.add(record)
    plan.problem = scan.problem
    plan.complete_chunks = scan.complete_chunks
    if plan.header is None:
        reason = str(scan.problem) if scan.problem is not None else f"{path.name}: no MCAP header"
        raise ReindexError(f"{reason}: nothing to reindex")
    problem = scan.problem
    if problem is None:
        return plan
    cut_short = problem.cut_short
    if cut_short and problem.offset + _RECORD_HEADER.size <= path.stat().st_size:
        cut_short, records, messages = _partial_chunk_records(path, problem.offset, catalog.channels)
        if cut_short and records is not None:
            plan.partial = PartialChunk(problem.offset, messages, kept=salvage)
            if salvage:
                plan.salvaged = [record for record in records if catalog.add(record)]
    if not cut_short and not _zeros_from(path, problem.offset):
        plan.unread_bytes = path.stat().st_size - problem.offset
    return plan


def _rewrite(plan: _FilePlan, destination: Path, rosbag2_record: str) -> None:
    """Write the new version of ``plan.source`` to ``destination``, synced to disk."""
    assert plan.header is not None
    with open(destination, "wb") as stream:
        writer = Writer(
            stream,
            chunk_size=_UNLIMITED_CHUNK_SIZE,
            compression=_COMPRESSION_TYPES.get(plan.compression, CompressionType.NONE),
            use_chunking=plan.chunked is not False,
        )
        writer.start(profile=plan.header.profile, library=plan.header.library)
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        rosbag2_written = False

        def put(record: McapRecord) -> None:
            if isinstance(record, Schema) and record.id not in schema_ids:
                schema_ids[record.id] = writer.register_schema(record.name, record.encoding, record.data)
            elif isinstance(record, Channel) and record.id not in channel_ids:
                channel_ids[record.id] = writer.register_channel(
                    record.topic, record.message_encoding, schema_ids.get(record.schema_id, 0), record.metadata
                )
            elif isinstance(record, Message) and record.channel_id in channel_ids:
                writer.add_message(
                    channel_ids[record.channel_id], record.log_time, record.data, record.publish_time, record.sequence
                )

        for record in _FileScan(plan.source).records():
            if isinstance(record, Chunk | DataEnd):
                writer.flush()  # the input chunk before this one (or the data section) ends here
            elif isinstance(record, Metadata):
                writer.flush()
                if record.name != MCAP_METADATA_NAME:
                    writer.add_metadata(record.name, record.metadata)
                elif not rosbag2_written:
                    # Where the recorder put it (before its last chunk), with the true counts.
                    writer.add_metadata(MCAP_METADATA_NAME, {"serialized_metadata": rosbag2_record})
                    rosbag2_written = True
            elif not isinstance(record, Header):
                put(record)
        writer.flush()
        for record in plan.salvaged:
            put(record)
        if not rosbag2_written:
            writer.add_metadata(MCAP_METADATA_NAME, {"serialized_metadata": rosbag2_record})
        writer.finish()
        stream.flush()
        os.fsync(stream.fileno())


def _bag_metadata(
    topics: dict[str, TopicInfo], plans: list[_FilePlan], names: list[str], recorded: BagMetadata | None
) -> BagMetadata:
    """metadata.yaml of ``plans`` (the files so far), named ``names`` in the new bag."""
    counts: dict[str, int] = {}
    for plan in plans:
        for topic, count in plan.topic_counts.items():
            counts[topic] = counts.get(topic, 0) + count
    starts = [plan.start_ns for plan in plans if plan.start_ns is not None]
    ends = [plan.end_ns for plan in plans if plan.end_ns is not None]
    start = min(starts) if starts else 0
    files = [
        FileInformation(
            name,
            plan.start_ns or 0,
            plan.end_ns - plan.start_ns if plan.start_ns is not None and plan.end_ns is not None else 0,
            plan.message_count,
        )
        for plan, name in zip(plans, names, strict=True)
    ]
    earlier = recorded or next((p.serialized_metadata for p in plans if p.serialized_metadata is not None), None)
    return BagMetadata(
        topics=[
            (
                TopicMetadata(
                    info.name,
                    info.type,
                    info.serialization_format,
                    info.offered_qos_profiles,
                    info.type_description_hash,
                ),
                counts[name],
            )
            for name, info in topics.items()
            if name in counts
        ],
        starting_time_ns=start,
        duration_ns=max(ends) - start if starts else 0,
        message_count=sum(counts.values()),
        files=files,
        custom_data=dict(earlier.custom_data) if earlier is not None else {},
        ros_distro=(earlier.ros_distro if earlier is not None else "") or ROS_DISTRO,
        compression_format=earlier.compression_format if earlier is not None else "",
        compression_mode=earlier.compression_mode if earlier is not None else "",
    )


def _output_directory(output: Path) -> bool:
    """Make the (new or empty) output directory; True when it was created here."""
    if output.exists() and (not output.is_dir() or any(output.iterdir())):
        raise ReindexError(f"output {output} already exists and is not an empty directory")
    created = not output.exists()
    output.mkdir(parents=True, exist_ok=True)
    return created


def reindex(
    bag: str | os.PathLike[str],
    output: str | os.PathLike[str] | None = None,
    *,
    salvage: bool = True,
) -> ReindexReport:
    """Rebuild ``bag`` (a directory; an ``.mcap`` file needs ``output``) in place or into the new ``output``.

    ``salvage`` keeps the complete messages of the chunk a cut file ends in (False drops that chunk). Raises
    ``ReindexError`` when nothing is readable, when ``output`` is not new, or when damage in place is followed by
    data that would be lost; the bag is then left as it was.
    """
    source = Path(bag)
    recorded: BagMetadata | None = None
    if source.is_dir():
        files, recorded, _ = bag_files(source)
    elif source.is_file():
        if output is None:
            raise ReindexError(f"{source} is a file: give a new bag directory to write to (--output DIR)")
        files = [source]
    else:
        raise ReindexError(f"no bag at {source}")
    topics: dict[str, TopicInfo] = {}
    plans = [_plan(path, topics, recorded, salvage) for path in files]
    created = False
    if output is None:
        for plan in plans:
            if plan.unread_bytes:
                raise ReindexError(
                    f"{plan.problem}; {plan.unread_bytes} bytes follow the damage and would be lost in place: "
                    f"write the readable part to a new bag with --output DIR (the original stays as it is)"
                )
        destination = source
        names = [path.name for path in files]
    else:
        destination = Path(output)
        created = _output_directory(destination)
        names = [f"{destination.resolve().name}_{index}.mcap" for index in range(len(files))]
    report = ReindexReport(source, destination, _bag_metadata(topics, plans, names, recorded))
    written: list[tuple[Path, Path]] = []
    finished = False
    try:
        for index, (plan, name) in enumerate(zip(plans, names, strict=True)):
            final = destination / name
            temporary = final.with_name(f".{name}.reindexing")
            written.append((temporary, final))
            _rewrite(
                plan, temporary, _bag_metadata(topics, plans[: index + 1], names[: index + 1], recorded).serialized()
            )
            if output is None:
                shutil.copymode(plan.source, temporary)
            report.files.append(
                FileReport(
                    plan.source,
                    final,
                    plan.message_count,
                    plan.complete_chunks,
                    plan.problem,
                    plan.partial,
                    plan.unread_bytes,
                )
            )
        # Every new file is complete and on disk: only now do they replace the originals, metadata.yaml last.
        for temporary, final in written:
            os.replace(temporary, final)
        written.clear()
        write_metadata_file(destination, report.metadata)
        finished = True
    finally:
        for temporary, _ in written:
            temporary.unlink(missing_ok=True)
        if created and not finished and not any(destination.iterdir()):
            destination.rmdir()
    directory = os.open(destination, os.O_RDONLY)
    try:
        os.fsync(directory)  # the renames themselves
    finally:
        os.close(directory)
    return report
