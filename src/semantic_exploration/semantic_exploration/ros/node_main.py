"""The one way every node process spins and shuts down."""

from __future__ import annotations

import rclpy
import torch
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node


def spin(node: Node) -> None:
    """Spin ``node`` until Ctrl-C or shutdown, then clean up quietly."""
    torch.set_num_threads(1)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
