"""Room sounds the gripper mic picks up that have nothing to do with the task: knocks, clanks, bursts.

A lab is not quiet: someone sets a mug down on the table (a **knock**, structure-borne through the
table and the arm: 120-700 Hz wooden modes, 10-40 ms), a tool or a bolt drops on a bench nearby (a
**clank**, airborne: 1.5-6 kHz metallic modes, 5-30 ms, the sound most like the screw), people talk or
a door swings (a **burst**: band-limited noise 200-4000 Hz, 50-300 ms). They come at random times, a
Poisson process whose rate is drawn per episode (0.1-1.0 events/s, log-uniform), so some fall in the
shake and the listening pause. Peak levels at the mic (before its gain), log-uniform per event:

======  ==================  ============================================
kind    peak (dBFS)         why
======  ==================  ============================================
knock   -55 .. -25          through the table and the arm: fairly well coupled
clank   -60 .. -30          airborne, a contact mic hears the air weakly
burst   -62 .. -40 (RMS)    airborne, broadband, long
======  ==================  ============================================

Everything is drawn from the episode's room stream (``SoundSortingSim`` spawns it; the condition never
touches it), in chunks of ``CHUNK_S`` seconds of the episode's sample clock, so the same seed gives the
same room sounds at the same samples whatever the arm or the screw does.
"""
from __future__ import annotations

import numpy as np

CHUNK_S = 10.0
KINDS = ("knock", "clank", "burst")
_KIND_P = (0.4, 0.3, 0.3)
_PEAK_DBFS = {"knock": (-55.0, -25.0), "clank": (-60.0, -30.0), "burst": (-62.0, -40.0)}


def _db(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(10.0 ** (rng.uniform(lo, hi) / 20.0))


class RoomSounds:
    """The episode's room events: ``due(start, stop)`` lists those starting in samples [start, stop)
    as (sample index, signal float (n,)).

    ``rate_hz`` (events per second) is drawn once per episode; each chunk of ``CHUNK_S`` s draws its
    event count, times, kinds, levels and a seed for each event's waveform when first needed.
    """

    def __init__(self, rng: np.random.Generator, sample_rate: int):
        self.rng, self.sr = rng, int(sample_rate)
        self.rate_hz = float(np.exp(rng.uniform(np.log(0.1), np.log(1.0))))
        self._chunk_n = int(CHUNK_S * self.sr)
        self._chunks: dict[int, list[tuple[int, str, float, int]]] = {}

    def _chunk(self, c: int) -> list[tuple[int, str, float, int]]:
        while c not in self._chunks:           # chunks are drawn in order, whichever is asked for first
            k = len(self._chunks)
            rng = self.rng
            n = int(rng.poisson(self.rate_hz * CHUNK_S))
            times = np.sort(rng.integers(0, self._chunk_n, n)) + k * self._chunk_n
            kinds = rng.choice(len(KINDS), n, p=_KIND_P)
            events = []
            for t, j in zip(times.tolist(), kinds.tolist()):
                kind = KINDS[j]
                events.append((int(t), kind, _db(rng, *_PEAK_DBFS[kind]), int(rng.integers(2 ** 31))))
            self._chunks[k] = events
        return self._chunks[c]

    def due(self, start: int, stop: int) -> list[tuple[int, np.ndarray]]:
        out = []
        for c in range(start // self._chunk_n, (max(stop, start + 1) - 1) // self._chunk_n + 1):
            for t, kind, level, seed in self._chunk(c):
                if start <= t < stop:
                    out.append((t, self.signal(kind, level, np.random.default_rng(seed))))
        return out

    def signal(self, kind: str, level: float, rng: np.random.Generator) -> np.ndarray:
        """One event's waveform (float (n,), peak about ``level``; a burst's RMS is ``level``)."""
        sr = self.sr
        if kind == "burst":
            n = int(rng.uniform(0.05, 0.3) * sr)
            f_lo, f_hi = rng.uniform(200.0, 600.0), rng.uniform(1500.0, 4000.0)
            spec = np.fft.rfft(rng.standard_normal(n))
            f = np.fft.rfftfreq(n, 1.0 / sr)
            spec[(f < f_lo) | (f > f_hi)] = 0.0
            y = np.fft.irfft(spec, n) * np.hanning(n)
            return y * level / (np.sqrt(np.mean(y ** 2)) + 1e-12)
        if kind == "knock":
            f0, d0, m = rng.uniform(120.0, 350.0), rng.uniform(0.010, 0.040), 4
        else:  # clank
            f0, d0, m = rng.uniform(1500.0, 3500.0), rng.uniform(0.005, 0.030), 5
        n = int(6 * d0 * sr)
        t = np.arange(n) / sr
        ratios = np.r_[1.0, np.sort(rng.uniform(1.3, 2.8, m - 1))]
        y = np.zeros(n)
        for r, a in zip(ratios, rng.uniform(0.3, 1.0, m)):
            y += a * np.exp(-t * r ** 0.5 / d0) * np.sin(2 * np.pi * f0 * r * t + rng.uniform(0, 2 * np.pi))
        y += 0.5 * rng.standard_normal(n) * np.exp(-t / 4e-4)  # the strike itself
        y[-64:] *= np.linspace(1.0, 0.0, 64)
        return y * level / (np.max(np.abs(y)) + 1e-12)
