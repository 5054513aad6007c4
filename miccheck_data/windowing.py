"""Windowing spec shared by audio windows and action chunks.

Lengths are given in seconds and converted to integer sample (or frame)
counts at each stream's own rate, so one spec serves a 48 kHz microphone and
a 50 Hz action stream alike. Indices are always integers; nothing is summed
in floating point.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

ALIGNS = ("causal", "centered", "forward")
EDGES = ("pad", "drop")


@dataclass(frozen=True)
class WindowSpec:
    """A window of ``length_s`` seconds, one every ``hop_s`` seconds.

    ``align`` places the window relative to its reference index ``r``:
    ``causal`` = ``[r - L, r)`` (ends at the reference time, sees no future),
    ``centered`` = ``[r - L//2, r - L//2 + L)``, ``forward`` = ``[r, r + L)``
    (an action chunk: the next L actions). ``edge`` says what happens where a
    window runs past the stream: ``pad`` (zeros plus a validity mask) or
    ``drop`` (such windows are not produced).

    Example::

        audio = WindowSpec(0.2, align="causal")              # 9600 samples at 48 kHz
        chunk = WindowSpec.frames(100, 50.0, align="forward")  # next 100 actions at 50 Hz
        start, stop, valid = chunk.bounds(ref=590, rate=50.0, n_total=600)
    """

    length_s: float
    hop_s: float | None = None  # None = length_s (no overlap)
    align: str = "causal"
    edge: str = "pad"

    def __post_init__(self):
        if self.length_s <= 0:
            raise ValueError(f"window length must be positive, got {self.length_s}")
        if self.hop_s is not None and self.hop_s <= 0:
            raise ValueError(f"window hop must be positive, got {self.hop_s}")
        if self.align not in ALIGNS:
            raise ValueError(f"align must be one of {ALIGNS}, got {self.align!r}")
        if self.edge not in EDGES:
            raise ValueError(f"edge must be one of {EDGES}, got {self.edge!r}")

    @classmethod
    def frames(cls, n: int, rate: float, **kwargs) -> "WindowSpec":
        """A spec of exactly ``n`` items at ``rate`` Hz (e.g. an action chunk)."""
        return cls(length_s=n / rate, **kwargs)

    def length(self, rate: float) -> int:
        """Window length in items at ``rate`` Hz."""
        return max(1, int(round(self.length_s * rate)))

    def hop(self, rate: float) -> int:
        return max(1, int(round((self.hop_s or self.length_s) * rate)))

    def start(self, ref: int, rate: float) -> int:
        n = self.length(rate)
        return {"causal": ref - n, "centered": ref - n // 2, "forward": ref}[self.align]

    def bounds(self, ref: int, rate: float, n_total: int) -> tuple[int, int, np.ndarray]:
        """``(start, stop, valid)``: the item range and a bool mask of which items exist."""
        start = self.start(ref, rate)
        stop = start + self.length(rate)
        idx = np.arange(start, stop)
        return start, stop, (idx >= 0) & (idx < n_total)

    def tile(self, n_total: int, rate: float) -> list[tuple[int, int]]:
        """Windows ``(start, stop)`` tiling a stream of ``n_total`` items from its start, one per hop.

        With ``edge="pad"`` the last, partial window is kept (to be zero-padded);
        with ``"drop"`` only full windows are returned.
        """
        n, h = self.length(rate), self.hop(rate)
        out = []
        start = 0
        while start < n_total:
            if start + n > n_total and self.edge == "drop":
                break
            out.append((start, start + n))
            if start + n >= n_total:
                break
            start += h
        return out

    def to_dict(self) -> dict:
        return asdict(self)
