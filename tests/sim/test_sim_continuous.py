"""Continuous motion: the twist integrator is exact, contact stops the robot without overlap, odometry noise
per action matches the discrete odometry's."""

import math

import numpy as np
import pytest

from semantic_exploration.config import RobotConfig
from semantic_exploration.sim.building import rectangular_room
from semantic_exploration.sim.continuous import ContinuousRobot, twist_displacement
from semantic_exploration.sim.robot import compose, relative_pose


def fine_integration(twist: tuple[float, float, float], dt: float, steps: int = 20000) -> np.ndarray:
    """Euler integration in tiny steps, independent of the closed form."""
    pose = np.zeros(3)
    h = dt / steps
    for _ in range(steps):
        cos, sin = math.cos(pose[2]), math.sin(pose[2])
        pose = pose + h * np.array([cos * twist[0] - sin * twist[1], sin * twist[0] + cos * twist[1], twist[2]])
    return pose


@pytest.mark.parametrize(
    "twist", [(0.3, 0.0, 0.0), (0.0, -0.2, 0.0), (0.0, 0.0, 1.2), (0.25, 0.1, 0.8), (-0.2, 0.05, -2.0)]
)
def test_twist_displacement_is_the_exact_arc(twist: tuple[float, float, float]) -> None:
    np.testing.assert_allclose(twist_displacement(*twist, 0.5), fine_integration(twist, 0.5), atol=1e-4)


def open_room_robot(drive: str, pose: tuple[float, float, float], robot: RobotConfig | None = None) -> ContinuousRobot:
    room = rectangular_room(4.0, 4.0)
    return ContinuousRobot(
        ~room.free, room.cell_m, robot or RobotConfig(), drive, np.array(pose), np.random.default_rng(0)
    )


def test_holonomic_moves_sideways_and_diff_drive_does_not() -> None:
    holonomic = open_room_robot("holonomic", (2.0, 2.0, math.pi / 2))
    diff = open_room_robot("diff_drive", (2.0, 2.0, math.pi / 2))
    for _ in range(50):
        holonomic.tick(0.0, 0.2, 0.0, 0.02)
        diff.tick(0.0, 0.2, 0.0, 0.02)
    np.testing.assert_allclose(holonomic.true_pose, [2.0 - 0.2, 2.0, math.pi / 2], atol=1e-9)  # left of north is west
    np.testing.assert_allclose(diff.true_pose, [2.0, 2.0, math.pi / 2], atol=1e-12)
    np.testing.assert_allclose(
        holonomic.odom_pose, relative_pose(np.array([[2.0, 2.0, math.pi / 2]]), holonomic.true_pose[None])[0], atol=1e-9
    )


def disk_overlaps_wall(room_blocked: np.ndarray, cell_m: float, xy: np.ndarray, radius: float) -> bool:
    """Independent check by dense sampling of the disk."""
    angles = np.linspace(0, 2 * math.pi, 128, endpoint=False)
    radii = np.linspace(0, radius * 0.999, 16)
    points = xy + np.stack([np.outer(radii, np.cos(angles)).ravel(), np.outer(radii, np.sin(angles)).ravel()], 1)
    cells = np.floor(points[:, ::-1] / cell_m).astype(int)
    return bool(room_blocked[cells[:, 0], cells[:, 1]].any())


@pytest.mark.parametrize("drive", ["holonomic", "diff_drive"])
def test_contact_stops_the_robot_at_the_wall(drive: str) -> None:
    robot = open_room_robot(drive, (3.5, 2.0, 0.0))  # the east wall's face is at x = 4.05
    radius = robot.robot.radius_m
    blocked_ticks = 0
    for _ in range(100):
        result = robot.tick(0.5, 0.0, 0.0, 0.02)
        blocked_ticks += result.blocked
        assert not disk_overlaps_wall(robot.blocked, robot.cell_m, robot.true_pose[:2], radius)
    assert abs(blocked_ticks - (100 - 37)) <= 1  # 0.37 m to contact at 1 cm per tick
    assert robot.true_pose[0] == pytest.approx(4.05 - radius, abs=0.01 / 4096 + 1e-9)
    np.testing.assert_allclose(robot.velocity[:2], 0.0, atol=1e-6)  # pressed against the wall: no motion
    # Turning in contact is free, and so is driving away.
    assert not robot.tick(0.0, 0.0, 1.0, 0.1).blocked
    robot.tick(0.0, 0.0, -1.0, 0.1)
    away = robot.tick(-0.5, 0.0, 0.0, 0.1)
    assert not away.blocked and away.velocity[0] == pytest.approx(-0.5)


def test_zero_noise_odometry_is_exact_and_noisy_odometry_per_action_matches_the_discrete_one() -> None:
    exact = open_room_robot("holonomic", (1.0, 1.0, 0.3))
    for twist in [(0.2, 0.0, 0.0)] * 20 + [(0.0, 0.0, 1.0)] * 30 + [(0.1, -0.1, 0.5)] * 25:
        exact.tick(*twist, 0.02)
    expected = relative_pose(np.array([[1.0, 1.0, 0.3]]), exact.true_pose[None])[0]
    np.testing.assert_allclose(exact.odom_pose, expected, atol=1e-9)

    config = RobotConfig(odom_trans_mean_m=0.01, odom_trans_std_m=0.02, odom_rot_mean_deg=0.5, odom_rot_std_deg=2.0)
    noisy = open_room_robot("holonomic", (1.0, 2.0, 0.0), config)
    lengths, yaw_errors = [], []
    for _ in range(400):  # one 0.4 m forward action's worth of motion, from the same place each time
        noisy.reset(np.array([1.0, 2.0, 0.0]))
        for _ in range(20):
            noisy.tick(1.0, 0.0, 0.0, 0.02)
        lengths.append(np.hypot(*noisy.odom_pose[:2]))
        yaw_errors.append(math.degrees(noisy.odom_pose[2]))
    assert np.mean(lengths) - 0.4 == pytest.approx(0.01, abs=0.003)
    assert np.std(lengths) == pytest.approx(0.02, rel=0.15)
    assert np.mean(yaw_errors) == pytest.approx(0.5, abs=0.3)
    assert np.std(yaw_errors) == pytest.approx(2.0, rel=0.15)


def test_reset_places_the_robot_and_restarts_odometry() -> None:
    robot = open_room_robot("diff_drive", (1.0, 1.0, 0.0))
    robot.tick(0.3, 0.0, 0.4, 0.5)
    robot.reset(np.array([2.0, 3.0, 1.0]))
    np.testing.assert_array_equal(robot.odom_pose, np.zeros(3))
    np.testing.assert_array_equal(robot.true_pose, [2.0, 3.0, 1.0])
    step = twist_displacement(0.3, 0.0, 0.4, 0.5)
    robot.tick(0.3, 0.0, 0.4, 0.5)
    np.testing.assert_allclose(robot.true_pose, compose(np.array([[2.0, 3.0, 1.0]]), step[None])[0])


def test_unknown_drive_is_refused() -> None:
    with pytest.raises(ValueError, match="drive must be one of"):
        open_room_robot("tracked", (1.0, 1.0, 0.0))
