"""A harness that spins nodes under test together with a probe node (imported by the ROS tests)."""

from __future__ import annotations

import time
from collections.abc import Callable

from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile

from semantic_exploration.ros import qos as qos_profiles

TINY = [
    "-p", "preset:=lite", "-p", "camera.width:=32", "-p", "camera.height:=32",
    "-p", "map.cell_m:=0.05", "-p", "map.size_cells:=161", "-p", "map.crop_cells:=33",
    "-p", "map.projection_range_m:=2.0", "-p", "checkpoint:=none",
]  # fmt: skip
"""Parameters that make every node small and fast (on the paper's 5 cm grid, which the tests' geometry uses),
with untrained networks (the shipped model fits lite's own sizes only)."""

COLLECT_DEPTH = 1000


class Harness:
    """Nodes under test plus a probe node, spun together on one executor."""

    def __init__(self) -> None:
        self.executor = SingleThreadedExecutor()
        self.probe = Node("test_probe")
        self.executor.add_node(self.probe)
        self.nodes: list[Node] = [self.probe]

    def add(self, node: Node) -> Node:
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def spin_until(self, done: Callable[[], bool], timeout_s: float = 10.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if done():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return done()

    def spin_for(self, seconds: float) -> None:
        self.spin_until(lambda: False, seconds)

    def collect(self, msg_type: type, topic: str, qos: QoSProfile) -> list:
        """Every message on ``topic``. The history is deepened (it does not affect matching): a latched,
        keep-last-1 subscriber would otherwise keep only the newest of two maps published in one spin."""
        received: list = []
        deep = qos_profiles.deeper(qos, COLLECT_DEPTH)
        self.probe.create_subscription(msg_type, topic, received.append, deep)
        return received

    def wait_for_subscribers(self, publisher: object, count: int = 1) -> None:
        assert self.spin_until(lambda: publisher.get_subscription_count() >= count), "no subscriber matched"
