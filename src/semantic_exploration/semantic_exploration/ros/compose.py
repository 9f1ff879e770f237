"""The four nodes in one process on one executor (``explore-launch --compose``): the rclpy counterpart of a
component container. Same node classes, names, topics, QoS and parameters as the four-process graph (one
params file, ``-p node:name:=value`` per node). Messages between the four go from node to node in-process
(ros.local_delivery, as rclcpp's intra-process communication), and through the middleware to anyone else.

Usage: python -m semantic_exploration.ros.compose --ros-args --params-file graph.yaml [-p sim_node:episodes:=1]
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable, Sequence

from rclpy.node import Node

from semantic_exploration.ros.local_delivery import LocalDelivery
from semantic_exploration.ros.node_main import run_nodes

COMPONENTS: dict[str, str] = {
    "sim_node": "sim_node.node:SimNode",
    "sem_seg_node": "sem_seg_node.node:SemSegNode",
    "mapper_node": "mapper_node.node:MapperNode",
    "policy_node": "policy_node.node:PolicyNode",
}
"""Node name -> its class as ``module:Class``, loaded by name as a container loads components (the glue does not
import the node packages). The sim comes first: the process ends when it has run its episode budget."""


def load_component(spec: str) -> Callable[[], Node]:
    """The node class that ``module:Class`` names."""
    module_name, _, class_name = spec.partition(":")
    component = getattr(importlib.import_module(module_name), class_name, None)
    if not (isinstance(component, type) and issubclass(component, Node)):
        raise ValueError(f"component {spec!r} is not a rclpy Node class")
    return component


PUBLICATION_MODE = ("RMW_FASTRTPS_PUBLICATION_MODE", "ASYNCHRONOUS")
"""Fast DDS's sending mode for this process unless the environment sets one. Between the four nodes nothing goes
through the middleware; what does (status, and whatever an outside listener takes) is handed to Fast DDS's own
thread, which sends it on the other core while the lock-step loop goes on (measured against synchronous sends, 5
alternating rounds: 259 -> 295 steps/s, 0.83 -> 0.90 of in-process; the four-process graph is slower with it, its
every hop waits for that thread)."""


def main(args: list[str] | None = None) -> None:
    os.environ.setdefault(*PUBLICATION_MODE)  # read when the nodes' middleware participant is made
    makers = [load_component(spec) for spec in COMPONENTS.values()]
    run_nodes(makers, args, until=lambda sim: bool(getattr(sim, "finished", False)), attach=attach_local_delivery)


def attach_local_delivery(nodes: Sequence[Node]) -> Callable[[], bool]:
    """Route the messages between ``nodes`` in-process; returns the spin loop's delivery work."""
    return LocalDelivery(nodes).deliver


if __name__ == "__main__":
    main()
