"""How good the segmenter of each checkpoint is where the map uses it: floor IoU, and the pixels whose floor
confidence passes the BEM threshold (precision, recall, non-floor pixels per image, and those by image row, i.e.
by distance on the floor), on pre-training's fixed validation frames (random walks in `val` buildings).

    .venv/bin/python scripts/segmenter_quality.py runs/lite16/segmenter.pt runs/lite16/checkpoint_0002400.pt

Accepts training checkpoints and explore-pretrain-seg's segmenter.pt of the preset (default lite).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch

from semantic_exploration.checkpoint import CheckpointError, load_agent_part
from semantic_exploration.cli import preset_with_overrides
from semantic_exploration.config import Preset
from semantic_exploration.perception import FLOOR_CLASS, build_segmenter, floor_confidence
from semantic_exploration.training.pretrain_seg import PretrainArgs, predict, segmentation_metrics, validation_frames

FRAMES = PretrainArgs(eval_batches=16, seed=0)
"""The validation set: pre-training's defaults (32 robots, 16 buildings, 25-step walks), 16 batches (512 frames)."""


def floor_distance_m(preset: Preset, row: int) -> float:
    """Distance along the floor of the point that image row ``row`` sees, for a level camera (inf at or above the
    horizon)."""
    camera = preset.camera
    below = row - camera.cy
    return camera.fy * camera.mount_height_m / below if below > 0 else float("inf")


def first_mapped_row(preset: Preset) -> int:
    """The top image row that the projection samples (bilinearly) for cells within ``map.projection_range_m``."""
    camera = preset.camera
    return int(camera.cy + camera.fy * camera.mount_height_m / preset.map.projection_range_m)


@torch.no_grad()
def quality(segmenter: torch.nn.Module, preset: Preset, frames: list[tuple[torch.Tensor, torch.Tensor]]) -> dict:
    """segmentation_metrics over ``frames``, and the non-floor pixels per image above the threshold by image row
    (keyed by the floor distance that row sees; the rows that the projection samples)."""
    logits, labels = predict(segmenter, frames, torch.device("cpu"))
    result = segmentation_metrics(logits, labels, preset.map.free_threshold)
    false_floor = (floor_confidence(logits) > preset.map.free_threshold) & (labels != FLOOR_CLASS)
    by_row = {
        f"{floor_distance_m(preset, row):.2f} m": false_floor[:, row].sum().item() / len(labels)
        for row in range(first_mapped_row(preset), preset.camera.height)
    }
    return {**result, "false_floor_pixels_per_image_by_row": by_row}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("checkpoints", nargs="+", type=Path)
    parser.add_argument("--preset", default="lite")
    parser.add_argument("--override", nargs="*", default=[], help="preset overrides section.field=value")
    parser.add_argument("--json", type=Path, help="also write the figures here")
    ns = parser.parse_args(argv)
    torch.set_num_threads(2)
    preset = preset_with_overrides(ns.preset, ns.override)
    frames = validation_frames(preset, FRAMES, torch.device("cpu"))
    results = {}
    print("| checkpoint | floor IoU | precision > thr | recall > thr | non-floor px > thr per image |")
    print("|---|---|---|---|---|")
    for path in ns.checkpoints:
        segmenter = build_segmenter(preset.network)
        try:
            load_agent_part(segmenter, path, preset, "segmenter")
        except CheckpointError as error:
            sys.exit(f"segmenter_quality: {error}")
        figures = results[str(path)] = quality(segmenter, preset, frames)
        print(f"| {path} | {figures['floor_iou']:.3f} | {figures['floor_precision_at_threshold']:.3f} | "
              f"{figures['floor_recall_at_threshold']:.3f} | {figures['false_floor_pixels_per_image']:.2f} |")
    for path, figures in results.items():
        rows = ", ".join(f"{key}: {value:.2f}" for key, value in figures["false_floor_pixels_per_image_by_row"].items())
        print(f"{path}: non-floor pixels above the threshold per image, by the floor distance of their row: {rows}")
    if ns.json:
        ns.json.write_text(json.dumps({"frames": len(frames) * FRAMES.num_envs, "results": results}, indent=2) + "\n")


if __name__ == "__main__":
    main()
