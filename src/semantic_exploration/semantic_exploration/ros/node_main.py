"""The one way every node process starts, spins and shuts down."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable

import rclpy
import torch
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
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


def make_executor(kind: str = "") -> Executor:
    """The executor a node process spins on: ``events`` (rclpy's EventsExecutor: ready callbacks are queued
    and dispatched from C++, no wait set rebuilt in Python per callback) or ``single`` (the classic
    SingleThreadedExecutor). The default comes from ``SEMEXP_EXECUTOR``, else ``events``."""
    kind = kind or os.environ.get("SEMEXP_EXECUTOR", "events")
    if kind == "events":
        return EventsExecutor()
    if kind == "single":
        return SingleThreadedExecutor()
    raise ValueError(f"unknown executor {kind!r}: expected 'events' or 'single'")


def spin(node: Node, until: Callable[[Node], bool] | None = None) -> None:
    """Spin ``node`` until Ctrl-C, shutdown or ``until(node)``, then clean up quietly."""
    executor = make_executor()
    executor.add_node(node)
    try:
        while rclpy.ok() and not (until is not None and until(node)):
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
