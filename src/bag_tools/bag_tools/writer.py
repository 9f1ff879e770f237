"""Writes rosbag2 bags: a directory with ``<name>_0.mcap`` (MCAP profile ``ros2``) and ``metadata.yaml``."""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from importlib.metadata import version
from pathlib import Path
from types import TracebackType
from typing import Self

from mcap.exceptions import UnsupportedCompressionError
from mcap.writer import CompressionType, Writer

from bag_tools.metadata import (
    MCAP_METADATA_NAME,
    METADATA_FILENAME,
    BagMetadata,
    FileInformation,
    TopicMetadata,
    write_metadata_file,
)
from bag_tools.reader import metadata_from_mcap
from bag_tools.schema import (
    MessageDefinition,
    MessageDefinitionNotFoundError,
    message_definition,
    normalize_type_name,
)

DEFAULT_CHUNK_SIZE = 1024 * 1024
LIBRARY = f"bag_tools {version('bag_tools')} (rosbag2-compatible)"
PROFILE = "ros2"
_COMPRESSIONS = {"none": CompressionType.NONE, "lz4": CompressionType.LZ4, "zstd": CompressionType.ZSTD}
_LOG = logging.getLogger(__name__)


class _UnbufferedSink:
    """Hands every write straight to the OS so that a killed process leaves each finished chunk on disk.

    The MCAP writer only writes whole records (a chunk and its indexes at a time), so this costs a few system
    calls per chunk rather than per message.
    """

    def __init__(self, path: Path) -> None:
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._position = 0

    def write(self, data: bytes | bytearray | memoryview) -> int:
        view = memoryview(data)
        while view:
            written = os.write(self._fd, view)
            view = view[written:]
            self._position += written
        return len(data)

    def tell(self) -> int:
        return self._position

    def flush(self) -> None:
        """Nothing is buffered here."""

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


class BagWriter:
    """A rosbag2 (Jazzy, storage ``mcap``) writer for serialized messages.

    ``path`` is the bag directory; it must not exist or be empty. Messages go into chunks of about ``chunk_size``
    bytes; a process killed mid-recording leaves a file readable up to its last complete chunk. A provisional
    metadata.yaml (no messages yet) is written at once, as rosbag2 does, so that the directory is a bag from the
    start; ``close()`` writes the summary, the footer and the final metadata.yaml. After an ``OSError`` (e.g. a
    full disk) the writer keeps what reached the disk: ``close()`` then skips the summary and describes the
    readable part in metadata.yaml.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        compression: str = "none",
        custom_data: dict[str, str] | None = None,
    ) -> None:
        if compression not in _COMPRESSIONS:
            raise ValueError(f"compression must be one of {sorted(_COMPRESSIONS)}, not {compression!r}")
        self.path = Path(path)
        if self.path.exists() and (not self.path.is_dir() or any(self.path.iterdir())):
            raise FileExistsError(f"bag output {self.path} already exists and is not an empty directory")
        self.path.mkdir(parents=True, exist_ok=True)
        self.mcap_path = self.path / f"{self.path.resolve().name}_0.mcap"
        self.custom_data = dict(custom_data or {})
        self._sink = _UnbufferedSink(self.mcap_path)
        try:
            self._mcap = Writer(
                self._sink,  # type: ignore[arg-type]  # mcap annotates file objects; it calls write, tell, flush
                chunk_size=chunk_size,
                compression=_COMPRESSIONS[compression],
            )
        except UnsupportedCompressionError as error:
            self._sink.close()
            raise ValueError(f"{compression} compression needs a package that is not installed: {error}") from error
        self._topics: dict[str, TopicMetadata] = {}
        self._channel_ids: dict[str, int] = {}
        self._schema_ids: dict[str, int] = {}
        self._counts: dict[str, int] = {}
        self._first_time_ns: int | None = None
        self._last_time_ns = 0
        self._failure: OSError | None = None
        self._closed = False
        self._guard(lambda: self._mcap.start(profile=PROFILE, library=LIBRARY))
        self._write_metadata_file(self.metadata())

    @property
    def message_count(self) -> int:
        """Messages accepted so far."""
        return sum(self._counts.values())

    @property
    def topic_message_counts(self) -> dict[str, int]:
        """Messages accepted so far, per topic."""
        return dict(self._counts)

    @property
    def failure(self) -> OSError | None:
        """The write error that stopped this writer, if any."""
        return self._failure

    @property
    def closed(self) -> bool:
        """Whether ``close()`` has run."""
        return self._closed

    def _guard(self, operation: Callable[[], object]) -> None:
        if self._closed:
            raise ValueError(f"bag {self.path} is closed")
        if self._failure is not None:
            raise OSError(f"bag {self.path} stopped after a write error: {self._failure}") from self._failure
        try:
            operation()
        except OSError as error:
            self._failure = error
            _LOG.error(
                "writing %s failed (%s); the bag keeps the %d messages in chunks already on disk",
                self.mcap_path,
                error,
                self.message_count,
            )
            raise

    def add_topic(
        self,
        name: str,
        type: str,
        offered_qos_profiles: str = "",
        type_hash: str = "",
        serialization_format: str = "cdr",
        definition: MessageDefinition | None = None,
    ) -> None:
        """Register ``name`` with type ``pkg/msg/Type``, its offered QoS (YAML string) and ``RIHS01_...`` hash.

        The schema text is read from the installed interface files unless ``definition`` is given; a type without
        one gets an empty schema of encoding ``unknown``, as rosbag2 does.
        """
        if name in self._topics:
            raise ValueError(f"topic {name} was already added to {self.path}")
        type_name = normalize_type_name(type)
        if type_name not in self._schema_ids:
            if definition is None:
                try:
                    definition = message_definition(type_name)
                except MessageDefinitionNotFoundError as error:
                    _LOG.warning("no message definition for %s (%s): its schema will be empty", type_name, error)
                    definition = MessageDefinition("unknown", "")
            schema = definition

            def register_schema() -> None:
                self._schema_ids[type_name] = self._mcap.register_schema(
                    name=type_name, encoding=schema.encoding, data=schema.text.encode("utf-8")
                )

            self._guard(register_schema)
        metadata = {"offered_qos_profiles": offered_qos_profiles, "topic_type_hash": type_hash}

        def register_channel() -> None:
            self._channel_ids[name] = self._mcap.register_channel(
                topic=name,
                message_encoding=serialization_format,
                schema_id=self._schema_ids[type_name],
                metadata=metadata,
            )

        self._guard(register_channel)
        self._topics[name] = TopicMetadata(name, type_name, serialization_format, offered_qos_profiles, type_hash)
        self._counts[name] = 0

    def write(self, topic: str, serialized: bytes, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        """Append one serialized message; ``publish_time_ns`` defaults to the log (receive) time."""
        channel_id = self._channel_ids.get(topic)
        if channel_id is None:
            raise KeyError(f"topic {topic} was not added to {self.path}")
        sequence = self._counts[topic] + 1
        self._guard(
            lambda: self._mcap.add_message(
                channel_id=channel_id,
                log_time=log_time_ns,
                data=serialized,
                publish_time=log_time_ns if publish_time_ns is None else publish_time_ns,
                sequence=sequence,
            )
        )
        self._counts[topic] = sequence
        if self._first_time_ns is None or log_time_ns < self._first_time_ns:
            self._first_time_ns = log_time_ns
        self._last_time_ns = max(self._last_time_ns, log_time_ns)

    def flush(self) -> None:
        """End the current chunk and put it on disk, so that it survives the process being killed."""
        self._guard(self._mcap.flush)

    def metadata(self) -> BagMetadata:
        """The metadata of everything accepted so far."""
        start = self._first_time_ns or 0
        duration = self._last_time_ns - start if self._first_time_ns is not None else 0
        count = self.message_count
        return BagMetadata(
            topics=[(topic, self._counts[name]) for name, topic in self._topics.items()],
            starting_time_ns=start,
            duration_ns=duration,
            message_count=count,
            files=[FileInformation(self.mcap_path.name, start, duration, count)],
            custom_data=self.custom_data,
        )

    def close(self) -> None:
        """Finish the MCAP file (summary, footer) and write metadata.yaml. Safe to call twice."""
        if self._closed:
            return
        metadata = self.metadata()
        if self._failure is None:
            try:
                self._mcap.add_metadata(MCAP_METADATA_NAME, {"serialized_metadata": metadata.serialized()})
                self._mcap.finish()
            except OSError as error:
                self._failure = error
                _LOG.error(
                    "finishing %s failed (%s); it stays readable up to its last complete chunk", self.mcap_path, error
                )
        self._sink.close()
        self._closed = True
        if self._failure is not None:
            # Part of what was accepted never reached the disk: describe what a reader can actually get back.
            metadata = metadata_from_mcap(self.mcap_path, self.custom_data)
        self._write_metadata_file(metadata)

    def _write_metadata_file(self, metadata: BagMetadata) -> None:
        try:
            write_metadata_file(self.path, metadata)
        except OSError as error:
            _LOG.error(
                "could not write %s (%s); `explore-bag reindex %s` rebuilds it from the MCAP file",
                METADATA_FILENAME,
                error,
                self.path,
            )

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, traceback: TracebackType | None
    ) -> None:
        self.close()
