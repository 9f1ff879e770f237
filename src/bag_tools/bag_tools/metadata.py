"""rosbag2's ``metadata.yaml`` (``rosbag2_bagfile_information``, format version 9, as written by Jazzy)."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from bag_tools.yaml_style import dump_yaml

METADATA_FILENAME = "metadata.yaml"
METADATA_VERSION = 9
STORAGE_IDENTIFIER = "mcap"
ROS_DISTRO = "jazzy"
MCAP_METADATA_NAME = "rosbag2"
"""Name of the MCAP metadata record in which rosbag2 repeats the bag metadata (key ``serialized_metadata``)."""


class MetadataError(ValueError):
    """metadata.yaml is not a rosbag2 metadata document."""


@dataclass
class TopicMetadata:
    """One recorded topic. ``offered_qos_profiles`` is the YAML string stored in the MCAP channel."""

    name: str
    type: str
    serialization_format: str = "cdr"
    offered_qos_profiles: str = ""
    type_description_hash: str = ""


@dataclass
class FileInformation:
    """One storage file of the bag (rosbag2's ``files`` entries)."""

    path: str
    starting_time_ns: int
    duration_ns: int
    message_count: int


@dataclass
class BagMetadata:
    """The contents of metadata.yaml."""

    topics: list[tuple[TopicMetadata, int]] = field(default_factory=list)
    """Each topic with its message count, in recording order."""
    starting_time_ns: int = 0
    duration_ns: int = 0
    message_count: int = 0
    files: list[FileInformation] = field(default_factory=list)
    custom_data: dict[str, str] = field(default_factory=dict)
    ros_distro: str = ROS_DISTRO
    storage_identifier: str = STORAGE_IDENTIFIER
    compression_format: str = ""
    compression_mode: str = ""
    version: int = METADATA_VERSION

    def to_dict(self) -> dict[str, Any]:
        """The ``rosbag2_bagfile_information`` mapping, with offered QoS profiles as a YAML list (version 9)."""
        return {
            "version": self.version,
            "storage_identifier": self.storage_identifier,
            "duration": {"nanoseconds": self.duration_ns},
            "starting_time": {"nanoseconds_since_epoch": self.starting_time_ns},
            "message_count": self.message_count,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": topic.name,
                        "type": topic.type,
                        "serialization_format": topic.serialization_format,
                        "offered_qos_profiles": (yaml.safe_load(topic.offered_qos_profiles) or [])
                        if topic.offered_qos_profiles
                        else [],
                        "type_description_hash": topic.type_description_hash,
                    },
                    "message_count": count,
                }
                for topic, count in self.topics
            ],
            "compression_format": self.compression_format,
            "compression_mode": self.compression_mode,
            "relative_file_paths": [entry.path for entry in self.files],
            "files": [
                {
                    "path": entry.path,
                    "starting_time": {"nanoseconds_since_epoch": entry.starting_time_ns},
                    "duration": {"nanoseconds": entry.duration_ns},
                    "message_count": entry.message_count,
                }
                for entry in self.files
            ],
            # yaml-cpp encodes an empty std::unordered_map as a null node.
            "custom_data": dict(self.custom_data) or None,
            "ros_distro": self.ros_distro,
        }

    def serialized(self) -> str:
        """The document rosbag2 stores in the MCAP ``rosbag2`` metadata record (no top-level key)."""
        return dump_yaml(self.to_dict())

    def to_yaml(self) -> str:
        """The text of metadata.yaml."""
        return dump_yaml({"rosbag2_bagfile_information": self.to_dict()}) + "\n"


def write_metadata_file(directory: str | os.PathLike[str], metadata: BagMetadata) -> Path:
    """Write ``directory/metadata.yaml`` atomically (a temporary file, synced, then renamed over it).

    A process killed while writing leaves the previous metadata.yaml, never half of one.
    """
    path = Path(directory) / METADATA_FILENAME
    temporary = path.with_name(f".{METADATA_FILENAME}.partial")
    try:
        with open(temporary, "w", encoding="utf-8") as file:
            file.write(metadata.to_yaml())
            file.flush()
            os.fsync(file.fileno())
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)
    return path


def parse_serialized_metadata(text: str) -> BagMetadata:
    """Read the document of an MCAP ``rosbag2`` metadata record (metadata.yaml without its top-level key)."""
    document = _load(text)
    if not isinstance(document, dict):
        raise MetadataError("the rosbag2 metadata record holds no mapping")
    return _metadata_from_mapping(document)


def _load(text: str) -> Any:
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise MetadataError(f"not valid YAML: {error}") from error


def _nanoseconds(node: Any, key: str) -> int:
    return int(node.get(key, 0) or 0) if isinstance(node, dict) else 0


def _qos_string(value: Any) -> str:
    # Versions 4 to 8 store the profiles as a YAML string, version 9 as a list; keep the string form internally.
    if isinstance(value, str):
        return value
    return dump_yaml(value) if value else ""


def parse_metadata(text: str) -> BagMetadata:
    """Read metadata.yaml of any rosbag2 version from 4 on; raises ``MetadataError`` when it is not one."""
    document = _load(text)
    info = document.get("rosbag2_bagfile_information") if isinstance(document, dict) else None
    if not isinstance(info, dict):
        raise MetadataError("no rosbag2_bagfile_information mapping")
    return _metadata_from_mapping(info)


def _metadata_from_mapping(info: dict[str, Any]) -> BagMetadata:
    try:
        topics = []
        for entry in info.get("topics_with_message_count") or []:
            topic = entry["topic_metadata"]
            topics.append(
                (
                    TopicMetadata(
                        name=str(topic["name"]),
                        type=str(topic["type"]),
                        serialization_format=str(topic.get("serialization_format", "cdr")),
                        offered_qos_profiles=_qos_string(topic.get("offered_qos_profiles")),
                        type_description_hash=str(topic.get("type_description_hash") or ""),
                    ),
                    int(entry.get("message_count", 0)),
                )
            )
        files = [
            FileInformation(
                path=str(entry["path"]),
                starting_time_ns=_nanoseconds(entry.get("starting_time"), "nanoseconds_since_epoch"),
                duration_ns=_nanoseconds(entry.get("duration"), "nanoseconds"),
                message_count=int(entry.get("message_count", 0)),
            )
            for entry in info.get("files") or []
        ]
        if not files:
            files = [FileInformation(str(path), 0, 0, 0) for path in info.get("relative_file_paths") or []]
        return BagMetadata(
            topics=topics,
            starting_time_ns=_nanoseconds(info.get("starting_time"), "nanoseconds_since_epoch"),
            duration_ns=_nanoseconds(info.get("duration"), "nanoseconds"),
            message_count=int(info.get("message_count", 0)),
            files=files,
            custom_data={str(k): str(v) for k, v in (info.get("custom_data") or {}).items()},
            ros_distro=str(info.get("ros_distro") or ""),
            storage_identifier=str(info.get("storage_identifier", "")),
            compression_format=str(info.get("compression_format") or ""),
            compression_mode=str(info.get("compression_mode") or ""),
            version=int(info.get("version", 0)),
        )
    except (KeyError, TypeError, ValueError, AttributeError) as error:
        raise MetadataError(f"malformed rosbag2 metadata: {error!r}") from error
