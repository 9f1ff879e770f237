"""Training telemetry: the progress bar's counts and text, and the reward-curve PNG."""

import io
from pathlib import Path

import cv2
import numpy as np

from semantic_exploration.training.metrics import ProgressBar, plot_curves, smooth


def test_progress_bar_counts_from_its_start_and_shows_the_text() -> None:
    stream = io.StringIO()
    bar = ProgressBar(2000, start=500, stream=stream)
    bar.update(1000, "reward +0.125")
    bar.close()
    text = stream.getvalue()
    assert "1.00k/2.00k" in text and "reward +0.125" in text and text.endswith("\n")


def test_reward_curves_are_written_at_the_requested_size(tmp_path: Path) -> None:
    path = tmp_path / "deep" / "reward.png"
    plot_curves(path, {"train": ([0, 1, 2, 3], [1.0, 3.0, 2.0, 4.0]), "val": ([], [])}, "return", size=(600, 300))
    image = cv2.imread(str(path))
    assert image is not None and image.shape == (300, 600, 3)
    assert np.allclose(smooth([2.0, 2.0, 2.0]), 2.0)  # debiased: a constant stays constant
