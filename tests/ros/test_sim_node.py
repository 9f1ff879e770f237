"""sim_node's callbacks: frames out, one action per Twist in, maps scored, episodes ended and begun."""

import numpy as np
from exploration_msgs.msg import ExplorationStatus, MoveFeedback
from geometry_msgs.msg import Twist
from nav_msgs.msg import OccupancyGrid, Odometry
from ros_harness import TINY, Harness
from sensor_msgs.msg import CameraInfo, Image
from std_srvs.srv import SetBool

from semantic_exploration.actions import Action, twist_of_action
from semantic_exploration.mapping.occupancy import map_origin_xy
from semantic_exploration.ros import convert, qos
from semantic_exploration.sim.score import score_odom_map
from sim_node.node import SimNode

NS = "/robot1"


def twist(linear_x: float, linear_y: float, angular_z: float) -> Twist:
    msg = Twist()
    msg.linear.x, msg.linear.y, msg.angular.z = linear_x, linear_y, angular_z
    return msg


def test_lockstep_episode(ros: Harness) -> None:
    args = [*TINY, "-p", "train.episode_steps:=2", "-p", "startup_delay_s:=0.0", "-p", "wait_for_loop:=false",
            "-p", "seed:=4", "-r", f"__ns:={NS}"]  # fmt: skip
    sim = ros.add(SimNode(cli_args=["--ros-args", *args]))
    images = ros.collect(Image, f"{NS}/camera/image_raw", qos.LOCKSTEP)
    depths = ros.collect(Image, f"{NS}/camera/depth", qos.LOCKSTEP)
    labels = ros.collect(Image, f"{NS}/camera/semantic", qos.LOCKSTEP)
    infos = ros.collect(CameraInfo, f"{NS}/camera/camera_info", qos.LOCKSTEP)
    odoms = ros.collect(Odometry, f"{NS}/odom", qos.LOCKSTEP)
    feedback = ros.collect(MoveFeedback, f"{NS}/base/move_feedback", qos.LOCKSTEP)
    statuses = ros.collect(ExplorationStatus, f"{NS}/exploration/status", qos.LOCKSTEP)
    truth = ros.collect(OccupancyGrid, f"{NS}/ground_truth/map", qos.LATCHED_MAP)
    cmd_pub = ros.probe.create_publisher(Twist, f"{NS}/cmd_vel", qos.LOCKSTEP)
    map_pub = ros.probe.create_publisher(OccupancyGrid, f"{NS}/map", qos.LATCHED_MAP)

    assert ros.spin_until(lambda: len(images) == 1 and len(feedback) == 1 and truth), "no first frame"
    assert convert.array_from_image(images[0], "rgb8", (32, 32)).shape == (32, 32, 3)
    assert convert.array_from_image(depths[0], "32FC1", (32, 32)).min() > 0
    assert convert.array_from_image(labels[0], "mono8", (32, 32)).max() <= 3
    assert np.allclose(np.array(infos[0].k).reshape(3, 3), sim.preset.camera.intrinsics())
    np.testing.assert_allclose(convert.pose_from_odometry(odoms[0]), [0.0, 0.0, 0.0], atol=1e-12)
    first = feedback[0]
    assert first.episode_start and first.action == MoveFeedback.NO_ACTION and not first.episode_end
    stamps = {convert.stamp_ns(m.header.stamp) for m in (images[0], odoms[0], first, depths[0])}
    assert len(stamps) == 1  # one frame, one stamp on every topic

    cmd_pub.publish(twist(0.2, 0.0, 0.0))  # no known action: dropped, no frame follows
    ros.spin_for(0.3)
    assert len(images) == 1

    cmd_pub.publish(twist(*twist_of_action(Action.TURN_LEFT)))
    assert ros.spin_until(lambda: len(feedback) == 2)
    assert feedback[1].action == Action.TURN_LEFT and feedback[1].step == 1 and not feedback[1].episode_start
    np.testing.assert_allclose(convert.pose_from_odometry(odoms[1])[2], np.pi / 2, atol=1e-9)

    # The second action ends the 2-step episode, sent before frame 1's map is in (the mapper sends the crops, so
    # the command can come first): its frame is final, and the next episode begins only once that frame's map has
    # been scored.
    cmd_pub.publish(twist(*twist_of_action(Action.FORWARD)))
    assert ros.spin_until(lambda: len(feedback) == 3)
    assert feedback[2].episode_end and feedback[2].step == 2

    # A map for frame 1: scored against ground truth and reported with that frame's stamp and its own action.
    map_cfg = sim.preset.map
    size = map_cfg.size_cells
    grid = np.full((size, size), -1, np.int8)
    grid[size // 2 - 5 : size // 2 + 5, size // 2 - 3 : size // 2 + 7] = 0
    # Off the map's cell corners or at another resolution: not scored, with a warning.
    map_pub.publish(convert.occupancy_grid_msg(grid, 0.05, (0.01, 0.0, 0.0), feedback[1].header))
    map_pub.publish(convert.occupancy_grid_msg(grid, 0.1, (*map_origin_xy(map_cfg), 0.0), feedback[1].header))
    ros.spin_for(0.3)
    assert not statuses
    # The known window only, as mapper_node sends it: scored as the whole map would be.
    map_pub.publish(convert.known_map_msg(grid == 0, np.zeros_like(grid, bool), map_cfg, feedback[1].header))
    assert ros.spin_until(lambda: len(statuses) == 1)
    expected = score_odom_map(grid == 0, 0.05, np.asarray(sim.info["start_pose"][0]), sim.env.building_of(0))
    assert statuses[0].step == 1 and statuses[0].score_m2 == np.float32(expected.score_m2)
    assert statuses[0].last_action == Action.TURN_LEFT and statuses[0].collisions == 0
    assert statuses[0].explored_free_area_m2 > 0
    ros.spin_for(0.2)
    assert len(feedback) == 3
    map_pub.publish(convert.occupancy_grid_msg(grid, 0.05, (*map_origin_xy(map_cfg), 0.0), feedback[2].header))
    assert ros.spin_until(lambda: len(feedback) == 4)
    assert feedback[3].episode_start and feedback[3].episode == 1 and feedback[3].step == 0
    assert ros.spin_until(lambda: len(statuses) == 2)
    assert statuses[-1].step == 2 and statuses[-1].episode == 0


def test_pause_holds_a_command_until_resumed(ros: Harness) -> None:
    args = [*TINY, "-p", "startup_delay_s:=0.0", "-p", "wait_for_loop:=false", "-p", "resend_after_s:=1.0",
            "-r", f"__ns:={NS}"]  # fmt: skip
    pause = ros.probe.create_client(SetBool, f"{NS}/sim_node/pause")
    ros.add(SimNode(cli_args=["--ros-args", *args]))
    ros.collect(Image, f"{NS}/camera/image_raw", qos.LOCKSTEP)  # the sim starts once someone listens
    feedback = ros.collect(MoveFeedback, f"{NS}/base/move_feedback", qos.LOCKSTEP)
    cmd_pub = ros.probe.create_publisher(Twist, f"{NS}/cmd_vel", qos.LOCKSTEP)
    assert ros.spin_until(lambda: bool(feedback) and pause.service_is_ready()), "no first frame"

    def call(data: bool) -> SetBool.Response:
        future = pause.call_async(SetBool.Request(data=data))
        assert ros.spin_until(future.done)
        return future.result()

    assert call(True).message == "paused"
    frames = len(feedback)
    ros.spin_for(1.5)  # longer than resend_after_s: a paused sim re-sends nothing
    cmd_pub.publish(twist(*twist_of_action(Action.TURN_LEFT)))
    ros.spin_for(0.3)  # and executes nothing
    assert len(feedback) == frames
    assert call(False).message == "running"
    assert ros.spin_until(lambda: len(feedback) == frames + 1)
    assert feedback[-1].action == Action.TURN_LEFT and feedback[-1].step == 1
    cmd_pub.publish(twist(*twist_of_action(Action.FORWARD)))  # running again: executed at once
    assert ros.spin_until(lambda: len(feedback) == frames + 2)
    assert feedback[-1].action == Action.FORWARD


def test_first_frame_waits_for_the_whole_lockstep_loop(ros: Harness) -> None:
    """A frame published before the nodes downstream have matched is lost (and the loop would stall until the
    resend): with a command publisher and an image listener alone the sim still waits for the rest."""
    ns = "/loop_wait"
    sim = ros.add(SimNode(cli_args=["--ros-args", *TINY, "-p", "startup_delay_s:=0.0", "-r", f"__ns:={ns}"]))
    images = ros.collect(Image, f"{ns}/camera/image_raw", qos.LOCKSTEP)
    ros.probe.create_publisher(Twist, f"{ns}/cmd_vel", qos.LOCKSTEP)
    ros.collect(Odometry, f"{ns}/odom", qos.LOCKSTEP)
    ros.collect(MoveFeedback, f"{ns}/base/move_feedback", qos.LOCKSTEP)
    ros.probe.create_publisher(Image, f"{ns}/floor_confidence", qos.LOCKSTEP)
    ros.collect(Image, f"{ns}/floor_confidence", qos.LOCKSTEP)
    ros.spin_for(1.0)
    assert not images  # no crop topics yet: the mapper and policy are not there
    for scale in sim.preset.map.crop_scales:
        ros.probe.create_publisher(OccupancyGrid, f"{ns}/policy/crop_s{scale}", qos.LOCKSTEP)
        ros.collect(OccupancyGrid, f"{ns}/policy/crop_s{scale}", qos.LOCKSTEP)
    assert ros.spin_until(lambda: len(images) == 1), "the loop is complete but no first frame came"

    # Until a /map answers it, the first frame is said again every startup_resend_s (2 s), with its stamp.
    assert ros.spin_until(lambda: len(images) == 2, timeout_s=4.0), "the unanswered first frame was not re-sent"
    assert images[1].header.stamp == images[0].header.stamp
    map_pub = ros.probe.create_publisher(OccupancyGrid, f"{ns}/map", qos.LATCHED_MAP)
    map_cfg = sim.preset.map
    empty = np.zeros((map_cfg.size_cells, map_cfg.size_cells), bool)
    map_pub.publish(convert.known_map_msg(empty, empty, map_cfg, images[1].header))
    ros.spin_for(3.0)
    assert len(images) == 2  # answered: from now on only resend_after_s (30 s) re-sends it
