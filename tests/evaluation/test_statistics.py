"""Cluster-bootstrap intervals on known samples."""

from __future__ import annotations

import numpy as np
import pytest

from semantic_exploration.evaluation.statistics import (
    cluster_means,
    curve_band,
    interval,
    ratio_interval,
    runs_difference_interval,
)


def test_interval_of_a_constant_sample_is_a_point() -> None:
    result = interval(np.full(30, 4.0), np.repeat(np.arange(6), 5))
    assert (result.mean, result.low, result.high) == (4.0, 4.0, 4.0)


def test_interval_resamples_buildings_not_episodes() -> None:
    # Two buildings, one scoring 0 and one 10 in every episode: resampling whole buildings gives means of
    # 0, 5 or 10 only; resampling episodes would give values in between.
    values = np.array([0.0] * 50 + [10.0] * 50)
    clusters = np.array([1] * 50 + [2] * 50)
    means = cluster_means(values, clusters, resamples=500, seed=1)
    assert set(np.round(means, 6)) <= {0.0, 5.0, 10.0}
    result = interval(values, clusters, resamples=2000, seed=1)
    assert result.mean == 5.0
    assert result.low == 0.0 and result.high == 10.0


def test_interval_of_a_normal_sample_covers_the_textbook_interval() -> None:
    rng = np.random.default_rng(0)
    values = rng.normal(10.0, 2.0, size=400)
    clusters = np.arange(400)  # independent episodes: the bootstrap interval is mean +- 1.96 s / sqrt(n)
    result = interval(values, clusters, resamples=4000, seed=0)
    half = 1.96 * values.std(ddof=1) / np.sqrt(len(values))
    assert result.low == pytest.approx(values.mean() - half, abs=0.05)
    assert result.high == pytest.approx(values.mean() + half, abs=0.05)


def test_curve_band_and_ratio() -> None:
    curves = np.tile(np.arange(5.0), (8, 1))
    band = curve_band(curves, np.arange(8))
    assert band["mean"] == band["low"] == band["high"] == [0.0, 1.0, 2.0, 3.0, 4.0]
    ratio = ratio_interval(np.full(10, 6.0), np.full(10, 3.0), np.arange(10))
    assert (ratio.mean, ratio.low, ratio.high) == (2.0, 2.0, 2.0)


def test_runs_difference_of_one_run_each_is_the_paired_interval() -> None:
    rng = np.random.default_rng(3)
    clusters = np.repeat(np.arange(10), 8)
    first, second = rng.normal(50, 10, (1, 80)), rng.normal(45, 10, (1, 80))
    pooled = runs_difference_interval(first, second, clusters, resamples=1000, seed=4)
    paired = interval(first[0] - second[0], clusters, resamples=1000, seed=4)
    assert pooled.as_dict() == pytest.approx(paired.as_dict())


def test_runs_difference_holds_the_spread_between_runs() -> None:
    # Every building alike, so only the choice of runs moves the mean: runs scoring 0 and 10 everywhere against
    # one run at 0 give 0, 5 or 10, and the interval spans the two runs, not the single point 5.
    clusters = np.repeat(np.arange(5), 4)
    first = np.stack([np.zeros(20), np.full(20, 10.0)])
    result = runs_difference_interval(first, np.zeros((1, 20)), clusters, resamples=2000, seed=0)
    assert result.mean == 5.0
    assert (result.low, result.high) == (0.0, 10.0)
    with pytest.raises(ValueError, match="same starts"):
        runs_difference_interval(first, np.zeros((1, 19)), clusters)
