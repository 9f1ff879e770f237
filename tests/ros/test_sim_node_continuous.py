"""sim_node with motion:=continuous: a held cmd_vel moves the robot, odometry and camera stream at their
rates with shared stamps, contact stops it (bumper), cmd_vel times out, and the base's frames are scored."""

from __future__ import annotations

import numpy as np
import pytest
from exploration_msgs.msg import ExplorationStatus, MoveFeedback
from geometry_msgs.msg import Twist
from nav_msgs.msg import OccupancyGrid, Odometry
from ros_harness import TINY, Harness
from sensor_msgs.msg import Image
from std_msgs.msg import Bool

from semantic_exploration.ros import convert, qos
from semantic_exploration.sim.robot import relative_pose
from semantic_exploration.sim.score import score_odom_map
from sim_node.continuous import ContinuousSimNode
from sim_node.node import SimNode, make_sim_node

pytestmark = pytest.mark.ros


def velocity(linear_x: float = 0.0, linear_y: float = 0.0, angular_z: float = 0.0) -> Twist:
    msg = Twist()
    msg.linear.x, msg.linear.y, msg.angular.z = linear_x, linear_y, angular_z
    return msg


@pytest.mark.parametrize(
    ("motion", "kind"), [(None, SimNode), ("discrete", SimNode), ("continuous", ContinuousSimNode)]
)
def test_the_motion_parameter_picks_the_simulator(ros: Harness, motion: str | None, kind: type) -> None:
    extra = [] if motion is None else ["-p", f"motion:={motion}"]
    node = ros.add(make_sim_node(cli_args=["--ros-args", *TINY, *extra]))
    assert type(node) is kind


def test_an_unknown_motion_is_refused(ros: Harness) -> None:
    with pytest.raises(ValueError, match="motion must be one of"):
        make_sim_node(cli_args=["--ros-args", *TINY, "-p", "motion:=teleport"])


def test_a_held_velocity_moves_the_robot_and_the_streams_share_stamps(ros: Harness) -> None:
    sim = ros.add(ContinuousSimNode(cli_args=["--ros-args", *TINY, "-p", "seed:=3", "-p", "publish_bumper:=true"]))
    odoms = ros.collect(Odometry, "odom", qos.LOCKSTEP)
    images = ros.collect(Image, "camera/image_raw", qos.LOCKSTEP)
    bumpers = ros.collect(Bool, "bumper", qos.LOCKSTEP)
    cmd_pub = ros.probe.create_publisher(Twist, "cmd_vel", qos.LOCKSTEP)
    ros.spin_for(1.0)
    assert 35 <= len(odoms) <= 55 and 7 <= len(images) <= 11  # 50 Hz and 10 Hz, give or take a busy machine
    assert np.all(sim.robot.odom_pose == 0.0)  # no command, no motion
    odom_stamps = {convert.stamp_ns(m.header.stamp) for m in odoms}
    assert all(convert.stamp_ns(m.header.stamp) in odom_stamps or convert.stamp_ns(m.header.stamp) > max(odom_stamps)
               for m in images)  # fmt: skip  # each image shows the pose of an odometry stamp
    start = sim.robot.true_pose.copy()
    turning = velocity(angular_z=0.5)
    for _ in range(10):  # published every 0.1 s, well inside cmd_timeout_s
        cmd_pub.publish(turning)
        ros.spin_for(0.1)
    odoms.clear()
    ros.spin_for(0.8)  # no new command: the sim stops after cmd_timeout_s (0.5 s)
    yaw = relative_pose(start[None], sim.robot.true_pose[None])[0, 2]
    assert yaw == pytest.approx(0.5 * 1.5, abs=0.2)  # about 1.5 s of turning at 0.5 rad/s (timer jitter)
    assert odoms[-1].twist.twist.angular.z == 0.0
    assert any(m.twist.twist.angular.z == pytest.approx(0.5) for m in odoms)
    np.testing.assert_allclose(convert.pose_from_odometry(odoms[-1]), sim.robot.odom_pose, atol=1e-9)
    assert not any(b.data for b in bumpers)
    # Drive at the nearest wall: the robot stops at contact and the bumper says so.
    for _ in range(60):
        cmd_pub.publish(velocity(linear_x=1.0))
        ros.spin_for(0.1)
        if bumpers and bumpers[-1].data:
            break
    assert bumpers[-1].data, "never reached a wall"
    pressed = sim.robot.true_pose.copy()
    cmd_pub.publish(velocity(linear_x=1.0))
    ros.spin_for(0.2)
    np.testing.assert_allclose(sim.robot.true_pose, pressed)  # pressed against it, it does not move on


def test_the_maps_of_the_bases_frames_are_scored_and_the_budget_ends_it(ros: Harness) -> None:
    args = ["--ros-args", *TINY, "-p", "seed:=4", "-p", "episodes:=1"]
    sim = ros.add(ContinuousSimNode(cli_args=args))
    statuses = ros.collect(ExplorationStatus, "exploration/status", qos.LOCKSTEP)
    feedback_pub = ros.probe.create_publisher(MoveFeedback, "frame/move_feedback", qos.LOCKSTEP)
    map_pub = ros.probe.create_publisher(OccupancyGrid, "map", qos.LATCHED_MAP)
    ros.wait_for_subscribers(feedback_pub)
    ros.wait_for_subscribers(map_pub)
    map_cfg = sim.preset.map
    size = map_cfg.size_cells
    grid = np.full((size, size), -1, np.int8)
    grid[size // 2 - 4 : size // 2 + 4, size // 2 - 2 : size // 2 + 6] = 0
    frames = [
        MoveFeedback(episode=0, step=0, action=MoveFeedback.NO_ACTION, episode_start=True),
        MoveFeedback(episode=0, step=1, action=0, collided=True),
        MoveFeedback(episode=0, step=2, action=4, episode_end=True),
    ]
    for index, feedback in enumerate(frames):
        feedback.header = convert.header(convert.stamp_of_ns(1_000_000_000 * (index + 1)), "base_link")
        known = convert.known_map_msg(grid == 0, np.zeros_like(grid, bool), map_cfg, feedback.header)
        if index == 1:  # the map may come before the feedback: it waits for it
            map_pub.publish(known)
            ros.spin_for(0.2)
            assert len(statuses) == 1
            feedback_pub.publish(feedback)
        else:
            feedback_pub.publish(feedback)
            ros.spin_for(0.2)
            map_pub.publish(known)
        assert ros.spin_until(lambda count=index + 1: len(statuses) == count)
    expected = score_odom_map(grid == 0, map_cfg.cell_m, sim.start_pose, sim.env.building_of(0))
    assert [s.step for s in statuses] == [0, 1, 2]
    assert [s.collisions for s in statuses] == [0, 1, 1]
    assert [s.last_action for s in statuses] == [ExplorationStatus.NO_ACTION, 0, 4]
    assert statuses[-1].score_m2 == np.float32(expected.score_m2) and statuses[-1].explored_free_area_m2 > 0
    assert sim.finished
