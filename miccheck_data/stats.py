"""Per-stream statistics that merge exactly, so a dataset's stats grow episode by episode."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

CHUNK_ROWS = 1 << 20  # rows per float64 chunk in RunningStats.of (8 MB per feature)


@dataclass
class RunningStats:
    """Count, mean, M2 (sum of squared deviations), min and max per feature (Chan et al. merge)."""

    count: int
    mean: np.ndarray
    m2: np.ndarray
    min: np.ndarray
    max: np.ndarray

    @classmethod
    def of(cls, x: np.ndarray) -> "RunningStats":
        """Stats of ``x`` (rows, features), computed in float64 (in chunks of ``CHUNK_ROWS`` rows, merged, so
        a long recording never needs a float64 copy of itself: 10 min of 48 kHz audio is 230 MB in float64)."""
        x = np.asarray(x)
        if x.ndim == 1:
            x = x[:, None]
        if len(x) > CHUNK_ROWS:
            out = cls.of(x[:0])
            for i in range(0, len(x), CHUNK_ROWS):
                out = out.merge(cls.of(x[i:i + CHUNK_ROWS]))
            return out
        x = x.astype(np.float64)
        if len(x) == 0:
            d = x.shape[1]
            return cls(0, np.zeros(d), np.zeros(d), np.full(d, np.inf), np.full(d, -np.inf))
        mean = x.mean(axis=0)
        return cls(len(x), mean, ((x - mean) ** 2).sum(axis=0), x.min(axis=0), x.max(axis=0))

    def merge(self, other: "RunningStats") -> "RunningStats":
        if other.count == 0:
            return self
        if self.count == 0:
            return other
        n = self.count + other.count
        delta = other.mean - self.mean
        mean = self.mean + delta * other.count / n
        m2 = self.m2 + other.m2 + delta**2 * self.count * other.count / n
        return RunningStats(n, mean, m2, np.minimum(self.min, other.min), np.maximum(self.max, other.max))

    @property
    def std(self) -> np.ndarray:
        return np.sqrt(self.m2 / max(self.count, 1))

    def to_json(self) -> dict:
        return {
            "count": int(self.count), "mean": self.mean.tolist(), "std": self.std.tolist(),
            "min": self.min.tolist(), "max": self.max.tolist(), "m2": self.m2.tolist(),
        }

    @classmethod
    def from_json(cls, d: dict) -> "RunningStats":
        return cls(int(d["count"]), np.asarray(d["mean"], float), np.asarray(d["m2"], float),
                   np.asarray(d["min"], float), np.asarray(d["max"], float))
