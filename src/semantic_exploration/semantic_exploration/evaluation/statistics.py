"""Intervals for episode metrics: a cluster bootstrap over buildings.

Starts in one building are not independent (the same rooms, the same corridors), so intervals resample whole
buildings with replacement and average all their episodes, as a hierarchical sample should be treated. Paired
differences are taken episode by episode on the same starts, then resampled the same way.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

RESAMPLES = 2000
"""Bootstrap resamples per interval."""
LEVEL = 0.95
"""Coverage of every interval."""


@dataclass(frozen=True)
class Interval:
    """A mean with its bootstrap interval."""

    mean: float
    low: float
    high: float

    def as_dict(self) -> dict[str, float]:
        """JSON form."""
        return {"mean": self.mean, "low": self.low, "high": self.high}

    def __str__(self) -> str:
        return f"{self.mean:.1f} [{self.low:.1f}, {self.high:.1f}]"


def _resampled_clusters(clusters: np.ndarray, resamples: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(inverse cluster index [N], resampled cluster indices [R, U])."""
    _, inverse = np.unique(clusters, return_inverse=True)
    count = int(inverse.max()) + 1
    rng = np.random.default_rng(seed)
    return inverse, rng.integers(0, count, size=(resamples, count))


def cluster_means(values: np.ndarray, clusters: np.ndarray, resamples: int = RESAMPLES, seed: int = 0) -> np.ndarray:
    """[R, ...] bootstrap means of ``values`` [N, ...]: each resample draws clusters with replacement and averages
    every episode of the drawn clusters."""
    values = np.asarray(values, np.float64)
    inverse, draws = _resampled_clusters(np.asarray(clusters), resamples, seed)
    count = draws.shape[1]
    sums = np.zeros((count, *values.shape[1:]))
    np.add.at(sums, inverse, values)
    sizes = np.bincount(inverse, minlength=count).astype(np.float64)
    total = sums[draws].sum(axis=1)
    return total / sizes[draws].sum(axis=1).reshape(-1, *([1] * (values.ndim - 1)))


def interval(values: np.ndarray, clusters: np.ndarray, resamples: int = RESAMPLES, seed: int = 0) -> Interval:
    """Mean of ``values`` [N] and its cluster-bootstrap interval."""
    means = cluster_means(values, clusters, resamples, seed)
    tail = 100 * (1 - LEVEL) / 2
    low, high = np.percentile(means, [tail, 100 - tail])
    return Interval(float(np.mean(values)), float(low), float(high))


def curve_band(values: np.ndarray, clusters: np.ndarray, resamples: int = RESAMPLES, seed: int = 0) -> dict[str, list]:
    """Per-step mean and interval of curves [N, T]."""
    means = cluster_means(values, clusters, resamples, seed)
    tail = 100 * (1 - LEVEL) / 2
    low, high = np.percentile(means, [tail, 100 - tail], axis=0)
    return {"mean": np.mean(values, axis=0).tolist(), "low": low.tolist(), "high": high.tolist()}


def ratio_interval(
    numerator: np.ndarray, denominator: np.ndarray, clusters: np.ndarray, resamples: int = RESAMPLES, seed: int = 0
) -> Interval:
    """Ratio of the means of two paired samples (same starts), with the interval of the resampled ratio."""
    both = np.stack([numerator, denominator], axis=1)
    means = cluster_means(both, clusters, resamples, seed)
    ratios = means[:, 0] / np.where(means[:, 1] != 0, means[:, 1], np.nan)
    tail = 100 * (1 - LEVEL) / 2
    low, high = np.nanpercentile(ratios, [tail, 100 - tail])
    mean_den = float(np.mean(denominator))
    return Interval(float(np.mean(numerator)) / mean_den if mean_den else float("nan"), float(low), float(high))


def runs_difference_interval(
    first: np.ndarray, second: np.ndarray, clusters: np.ndarray, resamples: int = RESAMPLES, seed: int = 0
) -> Interval:
    """Difference of two recipes, each trained more than once: ``first`` [Ra, N] and ``second`` [Rb, N] are the
    scores of each recipe's runs (one row per trained model) on the same N starts. The mean is the difference of
    the run-averaged scores; the interval is a two-level bootstrap that resamples buildings (paired, as
    :func:`interval` does) and, independently, each recipe's runs with replacement, so that it also holds the
    spread between training runs (with two or three runs a crude estimate of it, wider than none)."""
    first, second = np.atleast_2d(np.asarray(first, np.float64)), np.atleast_2d(np.asarray(second, np.float64))
    if first.shape[1] != second.shape[1] or first.shape[1] != len(clusters):
        raise ValueError("both recipes' runs must score the same starts")
    inverse, draws = _resampled_clusters(np.asarray(clusters), resamples, seed)
    count = draws.shape[1]
    picks = np.zeros((resamples, count))  # how often each building is drawn, per resample
    np.add.at(picks, (np.arange(resamples)[:, None], draws), 1.0)
    sizes = np.bincount(inverse, minlength=count).astype(np.float64)
    rng = np.random.default_rng(seed + 1)

    def resampled_sums(runs: np.ndarray) -> np.ndarray:
        per_building = np.stack([np.bincount(inverse, weights=row, minlength=count) for row in runs])
        weights = np.zeros((resamples, len(runs)))  # run draws with replacement, averaged
        np.add.at(weights, (np.arange(resamples)[:, None], rng.integers(0, len(runs), (resamples, len(runs)))), 1.0)
        weights /= len(runs)
        return np.einsum("rk,kc,rc->r", weights, per_building, picks)

    means = (resampled_sums(first) - resampled_sums(second)) / (picks @ sizes)
    tail = 100 * (1 - LEVEL) / 2
    low, high = np.percentile(means, [tail, 100 - tail])
    return Interval(float(first.mean() - second.mean()), float(low), float(high))
