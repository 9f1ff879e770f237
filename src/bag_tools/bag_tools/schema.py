"""Message definition text for MCAP schemas, assembled exactly as rosbag2's ``LocalMessageDefinitionSource``.

rosbag2 stores, for each topic type, the installed ``share/<pkg>/msg/<Type>.msg`` text followed by every
(recursive, deduplicated) dependency, each after a line of 80 ``=`` and ``MSG: pkg/Type``. Readers such as
Foxglove, ``rosbags`` and ``mcap_ros2`` decode messages with nothing but that text, so it must match.
"""

from __future__ import annotations

import functools
import importlib
import importlib.util
import json
import os
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

DELIMITER_LINE = "=" * 80 + "\n"
"""The separator rosbag2 writes before each dependency's definition."""

# Same expressions as rosbag2 (std::regex, ECMAScript): a field type at the start of a line, optionally an array.
_MSG_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_IDL_INCLUDE = re.compile(r"(?:^|\n)#include\s+(?:\"|<)([a-zA-Z0-9_/]+)\.idl(?:\"|>)")
_PRIMITIVE_TYPES = frozenset(
    {
        "bool",
        "byte",
        "char",
        "float32",
        "float64",
        "int8",
        "uint8",
        "int16",
        "uint16",
        "int32",
        "uint32",
        "int64",
        "uint64",
        "string",
    }
)
_ROS_NAME = r"[a-zA-Z][a-zA-Z0-9_]*"
_TYPE_WITHOUT_NAMESPACE = re.compile(rf"^({_ROS_NAME})/({_ROS_NAME})$")
_TYPE_WITH_NAMESPACE = re.compile(rf"^({_ROS_NAME})/({_ROS_NAME})/({_ROS_NAME})$")
_MAX_RECURSION_DEPTH = 50


class MessageDefinitionNotFoundError(LookupError):
    """No installed ``.msg`` or ``.idl`` file defines the requested type."""


@dataclass(frozen=True)
class MessageDefinition:
    """A schema as rosbag2 stores it: ``encoding`` is ``ros2msg``, ``ros2idl`` or ``unknown``."""

    encoding: str
    text: str


def split_type_name(type_name: str) -> tuple[str, str, str]:
    """``pkg/msg/Type`` or ``pkg/Type`` -> ``(pkg, namespace, Type)``; raises ``ValueError`` for anything else."""
    if match := _TYPE_WITHOUT_NAMESPACE.match(type_name):
        return match[1], "msg", match[2]
    if match := _TYPE_WITH_NAMESPACE.match(type_name):
        return match[1], match[2], match[3]
    raise ValueError(f"invalid message type name {type_name!r} (expected pkg/msg/Type)")


def normalize_type_name(type_name: str) -> str:
    """The ``pkg/msg/Type`` form that rosbag2 uses for topic types and schema names."""
    package, namespace, name = split_type_name(type_name)
    return f"{package}/{namespace}/{name}"


def _share_directory_candidates(package: str) -> list[Path]:
    candidates = []
    try:
        from ament_index_python.packages import get_package_share_directory

        candidates.append(Path(get_package_share_directory(package)))
    except (LookupError, OSError, ValueError):
        # Not sourced (AMENT_PREFIX_PATH unset) or not registered in the ament index: try the prefixes below.
        pass
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            candidates.append(Path(prefix) / "share" / package)
    candidates.append(Path(sys.prefix) / "share" / package)
    # A package installed as <prefix>/lib/pythonX.Y/site-packages/<pkg> keeps its interfaces in <prefix>/share/<pkg>.
    try:
        spec = importlib.util.find_spec(package)
    except (ImportError, ValueError):
        spec = None
    if spec is not None and spec.submodule_search_locations:
        for location in spec.submodule_search_locations:
            package_dir = Path(location).resolve()
            if len(package_dir.parents) > 3:
                candidates.append(package_dir.parents[3] / "share" / package)
    return candidates


@functools.cache
def package_share_directory(package: str) -> Path:
    """The ``share/<package>`` directory holding the package's interface files."""
    for candidate in _share_directory_candidates(package):
        if candidate.is_dir():
            return candidate
    raise MessageDefinitionNotFoundError(f"package {package!r} has no share directory")


@functools.cache
def _load_definition_file(type_name: str, extension: str) -> str:
    package, namespace, name = split_type_name(type_name)
    path = package_share_directory(package) / namespace / f"{name}{extension}"
    try:
        return path.read_text(encoding="utf-8")
    except OSError as error:
        raise MessageDefinitionNotFoundError(f"no {extension} file for {type_name} ({path})") from error


def _dependencies(text: str, extension: str, package: str) -> list[str]:
    if extension == ".idl":
        return sorted({match[1] for match in _IDL_INCLUDE.finditer(text)})
    found = set()
    for match in _MSG_FIELD_TYPE.finditer(text):
        field_type = match[1]
        if field_type in _PRIMITIVE_TYPES:
            continue
        found.add(field_type if "/" in field_type else f"{package}/{field_type}")
    # rosbag2 keeps dependencies in a std::set, so they are appended in byte-wise sorted order.
    return sorted(found)


def _full_text(root_type: str, extension: str) -> str:
    label = "MSG: " if extension == ".msg" else "IDL: "
    seen: set[str] = set()

    def append_recursive(type_name: str, depth: int) -> str:
        if depth <= 0:
            raise RecursionError(f"reached max recursion depth resolving definition of {root_type}")
        package = split_type_name(type_name)[0]
        text = _load_definition_file(type_name, extension)
        result = text
        for dependency in _dependencies(text, extension, package):
            if dependency not in seen:
                seen.add(dependency)
                result += "\n" + DELIMITER_LINE + label + dependency + "\n" + append_recursive(dependency, depth - 1)
        return result

    if extension == ".idl":
        return DELIMITER_LINE + label + root_type + "\n" + append_recursive(root_type, _MAX_RECURSION_DEPTH)
    return append_recursive(root_type, _MAX_RECURSION_DEPTH)


@functools.cache
def message_definition(type_name: str) -> MessageDefinition:
    """The schema rosbag2 would store for ``type_name`` (``pkg/msg/Type``): ``.msg`` text, else ``.idl`` text.

    Raises ``MessageDefinitionNotFoundError`` when neither is installed and ``ValueError`` for a malformed name.
    """
    try:
        return MessageDefinition("ros2msg", _full_text(type_name, ".msg"))
    except MessageDefinitionNotFoundError:
        return MessageDefinition("ros2idl", _full_text(type_name, ".idl"))


@functools.cache
def type_description_hash(type_name: str) -> str:
    """The ``RIHS01_<hex>`` hash of ``pkg/msg/Type`` from its installed type description (``<Type>.json``).

    This is the hash a publisher advertises; '' when the package ships no type description.
    """
    package, namespace, name = split_type_name(type_name)
    try:
        path = package_share_directory(package) / namespace / f"{name}.json"
        description = json.loads(path.read_text(encoding="utf-8"))
    except (MessageDefinitionNotFoundError, OSError, ValueError):
        return ""
    wanted = f"{package}/{namespace}/{name}"
    for entry in description.get("type_hashes", []):
        if entry.get("type_name") == wanted:
            return str(entry.get("hash_string", ""))
    return ""


def clear_definition_caches() -> None:
    """Forget cached share directories, definitions and hashes (after interface packages change at runtime)."""
    for cached in (package_share_directory, _load_definition_file, message_definition, type_description_hash):
        cached.cache_clear()


def import_message_type(type_name: str) -> Any:
    """The Python class of ``pkg/msg/Type`` (via rosidl_runtime_py when installed, else ``pkg.msg.Type``)."""
    try:
        from rosidl_runtime_py.utilities import get_message
    except ImportError:
        package, namespace, name = split_type_name(type_name)
        module = importlib.import_module(f"{package}.{namespace}")
        try:
            return getattr(module, name)
        except AttributeError as error:
            raise ImportError(f"{package}.{namespace} has no message {name}") from error
    return get_message(type_name)
