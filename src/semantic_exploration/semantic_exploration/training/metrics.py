"""Training telemetry: a JSONL log, a plain-text progress bar with ETA, section timers and PNG reward curves.

No plotting library: the curves are drawn with OpenCV (already a dependency), raw values thin and
translucent, the exponentially smoothed ones (TensorBoard's smoothing, weight 0.85) bold, like the
paper's reward figure.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections import defaultdict
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, TextIO

import cv2
import numpy as np
import torch

SMOOTHING = 0.85
"""Weight of the running average in the smoothed curves."""


class JsonlLog:
    """Appends one JSON object per line; each record is flushed so a killed run keeps everything it logged."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._handle = self.path.open("a", encoding="utf-8")

    def write(self, record: dict[str, Any]) -> None:
        """Append ``record`` (values must be JSON-serialisable numbers, strings, lists or dicts)."""
        self._handle.write(json.dumps(record, sort_keys=True) + "\n")
        self._handle.flush()

    def close(self) -> None:
        """Close the file."""
        self._handle.close()


def read_jsonl(path: str | Path) -> list[dict[str, Any]]:
    """All records of a JSONL log; a truncated last line (a killed writer) is skipped."""
    records = []
    for line in Path(path).read_text(encoding="utf-8").splitlines():
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return records


class ProgressBar:
    """``[#####.....]  42%  8400/20000 steps  512 steps/s  ETA 0:00:23  <text>`` redrawn in place on a stream."""

    def __init__(self, total: int, start: int = 0, stream: TextIO = sys.stderr, width: int = 30) -> None:
        self.total = max(total, 1)
        self.start = start
        self.stream = stream
        self.width = width
        self._started = time.perf_counter()

    def update(self, done: int, text: str = "") -> None:
        """Redraw for ``done`` units finished; the ETA is based on the rate since construction."""
        elapsed = time.perf_counter() - self._started
        rate = (done - self.start) / elapsed if elapsed > 0 else 0.0
        remaining = (self.total - done) / rate if rate > 0 else math.inf
        fraction = min(done / self.total, 1.0)
        filled = int(round(fraction * self.width))
        eta = _clock(remaining) if math.isfinite(remaining) else "?"
        bar = "#" * filled + "." * (self.width - filled)
        line = f"[{bar}] {fraction * 100:3.0f}%  {done}/{self.total} steps  {rate:.0f} steps/s  ETA {eta}  {text}"
        self.stream.write("\r" + line[:200].ljust(120))
        self.stream.flush()

    def close(self) -> None:
        """End the bar's line."""
        self.stream.write("\n")
        self.stream.flush()


def _clock(seconds: float) -> str:
    """h:mm:ss."""
    whole = int(seconds)
    return f"{whole // 3600}:{whole // 60 % 60:02d}:{whole % 60:02d}"


class SectionTimer:
    """Wall-clock seconds per named section (``with timer("render"): ...``), accumulated until :meth:`pop`.

    On CUDA the device is synchronised at each section edge, otherwise asynchronous kernels would be
    charged to whichever section happens to wait for them.
    """

    def __init__(self, device: torch.device) -> None:
        self.synchronise = device.type == "cuda"
        self.seconds: dict[str, float] = defaultdict(float)

    @contextmanager
    def __call__(self, name: str) -> Iterator[None]:
        if self.synchronise:
            torch.cuda.synchronize()
        started = time.perf_counter()
        try:
            yield
        finally:
            if self.synchronise:
                torch.cuda.synchronize()
            self.seconds[name] += time.perf_counter() - started

    def pop(self) -> dict[str, float]:
        """The accumulated seconds per section, and reset them."""
        seconds, self.seconds = dict(self.seconds), defaultdict(float)
        return seconds


def smooth(values: Iterable[float], weight: float = SMOOTHING) -> np.ndarray:
    """Exponential moving average with TensorBoard's debiasing (the first value is not pulled towards 0)."""
    smoothed, running = [], 0.0
    for count, value in enumerate(values, start=1):
        running = weight * running + (1 - weight) * value
        smoothed.append(running / (1 - weight**count))
    return np.asarray(smoothed, dtype=np.float64)


_COLOURS = ((200, 90, 30), (40, 40, 220), (40, 160, 40))
"""BGR line colours of the curves, in order."""


def plot_curves(
    path: str | Path,
    curves: dict[str, tuple[Sequence[float], Sequence[float]]],
    title: str,
    x_label: str = "env steps",
    size: tuple[int, int] = (900, 540),
) -> None:
    """Write a PNG of ``{label: (x, y)}`` curves: raw translucent, smoothed (weight 0.85) bold, shared axes."""
    width, height = size
    left, right, top, bottom = 90, 50, 40, 60
    canvas: np.ndarray = np.full((height, width, 3), 255, np.uint8)
    series = {k: (np.asarray(x, np.float64), np.asarray(y, np.float64)) for k, (x, y) in curves.items() if len(x)}
    cv2.putText(canvas, title, (left, 25), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 1, cv2.LINE_AA)
    if series:
        x_all = np.concatenate([x for x, _ in series.values()])
        y_all = np.concatenate([y for _, y in series.values()])
        x_lo, x_hi = float(x_all.min()), float(x_all.max())
        y_lo, y_hi = float(y_all.min()), float(y_all.max())
        x_hi = x_hi if x_hi > x_lo else x_lo + 1.0
        pad = 0.05 * (y_hi - y_lo) if y_hi > y_lo else 1.0
        y_lo, y_hi = y_lo - pad, y_hi + pad

        def to_pixels(x: np.ndarray, y: np.ndarray) -> np.ndarray:
            px = left + (x - x_lo) / (x_hi - x_lo) * (width - left - right)
            py = height - bottom - (y - y_lo) / (y_hi - y_lo) * (height - top - bottom)
            return np.stack([px, py], axis=1).round().astype(np.int32)

        _draw_axes(canvas, (left, right, top, bottom), (x_lo, x_hi, y_lo, y_hi), x_label)
        raw_layer = canvas.copy()
        for index, (x, y) in enumerate(series.values()):
            colour = _COLOURS[index % len(_COLOURS)]
            cv2.polylines(raw_layer, [to_pixels(x, y)], False, colour, 1, cv2.LINE_AA)
        # Blend the raw curves at 30 % so the smoothed ones stand out, as in the paper's figure.
        canvas = cv2.addWeighted(raw_layer, 0.3, canvas, 0.7, 0.0)
        for index, (label, (x, y)) in enumerate(series.items()):
            colour = _COLOURS[index % len(_COLOURS)]
            cv2.polylines(canvas, [to_pixels(x, smooth(y))], False, colour, 2, cv2.LINE_AA)
            legend_y = top + 18 * (index + 1)
            cv2.line(canvas, (width - right - 170, legend_y - 4), (width - right - 145, legend_y - 4), colour, 2)
            cv2.putText(
                canvas, label, (width - right - 140, legend_y), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1,
                cv2.LINE_AA,
            )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), canvas)


def _draw_axes(
    canvas: np.ndarray, margins: tuple[int, int, int, int], limits: tuple[float, float, float, float], x_label: str
) -> None:
    """Frame, five ticks per axis with values, and the x label."""
    height, width = canvas.shape[:2]
    left, right, top, bottom = margins
    x_lo, x_hi, y_lo, y_hi = limits
    cv2.rectangle(canvas, (left, top), (width - right, height - bottom), (0, 0, 0), 1)
    font, grey = cv2.FONT_HERSHEY_SIMPLEX, (90, 90, 90)
    for tick in range(5):
        fraction = tick / 4
        px = int(left + fraction * (width - left - right))
        py = int(height - bottom - fraction * (height - top - bottom))
        cv2.line(canvas, (px, height - bottom), (px, height - bottom + 5), (0, 0, 0), 1)
        cv2.putText(canvas, f"{x_lo + fraction * (x_hi - x_lo):.3g}", (px - 25, height - bottom + 20), font, 0.4, grey)
        cv2.line(canvas, (left - 5, py), (left, py), (0, 0, 0), 1)
        cv2.putText(canvas, f"{y_lo + fraction * (y_hi - y_lo):.3g}", (5, py + 4), font, 0.4, grey)
    cv2.putText(canvas, x_label, (width // 2 - 30, height - 15), font, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
