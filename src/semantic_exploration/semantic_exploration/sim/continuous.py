"""Continuous motion of the simulated robot: a body-frame velocity held and integrated in fixed time steps.

The discrete simulator teleports the robot by one whole action; a real base moves while it is told to.
:class:`ContinuousRobot` integrates (linear.x, linear.y, angular.z) exactly over each step (the pose moves
along the arc of a constant twist), holonomic or diff-drive (``diff_drive`` ignores linear.y, as such
bases do). Collisions use the discrete robot's exact swept-disk test (``robot.swept_disk_hits``): a step
whose sweep would bring the disk closer than its radius to a non-floor cell is cut where it first
touches (bisection of the step's translation), and the robot stays there until commanded away; turns
never collide (the footprint is a disk).

The reported odometry integrates the executed motion with the preset's noise, scaled so that one
action's worth of motion (``step_m`` of translation, or ``turn_rad`` of turning) draws, in distribution,
the discrete odometry's per-step errors: a translation error of mean ``odom_trans_mean_m * f`` and std
``odom_trans_std_m * sqrt(f)`` for a step that moves ``f * step_m``, and a heading error likewise from
the step's fraction of an action (translation and turning together).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..config import RobotConfig
from .robot import compose, swept_disk_hits

DRIVES = ("holonomic", "diff_drive")
"""Motion models: omni-directional, or two driven wheels (no sideways motion)."""

CONTACT_BISECTIONS = 12
"""Halvings of a blocked step's translation when finding the point of contact (the step / 4096)."""


def twist_displacement(linear_x: float, linear_y: float, angular_z: float, dt: float) -> np.ndarray:
    """(forward, left, yaw) displacement in the starting body frame after holding a twist for ``dt`` s."""
    yaw = angular_z * dt
    if abs(yaw) < 1e-9:
        return np.array([linear_x * dt, linear_y * dt, yaw])
    sin, cos = math.sin(yaw), math.cos(yaw)
    forward = (linear_x * sin + linear_y * (cos - 1.0)) / angular_z
    left = (linear_x * (1.0 - cos) + linear_y * sin) / angular_z
    return np.array([forward, left, yaw])


@dataclass(frozen=True)
class TickResult:
    """What one integration step did."""

    blocked: bool
    """The commanded translation was stopped by an obstacle (a bumper would press)."""
    velocity: np.ndarray
    """Executed body-frame (linear.x, linear.y, angular.z) over the step, as odometry reports its twist."""


class ContinuousRobot:
    """One robot moving continuously in a grid building; true pose in the world, reported pose in odom."""

    def __init__(
        self,
        blocked: np.ndarray,
        cell_m: float,
        robot: RobotConfig,
        drive: str,
        pose: np.ndarray,
        rng: np.random.Generator,
    ) -> None:
        if drive not in DRIVES:
            raise ValueError(f"drive must be one of {DRIVES}, got {drive!r}")
        self.blocked = blocked
        self.cell_m = cell_m
        self.robot = robot
        self.drive = drive
        self.rng = rng
        self.true_pose = np.asarray(pose, np.float64).copy()
        self.odom_pose = np.zeros(3)
        self.velocity = np.zeros(3)
        self._noisy = any(
            v != 0.0
            for v in (robot.odom_trans_mean_m, robot.odom_trans_std_m, robot.odom_rot_mean_deg, robot.odom_rot_std_deg)
        )

    def reset(self, pose: np.ndarray) -> None:
        """Place the robot at world ``pose``, at rest; odometry restarts at (0, 0, 0)."""
        self.true_pose = np.asarray(pose, np.float64).copy()
        self.odom_pose = np.zeros(3)
        self.velocity = np.zeros(3)

    def tick(self, linear_x: float, linear_y: float, angular_z: float, dt: float) -> TickResult:
        """Hold the twist for ``dt`` seconds from the current pose."""
        if self.drive == "diff_drive":
            linear_y = 0.0
        delta = twist_displacement(linear_x, linear_y, angular_z, dt)
        target = compose(self.true_pose[None], delta[None])[0]
        start_xy, end_xy = self.true_pose[:2], target[:2]
        blocked = bool(np.any(delta[:2] != 0.0)) and self._hits(start_xy, end_xy)
        if blocked:
            free, hit = 0.0, 1.0
            for _ in range(CONTACT_BISECTIONS):
                middle = 0.5 * (free + hit)
                if self._hits(start_xy, start_xy + middle * (end_xy - start_xy)):
                    hit = middle
                else:
                    free = middle
            target[:2] = start_xy + free * (end_xy - start_xy)
            cos, sin = math.cos(self.true_pose[2]), math.sin(self.true_pose[2])
            chord = target[:2] - start_xy
            delta[:2] = (cos * chord[0] + sin * chord[1], -sin * chord[0] + cos * chord[1])
        self.true_pose = target
        self.odom_pose = compose(self.odom_pose[None], self._reported(delta)[None])[0]
        self.velocity = delta / dt if dt > 0 else np.zeros(3)
        return TickResult(blocked, self.velocity.copy())

    def _hits(self, start_xy: np.ndarray, end_xy: np.ndarray) -> bool:
        return bool(swept_disk_hits(self.blocked, self.cell_m, start_xy[None], end_xy[None], self.robot.radius_m)[0])

    def _reported(self, delta: np.ndarray) -> np.ndarray:
        """The executed displacement as the noisy odometry reports it."""
        if not self._noisy:
            return delta
        robot = self.robot
        reported = delta.copy()
        length = float(np.hypot(delta[0], delta[1]))
        moved = length / robot.step_m
        turned = abs(float(delta[2])) / robot.turn_rad
        if length > 0.0:
            error = self.rng.normal(robot.odom_trans_mean_m * moved, robot.odom_trans_std_m * math.sqrt(moved))
            reported[:2] *= (length + error) / length
        share = moved + turned
        if share > 0.0:
            yaw_error = self.rng.normal(robot.odom_rot_mean_deg * share, robot.odom_rot_std_deg * math.sqrt(share))
            reported[2] += math.radians(yaw_error)
        return reported
