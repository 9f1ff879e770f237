"""mapper_node's callbacks: confidence + odometry + move feedback in, the library's maps and crops out."""

import math

import numpy as np
import torch
from exploration_msgs.msg import MoveFeedback
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from ros_harness import TINY, Harness
from sensor_msgs.msg import CameraInfo, Image

from mapper_node.node import MapperNode
from semantic_exploration.actions import Action
from semantic_exploration.agent import NO_ACTION, MoveReport, build_agent
from semantic_exploration.config import LITE, with_overrides
from semantic_exploration.mapping.occupancy import crop_to_grid_rows, encode_aem, encode_bem
from semantic_exploration.ros import convert, qos
from semantic_exploration.ros.lockstep import COUNT_MAX_AGE_S

PRESET = with_overrides(
    LITE,
    {"camera.width": 32, "camera.height": 32, "map.cell_m": 0.05, "map.size_cells": 161, "map.crop_cells": 33,
     "map.projection_range_m": 2.0},
)  # fmt: skip


def test_maps_match_the_library_and_bad_input_is_dropped(ros: Harness) -> None:
    ros.add(MapperNode(cli_args=["--ros-args", *TINY]))
    maps = ros.collect(OccupancyGrid, "/map", qos.LATCHED_MAP)
    aems = ros.collect(OccupancyGrid, "/aem", qos.LATCHED_MAP)
    crops = {s: ros.collect(OccupancyGrid, f"/policy/crop_s{s}", qos.LOCKSTEP) for s in PRESET.map.crop_scales}
    last_crop = crops[PRESET.map.crop_scales[-1]]  # the mapper publishes it last
    paths = ros.collect(Path, "/trajectory", qos.LATCHED_MAP)
    conf_pub = ros.probe.create_publisher(Image, "/floor_confidence", qos.LOCKSTEP)
    odom_pub = ros.probe.create_publisher(Odometry, "/odom", qos.LOCKSTEP)
    feedback_pub = ros.probe.create_publisher(MoveFeedback, "/base/move_feedback", qos.LOCKSTEP)
    for pub in (conf_pub, odom_pub, feedback_pub):
        ros.wait_for_subscribers(pub)

    rng = np.random.default_rng(0)
    turned = math.pi / 2
    moves = [  # (pose, action, collided, episode start)
        ((0.0, 0.0, 0.0), NO_ACTION, False, True),
        ((0.4, 0.0, 0.0), int(Action.FORWARD), False, False),
        ((0.4, 0.0, turned), int(Action.TURN_LEFT), False, False),
        ((0.4, 0.0, turned), int(Action.FORWARD), True, False),
    ]
    frames = [(rng.random((32, 32), dtype=np.float32), np.array(pose), *rest) for pose, *rest in moves]
    agent = build_agent(PRESET)
    expected = agent.init_maps(1)
    for index, (confidence, pose, action, collided, start) in enumerate(frames):
        header = convert.header(convert.stamp_of_ns(1_000 + index), "odom")
        if index == 1:  # bad inputs first: a NaN pose and a mis-sized confidence image are dropped
            bad = convert.odometry_msg(pose, header)
            bad.pose.pose.position.y = float("nan")
            odom_pub.publish(bad)
            conf_pub.publish(convert.image_msg(confidence[:8], "32FC1", header))
            ros.spin_for(0.2)
        feedback = MoveFeedback(header=header, step=index, collided=collided, episode_start=start)
        feedback.action = MoveFeedback.NO_ACTION if action == NO_ACTION else action
        inputs = [(feedback_pub, feedback), (odom_pub, convert.odometry_msg(pose, header)),
                  (conf_pub, convert.image_msg(confidence, "32FC1", header))]  # fmt: skip
        # Odometry and feedback before the image (the mapper plans the frame ahead), and the image first.
        for publisher, msg in inputs if index % 2 == 0 else inputs[::-1]:
            publisher.publish(msg)
        # /aem comes last (crops, /map, /aem): all three in before checking.
        assert ros.spin_until(lambda n=index: min(len(last_crop), len(maps), len(aems)) > n), f"no output for {index}"
        move = MoveReport(torch.tensor([action]), torch.tensor([collided]), torch.tensor([start]))
        with torch.no_grad():
            expected, _, policy_input = agent.map_step(
                expected, torch.from_numpy(confidence)[None], torch.from_numpy(pose)[None], move
            )
        expected_codes = encode_bem(expected.bem[0].numpy(), expected.bumped[0].numpy())
        np.testing.assert_array_equal(convert.full_map_from_grid(maps[index], PRESET.map), expected_codes)
        # /map carries just the window of known cells: nothing known lies outside it.
        window, row0, col0 = convert.map_window_from_grid(maps[index], PRESET.map)
        known = np.argwhere(expected_codes != -1)
        assert (known.min(0) == (row0, col0)).all()
        assert (known.max(0) + 1 == np.array([row0, col0]) + window.shape).all()
        np.testing.assert_array_equal(
            convert.array_from_occupancy_grid(aems[index]), encode_aem(expected.aem[0].numpy(), 40.0)
        )
        for scale_index, scale in enumerate(PRESET.map.crop_scales):
            grid = crop_to_grid_rows(convert.array_from_occupancy_grid(crops[scale][index]))
            np.testing.assert_array_equal(grid, torch.round(policy_input[0, scale_index] * 127).to(torch.int8).numpy())
    assert expected.bumped.any()  # the refused move was marked
    assert ros.spin_until(lambda: bool(paths) and len(paths[-1].poses) == len(frames))
    assert maps[-1].header.frame_id == "odom" and maps[-1].info.resolution == np.float32(0.05)


def test_camera_info_is_checked_once_then_no_longer_taken(ros: Harness) -> None:
    mapper = ros.add(MapperNode(cli_args=["--ros-args", *TINY, "-r", "__ns:=/info_once"]))
    info_pub = ros.probe.create_publisher(CameraInfo, "/info_once/camera/camera_info", qos.LOCKSTEP)
    ros.wait_for_subscribers(info_pub)
    wrong = convert.camera_info_msg(with_overrides(PRESET, {"camera.width": 64}).camera, convert.header(
        convert.stamp_of_ns(1), "camera_optical_frame"))
    info_pub.publish(wrong)  # a mismatch is reported (an error in the log), the configured camera stays in use
    assert ros.spin_until(lambda: mapper.camera_checked)
    assert ros.spin_until(lambda: info_pub.get_subscription_count() == 0), "camera_info still subscribed"
    assert mapper.preset.camera.width == 32


def test_a_late_trajectory_listener_gets_the_whole_path_and_an_episode_start_clears_it(ros: Harness) -> None:
    mapper = ros.add(MapperNode(cli_args=["--ros-args", *TINY, "-r", "__ns:=/late_path"]))
    crops = ros.collect(OccupancyGrid, f"/late_path/policy/crop_s{PRESET.map.crop_scales[-1]}", qos.LOCKSTEP)
    publishers = {
        topic: ros.probe.create_publisher(msg_type, f"/late_path/{topic}", qos.LOCKSTEP)
        for topic, msg_type in (("floor_confidence", Image), ("odom", Odometry), ("base/move_feedback", MoveFeedback))
    }
    for publisher in publishers.values():
        ros.wait_for_subscribers(publisher)
    poses = [np.array([0.4 * index, 0.1, 0.0]) for index in range(6)]

    def send(index: int, episode_start: bool) -> None:
        header = convert.header(convert.stamp_of_ns(1_000 + index), "odom")
        feedback = MoveFeedback(header=header, step=index, episode_start=episode_start)
        feedback.action = MoveFeedback.NO_ACTION if episode_start else int(Action.FORWARD)
        publishers["base/move_feedback"].publish(feedback)
        publishers["odom"].publish(convert.odometry_msg(poses[index], header))
        publishers["floor_confidence"].publish(convert.image_msg(np.zeros((32, 32), np.float32), "32FC1", header))
        assert ros.spin_until(lambda: len(crops) > index), f"no crops for frame {index}"

    for index in range(3):  # nobody listens to the trajectory yet
        send(index, episode_start=index == 0)
    paths = ros.collect(Path, "/late_path/trajectory", qos.LATCHED_MAP)
    ros.wait_for_subscribers(mapper.path_pub)
    ros.spin_for(COUNT_MAX_AGE_S)  # the mapper's cached count of listeners has seen it
    send(3, episode_start=False)
    assert ros.spin_until(lambda: bool(paths))
    assert [round(p.pose.position.x, 6) for p in paths[-1].poses] == [round(p[0], 6) for p in poses[:4]]
    assert [convert.stamp_ns(p.header.stamp) for p in paths[-1].poses] == [1_000 + i for i in range(4)]
    assert convert.stamp_ns(paths[-1].header.stamp) == 1_003
    send(4, episode_start=True)
    send(5, episode_start=False)
    assert ros.spin_until(lambda: len(paths) >= 3)
    assert [round(p.pose.position.x, 6) for p in paths[-1].poses] == [round(p[0], 6) for p in poses[4:]]
