"""scripts/segmenter_quality.py: the row geometry by hand, and figures for a real checkpoint's segmenter."""

import json
import math
import sys
from pathlib import Path

import pytest
import torch

from semantic_exploration.checkpoint import preset_fingerprint, save_checkpoint
from semantic_exploration.cli import preset_with_overrides
from semantic_exploration.config import LITE
from semantic_exploration.perception import build_segmenter

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import segmenter_quality  # noqa: E402


def test_floor_distance_of_rows_by_hand() -> None:
    # lite: 32x32, 90 deg, so fy = 16 and cy = 15.5; the camera 0.5 m above the floor.
    assert segmenter_quality.floor_distance_m(LITE, 17) == pytest.approx(16 * 0.5 / 1.5)
    assert segmenter_quality.floor_distance_m(LITE, 31) == pytest.approx(8 / 15.5)
    assert math.isinf(segmenter_quality.floor_distance_m(LITE, 15))
    # Cells 5 m away are seen at v = 15.5 + 8 / 5 = 17.1: rows 17 and 18 are sampled, row 16 never.
    assert segmenter_quality.first_mapped_row(LITE) == 17


def test_quality_of_a_checkpoint(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    overrides = ["map.size_cells=161", "map.crop_cells=33"]
    preset = preset_with_overrides("lite", overrides)
    segmenter = build_segmenter(preset.network, torch.Generator().manual_seed(0))
    path = tmp_path / "seg.pt"
    model = {f"segmenter.{key}": value for key, value in segmenter.state_dict().items()}
    save_checkpoint(path, {"kind": "pretrain_seg", "preset": preset_fingerprint(preset), "model": model})
    out = tmp_path / "quality.json"
    small = segmenter_quality.PretrainArgs(num_envs=2, building_pool=1, eval_batches=1)
    monkeypatch.setattr(segmenter_quality, "FRAMES", small)
    segmenter_quality.main([str(path), "--override", *overrides, "--json", str(out)])
    figures = json.loads(out.read_text())["results"][str(path)]
    assert 0.0 <= figures["floor_iou"] <= 1.0
    by_row = figures["false_floor_pixels_per_image_by_row"]
    assert list(by_row) == [f"{16 * 0.5 / (row - 15.5):.2f} m" for row in range(17, 32)]
    # Per image, the rows' non-floor pixels above the threshold add up to the whole image's.
    assert sum(by_row.values()) <= figures["false_floor_pixels_per_image"] + 1e-9
    assert str(path) in capsys.readouterr().out


def test_a_missing_checkpoint_is_one_line(tmp_path: Path) -> None:
    with pytest.raises(SystemExit, match="does not exist"):
        segmenter_quality.main([str(tmp_path / "none.pt")])
