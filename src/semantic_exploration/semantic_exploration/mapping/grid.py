"""Layout of the allocentric bird-view maps (AEM, BEM) in the odom frame.

Every robot has one square grid of ``S = MapConfig.size_cells`` (odd) cells of edge ``c = MapConfig.cell_m``,
indexed ``[row, col] = [y, x]`` (row 0 is the south edge, as in docs/conventions.md). The centre cell
``[(S-1)/2, (S-1)/2]`` is centred on the odom origin (the robot's pose at episode start), so cell ``[r, k]`` has
its centre at ``((k - (S-1)/2) c, (r - (S-1)/2) c)`` and the grid's corner (OccupancyGrid origin) is at
``(-S c / 2, -S c / 2)``.

Border: evidence that falls outside the grid is dropped, and anything that reads the grid (crops) reads the
outside as 0, i.e. unknown.
"""

from __future__ import annotations

import torch

from semantic_exploration.config import MapConfig


def centre_index(map_cfg: MapConfig) -> float:
    """Row (= column) index of the cell centred on the odom origin."""
    return (map_cfg.size_cells - 1) / 2.0


def cell_coordinates(x: torch.Tensor, y: torch.Tensor, map_cfg: MapConfig) -> tuple[torch.Tensor, torch.Tensor]:
    """Continuous (row, col) of odom-frame points; integer values are cell centres."""
    centre = centre_index(map_cfg)
    return y / map_cfg.cell_m + centre, x / map_cfg.cell_m + centre


def nearest_cell(x: torch.Tensor, y: torch.Tensor, map_cfg: MapConfig) -> tuple[torch.Tensor, torch.Tensor]:
    """(row, col) int64 of the cell containing each odom-frame point (may lie outside the grid)."""
    row, col = cell_coordinates(x, y, map_cfg)
    return torch.floor(row + 0.5).long(), torch.floor(col + 0.5).long()


def cell_centre_xy(row: torch.Tensor, col: torch.Tensor, map_cfg: MapConfig) -> tuple[torch.Tensor, torch.Tensor]:
    """Odom-frame (x, y) of cell centres given their (row, col)."""
    centre = centre_index(map_cfg)
    return (col - centre) * map_cfg.cell_m, (row - centre) * map_cfg.cell_m
