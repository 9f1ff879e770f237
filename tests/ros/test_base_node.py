"""base_node on the continuous simulator and on a probe's streams: each action reaches its target (holonomic
and diff-drive), a wall is a refused move and the robot stops, stale odometry stops the base, frames come
after the move, shutdown stops the base, bad input is dropped."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from exploration_msgs.msg import MoveFeedback
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from ros_harness import TINY, Harness
from sensor_msgs.msg import Image

from base_node.node import BaseNode
from semantic_exploration.actions import Action, body_delta, twist_of_action
from semantic_exploration.base.executor import BaseConfig, Outcome, wrap
from semantic_exploration.base.frames import NO_ACTION
from semantic_exploration.config import LITE, with_overrides
from semantic_exploration.ros import convert, qos
from semantic_exploration.sim.env import ExplorationVectorEnv
from semantic_exploration.sim.robot import compose, relative_pose, try_move
from sim_node.continuous import ContinuousSimNode

pytestmark = pytest.mark.ros

FAST = ["-p", "max_linear_mps:=0.8", "-p", "linear_accel_mps2:=2.0", "-p", "max_angular_rps:=3.0",
        "-p", "angular_accel_rps2:=8.0", "-p", "settle_s:=0.05", "-p", "startup_delay_s:=0.0"]  # fmt: skip
"""Quicker moves than the defaults (a real base's), so the tests take seconds."""

SEQUENCE = [Action.TURN_LEFT, Action.FORWARD, Action.LEFT, Action.BACKWARD, Action.RIGHT, Action.TURN_RIGHT]
PRESET = with_overrides(LITE, {"camera.width": 32, "camera.height": 32, "map.cell_m": 0.05})


def twist(action: int) -> Twist:
    msg = Twist()
    msg.linear.x, msg.linear.y, msg.angular.z = twist_of_action(action)
    return msg


def discrete_walk(seed: int, actions: list[int]) -> tuple[np.ndarray, list[bool]]:
    """The start pose of ``seed`` and which of ``actions`` the discrete simulator refuses, in order."""
    env = ExplorationVectorEnv(PRESET, num_envs=1, split="test", building_pool=1)
    _, info = env.reset(seed=seed)
    pose = np.asarray(info["start_pose"])
    refused = []
    for action in actions:
        pose, collided = try_move(env.building_of(0), 0.05, pose, np.array([action]), PRESET.robot)
        refused.append(bool(collided[0]))
    return np.asarray(info["start_pose"][0]), refused


def first_seed(accept: callable, actions: list[int]) -> int:  # type: ignore[valid-type]
    for seed in range(40):
        if accept(discrete_walk(seed, actions)[1]):
            return seed
    raise AssertionError("no start of test building 0 fits")


class Graph:
    """ContinuousSimNode + BaseNode in this process, and the probe as the policy and the mapper's eyes."""

    def __init__(self, ros: Harness, seed: int, drive: str, extra: list[str] = ()) -> None:  # type: ignore[assignment]
        self.ros = ros
        common = [*TINY, "-p", f"seed:={seed}", "-p", "train.episode_steps:=50"]
        self.sim = ros.add(ContinuousSimNode(cli_args=["--ros-args", *common, "-p", f"drive:={drive}"]))
        holonomic = "true" if drive == "holonomic" else "false"
        base_args = [*common, *FAST, "-p", f"holonomic:={holonomic}", *extra]
        self.base: BaseNode = ros.add(BaseNode(cli_args=["--ros-args", *base_args]))  # type: ignore[assignment]
        self.frames = ros.collect(Image, "frame/image_raw", qos.LOCKSTEP)
        self.frame_odoms = ros.collect(Odometry, "frame/odom", qos.LOCKSTEP)
        self.frame_feedback = ros.collect(MoveFeedback, "frame/move_feedback", qos.LOCKSTEP)
        self.feedback = ros.collect(MoveFeedback, "base/move_feedback", qos.LOCKSTEP)
        self.commands = ros.collect(Twist, "cmd_vel", qos.LOCKSTEP)
        self.odoms = ros.collect(Odometry, "odom", qos.LOCKSTEP)
        self.action_pub = ros.probe.create_publisher(Twist, "exploration/action", qos.LOCKSTEP)
        assert ros.spin_until(lambda: len(self.frame_feedback) == 1, 15.0), "no first frame"

    def act(self, action: int) -> MoveFeedback:
        count = len(self.frame_feedback)
        self.action_pub.publish(twist(action))
        assert self.ros.spin_until(lambda: len(self.frame_feedback) > count, 15.0), f"no frame after {action}"
        return self.frame_feedback[-1]


def stopped_at(odoms: list[Odometry], stamp_ns: int) -> bool:
    """Did the simulator's odometry at ``stamp_ns`` report zero velocity?"""
    match = [m for m in odoms if convert.stamp_ns(m.header.stamp) == stamp_ns]
    assert match, "the frame's stamp is no odometry stamp of the simulator"
    twist_at = match[0].twist.twist
    return max(abs(twist_at.linear.x), abs(twist_at.linear.y), abs(twist_at.angular.z)) < 1e-9


@pytest.mark.parametrize("drive", ["holonomic", "diff_drive"])
def test_every_action_reaches_its_target_and_the_frame_is_taken_after_it(ros: Harness, drive: str) -> None:
    seed = first_seed(lambda refused: not any(refused), SEQUENCE)
    graph = Graph(ros, seed, drive)
    first = graph.frame_feedback[0]
    assert first.episode_start and first.action == NO_ACTION == MoveFeedback.NO_ACTION and first.step == 0
    tolerance = BaseConfig()
    planned = np.zeros(3)
    for step, action in enumerate(SEQUENCE, start=1):
        report = graph.act(action)
        assert (report.step, report.action, report.collided, report.episode_start) == (step, action, False, False)
        planned = compose(planned[None], np.array([body_delta(action, 0.4, np.pi / 2)]))[0]
        pose = convert.pose_from_odometry(graph.frame_odoms[-1])
        assert np.hypot(*(pose[:2] - planned[:2])) <= tolerance.position_tolerance_m + 0.003, (action, pose, planned)
        assert abs(wrap(pose[2] - planned[2])) <= tolerance.yaw_tolerance_rad, (action, pose, planned)
        # One stamp per frame; it is after the move's own feedback (plus settle_s), and the robot stood still.
        stamp = convert.stamp_ns(graph.frames[-1].header.stamp)
        assert stamp == convert.stamp_ns(report.header.stamp) == convert.stamp_ns(graph.frame_odoms[-1].header.stamp)
        moved = graph.feedback[-1]
        assert (moved.step, moved.action, moved.collided) == (step, action, False)
        assert stamp > convert.stamp_ns(moved.header.stamp) + 50_000_000
        assert stopped_at(graph.odoms, stamp)
        assert graph.base.last_result is not None and graph.base.last_result.outcome is Outcome.DONE
    # The true pose agrees: the simulator moved the robot where odometry says (no noise configured).
    true_in_odom = relative_pose(graph.sim.start_pose[None], graph.sim.robot.true_pose[None])[0]
    np.testing.assert_allclose(true_in_odom, graph.sim.robot.odom_pose, atol=1e-9)
    if drive == "diff_drive":
        assert all(c.linear.y == 0.0 for c in graph.commands)
    else:
        assert any(abs(c.linear.y) > 0.1 for c in graph.commands)


def test_a_move_into_a_wall_is_refused_by_the_stall_detector_and_the_robot_stops(ros: Harness) -> None:
    walk = [Action.FORWARD] * 6
    seed = first_seed(lambda refused: refused[:3] == [False, False, True], walk)
    graph = Graph(ros, seed, "holonomic")
    for _ in range(2):
        assert not graph.act(Action.FORWARD).collided
    before = convert.pose_from_odometry(graph.frame_odoms[-1])
    true_before = graph.sim.robot.true_pose.copy()
    report = graph.act(Action.FORWARD)
    assert report.collided and report.action == Action.FORWARD and report.step == 3
    assert graph.feedback[-1].collided
    result = graph.base.last_result
    assert result is not None and result.outcome is Outcome.REFUSED and result.reason.startswith("stall")
    # Stopped: the last command is zero, nothing non-zero came after the feedback; back where it started.
    feedback_ns = convert.stamp_ns(graph.feedback[-1].header.stamp)
    assert graph.commands[-1] == Twist()
    assert stopped_at(graph.odoms, convert.stamp_ns(graph.frames[-1].header.stamp))
    ros.spin_for(0.3)
    assert graph.commands[-1] == Twist() and np.all(graph.sim.robot.velocity == 0.0)
    assert all(convert.stamp_ns(m.header.stamp) <= feedback_ns + 20_000_000 or m.twist.twist == Twist()
               for m in graph.odoms)  # fmt: skip
    # Back on the planned pose the refused move started from (two steps out), within tolerance, as the
    # discrete simulator leaves a refused move's pose unchanged.
    after = convert.pose_from_odometry(graph.frame_odoms[-1])
    tolerance = BaseConfig().position_tolerance_m + 0.003
    assert np.hypot(after[0] - 0.8, after[1]) <= tolerance and np.hypot(*(after[:2] - before[:2])) <= 2 * tolerance
    assert np.hypot(*(graph.sim.robot.true_pose[:2] - true_before[:2])) <= 2 * tolerance


class ProbeRobot:
    """The probe as a robot's drivers: odometry at 50 Hz and a camera at 10 Hz, from a still robot."""

    def __init__(self, ros: Harness) -> None:
        self.ros = ros
        self.odom_pub = ros.probe.create_publisher(Odometry, "odom", qos.LOCKSTEP)
        self.image_pub = ros.probe.create_publisher(Image, "camera/image_raw", qos.LOCKSTEP)
        self.odom_timer = ros.probe.create_timer(0.02, self.publish_odom)
        ros.probe.create_timer(0.1, self.publish_image)
        self.pose = np.zeros(3)
        self.odom_sent_ns: list[int] = []
        ros.probe.create_subscription(Image, "frame/image_raw", lambda _: None, qos.LOCKSTEP)  # the graph listens

    def now(self) -> int:
        return self.ros.probe.get_clock().now().nanoseconds

    def publish_odom(self) -> None:
        now = self.now()
        self.odom_pub.publish(convert.odometry_msg(self.pose, convert.header(convert.stamp_of_ns(now), "odom")))
        self.odom_sent_ns.append(now)

    def publish_image(self) -> None:
        header = convert.header(convert.stamp_of_ns(self.now()), "camera_optical_frame")
        self.image_pub.publish(convert.image_msg(np.zeros((32, 32, 3), np.uint8), "rgb8", header))


def test_stale_odometry_stops_the_base_and_the_move_is_reported_when_it_is_back(ros: Harness) -> None:
    base = ros.add(BaseNode(cli_args=["--ros-args", *TINY, *FAST, "-p", "odom_timeout_s:=0.3"]))
    robot = ProbeRobot(ros)
    frames = ros.collect(MoveFeedback, "frame/move_feedback", qos.LOCKSTEP)
    feedback = ros.collect(MoveFeedback, "base/move_feedback", qos.LOCKSTEP)
    commands: list[tuple[int, Twist]] = []
    ros.probe.create_subscription(Twist, "cmd_vel", lambda m: commands.append((robot.now(), m)), qos.LOCKSTEP)
    action_pub = ros.probe.create_publisher(Twist, "exploration/action", qos.LOCKSTEP)
    assert ros.spin_until(lambda: len(frames) == 1, 10.0)
    action_pub.publish(twist(Action.FORWARD))
    assert ros.spin_until(lambda: len(commands) > 5)
    assert commands[-1][1].linear.x > 0  # the robot (which does not move here) is told to go
    robot.odom_timer.cancel()
    last_odom_ns = robot.odom_sent_ns[-1]
    assert ros.spin_until(lambda: commands[-1][1] == Twist(), 2.0), "stale odometry did not stop the base"
    stop_ns = next(t for t, m in commands if m == Twist())
    assert stop_ns - last_odom_ns < 0.3e9 + 0.25e9  # the timeout plus a watchdog period and some scheduling
    ros.spin_for(0.5)
    assert commands[-1][1] == Twist() and not feedback  # stays stopped; nothing reported while odometry is gone
    assert base.last_result is None
    robot.odom_timer.reset()
    assert ros.spin_until(lambda: len(feedback) == 1 and len(frames) == 2, 5.0)
    assert feedback[0].action == Action.FORWARD and not feedback[0].collided  # aborted, not a bump
    assert base.last_result is not None and base.last_result.outcome is Outcome.ABORTED
    assert all(m == Twist() for t, m in commands if t > stop_ns)


def test_bad_input_is_dropped_and_moves_go_on(ros: Harness) -> None:
    base = ros.add(BaseNode(cli_args=["--ros-args", *TINY, *FAST]))
    robot = ProbeRobot(ros)
    frames = ros.collect(MoveFeedback, "frame/move_feedback", qos.LOCKSTEP)
    commands = ros.collect(Twist, "cmd_vel", qos.LOCKSTEP)
    action_pub = ros.probe.create_publisher(Twist, "exploration/action", qos.LOCKSTEP)
    odom_pub = ros.probe.create_publisher(Odometry, "odom", qos.LOCKSTEP)
    assert ros.spin_until(lambda: len(frames) == 1, 10.0)
    nonsense = Twist()
    nonsense.linear.x = 0.25  # no action
    action_pub.publish(nonsense)
    bad = convert.odometry_msg(np.zeros(3), convert.header(convert.stamp_of_ns(robot.now()), "odom"))
    bad.pose.pose.orientation.w = 2.0  # not a unit quaternion
    odom_pub.publish(bad)
    ros.spin_for(0.3)
    assert not commands and base.gate.phase.value == "await_action"
    action_pub.publish(twist(Action.TURN_LEFT))
    assert ros.spin_until(lambda: len(commands) > 3)
    action_pub.publish(twist(Action.FORWARD))  # while moving: dropped
    ros.spin_for(0.2)
    assert base.mover.action == Action.TURN_LEFT


@pytest.mark.parametrize(
    ("assignment", "message"),
    [("sideways:=strafe", "sideways must be one of"), ("max_linear_mps:=fast", "must be a number"),
     ("holonomic:=3", "must be true or false"), ("odom_timeout_s:=0.0", "odom_timeout_s must be > 0")],
)  # fmt: skip
def test_bad_parameters_stop_the_node_with_one_line(ros: Harness, assignment: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        BaseNode(cli_args=["--ros-args", *TINY, "-p", assignment])


def test_the_process_exits_2_on_a_bad_parameter_and_stops_the_robot_on_sigint(ros: Harness) -> None:
    script = str(Path(sys.executable).parent / "base_node")
    bad = subprocess.run([script, "--ros-args", "-p", "sideways:=strafe"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and bad.stderr.strip().count("\n") == 0 and "sideways" in bad.stderr
    robot = ProbeRobot(ros)
    frames = ros.collect(MoveFeedback, "frame/move_feedback", qos.LOCKSTEP)
    commands = ros.collect(Twist, "cmd_vel", qos.LOCKSTEP)
    action_pub = ros.probe.create_publisher(Twist, "exploration/action", qos.LOCKSTEP)
    process = subprocess.Popen([script, "--ros-args", *TINY, *FAST], env=dict(os.environ))
    try:
        assert ros.spin_until(lambda: len(frames) == 1, 40.0), "base_node did not take a first frame"
        action_pub.publish(twist(Action.FORWARD))
        assert ros.spin_until(lambda: len(commands) > 3 and commands[-1].linear.x > 0)
        process.send_signal(signal.SIGINT)
        assert ros.spin_until(lambda: process.poll() is not None and commands[-1] == Twist(), 10.0)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 0
    assert robot.odom_sent_ns  # the probe was the robot all along
