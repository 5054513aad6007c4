"""Automatic contact detection in pin-mic audio: when does the pad touch something.

Pure numpy and sans-IO: ``detect_contacts(pcm, sample_rate)`` takes int16 or float audio
``(samples,)`` or ``(samples, channels)`` and returns contact intervals in sample indices; the
``annotate contacts`` command (``annotate.py``) stores them as events. No absolute level is assumed
anywhere: every threshold is in dB relative to an adaptive noise floor, so the detector does not
depend on the microphone's gain, its AGC or its noise suppressor.

The signal path, in frames of ``frame_s`` (5 ms) every ``hop_s`` (2.5 ms):

1. Energy. ``fast`` = frame power in dB; ``slow`` = power over ``slow_s`` (40 ms) in dB.
2. Adaptive noise floor: the minimum of ``slow`` over a centred window of ``floor_window_s`` (4 s)
   (minimum statistics, computed on ``floor_block_s`` block minima), smoothed; a long window so that
   a drag or press lasting most of a take does not lift the floor.
3. Onsets (taps, knocks, the touch-down of a press): a frame whose ``fast`` energy rose by
   ``onset_rise_db`` over the minimum of the previous ``onset_lookback_s`` and lies at least
   ``onset_db`` above the floor. Motor noise (gear whine, broadband servo noise) rises over tens of
   milliseconds, so it does not make an onset. The onset time is refined back to the first frame
   that is half-way (in dB) up the rise.
4. Sustained activity (presses, drags): hysteresis on ``slow``: on above ``floor + on_db``, off
   below ``floor + off_db``; gaps shorter than ``max_gap_s`` are bridged (a drag's speed reversal,
   a press's quiet hold), and an active run without an onset counts only if it lasts at least
   ``min_sustained_s`` and its median lies ``sustained_db`` (20 dB) above the floor: a servo moving
   the arm in the air (gear whine, broadband motor noise) holds a median of 9-16 dB over the floor
   for a second or more (detector 2's 15 dB sat inside that range, so blank takes flipped to
   contact with small changes of the mic chain); a press or drag without a touch-down transient
   sits 25 dB and more above it.
5. Intervals: each onset opens a contact that lasts until the activity ends (at least
   ``min_contact_s``) or until the next onset that splits it: an onset inside ongoing sound starts a
   new contact only if its peak (within 20 ms) stands ``split_db`` above the mean level of the ``split_before_s`` before
   it (the next tap over a ring does; crackle in a press or a tap's lift-off "unstick" mostly do
   not). Sustained runs without an onset are contacts of their own. Onsets closer than
   ``min_onset_gap_s`` (0.2 s: a tap's lift-off comes 40-160 ms after it) are one.

Known limits (``benchmarks/bench_contacts.py``): a contact that begins with an impact lasts as long
as the object rings, not as long as the pad touches (interval IoU of taps and knocks is low), and
the crackle of a press or the squeak of a drag still splits some long contacts into pieces (their
union is right: the IoU counts it; their onset precision does not).

``DETECTOR_VERSION`` changes whenever the algorithm or the defaults change.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

__all__ = ["DETECTOR_VERSION", "ContactParams", "detect_contacts", "frame_energy_db"]

DETECTOR_VERSION = "3"


@dataclass(frozen=True)
class ContactParams:
    """Detector parameters: times in seconds, levels in dB relative to the noise floor."""

    frame_s: float = 0.005
    hop_s: float = 0.0025
    slow_s: float = 0.04
    floor_window_s: float = 4.0
    floor_block_s: float = 0.1
    onset_rise_db: float = 10.0
    onset_lookback_s: float = 0.02
    onset_db: float = 14.0
    min_onset_gap_s: float = 0.2
    split_db: float = 12.0
    split_before_s: float = 0.1
    on_db: float = 12.0
    off_db: float = 6.0
    sustained_db: float = 20.0
    max_gap_s: float = 0.3
    min_sustained_s: float = 0.35
    min_contact_s: float = 0.02

    def to_json(self) -> dict:
        return asdict(self)


def _mono(pcm) -> np.ndarray:
    x = np.asarray(pcm)
    if x.ndim == 2:
        x = x.astype(np.float64).mean(axis=1)
    return x.astype(np.float64).reshape(-1)


def frame_energy_db(x: np.ndarray, frame: int, hop: int) -> np.ndarray:
    """Power in dB of frames of ``frame`` samples every ``hop`` (float (frames,)); a tiny offset keeps
    digital silence finite."""
    if x.size < frame:
        return np.zeros(0)
    c = np.concatenate([[0.0], np.cumsum(x * x)])
    starts = np.arange(0, x.size - frame + 1, hop)
    p = (c[starts + frame] - c[starts]) / frame
    return 10.0 * np.log10(p + 1e-12)


def _moving_mean_db(e_db: np.ndarray, n: int) -> np.ndarray:
    """dB of the centred moving mean of power over ``n`` frames."""
    p = 10.0 ** (e_db / 10.0)
    k = np.ones(max(1, n)) / max(1, n)
    return 10.0 * np.log10(np.convolve(p, k, mode="same") + 1e-12)


def _noise_floor(slow: np.ndarray, block: int, window_blocks: int) -> np.ndarray:
    """Minimum statistics: block minima, the minimum over a centred run of blocks, per frame."""
    nb = -(-slow.size // block)
    padded = np.concatenate([slow, np.full(nb * block - slow.size, np.inf)])
    bmin = padded.reshape(nb, block).min(axis=1)
    half = window_blocks // 2
    ext = np.concatenate([np.full(half, np.inf), bmin, np.full(half, np.inf)])
    floor_b = sliding_window_view(ext, 2 * half + 1).min(axis=1)
    # smooth the staircase: linear interpolation between block centres
    centres = (np.arange(nb) + 0.5) * block
    return np.interp(np.arange(slow.size), centres, floor_b)


def _runs(mask: np.ndarray) -> np.ndarray:
    """Start/stop (exclusive) frame pairs of True runs, int (runs, 2)."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return np.stack([np.nonzero(d == 1)[0], np.nonzero(d == -1)[0]], axis=1)


def _hysteresis(level: np.ndarray, on: float, off: float) -> np.ndarray:
    """Boolean activity: runs above ``off`` that reach ``on`` somewhere (level and thresholds in dB)."""
    out = np.zeros(level.size, bool)
    for a, b in _runs(level > off):
        if (level[a:b] > on).any():
            out[a:b] = True
    return out


def _onsets(fast: np.ndarray, floor: np.ndarray, p: ContactParams, hop_s: float) -> np.ndarray:
    look = max(1, int(round(p.onset_lookback_s / hop_s)))
    if fast.size <= look:
        return np.zeros(0, np.int64)
    prev_min = sliding_window_view(np.concatenate([np.full(look, fast[0]), fast[:-1]]), look).min(axis=1)
    rise = fast - prev_min[: fast.size]
    cand = np.nonzero((rise > p.onset_rise_db) & (fast - floor > p.onset_db))[0]
    gap = max(1, int(round(p.min_onset_gap_s / hop_s)))
    out: list[int] = []
    for k in cand.tolist():
        if out and k - out[-1] < gap:
            continue
        # refine: back to the first frame half-way (in dB) up the rise
        lo = max(0, k - look)
        base = fast[lo:k + 1].min()
        half = base + 0.5 * (fast[k] - base)
        j = k
        while j > lo and fast[j - 1] > half:
            j -= 1
        out.append(j)
    return np.array(out, np.int64)


def _activity(rel: np.ndarray, p: ContactParams, hop_s: float) -> np.ndarray:
    """Hysteresis activity (frames, bool) with gaps up to ``max_gap_s`` bridged."""
    active = _hysteresis(rel, p.on_db, p.off_db)
    max_gap = int(round(p.max_gap_s / hop_s))
    runs = _runs(active)
    for (_, b0), (a1, _) in zip(runs[:-1], runs[1:]):
        if a1 - b0 <= max_gap:
            active[b0:a1] = True
    return active


def _splitting(onsets: np.ndarray, fast: np.ndarray, p: ContactParams, hop_s: float) -> np.ndarray:
    """The onsets whose peak (within ``onset_lookback_s``) stands ``split_db`` above the mean power of the ``split_before_s`` before them (or
    lie at the very start): the next tap over a ring does; crackle in a press or a tap's lift-off
    "unstick" mostly do not."""
    before = max(1, int(round(p.split_before_s / hop_s)))
    c = np.concatenate([[0.0], np.cumsum(10.0 ** (fast / 10.0))])
    lo = np.maximum(onsets - before, 0)
    level_before = 10.0 * np.log10((c[onsets] - c[lo]) / np.maximum(onsets - lo, 1) + 1e-12)
    reach = max(1, int(round(p.onset_lookback_s / hop_s)))   # the impact's peak follows within ~20 ms
    windows = np.minimum(onsets[:, None] + np.arange(reach)[None, :], fast.size - 1)
    peak = fast[windows].max(axis=1) if onsets.size else np.zeros(0)
    return onsets[(onsets - lo < before) | (peak - level_before > p.split_db)]


def _contacts(active: np.ndarray, rel: np.ndarray, onsets: np.ndarray, p: ContactParams,
              hop_s: float) -> list[tuple[int, int]]:
    """Contact frame ranges (unsorted, may overlap) from the activity runs and the splitting onsets."""
    min_c = max(1, int(round(p.min_contact_s / hop_s)))
    min_s = int(round(p.min_sustained_s / hop_s))
    out: list[tuple[int, int]] = []
    for a, b in _runs(active):
        inside = onsets[(onsets >= a) & (onsets < b)].tolist()
        if not inside:
            if b - a >= min_s and np.median(rel[a:b]) > p.sustained_db:
                out.append((a, b))   # sustained sound without a touch-down transient (a soft drag)
            continue
        # activity before the first onset (a press's slow touch-down) belongs to the first contact
        if inside[0] - a > min_s and rel[a:inside[0]].max() > p.sustained_db:
            inside[0] = a
        for i, s in enumerate(inside):
            e = inside[i + 1] if i + 1 < len(inside) else b
            out.append((s, max(e, s + min_c)))
    # onsets outside any active run (a soft tap that the slow energy smooths away)
    for s in onsets[~active[onsets]].tolist():
        e = s + min_c
        while e < rel.size and rel[e] > p.off_db:
            e += 1
        out.append((s, e))
    return out


def _disjoint(intervals: list[tuple[int, int]], is_onset: np.ndarray) -> list[list[int]]:
    """Sorted, non-overlapping frame ranges: an onset inside an earlier range ends it there (a new
    touch-down); any other overlap merges."""
    merged: list[list[int]] = []
    for s, e in sorted(intervals):
        if merged and s < merged[-1][1]:
            if is_onset[s] and s > merged[-1][0]:
                merged[-1][1] = s
                merged.append([s, e])
            else:
                merged[-1][1] = max(merged[-1][1], e)
        else:
            merged.append([s, e])
    return merged


def detect_contacts(pcm, sample_rate: int, params: ContactParams = ContactParams()) -> list[tuple[int, int]]:
    """Contact intervals ``[(start, stop), ...)`` in samples of ``pcm`` (int16 or float, (samples,) or
    (samples, channels); channels are averaged), sorted and disjoint."""
    p = params
    x = _mono(pcm)
    frame = max(2, int(round(p.frame_s * sample_rate)))
    hop = max(1, int(round(p.hop_s * sample_rate)))
    hop_s = hop / sample_rate
    fast = frame_energy_db(x, frame, hop)
    if fast.size == 0:
        return []
    slow = _moving_mean_db(fast, int(round(p.slow_s / hop_s)))
    block = max(1, int(round(p.floor_block_s / hop_s)))
    floor = _noise_floor(slow, block, max(1, int(round(p.floor_window_s / p.floor_block_s))))
    rel = slow - floor
    active = _activity(rel, p, hop_s)
    onsets = _splitting(_onsets(fast, floor, p, hop_s), fast, p, hop_s)
    is_onset = np.zeros(fast.size, bool)
    is_onset[onsets] = True
    merged = _disjoint(_contacts(active, rel, onsets, p, hop_s), is_onset)
    out = [[int(s * hop), int(min(x.size, e * hop + frame))] for s, e in merged if e > s]
    for cur, nxt in zip(out[:-1], out[1:]):
        cur[1] = min(cur[1], nxt[0])   # the last frame's tail must not reach into the next contact
    return [(a, b) for a, b in out if b > a]
