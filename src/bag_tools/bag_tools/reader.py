"""A tolerant reader of rosbag2 MCAP bags: it reads everything up to the first damaged byte and says where that is.

The reader walks the MCAP records in file order and never needs the summary section, so a bag whose recorder was
killed (no footer, no metadata.yaml) or whose file was cut short or corrupted still yields every message from the
complete chunks before the damage, with a ``BagProblem`` naming the byte offset, the last good chunk and its time.
"""

from __future__ import annotations

import logging
import os
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import NamedTuple

import yaml
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, DataEnd, Footer, Header, McapRecord, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk

from bag_tools.metadata import (
    MCAP_METADATA_NAME,
    METADATA_FILENAME,
    BagMetadata,
    FileInformation,
    MetadataError,
    TopicMetadata,
    parse_metadata,
)
from bag_tools.schema import MessageDefinition

MCAP_MAGIC = b"\x89MCAP0\r\n"
_RECORD_HEADER = struct.Struct("<BQ")
_PARSED_RECORDS: dict[int, type[McapRecord]] = {
    Opcode.HEADER: Header,
    Opcode.SCHEMA: Schema,
    Opcode.CHANNEL: Channel,
    Opcode.MESSAGE: Message,
    Opcode.CHUNK: Chunk,
    Opcode.METADATA: Metadata,
    Opcode.DATA_END: DataEnd,
    Opcode.FOOTER: Footer,
}
_KNOWN_OPCODES = {int(opcode) for opcode in Opcode}
# Opcodes from 0x80 on are for user records, which readers must skip; the rest is reserved, i.e. damage.
_FIRST_USER_OPCODE = 0x80
# Decoding damaged bytes can fail in any layer (struct, mcap, the lz4 and zstd codecs each with their own error
# types, allocation of a bogus size): any failure while decoding one record means that record is damaged.
_DECODE_ERRORS = (Exception,)
_LOG = logging.getLogger(__name__)


class BagError(Exception):
    """The path holds no readable bag at all (missing, empty, not MCAP)."""


def format_time(time_ns: int) -> str:
    """``Jul  5 2024 12:55:16.567 (1720184116.567)``, the layout ``ros2 bag info`` uses (local time)."""
    moment = datetime.fromtimestamp(time_ns / 1e9, tz=UTC).astimezone()
    seconds = f"{time_ns // 1_000_000_000}.{time_ns % 1_000_000_000 // 1_000_000:03d}"
    return f"{moment:%b} {moment.day:2d} {moment:%Y %H:%M:%S}.{moment.microsecond // 1000:03d} ({seconds})"


@dataclass(frozen=True)
class BagProblem:
    """Where and why a file stops being readable; everything before ``offset`` was read."""

    file: str
    offset: int
    reason: str
    complete_chunks: int
    last_good_time_ns: int | None
    """Log time of the last readable message (the end time of the last complete chunk in chunked files)."""
    cut_short: bool = False
    """The file just stops at or inside the record at ``offset`` (a killed writer, a power loss): nothing of the
    file exists past its end. False when damaged bytes are followed by more of the file."""

    def __str__(self) -> str:
        if self.last_good_time_ns is None:
            readable = "no message is readable before it"
        elif self.complete_chunks:
            readable = (
                f"readable up to chunk {self.complete_chunks} (last message at {format_time(self.last_good_time_ns)})"
            )
        else:
            readable = f"readable up to the message at {format_time(self.last_good_time_ns)}"
        return f"{self.file}: unreadable from byte {self.offset}: {self.reason}; {readable}"


class BagMessage(NamedTuple):
    """One recorded message: ``for topic, type, data, log_time_ns in reader``."""

    topic: str
    type: str
    data: bytes
    log_time_ns: int


@dataclass
class TopicInfo:
    """A recorded topic: its metadata, the number of readable messages and the stored schema."""

    name: str
    type: str
    serialization_format: str
    offered_qos_profiles: str
    type_description_hash: str
    message_count: int
    definition: MessageDefinition


class _FileScan:
    """One pass over the records of an MCAP file; ``problem`` is set once the pass hits damage."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.problem: BagProblem | None = None
        self.complete = False
        self.complete_chunks = 0
        self.last_good_time_ns: int | None = None

    def _fail(self, offset: int, reason: str, cut_short: bool = False) -> None:
        self.problem = BagProblem(
            self.path.name, offset, reason, self.complete_chunks, self.last_good_time_ns, cut_short
        )

    def records(self) -> Iterator[McapRecord]:
        """The header, then schemas, channels, messages and metadata in file order.

        Each chunk is yielded once it checks out (CRC included), followed by the records it holds; the summary
        section's repeated schemas and channels come again at the end.
        """
        with open(self.path, "rb") as file:
            size = os.fstat(file.fileno()).st_size
            magic = file.read(len(MCAP_MAGIC))
            if magic != MCAP_MAGIC:
                self._fail(0, "the file is empty" if not magic else "not an MCAP file (bad magic bytes)")
                return
            offset = len(MCAP_MAGIC)
            while True:
                header = file.read(_RECORD_HEADER.size)
                if not header:
                    self._fail(offset, "the file ends without a footer (the recording did not finish)", True)
                    return
                if len(header) < _RECORD_HEADER.size:
                    self._fail(offset, "the file ends inside a record header", True)
                    return
                opcode, length = _RECORD_HEADER.unpack(header)
                name = Opcode(opcode).name if opcode in _KNOWN_OPCODES else f"0x{opcode:02x}"
                available = size - offset - _RECORD_HEADER.size
                if opcode not in _KNOWN_OPCODES and opcode < _FIRST_USER_OPCODE:
                    self._fail(offset, f"corrupt record header (reserved opcode {name})")
                    return
                if length > available:
                    self._fail(offset, f"{name} record of {length} bytes is cut off after {available} bytes", True)
                    return
                record_type = _PARSED_RECORDS.get(opcode)
                if record_type is None:
                    file.seek(length, os.SEEK_CUR)
                else:
                    body = file.read(length)
                    try:
                        record, inner = self._decode(record_type, body)
                    except _DECODE_ERRORS as error:
                        self._fail(offset, f"corrupt {name} record ({type(error).__name__}: {error})")
                        return
                    if isinstance(record, Footer):
                        if file.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                            self._fail(
                                offset + _RECORD_HEADER.size + length, "the closing magic bytes are missing", True
                            )
                            return
                        self.complete = True
                        return
                    if isinstance(record, Chunk):
                        self.complete_chunks += 1
                        self.last_good_time_ns = record.message_end_time
                        yield record
                        yield from inner
                    elif not isinstance(record, DataEnd):
                        if isinstance(record, Message):
                            # Unchunked files (rosbag2's "fastwrite" preset) keep messages at the top level.
                            self.last_good_time_ns = max(record.log_time, self.last_good_time_ns or 0)
                        yield record
                offset += _RECORD_HEADER.size + length

    @staticmethod
    def _decode(record_type: type[McapRecord], body: bytes) -> tuple[McapRecord, list[McapRecord]]:
        stream = ReadDataStream(_BytesReader(body))  # type: ignore[arg-type]  # mcap types IO[bytes], calls read()
        if record_type is Message:
            return Message.read(stream, len(body)), []
        record = record_type.read(stream)  # type: ignore[attr-defined]
        if isinstance(record, Chunk):
            # The CRC covers the uncompressed records, so a damaged chunk is never partly believed.
            return record, breakup_chunk(record, validate_crc=True)
        return record, []


class _BytesReader:
    """The ``read`` that ``ReadDataStream`` needs, over one record body, without copying it into a BytesIO."""

    def __init__(self, data: bytes) -> None:
        self._view = memoryview(data)
        self._position = 0

    def read(self, length: int) -> bytes:
        chunk = self._view[self._position : self._position + length]
        if len(chunk) < length:
            raise EOFError(f"record body ends {length - len(chunk)} bytes early")
        self._position += length
        return bytes(chunk)


def bag_files(directory: Path) -> tuple[list[Path], BagMetadata | None, str | None]:
    """The MCAP files of a bag directory, its parsed metadata.yaml (None if absent or unreadable) and a note on it.

    The files are those metadata.yaml lists where they exist, else every ``*.mcap`` in sorted order.
    """
    recorded: BagMetadata | None = None
    note: str | None = None
    metadata_path = directory / METADATA_FILENAME
    if metadata_path.is_file():
        try:
            recorded = parse_metadata(metadata_path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, MetadataError) as error:
            note = f"{METADATA_FILENAME} ignored: {error}"
            _LOG.warning("%s: %s", directory, note)
    else:
        note = f"no {METADATA_FILENAME} (the recording did not finish); read from the MCAP file"
    listed = [directory / entry.path for entry in recorded.files] if recorded else []
    files = [path for path in listed if path.is_file()] or sorted(directory.glob("*.mcap"))
    if not files:
        raise BagError(f"no .mcap file in {directory}")
    return files, recorded, note


def topic_info(channel: Channel, schema: Schema | None, recorded: TopicMetadata | None) -> TopicInfo:
    """A channel's topic with no messages counted yet; what the MCAP lacks is taken from metadata.yaml's entry."""
    type_name = schema.name if schema is not None and schema.name else (recorded.type if recorded else "")
    if schema is None:
        definition = MessageDefinition("unknown", "")
    else:
        definition = MessageDefinition(schema.encoding, schema.data.decode("utf-8", "replace"))
    return TopicInfo(
        name=channel.topic,
        type=type_name,
        serialization_format=channel.message_encoding,
        offered_qos_profiles=channel.metadata.get("offered_qos_profiles")
        or (recorded.offered_qos_profiles if recorded else ""),
        type_description_hash=channel.metadata.get("topic_type_hash")
        or (recorded.type_description_hash if recorded else ""),
        message_count=0,
        definition=definition,
    )


class BagReader:
    """Reads a rosbag2 directory (or one ``.mcap`` file) written by ``BagWriter``, ``ros2 bag record`` or others.

    Construction indexes the bag in one pass: ``topics()``, ``message_count``, ``start_time_ns``/``end_time_ns``
    describe what is readable, and ``problems`` (``error``, ``truncated``) say where a damaged file stops being
    readable. Iterating yields ``BagMessage(topic, type, data, log_time_ns)`` in file order (for bags recorded by
    one recorder, receive-time order). Raises ``BagError`` when there is nothing to read at all.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.recorded_metadata: BagMetadata | None = None
        self.metadata_problem: str | None = None
        if self.path.is_dir():
            self.files, self.recorded_metadata, self.metadata_problem = bag_files(self.path)
        elif self.path.is_file():
            self.files = [self.path]
        else:
            raise BagError(f"no bag at {self.path}")
        self.problems: list[BagProblem] = []
        self._topics: dict[str, TopicInfo] = {}
        self._serialized_metadata: dict[str, object] = {}
        self.message_count = 0
        self.start_time_ns: int | None = None
        self.end_time_ns: int | None = None
        self.complete = True
        self._index()
        if not self._topics and self.problems and self.problems[0].offset == 0:
            raise BagError(str(self.problems[0]))
        recorded_count = self.recorded_metadata.message_count if self.recorded_metadata is not None else None
        if recorded_count is not None and recorded_count != self.message_count:
            # A recorder writes a provisional metadata.yaml at start; one killed before its clean stop leaves it.
            self.metadata_problem = (
                f"{METADATA_FILENAME} lists {recorded_count} messages, {self.message_count} are readable"
            )

    @property
    def truncated(self) -> bool:
        """Whether some file stops being readable before its end."""
        return bool(self.problems)

    @property
    def error(self) -> str | None:
        """A readable description of every problem, or None for an intact bag."""
        return "; ".join(str(problem) for problem in self.problems) or None

    @property
    def size_bytes(self) -> int:
        """Total size of the bag's MCAP files."""
        return sum(path.stat().st_size for path in self.files)

    @property
    def ros_distro(self) -> str:
        """The distribution recorded in metadata.yaml or in the MCAP ``rosbag2`` record ('' when unknown)."""
        if self.recorded_metadata is not None and self.recorded_metadata.ros_distro:
            return self.recorded_metadata.ros_distro
        return str(self._serialized_metadata.get("ros_distro", ""))

    def topics(self) -> list[TopicInfo]:
        """The recorded topics in recording order."""
        return list(self._topics.values())

    def _recorded_topic(self, name: str) -> TopicMetadata | None:
        if self.recorded_metadata is None:
            return None
        return next((topic for topic, _ in self.recorded_metadata.topics if topic.name == name), None)

    def _index(self) -> None:
        for path in self.files:
            scan = _FileScan(path)
            schemas: dict[int, Schema] = {}
            channel_topics: dict[int, str] = {}
            for record in scan.records():
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channel_topics[record.id] = record.topic
                    self._add_channel(record, schemas.get(record.schema_id))
                elif isinstance(record, Message):
                    topic = channel_topics.get(record.channel_id)
                    if topic is not None:
                        self._count_message(topic, record.log_time)
                elif isinstance(record, Metadata) and record.name == MCAP_METADATA_NAME:
                    self._read_serialized_metadata(record)
            if scan.problem is not None:
                self.problems.append(scan.problem)
            self.complete = self.complete and scan.complete

    def _add_channel(self, channel: Channel, schema: Schema | None) -> None:
        if channel.topic not in self._topics:
            self._topics[channel.topic] = topic_info(channel, schema, self._recorded_topic(channel.topic))

    def _count_message(self, topic: str, log_time_ns: int) -> None:
        self._topics[topic].message_count += 1
        self.message_count += 1
        if self.start_time_ns is None or log_time_ns < self.start_time_ns:
            self.start_time_ns = log_time_ns
        if self.end_time_ns is None or log_time_ns > self.end_time_ns:
            self.end_time_ns = log_time_ns

    def _read_serialized_metadata(self, record: Metadata) -> None:
        try:
            document = yaml.safe_load(record.metadata.get("serialized_metadata", ""))
        except yaml.YAMLError:
            return
        if isinstance(document, dict):
            self._serialized_metadata = document

    def messages(self, topics: Iterable[str] | None = None, start_time_ns: int | None = None) -> Iterator[BagMessage]:
        """The readable messages in file order, optionally only ``topics`` and those logged at/after ``start``."""
        wanted = set(topics) if topics is not None else None
        for path in self.files:
            channel_topics: dict[int, str] = {}
            for record in _FileScan(path).records():
                if isinstance(record, Channel):
                    channel_topics[record.id] = record.topic
                elif isinstance(record, Message):
                    topic = channel_topics.get(record.channel_id)
                    if topic is None or (wanted is not None and topic not in wanted):
                        continue
                    if start_time_ns is not None and record.log_time < start_time_ns:
                        continue
                    yield BagMessage(topic, self._topics[topic].type, record.data, record.log_time)

    def __iter__(self) -> Iterator[BagMessage]:
        return self.messages()

    @property
    def duration_ns(self) -> int:
        """Time from the first to the last readable message."""
        if self.start_time_ns is None or self.end_time_ns is None:
            return 0
        return self.end_time_ns - self.start_time_ns

    def metadata(self) -> BagMetadata:
        """metadata.yaml contents describing exactly what is readable."""
        start = self.start_time_ns or 0
        topics = [
            (
                TopicMetadata(
                    topic.name,
                    topic.type,
                    topic.serialization_format,
                    topic.offered_qos_profiles,
                    topic.type_description_hash,
                ),
                topic.message_count,
            )
            for topic in self._topics.values()
        ]
        custom_data = self.recorded_metadata.custom_data if self.recorded_metadata is not None else {}
        return BagMetadata(
            topics=topics,
            starting_time_ns=start,
            duration_ns=self.duration_ns,
            message_count=self.message_count,
            files=[FileInformation(path.name, start, self.duration_ns, self.message_count) for path in self.files],
            custom_data=dict(custom_data),
            ros_distro=self.ros_distro or "jazzy",
        )


def metadata_from_mcap(path: str | os.PathLike[str], custom_data: dict[str, str] | None = None) -> BagMetadata:
    """Rebuild metadata.yaml's contents from the readable part of one MCAP file (empty when nothing is)."""
    try:
        metadata = BagReader(path).metadata()
    except BagError:
        metadata = BagMetadata(files=[FileInformation(Path(path).name, 0, 0, 0)])
    metadata.custom_data = dict(custom_data or {})
    return metadata
