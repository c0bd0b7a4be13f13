"""Feature statistics as LeRobot v3.0 keeps them, shared by the converter and the validator.

Each episode gets ``min / max / mean / std / count / q01 / q10 / q50 / q90 / q99`` per feature
(the ``stats/<feature>/<stat>`` columns of ``meta/episodes``); ``meta/stats.json`` is their
aggregate, by the rule LeRobot's own writer and edit tools apply (``aggregate_stats``): min of
mins, max of maxes, count-weighted mean, pooled variance, count-weighted mean of each quantile.
Per-episode quantiles are exact: the smallest value with at least ``q * n`` of the ``n`` values at
or below it (``np.quantile(..., method="inverted_cdf")``), the quantity LeRobot estimates from a
5,000-bin histogram. The aggregate is streamed: memory does not grow with the number of episodes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from PIL import Image

QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
QUANTILE_KEYS = tuple(f"q{round(q * 100):02d}" for q in QUANTILES)
STAT_KEYS = ("min", "max", "mean", "std", "count", *QUANTILE_KEYS)
IMAGE_STATS_SHAPE = (3, 1, 1)  # per channel, as LeRobot stores image statistics

Stats = dict[str, np.ndarray]


def vector_stats(values: np.ndarray) -> Stats:
    """One episode's statistics of a numeric feature: ``values`` (T,) or (T, D) -> arrays of (1,) or (D,)."""
    v = np.asarray(values, np.float64).reshape(len(values), -1)
    ordered = np.sort(v, axis=0)  # one sort for every quantile: the smallest value with >= q * n values at or below
    out = {"min": ordered[0], "max": ordered[-1], "mean": v.mean(0), "std": v.std(0), "count": np.array([len(v)])}
    out.update({key: ordered[rank] for key, rank in zip(QUANTILE_KEYS, _ranks(len(v)), strict=True)})
    return out


def _ranks(n: int) -> list[int]:
    """0-based positions in n sorted values of the inverted-CDF quantiles (``np.quantile``'s ``inverted_cdf``)."""
    return [max(int(np.ceil(n * q - 1e-9 * n)) - 1, 0) for q in QUANTILES]


def sample_indices(length: int) -> list[int]:
    """The frames of an episode whose images LeRobot's writer samples for statistics (all, up to 100)."""
    count = length if length < 100 else max(100, min(int(length**0.75), 10_000))
    return np.round(np.linspace(0, length - 1, count)).astype(int).tolist()


@dataclass
class ImageHistogram:
    """Exact per-channel counts of the 256 levels of uint8 RGB frames."""

    counts: np.ndarray = field(default_factory=lambda: np.zeros((3, 256), np.int64))
    frames: int = 0

    def add(self, images: np.ndarray) -> None:
        """Add frames (T, H, W, 3) or one frame (H, W, 3), uint8."""
        frames = np.ascontiguousarray(images.reshape(-1, *images.shape[-3:]))
        # The frames stacked into one tall image: one call of pillow's C histogram (exact, far faster than bincount).
        tall = Image.fromarray(frames.reshape(-1, *frames.shape[2:]))
        self.counts += np.asarray(tall.histogram(), np.int64).reshape(3, 256)
        self.frames += len(frames)

    def stats(self) -> Stats:
        """Statistics per channel in [0, 1], shaped (3, 1, 1); ``count`` is the number of frames."""
        levels = np.arange(256) / 255.0
        pixels = self.counts.sum(1)
        mean = (self.counts * levels).sum(1) / pixels
        std = np.sqrt(np.maximum((self.counts * levels**2).sum(1) / pixels - mean**2, 0.0))
        present = self.counts > 0
        out = {"min": np.array([levels[row].min() for row in present]),
               "max": np.array([levels[row].max() for row in present]), "mean": mean, "std": std}
        quantiles = np.array([[_histogram_quantile(row, q) for q in QUANTILES] for row in self.counts]) / 255.0
        out.update({key: quantiles[:, i] for i, key in enumerate(QUANTILE_KEYS)})
        out = {key: value.reshape(IMAGE_STATS_SHAPE) for key, value in out.items()}
        out["count"] = np.array([self.frames])
        return out


def _histogram_quantile(counts: np.ndarray, q: float) -> float:
    """The inverted-CDF ``q`` quantile (a level) of the values that ``counts`` (per level) describes."""
    cumulative = np.cumsum(counts)
    return float(np.searchsorted(cumulative, q * cumulative[-1], side="left"))


@dataclass
class StatsAggregate:
    """LeRobot's ``aggregate_feature_stats`` over episodes, streamed: running weighted sums only."""

    count: np.ndarray | None = None
    low: np.ndarray | None = None
    high: np.ndarray | None = None
    sums: dict[str, np.ndarray] = field(default_factory=dict)  # count-weighted mean, mean of squares, quantiles

    def add(self, stats: Stats) -> None:
        """Add one episode's statistics of this feature."""
        c = stats["count"].astype(np.float64).reshape(-1, *([1] * (stats["mean"].ndim - 1)))
        weighted = {"mean": stats["mean"] * c, "squares": (stats["std"] ** 2 + stats["mean"] ** 2) * c,
                    **{key: stats[key] * c for key in QUANTILE_KEYS}}
        if self.count is None:
            self.count, self.low, self.high, self.sums = stats["count"].copy(), stats["min"], stats["max"], weighted
            return
        self.count = self.count + stats["count"]
        self.low, self.high = np.minimum(self.low, stats["min"]), np.maximum(self.high, stats["max"])
        self.sums = {key: self.sums[key] + value for key, value in weighted.items()}

    def stats(self) -> Stats:
        """The dataset's statistics of this feature."""
        total = self.count.astype(np.float64).reshape(-1, *([1] * (self.sums["mean"].ndim - 1)))
        mean = self.sums["mean"] / total
        out = {"min": self.low, "max": self.high, "mean": mean,
               "std": np.sqrt(np.maximum(self.sums["squares"] / total - mean**2, 0.0)), "count": self.count}
        out.update({key: self.sums[key] / total for key in QUANTILE_KEYS})
        return {key: out[key] for key in STAT_KEYS}


def stats_json(stats: Stats) -> dict[str, Any]:
    """One feature's statistics as JSON lists (``stats.json`` and the ``meta/episodes`` columns)."""
    return {key: np.asarray(stats[key]).tolist() for key in STAT_KEYS}
