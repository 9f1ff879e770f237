"""The closed-loop action executor driving the continuous simulator: every action reaches its target within
tolerance (holonomic and diff-drive), a wall is a refused move that drives back, bumper, timeout, abort."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pytest

from semantic_exploration.actions import Action, body_delta
from semantic_exploration.base.executor import (
    STOP,
    BaseConfig,
    MoveExecutor,
    MoveResult,
    Outcome,
    Velocity,
    approach_speed,
    compose,
    wrap,
)
from semantic_exploration.config import RobotConfig
from semantic_exploration.sim.building import rectangular_room
from semantic_exploration.sim.continuous import ContinuousRobot
from semantic_exploration.sim.robot import swept_disk_hits

RATE_HZ = 50.0
ROBOT = RobotConfig()


@dataclass
class Run:
    """One move driven to its end, and what happened on the way."""

    result: MoveResult
    commands: list[Velocity] = field(default_factory=list)
    true_poses: list[np.ndarray] = field(default_factory=list)


def drive(
    executor: MoveExecutor,
    robot: ContinuousRobot,
    action: int,
    now_s: float = 0.0,
    bumper: bool = False,
    max_s: float = 40.0,
) -> Run:
    """Start ``action`` and close the loop at RATE_HZ: odometry -> executor -> twist held for one period."""
    immediate = executor.start(action, robot.odom_pose, now_s)
    if immediate is not None:
        return Run(immediate)
    commands, poses = [], []
    dt = 1.0 / RATE_HZ
    for tick in range(int(max_s * RATE_HZ)):
        command, result = executor.update(robot.odom_pose, now_s + tick * dt, bumped=bumper and robot_blocked(robot))
        commands.append(command)
        if result is not None:
            assert command == STOP
            return Run(result, commands, poses)
        robot.tick(command.linear_x, command.linear_y, command.angular_z, dt)
        poses.append(robot.true_pose.copy())
    raise AssertionError(f"action {action} did not end within {max_s} s")


def robot_blocked(robot: ContinuousRobot) -> bool:
    """A bumper: is the robot's disk within 2 mm of a wall?"""
    xy = robot.true_pose[None, :2]
    return bool(swept_disk_hits(robot.blocked, robot.cell_m, xy, xy, ROBOT.radius_m + 0.002)[0])


def room_robot(drive_kind: str, pose: tuple[float, float, float], size_m: float = 6.0) -> ContinuousRobot:
    room = rectangular_room(size_m, size_m)
    return ContinuousRobot(~room.free, room.cell_m, ROBOT, drive_kind, np.array(pose), np.random.default_rng(1))


def config_for(drive_kind: str, **changes: object) -> BaseConfig:
    return BaseConfig(holonomic=drive_kind == "holonomic", **changes)  # type: ignore[arg-type]


@pytest.mark.parametrize("drive_kind", ["holonomic", "diff_drive"])
@pytest.mark.parametrize("action", list(Action))
def test_each_action_reaches_its_target_within_tolerance(drive_kind: str, action: Action) -> None:
    config = config_for(drive_kind)
    executor = MoveExecutor(config, ROBOT.step_m, ROBOT.turn_rad)
    start = (3.05, 3.05, 0.7)
    robot = room_robot(drive_kind, start)
    run = drive(executor, robot, action)
    assert run.result.outcome is Outcome.DONE, run.result.reason
    target = compose(np.zeros(3), *body_delta(action, ROBOT.step_m, ROBOT.turn_rad))
    reached = robot.odom_pose
    along_error = np.hypot(*(reached[:2] - target[:2]))
    assert along_error <= config.position_tolerance_m + 0.003
    assert abs(wrap(reached[2] - target[2])) <= config.yaw_tolerance_rad
    np.testing.assert_allclose(run.result.pose, reached)
    # Within the limits on the way: speed, acceleration (one floor-speed step of slack), no sideways on diff-drive.
    linear = np.array([[c.linear_x, c.linear_y] for c in run.commands])
    angular = np.array([c.angular_z for c in run.commands])
    assert np.hypot(linear[:, 0], linear[:, 1]).max() <= config.max_linear_mps * 1.2
    assert np.abs(angular).max() <= config.max_angular_rps + 1e-9
    if drive_kind == "diff_drive":
        assert np.all(linear[:, 1] == 0.0)
    speed = np.abs(linear[:, 0] if action in (Action.FORWARD, Action.BACKWARD) else angular)
    accel = config.linear_accel_mps2 if action in (Action.FORWARD, Action.BACKWARD) else config.angular_accel_rps2
    assert np.diff(speed).max() <= accel / RATE_HZ + config.min_angular_rps
    # A move of 0.4 m / 90 deg at the default speeds takes about 2 s (3 moves for a diff-drive sideways step).
    limit = 8.0 if drive_kind == "diff_drive" and action in (Action.LEFT, Action.RIGHT) else 3.5
    assert 1.0 < run.result.duration_s < limit


@pytest.mark.parametrize("drive_kind", ["holonomic", "diff_drive"])
def test_an_episode_of_moves_stays_on_the_lattice(drive_kind: str) -> None:
    """Targets compose on the planned poses, so 40 moves end within one tolerance of the exact lattice pose."""
    executor = MoveExecutor(
        config_for(drive_kind, max_linear_mps=0.6, max_angular_rps=2.5), ROBOT.step_m, ROBOT.turn_rad
    )
    robot = room_robot(drive_kind, (5.05, 5.05, 0.0), size_m=10.0)
    rng = np.random.default_rng(3)
    planned = np.zeros(3)
    now = 0.0
    for _ in range(40):
        action = int(rng.integers(6))
        candidate = compose(planned, *body_delta(action, ROBOT.step_m, ROBOT.turn_rad))
        if np.abs(candidate[:2]).max() > 3.5:  # keep away from the walls: every move must succeed
            continue
        run = drive(executor, robot, action, now)
        now += run.result.duration_s + 0.1
        assert run.result.outcome is Outcome.DONE
        planned = candidate
        assert np.hypot(*(robot.odom_pose[:2] - planned[:2])) <= executor.config.position_tolerance_m + 0.003
        assert abs(wrap(robot.odom_pose[2] - planned[2])) <= executor.config.yaw_tolerance_rad
        np.testing.assert_allclose(executor.nominal, planned, atol=1e-9)


@pytest.mark.parametrize("drive_kind", ["holonomic", "diff_drive"])
@pytest.mark.parametrize("action", [Action.FORWARD, Action.LEFT])
def test_a_move_into_a_wall_is_refused_by_the_stall_detector_and_drives_back(drive_kind: str, action: Action) -> None:
    config = config_for(drive_kind)
    executor = MoveExecutor(config, ROBOT.step_m, ROBOT.turn_rad)
    # 0.3 m from the wall the move heads for (east wall face at x = 2.05 for FORWARD at yaw 0, LEFT at yaw -90 deg).
    yaw = 0.0 if action is Action.FORWARD else -math.pi / 2
    robot = room_robot(drive_kind, (1.75, 1.05, yaw), size_m=2.0)
    run = drive(executor, robot, action)
    result = run.result
    assert result.outcome is Outcome.REFUSED and result.reason.startswith("stall"), result.reason
    furthest = max(p[0] for p in run.true_poses)
    assert furthest == pytest.approx(2.05 - ROBOT.radius_m, abs=1e-3)  # it drove up to the wall, and no further
    # Stalled for stall_time_s at the wall, then back where it started, heading as before; stopped.
    assert result.duration_s > config.stall_time_s
    assert np.hypot(*robot.odom_pose[:2]) <= config.position_tolerance_m + 0.003
    assert abs(wrap(robot.odom_pose[2])) <= config.yaw_tolerance_rad
    np.testing.assert_allclose(executor.nominal, np.zeros(3), atol=1e-12)
    assert not executor.busy and executor.update(robot.odom_pose, 99.0) == (STOP, None)


def test_a_bumper_refuses_the_move_at_the_first_contact() -> None:
    config = BaseConfig(stall_time_s=5.0)  # the stall detector would take 5 s: the bumper is first
    executor = MoveExecutor(config, ROBOT.step_m, ROBOT.turn_rad)
    robot = room_robot("holonomic", (1.75, 1.05, 0.0), size_m=2.0)
    run = drive(executor, robot, Action.FORWARD, bumper=True)
    assert run.result.outcome is Outcome.REFUSED and run.result.reason == "bumper"
    assert run.result.duration_s < 2.5
    assert np.hypot(*robot.odom_pose[:2]) <= config.position_tolerance_m + 0.003


def test_without_return_a_refused_move_stops_at_the_wall_and_the_next_starts_there() -> None:
    executor = MoveExecutor(BaseConfig(return_on_refusal=False), ROBOT.step_m, ROBOT.turn_rad)
    robot = room_robot("holonomic", (1.75, 1.05, 0.0), size_m=2.0)
    run = drive(executor, robot, Action.FORWARD)
    assert run.result.outcome is Outcome.REFUSED
    assert robot.true_pose[0] == pytest.approx(2.05 - ROBOT.radius_m, abs=1e-3)
    assert executor.nominal is None
    back = drive(executor, robot, Action.BACKWARD, now_s=10.0)
    assert back.result.outcome is Outcome.DONE
    assert robot.true_pose[0] == pytest.approx(2.05 - ROBOT.radius_m - ROBOT.step_m, abs=0.012)


def test_a_slow_move_times_out_as_refused() -> None:
    executor = MoveExecutor(BaseConfig(max_linear_mps=0.05, move_timeout_s=1.0), ROBOT.step_m, ROBOT.turn_rad)
    robot = room_robot("holonomic", (3.05, 3.05, 0.0))
    run = drive(executor, robot, Action.FORWARD)
    assert run.result.outcome is Outcome.REFUSED and run.result.reason.startswith("timeout")
    assert np.hypot(*robot.odom_pose[:2]) <= executor.config.position_tolerance_m + 0.003  # and it drove back


def test_abort_stops_at_once_and_the_next_move_starts_from_odometry() -> None:
    executor = MoveExecutor(BaseConfig(), ROBOT.step_m, ROBOT.turn_rad)
    robot = room_robot("holonomic", (3.05, 3.05, 0.0))
    executor.start(Action.FORWARD, robot.odom_pose, 0.0)
    for tick in range(30):
        command, result = executor.update(robot.odom_pose, tick / RATE_HZ)
        assert result is None and not command.is_zero()
        robot.tick(command.linear_x, command.linear_y, command.angular_z, 1.0 / RATE_HZ)
    result = executor.abort("odometry stale", robot.odom_pose, 0.6)
    assert result is not None and result.outcome is Outcome.ABORTED and result.reason == "odometry stale"
    assert not executor.busy and executor.nominal is None
    assert executor.update(robot.odom_pose, 0.62) == (STOP, None)
    assert executor.abort("again", robot.odom_pose, 0.7) is None
    partway = robot.odom_pose.copy()
    run = drive(executor, robot, Action.FORWARD, now_s=1.0)
    assert run.result.outcome is Outcome.DONE
    assert robot.odom_pose[0] == pytest.approx(
        partway[0] + ROBOT.step_m, abs=executor.config.position_tolerance_m + 0.003
    )


def test_sideways_moves_of_a_non_holonomic_base_can_be_refused_without_moving() -> None:
    executor = MoveExecutor(BaseConfig(holonomic=False, sideways="refuse"), ROBOT.step_m, ROBOT.turn_rad)
    result = executor.start(Action.RIGHT, np.array([0.1, 0.2, 0.3]), 5.0)
    assert result is not None and result.outcome is Outcome.REFUSED and result.duration_s == 0.0
    assert not executor.busy
    assert executor.start(Action.TURN_LEFT, np.array([0.1, 0.2, 0.3]), 5.0) is None and executor.busy
    with pytest.raises(RuntimeError, match="still in progress"):
        executor.start(Action.FORWARD, np.zeros(3), 5.1)


def test_a_pushed_robot_starts_its_next_move_from_where_odometry_says() -> None:
    executor = MoveExecutor(BaseConfig(), ROBOT.step_m, ROBOT.turn_rad)
    robot = room_robot("holonomic", (3.05, 3.05, 0.0))
    assert drive(executor, robot, Action.FORWARD).result.outcome is Outcome.DONE
    robot.odom_pose = robot.odom_pose + np.array([0.0, 0.2, 0.0])  # moved by hand, beyond the lattice slack
    pushed = robot.odom_pose.copy()
    run = drive(executor, robot, Action.FORWARD, now_s=5.0)
    assert run.result.outcome is Outcome.DONE
    tolerance = executor.config.position_tolerance_m
    np.testing.assert_allclose(robot.odom_pose[:2], pushed[:2] + [ROBOT.step_m, 0.0], atol=tolerance + 0.003)


@pytest.mark.parametrize(
    ("remaining", "previous", "expected"),
    [
        (0.4, 0.0, 0.02),  # from rest: the floor speed, as accel * dt = 0.01 < 0.02
        (0.4, 0.2, 0.21),  # ramping up by accel * dt
        (0.4, 0.25, 0.25),  # cruising
        (0.01, 0.25, math.sqrt(2 * 0.5 * 0.005)),  # braking: what is left after one more period at 0.25 m/s
        (0.0003, 0.02, 0.02),  # never below the floor speed (the sqrt profile gives 0 here)
        (-0.4, 0.1, -0.02),  # reversing starts again from rest
    ],
)
def test_approach_speed(remaining: float, previous: float, expected: float) -> None:
    assert approach_speed(remaining, previous, 0.25, 0.5, 0.02, 0.02) == pytest.approx(expected)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"sideways": "strafe"}, "sideways must be one of"),
        ({"max_linear_mps": 0.0}, "max_linear_mps must be > 0"),
        ({"stall_time_s": -1.0}, "stall_time_s must be a finite number"),
        ({"position_tolerance_m": math.nan}, "position_tolerance_m must be a finite number"),
        ({"min_angular_rps": 2.0}, "must not exceed"),
    ],
)
def test_bad_configurations_are_refused(changes: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        BaseConfig(**changes)  # type: ignore[arg-type]


def test_velocity_is_zero() -> None:
    assert STOP.is_zero() and Velocity().is_zero() and not Velocity(angular_z=0.1).is_zero()
