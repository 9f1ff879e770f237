"""The recent odometry stream of a base: the latest pose, the pose at any recent stamp, and its freshness."""

from __future__ import annotations

import bisect
from collections import deque

import numpy as np

from .executor import wrap


class OdomHistory:
    """Stamped (x, y, yaw) poses of the last ``span_ns`` nanoseconds, in stamp order."""

    def __init__(self, span_ns: int = 2_000_000_000) -> None:
        self.span_ns = span_ns
        self._stamps: deque[int] = deque()
        self._poses: deque[np.ndarray] = deque()
        self.last_received_ns: int | None = None
        """Receiver's clock when the latest pose arrived (freshness is judged on it, not on the sender's stamps)."""

    def __len__(self) -> int:
        return len(self._stamps)

    def add(self, stamp_ns: int, pose: np.ndarray, received_ns: int) -> str | None:
        """Append one pose; returns why it was dropped (a stamp that does not increase), else None."""
        if self._stamps and stamp_ns <= self._stamps[-1]:
            kind = "repeats" if stamp_ns == self._stamps[-1] else "is older than"
            return f"odometry stamp {stamp_ns} {kind} the latest {self._stamps[-1]}; dropped"
        self._stamps.append(int(stamp_ns))
        self._poses.append(np.asarray(pose, np.float64).copy())
        while self._stamps[-1] - self._stamps[0] > self.span_ns:
            self._stamps.popleft()
            self._poses.popleft()
        self.last_received_ns = received_ns
        return None

    def clear(self) -> None:
        """Forget every pose (the stream restarted)."""
        self._stamps.clear()
        self._poses.clear()
        self.last_received_ns = None

    def latest(self) -> tuple[int, np.ndarray] | None:
        """(stamp, pose) of the newest pose, if any."""
        return (self._stamps[-1], self._poses[-1].copy()) if self._stamps else None

    def is_stale(self, now_ns: int, timeout_ns: int) -> bool:
        """Has no pose arrived for ``timeout_ns`` (or none ever)?"""
        return self.last_received_ns is None or now_ns - self.last_received_ns > timeout_ns

    def pose_at(self, stamp_ns: int) -> np.ndarray | None:
        """The pose at ``stamp_ns``, interpolated between the two poses around it (yaw along the shorter
        arc); the oldest pose for an older stamp; None for a stamp newer than the newest pose (wait for more)."""
        if not self._stamps or stamp_ns > self._stamps[-1]:
            return None
        index = bisect.bisect_left(self._stamps, stamp_ns)
        if index == 0:
            return self._poses[0].copy()
        t0, t1 = self._stamps[index - 1], self._stamps[index]
        p0, p1 = self._poses[index - 1], self._poses[index]
        fraction = (stamp_ns - t0) / (t1 - t0)
        xy = p0[:2] + fraction * (p1[:2] - p0[:2])
        yaw = wrap(float(p0[2] + fraction * wrap(float(p1[2] - p0[2]))))
        return np.array([xy[0], xy[1], yaw])
