"""Presets: the paper's numbers, documented fields, overrides."""

import dataclasses

import pytest

from semantic_exploration.config import LITE, PAPER, SECTIONS, Preset, field_docs, get_preset, with_overrides


def test_paper_numbers() -> None:
    assert (PAPER.camera.width, PAPER.camera.height) == (257, 257)
    assert PAPER.map.cell_m == 0.05
    assert PAPER.map.crop_cells == 257 and PAPER.map.crop_scales == (1, 3)
    assert PAPER.map.free_threshold == 0.8
    assert PAPER.map.visit_bonus == 20.0 and PAPER.map.bump_penalty == 20.0
    assert PAPER.robot.step_m == 0.4
    assert PAPER.train.episode_steps == 200 and PAPER.train.n_steps == 20 and PAPER.train.gamma == 0.99
    assert PAPER.train.learning_rate == 2e-5
    assert PAPER.network.seg_backbone == "resnet50" and PAPER.network.policy_trunk == "resnet18"


@pytest.mark.parametrize("section", SECTIONS)
def test_every_field_has_a_docstring(section: str) -> None:
    cls = type(getattr(PAPER, section))
    docs = field_docs(cls)
    assert {f.name for f in dataclasses.fields(cls)} == set(docs)


def test_crop_geometry_is_centred() -> None:
    for preset in (PAPER, LITE):
        assert preset.map.size_cells % 2 == 1 and preset.map.crop_cells % 2 == 1
        assert all(scale % 2 == 1 for scale in preset.map.crop_scales)


def test_overrides_and_errors() -> None:
    changed = with_overrides(LITE, {"camera.width": 32, "map.crop_scales": [1, 3], "camera.hfov_deg": 60})
    assert changed.camera.width == 32 and changed.map.crop_scales == (1, 3)
    assert isinstance(changed.camera.hfov_deg, float)
    with pytest.raises(ValueError, match="unknown preset field"):
        with_overrides(LITE, {"camera.nope": 1})
    with pytest.raises(ValueError, match="known presets"):
        get_preset("huge")


@pytest.mark.parametrize(
    ("key", "value", "error"),
    [
        ("map.crop_scales", 3, "'map.crop_scales' must be a list of int, got 3"),
        ("map.crop_scales", ["a", "b"], "'map.crop_scales' must be a list of int"),
        ("camera.width", [32], "'camera.width' must be int, got \\[32\\]"),
        ("camera.width", "wide", "'camera.width' must be int, got 'wide'"),
        ("train.learning_rate", "fast", "'train.learning_rate' must be float, got 'fast'"),
    ],
)
def test_an_override_of_the_wrong_type_is_one_value_error(key: str, value: object, error: str) -> None:
    with pytest.raises(ValueError, match=error):
        with_overrides(LITE, {key: value})


@pytest.mark.parametrize(("key", "value", "error"), [
    ("train.episode_steps", -3, "train.episode_steps must be > 0, got -3"),
    ("train.learning_rate", float("nan"), "train.learning_rate must be > 0, got nan"),
    ("train.gamma", 1.5, r"train.gamma must be within \[0, 1\], got 1.5"),
    ("train.entropy_coef", -0.1, "train.entropy_coef must be >= 0, got -0.1"),
    ("map.crop_cells", 64, "map.crop_cells must be a positive odd number, got 64"),
    ("map.size_cells", 0, "map.size_cells must be a positive odd number, got 0"),
    ("map.crop_scales", [1, 0], r"map.crop_scales must be one or more positive integers, got \(1, 0\)"),
    ("map.crop_scales", [], r"map.crop_scales must be one or more positive integers, got \(\)"),
    ("map.free_threshold", 1.2, r"map.free_threshold must be within \[0, 1\], got 1.2"),
    ("camera.hfov_deg", 180, r"camera.hfov_deg must be within \(0, 180\), got 180.0"),
    ("camera.width", 0, "camera.width must be > 0, got 0"),
    ("robot.step_m", 0, "robot.step_m must be > 0, got 0.0"),
    ("robot.odom_rot_std_deg", -1, "robot.odom_rot_std_deg must be >= 0, got -1.0"),
    ("network.policy_width", 0, "network.policy_width must be > 0, got 0"),
])  # fmt: skip
def test_a_value_outside_its_range_is_one_value_error_naming_the_field(key: str, value: object, error: str) -> None:
    # The nodes' parameters and every CLI's --override reach the configs through with_overrides.
    with pytest.raises(ValueError, match=f"^{error}$"):
        with_overrides(LITE, {key: value})


@pytest.mark.parametrize("preset", [LITE, PAPER], ids=["lite", "paper"])
def test_the_presets_and_their_edge_values_are_accepted(preset: Preset) -> None:
    edges = {"train.gamma": 1.0, "train.gae_lambda": 0.0, "map.free_threshold": 0.0, "camera.pixel_noise_std": 0.0,
             "map.crop_scales": [1], "train.entropy_coef": 0.0}  # fmt: skip
    assert with_overrides(preset, edges).map.crop_scales == (1,)


def test_precision_is_checked() -> None:
    assert with_overrides(LITE, {"train.precision": "float32"}).train.precision == "float32"
    with pytest.raises(ValueError, match="precision must be one of auto, float32, bfloat16"):
        with_overrides(LITE, {"train.precision": "float16"})
