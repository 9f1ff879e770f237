"""The odometry history: interpolation at a frame's stamp, ordering, freshness."""

import math

import numpy as np
import pytest

from semantic_exploration.base.odometry import OdomHistory

MS = 1_000_000


CROSSING = 2 * math.pi - 6.0
"""From yaw 3.0 to yaw -3.0 the short way is +0.283 rad, across +pi."""


@pytest.mark.parametrize(
    ("stamp_ms", "expected"),
    [
        (100, [0.0, 0.0, 3.0]),  # the first pose
        (125, [0.25, -0.125, 3.0 + CROSSING / 4]),  # a quarter of the way, yaw along the shorter arc
        (175, [0.75, -0.375, 3.0 + 3 * CROSSING / 4 - 2 * math.pi]),  # past +pi: wrapped
        (200, [1.0, -0.5, -3.0]),  # exactly a pose
        (250, [1.0, -0.5, -3.0]),
        (50, [0.0, 0.0, 3.0]),  # older than the history: its oldest pose
    ],
)
def test_pose_at_interpolates_between_the_poses_around_the_stamp(stamp_ms: int, expected: list[float]) -> None:
    history = OdomHistory()
    history.add(100 * MS, np.array([0.0, 0.0, 3.0]), received_ns=0)
    history.add(200 * MS, np.array([1.0, -0.5, -3.0]), received_ns=1)
    history.add(300 * MS, np.array([1.0, -0.5, -3.0]), received_ns=2)
    pose = history.pose_at(stamp_ms * MS)
    assert pose is not None
    np.testing.assert_allclose(pose, expected, atol=1e-12)


def test_newer_stamps_wait_and_bad_order_is_reported() -> None:
    history = OdomHistory()
    assert history.pose_at(0) is None and history.latest() is None
    assert history.add(100 * MS, np.array([1.0, 2.0, 0.5]), received_ns=5 * MS) is None
    assert history.pose_at(101 * MS) is None  # not yet known: wait for the next pose
    assert "repeats" in str(history.add(100 * MS, np.zeros(3), received_ns=6 * MS))
    assert "older" in str(history.add(99 * MS, np.zeros(3), received_ns=6 * MS))
    stamp, pose = history.latest()  # type: ignore[misc]
    assert stamp == 100 * MS and pose.tolist() == [1.0, 2.0, 0.5]
    assert history.last_received_ns == 5 * MS  # dropped messages do not count as fresh


def test_staleness_is_judged_on_arrival_times() -> None:
    history = OdomHistory()
    assert history.is_stale(0, 500 * MS)  # nothing yet
    history.add(10**12, np.zeros(3), received_ns=1000 * MS)  # the sender's clock does not matter
    assert not history.is_stale(1400 * MS, 500 * MS)
    assert history.is_stale(1501 * MS, 500 * MS)
    history.clear()
    assert len(history) == 0 and history.is_stale(1501 * MS, 500 * MS)


def test_history_keeps_its_span() -> None:
    history = OdomHistory(span_ns=100 * MS)
    for index in range(50):
        history.add(index * 10 * MS, np.array([index, 0.0, 0.0]), received_ns=index)
    assert len(history) == 11  # 390 ms .. 490 ms
    np.testing.assert_allclose(history.pose_at(0), [39.0, 0.0, 0.0])
