"""Pictures of a finished map: ground truth, the BEM's correct and falsely-free cells, the trajectory."""

from __future__ import annotations

import math

import cv2
import numpy as np

GT_FREE, GT_OCCUPIED, GT_UNKNOWN = (200, 200, 200), (60, 60, 60), (30, 30, 30)
CORRECT_FREE, FALSE_FREE = (80, 200, 80), (40, 40, 230)  # BGR for OpenCV
TRAJECTORY, START = (230, 120, 30), (0, 220, 255)


def lookup_grid(
    data: np.ndarray, resolution: float, origin_xyyaw: tuple[float, float, float], points_xy: np.ndarray, outside: int
) -> np.ndarray:
    """Values of an OccupancyGrid-layout grid at ``points_xy`` [N, 2] given in the grid's parent frame."""
    x0, y0, yaw = origin_xyyaw
    cos, sin = math.cos(yaw), math.sin(yaw)
    dx, dy = points_xy[:, 0] - x0, points_xy[:, 1] - y0
    cols = np.floor((cos * dx + sin * dy) / resolution).astype(np.int64)
    rows = np.floor((-sin * dx + cos * dy) / resolution).astype(np.int64)
    inside = (rows >= 0) & (rows < data.shape[0]) & (cols >= 0) & (cols < data.shape[1])
    values = np.full(len(points_xy), outside, dtype=data.dtype)
    values[inside] = data[rows[inside], cols[inside]]
    return values


def map_picture(
    bem_free: np.ndarray,
    cell_m: float,
    map_origin_xy: tuple[float, float],
    ground_truth: tuple[np.ndarray, float, tuple[float, float, float]] | None,
    trajectory_xy: np.ndarray,
    pixels_per_cell: int = 4,
    margin_m: float = 2.0,
) -> np.ndarray:
    """A BGR image (north up) of the odom-frame map, cropped to what matters.

    Ground-truth free space is light grey and walls dark; BEM cells that are truly free are green, the
    falsely-free ones red; the trajectory is a blue line from a yellow start dot.
    """
    height, width = bem_free.shape
    # The picture spans the free cells and the trajectory with a margin; ``bem_free`` may be a window of
    # the map (as /map is), so the picture can reach past it (unknown there).
    traj_cells = np.floor((trajectory_xy - np.asarray(map_origin_xy)) / cell_m).astype(int)
    free_rows, free_cols = np.nonzero(bem_free)
    ys = np.concatenate([free_rows, traj_cells[:, 1]]) if len(free_rows) + len(traj_cells) else np.zeros(1, int)
    xs = np.concatenate([free_cols, traj_cells[:, 0]]) if len(free_cols) + len(traj_cells) else np.zeros(1, int)
    pad = int(margin_m / cell_m)
    r0, r1, c0, c1 = ys.min() - pad, ys.max() + pad + 1, xs.min() - pad, xs.max() + pad + 1
    rows, cols = np.mgrid[r0:r1, c0:c1]
    centres = np.stack(
        [map_origin_xy[0] + (cols.ravel() + 0.5) * cell_m, map_origin_xy[1] + (rows.ravel() + 0.5) * cell_m], axis=1
    )
    crop = np.empty((*rows.shape, 3), dtype=np.uint8)
    crop[:] = GT_UNKNOWN
    truly_free = np.zeros(rows.size, dtype=bool)
    if ground_truth is not None:
        data, resolution, origin = ground_truth
        gt = lookup_grid(data, resolution, origin, centres, outside=-1).reshape(rows.shape)
        crop[gt == 0] = GT_FREE
        crop[gt == 100] = GT_OCCUPIED
        truly_free = (gt == 0).ravel()
    inside = (rows >= 0) & (rows < height) & (cols >= 0) & (cols < width)
    free = np.zeros(rows.shape, dtype=bool)
    free[inside] = bem_free[rows[inside], cols[inside]]
    free = free.ravel()
    flat = crop.reshape(-1, 3)
    flat[free & truly_free] = CORRECT_FREE
    flat[free & ~truly_free] = FALSE_FREE
    crop = cv2.resize(crop, None, fx=pixels_per_cell, fy=pixels_per_cell, interpolation=cv2.INTER_NEAREST)
    points = ((traj_cells - [c0, r0]) * pixels_per_cell + pixels_per_cell // 2).astype(np.int32)
    crop = np.ascontiguousarray(crop)
    if len(points) > 1:
        cv2.polylines(crop, [points.reshape(-1, 1, 2)], False, TRAJECTORY, 1, cv2.LINE_AA)
    if len(points):
        cv2.circle(crop, tuple(int(v) for v in points[0]), 3 * pixels_per_cell, START, -1)
    return np.ascontiguousarray(crop[::-1])  # row 0 is south; pictures have north up
