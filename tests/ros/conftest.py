"""Fixtures for tests that run real rclpy nodes in this process."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import rclpy
from ros_harness import Harness


@pytest.fixture
def ros() -> Iterator[Harness]:
    rclpy.init()
    harness = Harness()
    try:
        yield harness
    finally:
        for node in harness.nodes:
            node.destroy_node()
        harness.executor.shutdown()
        rclpy.try_shutdown()
