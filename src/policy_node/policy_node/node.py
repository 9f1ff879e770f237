"""policy_node: the mapper's egocentric crops -> one discrete action per frame, as a /cmd_vel Twist."""

from __future__ import annotations

from functools import partial
from typing import Any

import torch
from geometry_msgs.msg import Twist
from nav_msgs.msg import OccupancyGrid
from rclpy.node import Node

from semantic_exploration.actions import twist_of_action
from semantic_exploration.agent import select_actions
from semantic_exploration.mapping.occupancy import crop_to_grid_rows, decode_aem_code
from semantic_exploration.ros import convert, qos, topics
from semantic_exploration.ros.lockstep import create_lockstep_publisher
from semantic_exploration.ros.node_main import run_node
from semantic_exploration.ros.parameters import declare, declare_agent
from semantic_exploration.ros.sync import ExactStampSync


class PolicyNode(Node):
    """Runs the shared actor-critic on the crops of each frame."""

    def __init__(self, **node_options: Any) -> None:
        super().__init__("policy_node", **node_options)
        built = declare_agent(self, ("camera", "map", "network"), "policy")
        self.preset, self.device, self.agent = built.preset, built.device, built.agent
        self.greedy = bool(declare(self, "greedy", False, "Take the most likely action instead of sampling."))
        self.generator = torch.Generator().manual_seed(built.seed)
        scales = self.preset.map.crop_scales
        self.sync = ExactStampSync(tuple(topics.crop_topic(s) for s in scales))
        self.cmd_pub = create_lockstep_publisher(self, Twist, topics.CMD_VEL)  # held until the sim has matched
        self.last_twist: Twist | None = None
        for scale in scales:
            topic = topics.crop_topic(scale)
            self.create_subscription(OccupancyGrid, topic, partial(self.on_crop, topic), qos.LOCKSTEP)

    def on_crop(self, topic: str, msg: OccupancyGrid) -> None:
        cells = self.preset.map.crop_cells
        try:
            grid = convert.array_from_occupancy_grid(msg, (cells, cells))
        except convert.BadMessage as error:
            self.get_logger().warning(f"{topic}: {error}; dropped")
            return
        stamp = convert.stamp_ns(msg.header.stamp)
        if self.sync.is_repeat(stamp) and self.last_twist is not None:
            # The sim re-sent a frame it got no answer to: our command was lost, so send it again.
            if topic == self.sync.topics[0]:
                self.cmd_pub.publish(self.last_twist)
            return
        frame, warning = self.sync.add(topic, stamp, crop_to_grid_rows(grid))
        if warning:
            self.get_logger().warning(warning)
        if frame is None:
            return
        codes = torch.stack([torch.from_numpy(frame[t].astype("float32")) for t in self.sync.topics])
        with torch.no_grad():
            logits, _ = self.agent.act(decode_aem_code(codes).unsqueeze(0).to(self.device))
        action = int(select_actions(logits.cpu(), self.generator, self.greedy)[0])
        linear_x, linear_y, angular_z = twist_of_action(action)
        twist = Twist()
        twist.linear.x, twist.linear.y, twist.angular.z = linear_x, linear_y, angular_z
        self.cmd_pub.publish(twist)
        self.last_twist = twist


def main(args: list[str] | None = None) -> None:
    run_node(PolicyNode, args)
