"""The robot's discrete moves in a grid building (exact swept-disk collision) and its noisy odometry.

A translation sweeps the robot's disk along a straight segment; it is refused, leaving the pose
unchanged, when the swept disk comes closer than the radius to any cell that is not bare floor
(anything standing there, or outside the grid). Turns never collide: the footprint is a disk.
The odometry reports the pose in the episode's odom frame; per step it adds Gaussian errors to the
translation length (executed moves only) and to the heading, so errors accumulate while the true pose
stays exact.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..actions import ACTION_UNIT_DELTAS
from ..config import RobotConfig
from .building import Building


def swept_disk_hits(
    blocked: np.ndarray, cell_m: float, start_xy: np.ndarray, end_xy: np.ndarray, radius_m: float
) -> np.ndarray:
    """bool [B]: does the disk swept from ``start_xy`` to ``end_xy`` [B, 2] come closer than ``radius_m``
    to a blocked cell of ``blocked`` [H, W] (cells outside the grid count as blocked)?"""
    start_xy = np.asarray(start_xy, dtype=np.float64)
    end_xy = np.asarray(end_xy, dtype=np.float64)
    lo = np.minimum(start_xy, end_xy) - radius_m
    hi = np.maximum(start_xy, end_xy) + radius_m
    first = np.floor(lo / cell_m).astype(np.int64)
    span = int((np.floor(hi / cell_m).astype(np.int64) - first).max()) + 1
    offsets = np.arange(span)
    cols = first[:, 0, None, None] + offsets[None, None, :]
    rows = first[:, 1, None, None] + offsets[None, :, None]
    rows, cols = np.broadcast_arrays(rows, cols)
    inside = (rows >= 0) & (rows < blocked.shape[0]) & (cols >= 0) & (cols < blocked.shape[1])
    in_grid = blocked[rows.clip(0, blocked.shape[0] - 1), cols.clip(0, blocked.shape[1] - 1)]
    cell_blocked = np.where(inside, in_grid, True)
    # Only blocked cells can refuse a move: the (element-wise, so unchanged) distances are taken for them alone.
    robot, row, col = np.nonzero(cell_blocked)
    box_lo = np.stack([cols[robot, row, col] * cell_m, rows[robot, row, col] * cell_m], axis=-1)
    distance = _segment_box_distance(start_xy[robot], end_xy[robot], box_lo, box_lo + cell_m)
    return np.bincount(robot[distance < radius_m], minlength=len(start_xy)) > 0


def _point_box_distance(p: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    gap = np.maximum(np.maximum(lo - p, p - hi), 0.0)
    return np.hypot(gap[..., 0], gap[..., 1])


def _point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = b - a
    length2 = (d**2).sum(-1)
    t = np.clip(((p - a) * d).sum(-1) / np.where(length2 > 0, length2, 1.0), 0.0, 1.0)
    closest = a + t[..., None] * d
    return np.hypot(*(p - closest).transpose(-1, *range(p.ndim - 1)))


def _segment_box_distance(a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Exact distance between segments a-b and axis-aligned boxes [lo, hi] (0 when they meet)."""
    # Disjoint convex sets are closest at a vertex of one of them: a segment end or a box corner.
    best = np.minimum(_point_box_distance(a, lo, hi), _point_box_distance(b, lo, hi))
    for corner_x in (lo[..., 0], hi[..., 0]):
        for corner_y in (lo[..., 1], hi[..., 1]):
            corner = np.stack([corner_x, corner_y], axis=-1)
            best = np.minimum(best, _point_segment_distance(corner, a, b))
    # Slab test: a segment passing through a box with both ends outside it.
    d = b - a
    with np.errstate(divide="ignore", invalid="ignore"):
        t0 = (lo - a) / d
        t1 = (hi - a) / d
    parallel = d == 0
    inside_slab = (a >= lo) & (a <= hi)
    t_near = np.where(parallel, np.where(inside_slab, -np.inf, np.inf), np.minimum(t0, t1))
    t_far = np.where(parallel, np.where(inside_slab, np.inf, -np.inf), np.maximum(t0, t1))
    enter = np.maximum(np.maximum(t_near[..., 0], t_near[..., 1]), 0.0)
    leave = np.minimum(np.minimum(t_far[..., 0], t_far[..., 1]), 1.0)
    return np.where(enter <= leave, 0.0, best)


def body_deltas(actions: np.ndarray, robot: RobotConfig) -> np.ndarray:
    """float64 [B, 3] (forward m, left m, yaw rad) of each action."""
    scale = np.array([robot.step_m, robot.step_m, robot.turn_rad])
    return ACTION_UNIT_DELTAS[np.asarray(actions, dtype=np.int64)] * scale


def compose(poses: np.ndarray, deltas: np.ndarray) -> np.ndarray:
    """Poses [B, 3] moved by body-frame deltas [B, 3] (translation first, in the pose's heading)."""
    cos, sin = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    out = poses.copy()
    out[:, 0] += cos * deltas[:, 0] - sin * deltas[:, 1]
    out[:, 1] += sin * deltas[:, 0] + cos * deltas[:, 1]
    out[:, 2] = wrap_angle(poses[:, 2] + deltas[:, 2])
    return out


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2 * np.pi) - np.pi


def try_move(
    blocked: Sequence[np.ndarray | Building] | np.ndarray | Building,
    cell_m: float,
    poses: np.ndarray,
    actions: np.ndarray,
    robot: RobotConfig,
    grid_index: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Apply ``actions`` [B] to world ``poses`` [B, 3]; returns (new poses, collided [B] bool).

    ``blocked`` is one bool [H, W] grid of non-floor cells (``~building.free``) or a building, or a list
    of them, with ``grid_index`` [B] saying which one each robot is in.
    """
    poses = np.asarray(poses, dtype=np.float64)
    deltas = body_deltas(actions, robot)
    targets = compose(poses, deltas)
    grids = [blocked] if isinstance(blocked, (np.ndarray, Building)) else list(blocked)
    grids = [~g.free if isinstance(g, Building) else g for g in grids]
    index = np.zeros(len(poses), np.int64) if grid_index is None else np.asarray(grid_index, np.int64)
    translating = np.any(deltas[:, :2] != 0, axis=1)
    collided = np.zeros(len(poses), dtype=bool)
    for g in np.unique(index[translating]):
        robots = np.nonzero(translating & (index == g))[0]
        collided[robots] = swept_disk_hits(grids[g], cell_m, poses[robots, :2], targets[robots, :2], robot.radius_m)
    return np.where(collided[:, None], poses, targets), collided


class Odometry:
    """Reported poses of ``num_robots`` robots in their odom frames, with accumulating Gaussian errors."""

    def __init__(self, robot: RobotConfig, num_robots: int) -> None:
        self.robot = robot
        self.poses = np.zeros((num_robots, 3), dtype=np.float64)

    def reset(self, robots: np.ndarray | Sequence[int]) -> None:
        """Start new episodes: the reported pose of ``robots`` returns to (0, 0, 0)."""
        self.poses[np.asarray(robots, dtype=np.int64)] = 0.0

    def step(self, actions: np.ndarray, collided: np.ndarray, rngs: Sequence[np.random.Generator]) -> np.ndarray:
        """Integrate one step of every robot (one generator each); returns the reported poses [B, 3]."""
        robot = self.robot
        deltas = body_deltas(actions, robot)
        deltas[np.asarray(collided, bool), :2] = 0.0
        length = np.hypot(deltas[:, 0], deltas[:, 1])
        trans_error = np.array([rng.normal(robot.odom_trans_mean_m, robot.odom_trans_std_m) for rng in rngs])
        yaw_error = np.radians([rng.normal(robot.odom_rot_mean_deg, robot.odom_rot_std_deg) for rng in rngs])
        moving = length > 0
        scale = np.where(moving, (length + trans_error) / np.where(moving, length, 1.0), 0.0)
        deltas[:, :2] *= scale[:, None]
        deltas[:, 2] += yaw_error
        self.poses = compose(self.poses, deltas)
        return self.poses.copy()


def relative_pose(origin: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """World ``poses`` [B, 3] expressed in the frames of ``origin`` poses [B, 3]."""
    origin = np.asarray(origin, np.float64)
    poses = np.asarray(poses, np.float64)
    dx, dy = poses[:, 0] - origin[:, 0], poses[:, 1] - origin[:, 1]
    cos, sin = np.cos(origin[:, 2]), np.sin(origin[:, 2])
    return np.stack([cos * dx + sin * dy, -sin * dx + cos * dy, wrap_angle(poses[:, 2] - origin[:, 2])], axis=1)
