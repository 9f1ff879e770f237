"""The shared command-line helpers: preset overrides parse the same way in every CLI."""

import pytest

from semantic_exploration.cli import parse_override, preset_with_overrides


@pytest.mark.parametrize(("text", "expected"), [
    ("camera.width=48", ("camera.width", 48)),
    ("train.learning_rate=3e-4", ("train.learning_rate", 3e-4)),
    ("map.crop_scales=1,3", ("map.crop_scales", ["1", "3"])),
    ("map.crop_scales=[1, 3]", ("map.crop_scales", [1, 3])),
    ("train.precision=bfloat16", ("train.precision", "bfloat16")),
    (" robot.holonomic = false ", ("robot.holonomic", False)),
])  # fmt: skip
def test_values_parse_as_json_lists_or_strings(text: str, expected: tuple[str, object]) -> None:
    assert parse_override(text) == expected


@pytest.mark.parametrize("text", ["camera.width", "=3", ""])
def test_a_non_assignment_is_refused(text: str) -> None:
    with pytest.raises(ValueError, match="section.field=value"):
        parse_override(text)


def test_overrides_take_the_fields_types() -> None:
    preset = preset_with_overrides("lite", ["map.crop_scales=1,5", "camera.width=48", "train.precision=float32"])
    assert preset.map.crop_scales == (1, 5) and preset.camera.width == 48 and preset.train.precision == "float32"
    with pytest.raises(ValueError, match="unknown preset field"):
        preset_with_overrides("lite", ["camera.nope=1"])
