"""``explore-sim``: look at the simulator's buildings and views.

``explore-sim view --split test --index 0 --preset paper --out view.png`` renders a robot's view at a
start pose as RGB | labels | depth side by side; ``explore-sim map --split test --index 0 --out map.png``
writes the building's top-down class map (rooms and corridors tinted, north up).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence

import cv2
import numpy as np
import torch

from ..config import get_preset
from .building import REGION_CORRIDOR, REGION_ROOM, SPLIT_SEEDS, generate_building, split_seed
from .render import Renderer

CLASS_COLOURS = np.array(
    [
        (170, 170, 170),  # floor
        (60, 60, 200),  # wall
        (200, 200, 120),  # ceiling
        (40, 160, 240),  # door
        (240, 240, 60),  # window
        (120, 60, 160),  # column
        (160, 110, 60),  # beam
        (220, 60, 60),  # table
        (240, 140, 40),  # chair
        (200, 80, 160),  # sofa
        (100, 200, 80),  # bookcase
        (250, 250, 250),  # board
        (30, 120, 30),  # clutter
        (90, 90, 30),  # other
    ],
    dtype=np.uint8,
)
"""RGB colour per FineClass for label images and maps."""


def label_image(labels: np.ndarray) -> np.ndarray:
    """RGB uint8 [..., 3] of a FineClass id image."""
    return CLASS_COLOURS[np.asarray(labels, np.int64)]


def depth_image(depth: np.ndarray, max_depth_m: float) -> np.ndarray:
    """RGB uint8 [H, W, 3]: near bright, far dark."""
    grey = (255.0 * (1.0 - np.clip(depth / max_depth_m, 0.0, 1.0)) ** 2).astype(np.uint8)
    return np.repeat(grey[..., None], 3, axis=-1)


def map_image(building_split: str, index: int) -> np.ndarray:
    """RGB uint8 top-down map of a building, north up."""
    b = generate_building(split_seed(building_split, index))
    rgb = label_image(b.fine_class).astype(np.float32)
    tint = np.zeros_like(rgb)
    tint[b.region_kind == REGION_ROOM] = (255, 235, 200)
    tint[b.region_kind == REGION_CORRIDOR] = (200, 230, 255)
    free = b.region_kind != 0
    rgb[free] = 0.5 * rgb[free] + 0.5 * tint[free]
    return rgb[::-1].astype(np.uint8)


def view_image(building_split: str, index: int, preset_name: str, seed: int) -> np.ndarray:
    """RGB uint8 [H, 3W, 3]: the view at a random start pose as RGB | labels | depth."""
    preset = get_preset(preset_name)
    b = generate_building(split_seed(building_split, index))
    rng = np.random.default_rng(seed)
    starts = b.start_cells("any", preset.robot.radius_m)
    x, y = b.cell_centre(starts[rng.integers(len(starts))])
    pose = torch.tensor([[x, y, rng.integers(4) * math.pi / 2]], dtype=torch.float32)
    renderer = Renderer([b], preset.camera)
    out = renderer.render(torch.zeros(1, dtype=torch.int64), pose, torch.Generator().manual_seed(seed))
    rgb = out.rgb[0].numpy()
    labels = label_image(out.labels[0].numpy())
    depth = depth_image(out.depth[0].numpy(), preset.camera.max_depth_m)
    return np.concatenate([rgb, labels, depth], axis=1)


def _write(path: str, rgb: np.ndarray) -> None:
    if not cv2.imwrite(path, rgb[..., ::-1]):
        raise SystemExit(f"could not write {path}")
    print(f"wrote {path} ({rgb.shape[1]}x{rgb.shape[0]})")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``explore-sim``."""
    parser = argparse.ArgumentParser(prog="explore-sim", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    for name, help_text in (("view", "render a robot's view"), ("map", "draw a building's top-down map")):
        sub = commands.add_parser(name, help=help_text)
        sub.add_argument("--split", default="test", choices=sorted(SPLIT_SEEDS))
        sub.add_argument("--index", type=int, default=0, help="building index within the split")
        sub.add_argument("--out", default=f"{name}.png", help="PNG file to write")
        if name == "view":
            sub.add_argument("--preset", default="paper")
            sub.add_argument("--seed", type=int, default=0, help="draws the start pose and sensor noise")
    args = parser.parse_args(argv)
    if args.command == "view":
        _write(args.out, view_image(args.split, args.index, args.preset, args.seed))
    else:
        _write(args.out, map_image(args.split, args.index))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
