"""Live listening, the logic: a stream of microphone blocks in, one prediction per hop out (sans-IO).

    blocks (int16 (n, ch), stream position, arrival time) --StreamListener.push--> [Prediction, ...]

* :class:`StreamListener` keeps the newest ``window_s`` of samples in a ring indexed by stream position
  and, each time the stream passes a hop boundary (every ``hop_s`` of *samples*, not of wall time),
  hands the window ending there to the classifier. When it falls behind (a burst after a stall, a slow
  classifier), it classifies only the newest boundary and counts the others as ``skipped``: a live label
  is only worth having when it is fresh.
* :class:`ContactGate` says whether something touches the mic: block RMS level against an adaptive noise
  floor, with hysteresis and a hold time. (TODO: switch to ``miccheck_data.contacts`` once it exists; this
  one is deliberately small.)
* :class:`ListeningHook` is the glue to the recorder: the microphone's tap (:attr:`AudioSourceBase.taps`)
  queues blocks from the pump thread; :meth:`ListeningHook.pop_events` (the session's per-tick hook) runs
  the listener, updates the status line and returns ``prediction`` events for the episode.

Time: positions come from the sample count; host times of positions from ``time_of`` (injected; by default
the lower envelope of ``arrival - samples / rate`` over recent blocks, the same estimate as
:class:`~recorders.audio.AudioClock` without its look-ahead); "now" from ``clock`` (injected,
``time.monotonic_ns`` by default). Tests drive all three with made-up numbers.

The classifier is duck-typed (the ``miccheck.classifiers`` entry points give one, see
:mod:`recorders.listen_cli`): ``window_s``, ``class_names``, ``blank_label``, ``sample_rate`` (the stream
rate it was built for) and ``predict(window int16 (n, channels)) -> probabilities (n_classes,)``.
"""
from __future__ import annotations

import collections
import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

__all__ = ["ContactGate", "ListeningHook", "Prediction", "StreamListener", "format_prediction"]

NS = 1_000_000_000


def _level_db(pcm: np.ndarray) -> float:
    """RMS level of int16 samples in dBFS, floored at -120 (digital silence)."""
    if pcm.size == 0:
        return -120.0
    x = pcm.astype(np.float64)
    rms = math.sqrt(float(np.mean(x * x)))
    return max(-120.0, 20.0 * math.log10(rms / 32768.0)) if rms > 0 else -120.0


class ContactGate:
    """Contact on/off from block levels: energy over an adaptive noise floor, with hysteresis.

    ``update(level_db, duration_s)`` per block. The floor follows quiet blocks down at once and rises at
    most ``rise_db_per_s`` (so a long press does not become the floor within a second). Contact turns on
    when a block is ``on_db`` above the floor (and above ``min_dbfs``), and off once blocks have stayed
    below ``floor + off_db`` for ``hold_s``. Digital silence (exact zeros) is no contact and does not pull
    the floor down (a real microphone always has some noise; an idle PulseAudio monitor has none).
    """

    def __init__(self, *, on_db: float = 12.0, off_db: float = 6.0, hold_s: float = 0.08,
                 rise_db_per_s: float = 3.0, min_dbfs: float = -70.0):
        self.on_db, self.off_db, self.hold_s = on_db, off_db, hold_s
        self.rise_db_per_s, self.min_dbfs = rise_db_per_s, min_dbfs
        self.silence_db = -119.0
        self.floor_db: float | None = None
        self.contact = False
        self._quiet_s = 0.0

    def update(self, level_db: float, duration_s: float) -> bool:
        if level_db <= self.silence_db:  # digital zeros (no signal at all, e.g. an idle null sink): no floor
            self.contact, self._quiet_s = False, 0.0
            return False
        if self.floor_db is None or level_db < self.floor_db:
            self.floor_db = level_db
        else:
            self.floor_db = min(level_db, self.floor_db + self.rise_db_per_s * duration_s)
        above = level_db - self.floor_db
        if not self.contact:
            if above >= self.on_db and level_db >= self.min_dbfs:
                self.contact, self._quiet_s = True, 0.0
        elif above < self.off_db:
            self._quiet_s += duration_s
            if self._quiet_s >= self.hold_s:
                self.contact = False
        else:
            self._quiet_s = 0.0
        return self.contact


@dataclass(frozen=True)
class Prediction:
    """The classifier's answer for the window ending at stream position ``end_position`` (exclusive)."""

    end_position: int  # samples since the stream started
    end_ns: int  # host time of the window's end (of its last sample, + 1 sample)
    decided_ns: int  # host time the answer was ready
    label: str
    probability: float
    probabilities: tuple  # per class, in the classifier's class order
    level_dbfs: float  # RMS of the last ~0.1 s
    contact: bool
    compute_ms: float  # the classifier call alone

    @property
    def latency_ms(self) -> float:
        """From the window's last sample to the answer: buffering + waiting to be read + classifying."""
        return (self.decided_ns - self.end_ns) / 1e6

    def event_data(self) -> dict:
        """What a ``prediction`` event stores (JSON)."""
        return {"label": self.label, "probability": round(self.probability, 4), "contact": self.contact,
                "level_dbfs": round(self.level_dbfs, 1), "latency_ms": round(self.latency_ms, 1),
                "end_position": self.end_position}


class StreamListener:
    """Windows of a sample stream -> predictions, every ``hop_s`` of samples (see module docstring).

    ``sample_rate``/``channels``: the stream's. ``time_of(position) -> ns``: host time of a stream position
    (default: the envelope fit of the arrival times). ``clock() -> ns``: now (default ``time.monotonic_ns``).
    """

    def __init__(self, classifier, sample_rate: int, *, channels: int = 1, hop_s: float = 0.25,
                 time_of: Callable[[int], int | None] | None = None, clock: Callable[[], int] | None = None,
                 gate: ContactGate | None = None, envelope_blocks: int = 200):
        if hop_s <= 0:
            raise ValueError("hop_s must be positive")
        self.classifier = classifier
        self.sample_rate = int(sample_rate)
        self.channels = int(channels)
        self.window_n = max(1, int(round(classifier.window_s * self.sample_rate)))
        self.hop_n = max(1, int(round(hop_s * self.sample_rate)))
        self._ring = np.zeros((self.window_n, self.channels), dtype=np.int16)
        self._end = 0  # stream position after the newest sample in the ring
        self._next = self.window_n  # the next hop boundary (a full window first)
        self._time_of = time_of
        self.clock = clock or time.monotonic_ns
        self.gate = gate or ContactGate()
        self._env: collections.deque = collections.deque(maxlen=envelope_blocks)
        self._level_n = max(1, self.sample_rate // 10)
        self._recent: collections.deque = collections.deque()
        self.level_dbfs = -120.0
        self.predictions = 0
        self.skipped = 0
        self.gap_samples = 0

    # ------------------------------------------------------------------ time
    def time_of(self, position: int) -> int | None:
        """Host time (ns) of stream position ``position``; None before the first block's arrival time."""
        if self._time_of is not None:
            t = self._time_of(position)
            if t is not None:
                return int(t)
        if not self._env:
            return None
        t0 = min(self._env)  # host time of position 0: the block that waited least
        return t0 + position * NS // self.sample_rate

    # ------------------------------------------------------------------ input
    def push(self, pcm: np.ndarray, position: int | None = None, arrival_ns: int | None = None) -> list[Prediction]:
        """One block: int16 ``pcm`` (n, channels), the stream position of its first sample (None: right
        after the previous block), the host time it arrived. Returns the predictions it completed."""
        pcm = np.asarray(pcm)
        if pcm.ndim == 1:
            pcm = pcm[:, None]
        if position is not None and position > self._end:
            self.gap_samples += position - self._end  # lost samples: silence in their place
            self._write(np.zeros((min(position - self._end, self.window_n), self.channels), np.int16),
                        position - min(position - self._end, self.window_n))
            self._end = position
        n = len(pcm)
        if arrival_ns is not None and n:
            self._env.append(int(arrival_ns) - (self._end + n) * NS // self.sample_rate)
        self._update_level(pcm)
        out: list[Prediction] = []
        i = 0
        while i < n:
            take = min(n - i, self._next - self._end)
            self._write(pcm[i:i + take], self._end)
            self._end += take
            i += take
            if self._end == self._next:
                self._next += self.hop_n
                if n - i >= self.hop_n:  # a newer boundary is already in this block: this one is stale
                    self.skipped += 1
                    continue
                out.append(self._predict())
        return out

    def _write(self, pcm: np.ndarray, start: int) -> None:
        m = len(pcm)
        if m == 0:
            return
        if m >= self.window_n:
            pcm, start = pcm[-self.window_n:], start + m - self.window_n
            m = self.window_n
        idx = np.arange(start, start + m) % self.window_n
        self._ring[idx] = pcm

    def _update_level(self, pcm: np.ndarray) -> None:
        if not len(pcm):
            return
        self.gate.update(_level_db(pcm), len(pcm) / self.sample_rate)
        self._recent.append(pcm)
        total = sum(len(b) for b in self._recent)
        while len(self._recent) > 1 and total - len(self._recent[0]) >= self._level_n:
            total -= len(self._recent.popleft())
        self.level_dbfs = _level_db(np.concatenate(list(self._recent)))

    def window(self) -> np.ndarray:
        """The newest ``window_s`` of samples, oldest first: int16 (window_n, channels)."""
        return np.roll(self._ring, -(self._end % self.window_n), axis=0)

    def _predict(self) -> Prediction:
        t0 = self.clock()
        probs = np.asarray(self.classifier.predict(self.window()), dtype=np.float64).reshape(-1)
        decided = self.clock()
        k = int(np.argmax(probs))
        self.predictions += 1
        end_ns = self.time_of(self._end)
        return Prediction(self._end, decided if end_ns is None else end_ns, decided,
                          str(self.classifier.class_names[k]), float(probs[k]), tuple(float(p) for p in probs),
                          self.level_dbfs, self.gate.contact, (decided - t0) / 1e6)


def format_prediction(p: Prediction | None, level_dbfs: float, contact: bool, *, elapsed_s: float = 0.0) -> str:
    """The live line: label, its probability, the input level in dBFS, the contact state, the latency."""
    contact_text = "contact" if contact else "no contact"
    if p is None:
        return f"{elapsed_s:6.1f} s  {'(listening)':<18s}          | {level_dbfs:6.1f} dBFS | {contact_text}"
    return (f"{elapsed_s:6.1f} s  {p.label:<18s} p={p.probability:4.2f} | {level_dbfs:6.1f} dBFS | "
            f"{contact_text:<10s} | {p.latency_ms:5.0f} ms")


class ListeningHook:
    """The listener inside a recording session (or any loop): blocks in through :meth:`feed`, the
    microphone's tap, from whichever thread reads the microphone; predictions out of :meth:`step`.

    As a session hook, :meth:`pop_events` (called every control tick) steps and returns the new
    predictions as ``prediction`` events at their windows' end times. ``status``: a
    :class:`~recorders.terminal.StatusLine` (or None) that shows :func:`format_prediction`.
    """

    def __init__(self, listener: StreamListener, *, status=None, keep: int = 100_000):
        self.listener = listener
        self.status = status
        self._queue: collections.deque = collections.deque()
        self.history: collections.deque = collections.deque(maxlen=keep)
        self.last: Prediction | None = None
        self.started_ns: int | None = None

    def feed(self, pcm: np.ndarray, position: int, arrival_ns: int) -> None:
        self._queue.append((pcm, position, arrival_ns))

    def step(self) -> list[Prediction]:
        """Run the listener over the blocks fed so far; returns the new predictions."""
        out: list[Prediction] = []
        while self._queue:
            pcm, pos, arrival = self._queue.popleft()
            if self.started_ns is None:
                self.started_ns = arrival
            out.extend(self.listener.push(pcm, pos, arrival))
        if out:
            self.last = out[-1]
            self.history.extend(out)
        if self.status is not None and self.started_ns is not None:
            elapsed = (self.listener.clock() - self.started_ns) / NS
            self.status.update(format_prediction(self.last, self.listener.level_dbfs, self.listener.gate.contact,
                                                 elapsed_s=elapsed))
        return out

    def pop_events(self) -> list[tuple[int, str, dict]]:
        return [(p.end_ns, "prediction", p.event_data()) for p in self.step()]
