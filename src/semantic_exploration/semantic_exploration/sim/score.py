"""The paper's map score against the ground-truth 5 cm free grid.

A map is allocentric in the episode's odom frame: a square bool array [S, S] indexed [row = y, col = x]
with cell edge c whose centre cell [(S-1)/2, (S-1)/2] is centred on the odom origin (the true start
pose; odom x = start heading). Each map cell marked free is looked up at its centre in the building's
free grid: truly free cells add their area to ``correct_m2``, all others (obstacles, outside the
building) to ``false_m2``; the score is ``correct_m2 - false_m2``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from .building import Building


@dataclass(frozen=True)
class ScoreResult:
    """Areas in m^2 of a scored map."""

    correct_m2: float
    false_m2: float
    score_m2: float


def odom_cells_to_world(
    rows: np.ndarray, cols: np.ndarray, size: int, cell_m: float, start_pose: np.ndarray
) -> np.ndarray:
    """World (x, y) [N, 2] of the centres of odom-map cells (``rows``, ``cols``) of a [size, size] map."""
    centre = (size - 1) / 2.0
    x = (np.asarray(cols, np.float64) - centre) * cell_m
    y = (np.asarray(rows, np.float64) - centre) * cell_m
    x0, y0, yaw = (float(v) for v in start_pose)
    cos, sin = math.cos(yaw), math.sin(yaw)
    return np.stack([x0 + cos * x - sin * y, y0 + sin * x + cos * y], axis=-1)


def score_odom_map(free: np.ndarray, cell_m: float, start_pose_world: np.ndarray, building: Building) -> ScoreResult:
    """Score a bool [S, S] odom-frame map of free cells against ``building``'s ground truth."""
    free = np.asarray(free, dtype=bool)
    if free.ndim != 2 or free.shape[0] != free.shape[1]:
        raise ValueError(f"the map must be square [S, S], got {free.shape}")
    rows, cols = np.nonzero(free)
    truly_free = gt_free_at(building, odom_cells_to_world(rows, cols, free.shape[0], cell_m, start_pose_world))
    area = cell_m * cell_m
    correct = float(truly_free.sum()) * area
    false = float((~truly_free).sum()) * area
    return ScoreResult(correct, false, correct - false)


class OdomMapScorer:
    """Scores the maps of one episode, each exactly as :func:`score_odom_map` does, with the ground truth under
    every odom-map cell looked up once (a whole map then costs two counts instead of a lookup per free cell)."""

    def __init__(self, building: Building, start_pose_world: np.ndarray, size: int, cell_m: float) -> None:
        rows, cols = np.indices((size, size)).reshape(2, -1)
        world = odom_cells_to_world(rows, cols, size, cell_m, start_pose_world)
        self.truly_free = gt_free_at(building, world).reshape(size, size)
        self.cell_area_m2 = cell_m * cell_m

    def score(self, free: np.ndarray, row0: int = 0, col0: int = 0) -> ScoreResult:
        """Score a bool odom-frame map of free cells: the whole [S, S] map, or the window of it whose first
        cell is [row0, col0] (every cell outside it unknown)."""
        free = np.asarray(free, dtype=bool)
        rows, cols = free.shape
        size_rows, size_cols = self.truly_free.shape
        if row0 < 0 or col0 < 0 or row0 + rows > size_rows or col0 + cols > size_cols:
            raise ValueError(
                f"a {rows}x{cols} window at [{row0}, {col0}] does not fit the {size_rows}x{size_cols} map"
            )
        truly_free = self.truly_free[row0 : row0 + rows, col0 : col0 + cols]
        correct_cells = int(np.count_nonzero(free & truly_free))
        correct = correct_cells * self.cell_area_m2
        false = (int(np.count_nonzero(free)) - correct_cells) * self.cell_area_m2
        return ScoreResult(correct, false, correct - false)


def gt_free_at(building: Building, xy: np.ndarray) -> np.ndarray:
    """bool [N]: is world point (x, y) [N, 2] on bare floor of ``building`` (False outside it)?"""
    cells = building.world_to_cell(xy)
    rows, cols = cells[:, 0], cells[:, 1]
    inside = (rows >= 0) & (rows < building.shape[0]) & (cols >= 0) & (cols < building.shape[1])
    result = np.zeros(len(cells), dtype=bool)
    result[inside] = building.free[rows[inside], cols[inside]]
    return result


class FreeGridStack:
    """Ground-truth free grids of several buildings on one device, to score batches of maps at once."""

    def __init__(self, buildings: list[Building], device: str | torch.device = "cpu") -> None:
        self.device = torch.device(device)
        self.cell_m = buildings[0].cell_m
        self.rows = max(b.shape[0] for b in buildings)
        self.cols = max(b.shape[1] for b in buildings)
        stack = np.zeros((len(buildings), self.rows, self.cols), dtype=bool)
        for i, b in enumerate(buildings):
            stack[i, : b.shape[0], : b.shape[1]] = b.free
        self.free = torch.from_numpy(stack).to(self.device)

    def score(
        self, free_maps: torch.Tensor, map_cell_m: float, start_poses: torch.Tensor, building_index: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(correct_m2, false_m2, score_m2) [B] of bool maps [B, S, S] with world start poses [B, 3]."""
        free_maps = free_maps.to(self.device, torch.bool)
        size = free_maps.shape[-1]
        centre = (size - 1) / 2.0
        coords = (torch.arange(size, device=self.device, dtype=torch.float64) - centre) * map_cell_m
        poses = start_poses.to(self.device, torch.float64)
        cos, sin = torch.cos(poses[:, 2])[:, None, None], torch.sin(poses[:, 2])[:, None, None]
        x, y = coords[None, None, :], coords[None, :, None]
        world_x = poses[:, 0, None, None] + cos * x - sin * y
        world_y = poses[:, 1, None, None] + sin * x + cos * y
        cols = torch.floor(world_x / self.cell_m).long()
        rows = torch.floor(world_y / self.cell_m).long()
        inside = (rows >= 0) & (rows < self.rows) & (cols >= 0) & (cols < self.cols)
        b = building_index.to(self.device, torch.int64)[:, None, None]
        truly_free = inside & self.free[b, rows.clamp(0, self.rows - 1), cols.clamp(0, self.cols - 1)]
        area = map_cell_m * map_cell_m
        correct = (free_maps & truly_free).sum(dim=(1, 2)).double() * area
        false = (free_maps & ~truly_free).sum(dim=(1, 2)).double() * area
        return correct, false, correct - false
