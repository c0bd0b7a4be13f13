"""Mergeable feature statistics (min, max, mean, std, count), shared by the converter and validator."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from PIL import Image


@dataclass
class Moments:
    """Running moments of vector samples (N, D), merged in a fixed order so results are reproducible."""

    total: np.ndarray | None = None
    squares: np.ndarray | None = None
    low: np.ndarray | None = None
    high: np.ndarray | None = None
    samples: int = 0
    frames: int = 0

    def add(self, values: np.ndarray, frames: int | None = None) -> None:
        """Add samples ``values`` (N, D) that came from ``frames`` frames (default N)."""
        v = np.asarray(values, np.float64).reshape(len(values), -1)
        self._merge(v.sum(0), np.square(v).sum(0), v.min(0), v.max(0), len(v), len(v) if frames is None else frames)

    def merge(self, other: Moments) -> None:
        """Add everything ``other`` has seen."""
        if other.samples:
            self._merge(other.total, other.squares, other.low, other.high, other.samples, other.frames)

    def _merge(self, total, squares, low, high, samples: int, frames: int) -> None:
        if self.total is None:
            self.total, self.squares, self.low, self.high = total, squares, low, high
        else:
            self.total = self.total + total
            self.squares = self.squares + squares
            self.low = np.minimum(self.low, low)
            self.high = np.maximum(self.high, high)
        self.samples += samples
        self.frames += frames

    def summary(self) -> dict[str, np.ndarray]:
        """min / max / mean / std (population) of all samples."""
        mean = self.total / self.samples
        std = np.sqrt(np.maximum(self.squares / self.samples - mean**2, 0.0))
        return {"min": self.low, "max": self.high, "mean": mean, "std": std}


@dataclass
class ImageStats:
    """Exact per-channel statistics of uint8 RGB frames (values scaled to [0, 1]) from histograms."""

    histogram: np.ndarray = field(default_factory=lambda: np.zeros((3, 256), np.int64))
    frames: int = 0

    def add(self, images: np.ndarray) -> None:
        """Add frames (T, H, W, 3) or one frame (H, W, 3), uint8."""
        frames = images.reshape(-1, *images.shape[-3:])
        for frame in frames:  # pillow's C histogram: exact, and far faster than numpy's bincount here
            self.histogram += np.asarray(Image.fromarray(frame).histogram(), np.int64).reshape(3, 256)
        self.frames += len(frames)

    def merge(self, other: ImageStats) -> None:
        """Add everything ``other`` has seen."""
        self.histogram += other.histogram
        self.frames += other.frames

    def summary(self) -> dict[str, np.ndarray]:
        """min / max / mean / std per channel, in [0, 1]."""
        levels = np.arange(256) / 255.0
        counts = self.histogram.sum(1)
        mean = (self.histogram * levels).sum(1) / counts
        std = np.sqrt(np.maximum((self.histogram * levels**2).sum(1) / counts - mean**2, 0.0))
        present = self.histogram > 0
        low = np.array([levels[row].min() for row in present])
        high = np.array([levels[row].max() for row in present])
        return {"min": low, "max": high, "mean": mean, "std": std}


def stats_json(entry: Moments | ImageStats, image: bool = False) -> dict[str, Any]:
    """One feature's ``stats.json`` entry (images per channel shaped (3, 1, 1), as in LeRobot)."""
    shape = (3, 1, 1) if image else (-1,)
    out = {k: np.round(v, 9).reshape(shape).tolist() for k, v in entry.summary().items()}
    out["count"] = [int(entry.frames)]
    return out
