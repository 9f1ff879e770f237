"""policy_node's callback: two crops with one stamp in, one Twist of the shared policy out."""

import numpy as np
import torch
from geometry_msgs.msg import Twist
from nav_msgs.msg import OccupancyGrid
from ros_harness import TINY, Harness

from policy_node.node import PolicyNode
from semantic_exploration.actions import action_from_twist
from semantic_exploration.agent import build_agent
from semantic_exploration.config import LITE, with_overrides
from semantic_exploration.mapping.occupancy import crop_to_grid_rows
from semantic_exploration.ros import convert, qos


def test_action_matches_the_library_and_bad_crops_are_dropped(ros: Harness) -> None:
    ros.add(PolicyNode(cli_args=["--ros-args", *TINY, "-p", "greedy:=true", "-p", "seed:=5"]))
    received = ros.collect(Twist, "/cmd_vel", qos.LOCKSTEP)
    scales = LITE.map.crop_scales
    pubs = {s: ros.probe.create_publisher(OccupancyGrid, f"/policy/crop_s{s}", qos.LOCKSTEP) for s in scales}
    for pub in pubs.values():
        ros.wait_for_subscribers(pub)
    rng = np.random.default_rng(1)
    codes = rng.integers(-127, 128, (2, 33, 33)).astype(np.int8)
    header = convert.header(convert.stamp_of_ns(42), "odom")

    pubs[1].publish(convert.occupancy_grid_msg(np.zeros((5, 5), np.int8), 0.05, (0, 0, 0), header))  # mis-sized
    ros.spin_for(0.3)
    for index, scale in enumerate(scales):
        grid = crop_to_grid_rows(codes[index])
        pubs[scale].publish(convert.occupancy_grid_msg(grid, 0.05 * scale, (0, 0, 0), header))
    assert ros.spin_until(lambda: len(received) == 1)
    twist = received[0]
    action = action_from_twist(twist.linear.x, twist.linear.y, twist.angular.z)

    preset = with_overrides(LITE, {"camera.width": 32, "camera.height": 32, "map.crop_cells": 33})
    with torch.no_grad():
        logits, _ = build_agent(preset, seed=5).act(torch.from_numpy(codes.astype(np.float32) / 127.0).unsqueeze(0))
    assert action == int(logits.argmax())
    ros.spin_for(0.2)
    assert len(received) == 1  # one frame, one command
