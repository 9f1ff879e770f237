"""The metadata YAML is laid out as rosbag2's yaml-cpp writes it, and reads back as what was written."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import yaml

from bag_tools.metadata import parse_metadata
from bag_tools.yaml_style import dump_yaml

SAMPLE_METADATA = Path(__file__).resolve().parents[2] / "bags" / "sample_episode" / "metadata.yaml"


def test_the_sample_bags_metadata_is_rewritten_byte_for_byte():
    text = SAMPLE_METADATA.read_text()
    assert parse_metadata(text).to_yaml() == text


def test_the_layout_is_yaml_cpps():
    document = {
        "version": 9,
        "topics": [{"topic_metadata": {"name": "/odom", "offered_qos_profiles": [{"depth": 5, "durable": False}]}}],
        "compression_format": "",
        "relative_file_paths": ["bag_0.mcap"],
        "empty_list": [],
        "empty_map": {},
        "custom_data": None,
    }
    assert dump_yaml(document) == (
        "version: 9\n"
        "topics:\n"
        "  - topic_metadata:\n"
        "      name: /odom\n"
        "      offered_qos_profiles:\n"
        "        - depth: 5\n"
        "          durable: false\n"
        'compression_format: ""\n'
        "relative_file_paths:\n"
        "  - bag_0.mcap\n"
        "empty_list: []\n"
        "empty_map: {}\n"
        "custom_data: ~"
    )


@pytest.mark.parametrize(
    "value",
    [
        "",
        "plain/topic_name",
        "true",
        "No",
        "~",
        "12",
        "a: b",
        "- dash",
        " leading space",
        'quote " and backslash \\',
        "line\nbreak\ttab",
        "héllo",
        "word " * 40,
        {"nested": [[1, 2], {"inner": []}], "none": None, "flag": True, "ratio": 0.5},
        [{"a": {"b": {}}}, "x", -3],
    ],
)
def test_values_read_back_as_written(value: Any):
    text = dump_yaml(value)
    assert yaml.safe_load(text) == value
    if isinstance(value, str):
        assert len(text.splitlines()) == 1  # never folded: rosbag2 writes a string on one line
