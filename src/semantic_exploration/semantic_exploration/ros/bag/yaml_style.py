"""A YAML emitter that lays documents out like yaml-cpp's ``YAML::Dump``, which rosbag2 uses for its metadata."""

from __future__ import annotations

import json
import re
from typing import Any

_PLAIN_SAFE = re.compile(r"^[A-Za-z_/.][A-Za-z0-9_/.\-]*$")
_YAML_KEYWORDS = frozenset({"true", "false", "yes", "no", "on", "off", "null", "~", "y", "n"})


def _scalar(value: Any) -> str:
    if value is None:
        return "~"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return str(value)
    text = str(value)
    if _PLAIN_SAFE.match(text) and text.lower() not in _YAML_KEYWORDS:
        return text
    # A JSON string literal is a valid double-quoted YAML scalar.
    return json.dumps(text)


def _is_collection(value: Any) -> bool:
    return isinstance(value, dict | list) and len(value) > 0


def _lines(value: Any, indent: int) -> list[str]:
    pad = " " * indent
    lines: list[str] = []
    if isinstance(value, dict):
        for key, item in value.items():
            if _is_collection(item):
                lines.append(f"{pad}{key}:")
                lines.extend(_lines(item, indent + 2))
            else:
                lines.append(f"{pad}{key}: {_empty_or_scalar(item)}")
    elif isinstance(value, list):
        for item in value:
            if _is_collection(item):
                nested = _lines(item, indent + 2)
                # The first line of a nested block goes on the dash line, as in "- name: /odom".
                lines.append(f"{pad}- {nested[0][indent + 2 :]}")
                lines.extend(nested[1:])
            else:
                lines.append(f"{pad}- {_empty_or_scalar(item)}")
    else:
        lines.append(pad + _scalar(value))
    return lines


def _empty_or_scalar(value: Any) -> str:
    if isinstance(value, dict):
        return "{}"
    if isinstance(value, list):
        return "[]"
    return _scalar(value)


def dump_yaml(value: Any) -> str:
    """Block-style YAML with 2-space indents, sequences of maps written ``- key: value``; no trailing newline."""
    if not _is_collection(value):
        return _empty_or_scalar(value)
    return "\n".join(_lines(value, 0))
