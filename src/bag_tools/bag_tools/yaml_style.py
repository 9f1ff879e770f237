"""PyYAML laid out like yaml-cpp's ``YAML::Dump``, which rosbag2 writes its metadata with: block style, 2-space
indents, sequences indented under their key (``- name: /odom``), null as ``~``, strings plain where yaml-cpp
writes them plain and double-quoted otherwise, no line folding."""

from __future__ import annotations

import re
from typing import Any

import yaml

_PLAIN_SAFE = re.compile(r"^[A-Za-z_/.][A-Za-z0-9_/.\-]*$")
"""Strings written unquoted (yaml-cpp quotes any string that would read back as something else)."""
_YAML_KEYWORDS = frozenset({"true", "false", "yes", "no", "on", "off", "null", "~", "y", "n"})


class _YamlCppDumper(yaml.SafeDumper):
    """The pure-Python emitter (libyaml's cannot indent a sequence under its mapping key as yaml-cpp does)."""

    def increase_indent(self, flow: bool = False, indentless: bool = False) -> None:
        super().increase_indent(flow, False)


def _represent_str(dumper: yaml.SafeDumper, text: str) -> yaml.ScalarNode:
    plain = _PLAIN_SAFE.match(text) is not None and text.lower() not in _YAML_KEYWORDS
    return dumper.represent_scalar("tag:yaml.org,2002:str", text, style=None if plain else '"')


def _represent_none(dumper: yaml.SafeDumper, _: None) -> yaml.ScalarNode:
    return dumper.represent_scalar("tag:yaml.org,2002:null", "~")


_YamlCppDumper.add_representer(str, _represent_str)
_YamlCppDumper.add_representer(type(None), _represent_none)


def dump_yaml(value: Any) -> str:
    """``value`` as yaml-cpp's ``YAML::Dump`` writes it (keys in insertion order); no trailing newline."""
    text = yaml.dump(
        value, Dumper=_YamlCppDumper, default_flow_style=False, sort_keys=False, indent=2, width=float("inf"),
        allow_unicode=True,
    )  # fmt: skip
    # A lone scalar ends with PyYAML's document end marker ("...").
    return text.removesuffix("\n...\n").removesuffix("\n")
