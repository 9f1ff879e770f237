"""The one way every node process starts, spins and shuts down."""

from __future__ import annotations

import sys
from collections.abc import Callable

import rclpy
import torch
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from semantic_exploration.training.checkpoint import CheckpointError


def run_node(
    make_node: Callable[[], Node], args: list[str] | None = None, until: Callable[[Node], bool] | None = None
) -> None:
    """Build the node and spin it until Ctrl-C or shutdown.

    A node that cannot start (a missing or mismatched checkpoint, a bad parameter) says why in one
    line on stderr and exits with status 2, instead of a traceback."""
    rclpy.init(args=args)
    torch.set_num_threads(1)  # one node per process, several processes per machine
    try:
        node = make_node()
    except (CheckpointError, ValueError) as error:
        print(f"[FATAL] {error}", file=sys.stderr)
        rclpy.try_shutdown()
        sys.exit(2)
    spin(node, until)


def spin(node: Node, until: Callable[[Node], bool] | None = None) -> None:
    """Spin ``node`` until Ctrl-C, shutdown or ``until(node)``, then clean up quietly."""
    try:
        if until is None:
            rclpy.spin(node)
        while until is not None and rclpy.ok() and not until(node):
            rclpy.spin_once(node, timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
