"""Microphone capture: PortAudio input streams, a generated stand-in, and the block clock.

Sans-IO split:

* :class:`AudioClock` is pure logic. It is fed what a capture callback saw
  (block length, host monotonic arrival time, the running frame position,
  overflow flag) and decides each block's host time and ``BLOCK_*`` flags.
  No device, no thread, no sleep: unit tests drive it with made-up numbers.
* :class:`MicrophoneStream` is the thin device adapter: its PortAudio callback
  copies the block, ``time.monotonic_ns()``, the running frame count and the
  overflow flag into a queue, nothing else.
* :class:`GeneratedAudioSource` produces blocks from a WAV file, an array or a
  generator function, paced by a thread, for machines without PulseAudio.

Both sources share one consumer API (:class:`AudioSourceBase`): ``start()``,
``read_blocks()`` (timed blocks ready to append to an episode), ``stop()``.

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
Nothing is ever silently misaligned. (See :class:`MicrophoneStream` for why
the envelope fit subtracts one block rather than PortAudio's reported latency.)
"""
from __future__ import annotations

import collections
import math
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from miccheck_data.schema import BLOCK_GAP, BLOCK_OVERFLOW
from miccheck_data.writer import AudioSpec

__all__ = [
    "AudioClock",
    "AudioDeviceError",
    "AudioSourceBase",
    "AudioUnavailableError",
    "GeneratedAudioSource",
    "SampleRing",
    "MicrophoneStream",
    "TimedBlock",
    "dbfs",
    "find_input_device",
    "import_sounddevice",
    "list_input_devices",
]

NS = 1_000_000_000


class AudioUnavailableError(RuntimeError):
    """python-sounddevice or the PortAudio library it needs is missing."""


class AudioDeviceError(RuntimeError):
    """An audio device could not be found or opened as requested."""


def import_sounddevice():
    """Import python-sounddevice lazily, with an actionable message when it cannot load.

    Its Linux wheel does not bundle PortAudio: without the system library the
    import raises ``OSError('PortAudio library not found')``.
    """
    try:
        import sounddevice
    except OSError as exc:
        raise AudioUnavailableError(
            f"python-sounddevice cannot load the PortAudio library ({exc}); "
            "install it with `sudo apt-get install libportaudio2` (Debian/Ubuntu), "
            "`sudo dnf install portaudio` (Fedora) or `brew install portaudio` (macOS)"
        ) from None
    except ImportError:
        raise AudioUnavailableError(
            "sounddevice is not installed (pip install 'miccheck[record]'; "
            "it also needs the PortAudio system library, libportaudio2 on Debian/Ubuntu)"
        ) from None
    return sounddevice


def dbfs(pcm: np.ndarray) -> float:
    """RMS level of int16 samples in dB relative to full scale (-inf for silence)."""
    if pcm.size == 0:
        return -math.inf
    x = pcm.astype(np.float64)
    rms = math.sqrt(float(np.mean(x * x)))
    return 20.0 * math.log10(rms / 32768.0) if rms > 0 else -math.inf


# --------------------------------------------------------------------------- the clock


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


# --------------------------------------------------------------------------- PortAudio


def list_input_devices() -> list[dict]:
    """PortAudio devices with input channels: index, name, host API, channels, default rate."""
    sd = import_sounddevice()
    apis = sd.query_hostapis()
    out = []
    for i, d in enumerate(sd.query_devices()):
        if d["max_input_channels"] > 0:
            out.append({
                "index": i, "name": d["name"], "hostapi": apis[d["hostapi"]]["name"],
                "max_input_channels": d["max_input_channels"],
                "default_samplerate": d["default_samplerate"],
                "default_low_input_latency": d["default_low_input_latency"],
            })
    return out


def find_input_device(device: int | str | None) -> int | None:
    """Resolve a device index or a case-insensitive name substring to a PortAudio index.

    ``None`` means PortAudio's default input. Raises :class:`AudioDeviceError`
    listing the inputs when nothing (or more than one thing) matches.
    """
    if device is None:
        return None
    devices = list_input_devices()
    listing = "; ".join(f"[{d['index']}] {d['name']} ({d['hostapi']})" for d in devices) or "none"
    if isinstance(device, int) or (isinstance(device, str) and device.strip().isdigit()):
        idx = int(device)
        if not any(d["index"] == idx for d in devices):
            raise AudioDeviceError(f"no audio input with index {idx}; inputs: {listing}")
        return idx
    exact = [d for d in devices if d["name"] == device]
    if exact:
        return exact[0]["index"]
    matches = [d for d in devices if device.lower() in d["name"].lower()]
    if not matches:
        raise AudioDeviceError(f"no audio input matches {device!r}; inputs: {listing}")
    if len(matches) > 1:
        names = ", ".join(f"[{d['index']}] {d['name']}" for d in matches)
        raise AudioDeviceError(f"audio input name {device!r} is ambiguous ({names}); give an index or a longer name")
    return matches[0]["index"]


class MicrophoneStream(AudioSourceBase):
    """A PortAudio input stream (int16) through python-sounddevice.

    ``device``: index, name substring, or None for the default input; use
    ``"pulse"`` for the PulseAudio stand-in. ``compensation`` says how much
    older than its callback a block's first sample is taken to be:

    * ``"block"`` (default): the block's own duration. The clock fits the
      lower envelope of the arrival times, i.e. the callbacks that ran as soon
      as their block was complete, so queueing delay is already removed and
      what remains is the block itself (measured through the PulseAudio null
      sink: audio vs. a flash frame +0.3 ms).
    * ``"reported"``: the stream's reported input latency. PortAudio's ALSA
      back end reports the whole ALSA buffer (``bufferSize / rate``, here two
      periods = 20 ms), an upper bound that only a late callback sees; with
      the envelope fit it counts the buffering twice (measured: -9.6 ms).
    * seconds: measured for your device (e.g. a clap in front of the camera),
      for hardware delay in the ADC and USB transport beyond the block.

    The callback only copies the block, ``time.monotonic_ns()``, the running
    frame count and the overflow flag; timing is done by :class:`AudioClock`
    in :meth:`read_blocks`.
    """

    def __init__(self, device: int | str | None = None, *, name: str = "pin_mic", sample_rate: int = 48_000,
                 channels: int = 1, blocksize: int = 480, latency: str | float = "low",
                 compensation: str | float = "block", lookahead_s: float = 0.2,
                 gap_tolerance_ns: int | None = None):
        super().__init__(name, sample_rate, channels, blocksize, lookahead_s=lookahead_s,
                         gap_tolerance_ns=gap_tolerance_ns)
        self.device = device
        self.latency = latency
        self.compensation = compensation
        self._stream = None
        self._device_index = None
        self._device_name = str(device)
        self.reported_latency_s: float | None = None

    def _callback(self, indata, frames, time_info, status) -> None:
        # Runs on PortAudio's thread: copy, timestamp, count. Nothing that can block.
        self._deliver(indata.copy(), time.monotonic_ns(), bool(status.input_overflow))

    def start(self) -> "MicrophoneStream":
        if self._stream is not None:
            return self
        sd = import_sounddevice()
        if isinstance(self.device, str) and self.device in ("pulse", "default"):
            self._device_index = self.device  # ALSA virtual devices: pass the name through
        else:
            self._device_index = find_input_device(self.device)
        try:
            info = sd.query_devices(self._device_index, "input")
            self._device_name = info["name"]
            stream = sd.InputStream(
                device=self._device_index, samplerate=self.sample_rate, channels=self.channels, dtype="int16",
                blocksize=self.blocksize, latency=self.latency, callback=self._callback,
            )
        except (sd.PortAudioError, ValueError) as exc:
            raise AudioDeviceError(
                f"cannot open audio input {self.device!r} at {self.sample_rate} Hz, {self.channels} channel(s), "
                f"int16: {exc}"
            ) from None
        if int(round(stream.samplerate)) != self.sample_rate:
            stream.close()
            raise AudioDeviceError(f"audio input {self._device_name!r} runs at {stream.samplerate} Hz, "
                                   f"not the requested {self.sample_rate} Hz")
        self.reported_latency_s = float(stream.latency)
        if self.compensation == "reported":
            comp = self.reported_latency_s
        elif self.compensation == "block":
            comp = 0.0  # the clock always subtracts at least the block's own duration
        else:
            comp = float(self.compensation)
        self.clock.latency_ns = int(comp * NS)
        self.clock.reset()
        self._pos = 0
        self._raw.clear()
        self._stream = stream
        stream.start()
        self.running = True
        return self

    def stop(self) -> None:
        if self._stream is None:
            return
        try:
            self._stream.stop()
        finally:
            self._stream.close()
            self._stream = None
            self.running = False

    def device_info(self) -> dict:
        info = super().device_info()
        info.update(name=self._device_name, requested=str(self.device), reported_latency_s=self.reported_latency_s,
                    compensation=self.compensation, portaudio_latency=str(self.latency))
        return info


# --------------------------------------------------------------------------- generated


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
