"""A generated audio source for machines without a microphone or PulseAudio: blocks from a WAV file, an
array or a generator function, paced by a thread, through the same consumer API as the microphone
(:class:`~recorders.audio_source.AudioSourceBase`)."""
from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Callable

import numpy as np

from .audio_clock import NS
from .audio_source import AudioDeviceError, AudioSourceBase

__all__ = ["GeneratedAudioSource"]

Generator = Callable[[int, int], np.ndarray]


def _to_int16(x: np.ndarray, channels: int) -> np.ndarray:
    x = np.asarray(x)
    if x.dtype != np.int16:
        x = np.clip(np.round(np.asarray(x, dtype=np.float64) * 32767.0), -32768, 32767).astype(np.int16)
    if x.ndim == 1:
        x = x[:, None]
    if x.shape[1] != channels:
        x = np.repeat(x[:, :1], channels, axis=1)
    return x


class GeneratedAudioSource(AudioSourceBase):
    """Blocks from a WAV file, an int16/float array, or ``generator(start_sample, n)``, paced by a thread.

    The source defines its own time line: sample ``k`` is "captured" at
    ``t0_ns + k / rate`` and each block is delivered when its last sample is
    due (so the clock subtracts exactly the block duration). Float input is in
    [-1, 1]. Files and arrays loop. Test hooks: :meth:`schedule_click` adds a
    click at a host time, :meth:`stall` stops delivery for a while (``drop``:
    those samples are lost and the running count does not show it, like a
    stalled PulseAudio callback; otherwise they arrive late in a burst).
    """

    def __init__(self, source: str | Path | np.ndarray | Generator | None = None, *, name: str = "pin_mic",
                 sample_rate: int = 48_000, channels: int = 1, blocksize: int = 480, loop: bool = True,
                 lookahead_s: float = 0.2, gap_tolerance_ns: int | None = None, noise_dbfs: float = -60.0):
        super().__init__(name, sample_rate, channels, blocksize, latency_ns=0, lookahead_s=lookahead_s,
                         gap_tolerance_ns=gap_tolerance_ns)
        self.loop = loop
        self._array: np.ndarray | None = None
        self._gen: Generator | None = None
        self._desc = "noise"
        if source is None:
            amp = 10 ** (noise_dbfs / 20.0)
            rng = np.random.default_rng(0)
            self._gen = lambda start, n: rng.normal(0.0, amp, size=n)
        elif callable(source):
            self._gen = source
            self._desc = getattr(source, "__name__", "generator")
        elif isinstance(source, (str, Path)):
            import soundfile

            data, sr = soundfile.read(str(source), dtype="int16", always_2d=True)
            if sr != sample_rate:
                raise AudioDeviceError(f"{source}: sample rate {sr} Hz, the source needs {sample_rate} Hz")
            self._array = _to_int16(data, channels)
            self._desc = str(source)
        else:
            self._array = _to_int16(source, channels)
            self._desc = "array"
        if self._array is not None and len(self._array) == 0:
            raise AudioDeviceError("audio source is empty")
        self._clicks: list[tuple[int, float, int]] = []
        self._clicks_lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._stall_until_ns = 0
        self._stall_drop = False
        self._skip_samples = 0  # samples lost to a dropping stall: the time line moves on without them
        self.t0_ns: int | None = None
        self.ended = False

    # -- test hooks
    def sample_index_at(self, t_ns: int) -> int:
        """Index (in the source's own time line) of the sample captured at host time ``t_ns``."""
        if self.t0_ns is None:
            raise RuntimeError("source not started")
        return (int(t_ns) - self.t0_ns) * self.sample_rate // NS

    def schedule_click(self, at_ns: int, amplitude: float = 0.9, length: int = 24) -> int:
        """Put a click (``length`` samples at ``amplitude``) at host time ``at_ns``; returns that time."""
        with self._clicks_lock:
            self._clicks.append((self.sample_index_at(at_ns), float(amplitude), int(length)))
        return int(at_ns)

    def stall(self, seconds: float, *, drop: bool = True) -> None:
        """Stop delivering for ``seconds`` (see class docstring)."""
        self._stall_drop = drop
        self._stall_until_ns = time.monotonic_ns() + int(seconds * NS)

    # -- production
    def _samples(self, start: int, n: int) -> np.ndarray:
        if self._gen is not None:
            block = _to_int16(self._gen(start, n), self.channels)
        else:
            arr = self._array
            if not self.loop and start >= len(arr):
                return np.zeros((0, self.channels), dtype=np.int16)
            idx = np.arange(start, start + n) % len(arr)
            block = arr[idx] if self.loop else arr[start:start + n]
        block = np.array(block, dtype=np.int16, copy=True)
        with self._clicks_lock:
            for k, amp, length in list(self._clicks):
                lo, hi = max(k, start), min(k + length, start + n)
                if lo < hi:
                    block[lo - start:hi - start] = int(amp * 32767)
                if k + length <= start + n:
                    self._clicks.remove((k, amp, length))
        return block

    def _run(self) -> None:
        B = self.blocksize
        k = 0  # index of the next sample on the source's time line
        while not self._stop.is_set():
            due = self.t0_ns + (k + B) * NS // self.sample_rate
            now = time.monotonic_ns()
            if now < due:
                self._stop.wait((due - now) / NS)
                continue
            if now < self._stall_until_ns:
                if self._stall_drop:
                    k += B  # these samples are never delivered
                else:
                    self._stop.wait(0.002)
                continue
            block = self._samples(k, B)
            k += B
            if len(block) == 0:
                self.ended = True
                return
            self._deliver(block, time.monotonic_ns(), False)

    def start(self) -> "GeneratedAudioSource":
        if self._thread is not None:
            return self
        self.clock.reset()
        self._pos = 0
        self._raw.clear()
        self._stop.clear()
        self.t0_ns = time.monotonic_ns()
        self._thread = threading.Thread(target=self._run, name=f"audio-{self.name}", daemon=True)
        self._thread.start()
        self.running = True
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self.running = False

    def device_info(self) -> dict:
        info = super().device_info()
        info.update(name=f"generated:{self._desc}")
        return info
