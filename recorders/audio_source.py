"""What every audio source shares: the errors, ``dbfs``, :class:`SampleRing` and the consumer side
(:class:`AudioSourceBase`: ``start()``, ``read_blocks()``, ``stop()``, the level meter and drop counts).

The sources: :class:`~recorders.audio.MicrophoneStream` (PortAudio, ``audio.py``) and
:class:`~recorders.audio_generated.GeneratedAudioSource` (a WAV file, array or generator, paced by a thread).
"""
from __future__ import annotations

import collections
import math
import threading
import time
from typing import Callable

import numpy as np

from miccheck_data.writer import AudioSpec

from .audio_clock import NS, AudioClock, TimedBlock

__all__ = ["AudioDeviceError", "AudioSourceBase", "AudioUnavailableError", "SampleRing", "dbfs"]

class AudioUnavailableError(RuntimeError):
    """python-sounddevice or the PortAudio library it needs is missing."""


class AudioDeviceError(RuntimeError):
    """An audio device could not be found or opened as requested."""


def dbfs(pcm: np.ndarray) -> float:
    """RMS level of int16 samples in dB relative to full scale (-inf for silence)."""
    if pcm.size == 0:
        return -math.inf
    x = pcm.astype(np.float64)
    rms = math.sqrt(float(np.mean(x * x)))
    return 20.0 * math.log10(rms / 32768.0) if rms > 0 else -math.inf


# --------------------------------------------------------------------------- sources


class SampleRing:
    """The last few seconds of a stream (thread-safe): what a listening policy sees, without the
    clock's look-ahead delay."""

    def __init__(self, sample_rate: int, channels: int, seconds: float = 2.0):
        self.n = max(1, int(sample_rate * seconds))
        self.sample_rate = sample_rate
        self._buf = np.zeros((self.n, channels), dtype=np.int16)
        self._filled = 0
        self._lock = threading.Lock()

    def push(self, pcm: np.ndarray) -> None:
        m = len(pcm)
        with self._lock:
            if m >= self.n:
                self._buf[:] = pcm[-self.n:]
            else:
                self._buf[:-m] = self._buf[m:]
                self._buf[-m:] = pcm
            self._filled = min(self.n, self._filled + m)

    def latest(self, seconds: float) -> np.ndarray:
        with self._lock:
            k = min(self._filled, int(seconds * self.sample_rate))
            return self._buf[self.n - k:].copy()


class AudioSourceBase:
    """Common consumer side of an audio source.

    The producer (a PortAudio callback or a pacing thread) calls
    :meth:`_deliver` with a copied block; it only appends to a deque. The
    consumer calls :meth:`read_blocks` from one thread and gets
    :class:`TimedBlock` objects with host times and flags.
    """

    kind = "audio"

    def __init__(self, name: str, sample_rate: int, channels: int, blocksize: int, *,
                 latency_ns: int = 0, lookahead_s: float = 0.2, gap_tolerance_ns: int | None = None,
                 max_queue_s: float = 5.0):
        self.name = name
        self.sample_rate = int(sample_rate)
        self.channels = int(channels)
        self.blocksize = int(blocksize)
        self.clock = AudioClock(self.sample_rate, latency_ns=latency_ns, lookahead_s=lookahead_s,
                                gap_tolerance_ns=gap_tolerance_ns)
        self._raw: collections.deque = collections.deque()
        self._max_queue = max(4, int(max_queue_s * self.sample_rate / max(1, self.blocksize or 480)))
        self._pos = 0  # running frame count, producer side
        self.queue_dropped = 0
        self.callbacks = 0
        self.last_arrival_ns: int | None = None
        self.level_dbfs = -math.inf
        self.peak_dbfs = -math.inf
        self._level_buf: collections.deque = collections.deque(maxlen=10)
        self.recent = SampleRing(self.sample_rate, self.channels)
        #: ``fn(pcm, position, arrival_ns)`` called by :meth:`read_blocks` for each block as it is read,
        #: before the clock's look-ahead (a live listener; see :mod:`recorders.listen`). Keep them cheap.
        self.taps: list[Callable[[np.ndarray, int, int], None]] = []
        self.running = False

    # -- producer side (callback thread): copy + time + count, nothing else
    def _deliver(self, pcm: np.ndarray, arrival_ns: int, overflow: bool = False) -> None:
        pos = self._pos
        self._pos += len(pcm)
        self.callbacks += 1
        self.last_arrival_ns = arrival_ns
        if len(self._raw) >= self._max_queue:
            self.queue_dropped += 1  # consumer stuck: the clock sees the position jump -> BLOCK_GAP
            return
        self._raw.append((pcm, arrival_ns, pos, overflow))

    # -- consumer side
    def read_blocks(self, now_ns: int | None = None) -> list[TimedBlock]:
        """Blocks whose host time is now final (held ~``lookahead_s`` for the envelope fit)."""
        out: list[TimedBlock] = []
        raw = self._raw
        while raw:
            pcm, arrival, pos, overflow = raw.popleft()
            self._level_buf.append(pcm)
            self.recent.push(pcm)
            for tap in self.taps:
                tap(pcm, pos, arrival)
            out.extend(self.clock.push(pcm, arrival, position=pos, overflow=overflow))
        out.extend(self.clock.pop_ready(time.monotonic_ns() if now_ns is None else now_ns))
        if self._level_buf:
            recent = np.concatenate(list(self._level_buf))
            self.level_dbfs = dbfs(recent)
            peak = int(np.max(np.abs(recent.astype(np.int32)))) if recent.size else 0
            self.peak_dbfs = 20 * math.log10(peak / 32768.0) if peak else -math.inf
        return out

    def latest_samples(self, seconds: float) -> np.ndarray:
        """The newest ``seconds`` of samples as read so far (int16 (n, channels)), for observations."""
        return self.recent.latest(seconds)

    def flush_blocks(self) -> list[TimedBlock]:
        """After ``stop()``: every remaining block, finalized."""
        out = self.read_blocks()
        return out + self.clock.flush()

    @property
    def finalized_until_ns(self) -> int | None:
        """Host time up to which blocks have been finalized (None before the first)."""
        return self.clock.finalized_until_ns

    @property
    def latency_ns(self) -> int:
        """Effective compensation: a block's first sample is taken to be this much older than its callback."""
        return self.clock.effective_latency_ns

    @property
    def spec(self) -> AudioSpec:
        return AudioSpec(self.sample_rate, self.channels, self.device_info())

    def device_info(self) -> dict:
        block_ns = self.blocksize * NS // self.sample_rate if self.blocksize else 0
        return {"source": type(self).__name__, "blocksize": self.blocksize,
                "compensation_s": max(self.clock.latency_ns, block_ns) / NS,
                "lookahead_s": self.clock.lookahead_ns / NS}

    def stats(self) -> dict:
        s = dict(self.clock.stats)
        s.update(callbacks=self.callbacks, queue_dropped=self.queue_dropped)
        return s

    def start(self) -> "AudioSourceBase":
        raise NotImplementedError

    def stop(self) -> None:
        raise NotImplementedError

    def close(self) -> None:
        self.stop()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()
