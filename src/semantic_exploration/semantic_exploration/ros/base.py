"""ROS glue of the closed-loop base: its parameters and velocity messages."""

from __future__ import annotations

import dataclasses
import signal
from collections.abc import Callable

from geometry_msgs.msg import Twist
from rclpy.node import Node
from rclpy.signals import uninstall_signal_handlers

from semantic_exploration.base.executor import BaseConfig, Velocity
from semantic_exploration.config import field_docs
from semantic_exploration.ros.parameters import declare


def declare_base_config(node: Node) -> BaseConfig:
    """Declare every field of :class:`BaseConfig` as a parameter of the same name (its docstring as
    description); ValueError naming the field for a value of the wrong type or out of range."""
    defaults = BaseConfig()
    docs = field_docs(BaseConfig)
    values: dict[str, object] = {}
    for item in dataclasses.fields(BaseConfig):
        default = getattr(defaults, item.name)
        value = declare(node, item.name, default, docs.get(item.name, item.name))
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise ValueError(f"parameter {item.name} must be true or false, got {value!r}")
        elif isinstance(default, float):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"parameter {item.name} must be a number, got {value!r}")
            value = float(value)
        elif not isinstance(value, type(default)):
            raise ValueError(f"parameter {item.name} must be a {type(default).__name__}, got {value!r}")
        values[item.name] = value
    return BaseConfig(**values)  # type: ignore[arg-type]


def twist_msg(velocity: Velocity) -> Twist:
    """The Twist of a body-frame velocity command."""
    msg = Twist()
    msg.linear.x, msg.linear.y, msg.angular.z = velocity.linear_x, velocity.linear_y, velocity.angular_z
    return msg


def stop_on_signals(request_stop: Callable[[], None]) -> None:
    """Make SIGINT and SIGTERM call ``request_stop`` (a node sets a flag its spin loop ends on) instead of rclpy's
    handlers shutting the context down first, so that ``destroy_node`` can still publish: base_node stops the
    robot there. Call after ``rclpy.init``."""
    uninstall_signal_handlers()

    def handler(signum: int, frame: object) -> None:
        del signum, frame
        request_stop()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
