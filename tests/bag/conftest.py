"""Fixtures for the bag tests: an rclpy context in a DDS domain of this test session, and sample messages."""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable, Iterator

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

# Valid Fast DDS domain ids are 0..232; the pid keeps concurrent test sessions on this machine apart.
_SESSION_DOMAIN_ID = 1 + os.getpid() % 200


@pytest.fixture(scope="session", autouse=True)
def bag_domain_id() -> Iterator[int]:
    """This session's ROS_DOMAIN_ID, also exported so that subprocesses (the CLI) join the same domain."""
    previous = {key: os.environ.get(key) for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")}
    os.environ["ROS_DOMAIN_ID"] = str(_SESSION_DOMAIN_ID)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    yield _SESSION_DOMAIN_ID
    for key, value in previous.items():
        if value is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = value


class Spinner:
    """Nodes of one rclpy context spun by an executor on a background thread."""

    def __init__(self, context: Context) -> None:
        self.context = context
        self.executor = SingleThreadedExecutor(context=context)
        self.nodes: list[Node] = []
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._running = True
        self._thread.start()

    def _spin(self) -> None:
        while self._running and self.context.ok():
            self.executor.spin_once(timeout_sec=0.02)

    def node(self, name: str) -> Node:
        """A new plain node, spun."""
        return self.add(Node(name, context=self.context))

    def add(self, node: Node) -> Node:
        """Spin ``node`` too."""
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def remove(self, node: Node) -> None:
        """Stop spinning ``node`` and destroy it."""
        self.executor.remove_node(node)
        self.nodes.remove(node)
        node.destroy_node()

    def close(self) -> None:
        """Stop the thread, then destroy every node."""
        self._running = False
        self._thread.join()
        for node in list(self.nodes):
            self.remove(node)
        self.executor.shutdown()


@pytest.fixture
def spinner(bag_domain_id: int) -> Iterator[Spinner]:
    """A fresh rclpy context (this session's domain) with a spinning executor; torn down after the test."""
    context = Context()
    rclpy.init(context=context, domain_id=bag_domain_id)
    spinning = Spinner(context)
    yield spinning
    spinning.close()
    rclpy.shutdown(context=context)


def _wait_for(condition: Callable[[], bool], timeout_s: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.01)
    return condition()


@pytest.fixture
def wait_for() -> Callable[..., bool]:
    """``wait_for(condition, timeout_s=10.0)``: poll until ``condition()`` holds; returns its last value."""
    return _wait_for
