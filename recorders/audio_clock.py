"""The capture-block clock: host times and flags for microphone blocks (pure logic, sans-IO).

:class:`AudioClock` is fed what a capture callback saw (block length, host monotonic arrival time, the
running frame position, overflow flag) and decides each block's host time and ``BLOCK_*`` flags. No device,
no thread, no sleep: unit tests drive it with made-up numbers (``tests/recorders/test_audio_clock.py``).

Timing model. PortAudio's callback times under ALSA/PulseAudio are on the wall
clock and unreliable, so the clock uses the host monotonic arrival time of each
callback. A block can only be delivered after its last sample exists, so
``arrival - latency`` is a *late-biased* estimate of its first sample's time
(scheduling jitter only ever adds delay). The clock therefore keeps a short
look-ahead window and takes the lower envelope: the first sample of block
``b`` is at ``min_i(est_i - (pos_i - pos_b) / rate)`` over the blocks ``i``
after it, then every block gets ``anchor + (pos - anchor_pos) / rate``. Slow
drift between the device and host clocks is followed by small bounded
corrections; a jump larger than ``gap_tolerance`` (samples lost without an
overflow report, e.g. a stalled callback under PulseAudio) re-anchors and is
flagged ``BLOCK_GAP``; a driver overflow is flagged ``BLOCK_OVERFLOW``.
Nothing is ever silently misaligned. (See :class:`~recorders.audio.MicrophoneStream` for why
the envelope fit subtracts one block rather than PortAudio's reported latency.)
"""
from __future__ import annotations

import collections
from dataclasses import dataclass

import numpy as np

from miccheck_data.schema import BLOCK_GAP, BLOCK_OVERFLOW

__all__ = ["NS", "AudioClock", "TimedBlock"]

NS = 1_000_000_000



@dataclass(frozen=True)
class TimedBlock:
    """One capture block with its host time, ready for ``EpisodeWriter.append_audio``."""

    pcm: np.ndarray  # int16 (n, channels)
    host_time_ns: int  # host monotonic time of the first sample, latency-compensated
    position: int  # stream position of the first sample (frames since the stream started)
    flags: int  # BLOCK_OVERFLOW | BLOCK_GAP
    arrival_ns: int  # when the callback saw it

    @property
    def n_samples(self) -> int:
        return int(self.pcm.shape[0])

    def end_time_ns(self, sample_rate: int) -> int:
        return self.host_time_ns + self.n_samples * NS // sample_rate


class _Pending:
    __slots__ = ("pcm", "n", "pos", "est", "overflow", "lost", "arrival")

    def __init__(self, pcm, n, pos, est, overflow, lost, arrival):
        self.pcm, self.n, self.pos, self.est = pcm, n, pos, est
        self.overflow, self.lost, self.arrival = overflow, lost, arrival


class AudioClock:
    """Assign host times and flags to capture blocks (pure logic, see module docstring).

    ``latency_ns``: how long before the callback the block's *first* sample
    was captured (PortAudio's ``inputLatency`` convention); it is never taken
    as less than the block's own duration, since a block cannot arrive before
    its last sample exists. ``lookahead_s``: how long a block is held to see
    later arrivals (the lower envelope); stalls shorter than this are told
    apart from lost samples. ``gap_tolerance_ns``: a deviation from the
    sample-count prediction beyond this re-anchors and flags ``BLOCK_GAP``
    (default: 1.5 blocks, at least 10 ms). ``max_slew_ppm``: how fast the
    clock may be pulled to follow drift between device and host clocks.

    ``push()`` returns the blocks that became final (oldest first); ``flush()``
    finalizes the rest (at stream end).
    """

    def __init__(
        self,
        sample_rate: int,
        *,
        latency_ns: int = 0,
        lookahead_s: float = 0.2,
        gap_tolerance_ns: int | None = None,
        max_slew_ppm: float = 1000.0,
        track_s: float = 1.0,
    ):
        if sample_rate <= 0:
            raise ValueError("sample_rate must be positive")
        self.sample_rate = int(sample_rate)
        self.latency_ns = max(0, int(latency_ns))
        self.lookahead_ns = int(lookahead_s * NS)
        self._gap_tolerance_ns = gap_tolerance_ns
        self.max_slew_ppm = float(max_slew_ppm)
        self.track_ns = int(track_s * NS)
        self.reset()

    def reset(self) -> None:
        """Forget everything (a restarted stream)."""
        self._pending: collections.deque[_Pending] = collections.deque()
        self._anchor_t: int | None = None
        self._anchor_pos = 0
        self._next_pos: int | None = None
        self._last_host: int | None = None
        self._block_ns: int | None = None
        self._track_min: int | None = None
        self._track_start_pos: int | None = None
        self.finalized_until_ns: int | None = None
        self.stats = collections.Counter()

    # ------------------------------------------------------------- helpers
    def _dur(self, n: int) -> int:
        return n * NS // self.sample_rate

    @property
    def gap_tolerance_ns(self) -> int:
        if self._gap_tolerance_ns is not None:
            return int(self._gap_tolerance_ns)
        block = self._block_ns or self._dur(480)
        return max(10_000_000, (3 * block) // 2)

    @property
    def effective_latency_ns(self) -> int:
        """What is subtracted from a block's arrival time: the latency, at least one block."""
        return max(self.latency_ns, self._block_ns or 0)

    def predicted_time(self, position: int) -> int | None:
        """Host time the current fit gives stream position ``position`` (None before the first block)."""
        if self._anchor_t is None:
            return None
        return self._anchor_t + (position - self._anchor_pos) * NS // self.sample_rate

    # ------------------------------------------------------------- input
    def push(self, pcm: np.ndarray, arrival_ns: int, *, position: int | None = None,
             overflow: bool = False, now_ns: int | None = None) -> list[TimedBlock]:
        """One callback's block: int16 ``pcm`` (n, ch), host monotonic ``arrival_ns``,
        the stream ``position`` of its first sample (the callback's running frame
        count; a jump means blocks were dropped in between), the driver's overflow flag.

        Returns the blocks held at least ``lookahead_s`` (by ``now_ns``, default
        the latest arrival), now final."""
        n = int(pcm.shape[0])
        if n <= 0:
            return []
        if self._block_ns is None:
            self._block_ns = self._dur(n)
        lost = False
        if position is None:
            position = self._next_pos if self._next_pos is not None else 0
        elif self._next_pos is not None and position != self._next_pos:
            lost = True  # frames the callback saw never reached us (queue overflow)
        self._next_pos = position + n
        est = int(arrival_ns) - max(self.latency_ns, self._dur(n))
        self._pending.append(_Pending(pcm, n, int(position), est, bool(overflow), lost, int(arrival_ns)))
        return self.pop_ready(now_ns)

    def pop_ready(self, now_ns: int | None = None) -> list[TimedBlock]:
        """Finalize the blocks that arrived at least ``lookahead_s`` before ``now_ns``
        (default: the latest arrival), so a stalled stream still releases what it has."""
        if not self._pending:
            return []
        now = self._pending[-1].arrival if now_ns is None else max(int(now_ns), self._pending[-1].arrival)
        out = []
        while self._pending and now - self._pending[0].arrival >= self.lookahead_ns:
            out.append(self._finalize())
        return out

    def flush(self) -> list[TimedBlock]:
        """Finalize every held block (the stream ended or stopped)."""
        out = []
        while self._pending:
            # The last blocks have little look-ahead: a late arrival is more likely jitter
            # than lost samples, so only a much larger jump counts as a gap here.
            out.append(self._finalize(late_tolerance_factor=4))
        return out

    # ------------------------------------------------------------- the fit
    def _envelope(self) -> int:
        """Best estimate of the oldest pending block's first-sample time."""
        b = self._pending[0]
        best = b.est
        for i, p in enumerate(self._pending):
            if i and (p.overflow or p.lost):
                break  # positions before and after a discontinuity do not share a time line
            cand = p.est - (p.pos - b.pos) * NS // self.sample_rate
            if cand < best:
                best = cand
        return best

    def _finalize(self, late_tolerance_factor: int = 1) -> TimedBlock:
        est = self._envelope()
        b = self._pending.popleft()
        flags = 0
        tol = self.gap_tolerance_ns
        if b.overflow:
            flags |= BLOCK_OVERFLOW
            self.stats["overflows"] += 1
        if b.lost:
            flags |= BLOCK_GAP
            self.stats["lost"] += 1
        if self._anchor_t is None:
            self._reanchor(b.pos, est)
        else:
            pred = self.predicted_time(b.pos)
            resid = est - pred
            if b.overflow and resid > 0:
                # Samples were lost before this block: the count-based prediction is too early.
                if resid > tol:
                    flags |= BLOCK_GAP
                self._reanchor(b.pos, est)
            elif resid > tol * late_tolerance_factor or resid < -tol:
                flags |= BLOCK_GAP
                self.stats["gaps"] += 1
                self._reanchor(b.pos, est)
            else:
                self._track(b.pos, resid)
        host = self.predicted_time(b.pos)
        if self._last_host is not None and host <= self._last_host:
            host = self._last_host + 1  # the writer needs non-decreasing block times
            self._reanchor(b.pos, host)
        self._last_host = host
        self.stats["blocks"] += 1
        block = TimedBlock(b.pcm, host, b.pos, flags, b.arrival)
        self.finalized_until_ns = block.end_time_ns(self.sample_rate)
        return block

    def _reanchor(self, pos: int, t: int) -> None:
        if self._anchor_t is not None:
            self.stats["reanchors"] += 1
        self._anchor_t, self._anchor_pos = int(t), int(pos)
        self._track_min, self._track_start_pos = None, pos

    def _track(self, pos: int, resid: int) -> None:
        """Follow slow drift: once per tracking period, move the anchor toward the lower envelope."""
        self._track_min = resid if self._track_min is None else min(self._track_min, resid)
        span_ns = (pos - self._track_start_pos) * NS // self.sample_rate
        if span_ns < self.track_ns:
            return
        max_step = int(self.max_slew_ppm * 1e-6 * span_ns)
        step = max(-max_step, min(max_step, self._track_min))
        if step:
            self._anchor_t += step
            self.stats["corrections"] += 1
        self._track_min, self._track_start_pos = None, pos
