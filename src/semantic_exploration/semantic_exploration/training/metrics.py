"""Training telemetry: a JSONL log, a tqdm progress bar, section timers and PNG reward curves (matplotlib):
raw values thin and translucent, the exponentially smoothed ones (TensorBoard's smoothing, weight 0.85) bold,
like the paper's reward figure.
"""

from __future__ import annotations

import json
import sys
import time
from collections import defaultdict
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, TextIO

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
    """tqdm's bar over env steps (rate, ETA) with the latest training figures as its postfix."""

    def __init__(self, total: int, start: int = 0, stream: TextIO = sys.stderr) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=max(total, 1), initial=start, unit="step", unit_scale=True, file=stream,
                        dynamic_ncols=True, smoothing=0.1)

    def update(self, done: int, text: str = "") -> None:
        """Advance to ``done`` units finished and show ``text``."""
        self.bar.update(done - self.bar.n)
        if text:
            self.bar.set_postfix_str(text, refresh=False)

    def close(self) -> None:
        """End the bar's line."""
        self.bar.close()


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


def plot_curves(
    path: str | Path,
    curves: dict[str, tuple[Sequence[float], Sequence[float]]],
    title: str,
    x_label: str = "env steps",
    size: tuple[int, int] = (900, 540),
) -> None:
    """Write a PNG of ``{label: (x, y)}`` curves: raw translucent, smoothed (weight 0.85) bold, shared axes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dpi = 100
    fig, ax = plt.subplots(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi)
    for label, (x, y) in curves.items():
        if not len(x):
            continue
        x_values, y_values = np.asarray(x, np.float64), np.asarray(y, np.float64)
        (line,) = ax.plot(x_values, y_values, alpha=0.3, lw=1)
        ax.plot(x_values, smooth(y_values), color=line.get_color(), lw=2, label=label)
    ax.set_title(title, fontsize=10)
    ax.set_xlabel(x_label)
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
