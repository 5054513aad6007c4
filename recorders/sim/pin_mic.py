"""What the two simulated pin microphones share: the device's format, full scale and capture blocks.

Both simulators model the same device, a wireless pin microphone clipped into the gripper: mono, 16 bit,
48 kHz, its driver handing the host fixed blocks of ``CAPTURE_BLOCK`` samples (like a USB audio period),
each stamped with the host time of its first sample. Both synthesise in float full-scale units (1.0 =
int16 full scale) and quantise once, rounding and clipping hard at full scale (``to_int16``).

What the two do not share, on purpose, is the signal: the sound-sorting mic
(``sound_sorting/acoustics.py``) is synthesised one control step at a time in the time domain (noise
floor, servo and gear noise, creaks, hold hum, contact and room transients; no suppressor) so that a closed loop can run on it; the
materials chain (``materials/mic_chain.py``) processes a whole take in the STFT domain and adds the
consumer device's noise suppressor and AGC. Their spectra, levels and random draws were tuned
separately, and recorded datasets and measured policies depend on them bit for bit.

One stage they do share is the capsule and codec high-pass (``HighPass``, 2nd order at
``HIGHPASS_HZ`` = 30 Hz): an electret capsule's vent and the codec's DC blocker remove what lies
below a few tens of Hz (sway, handling, DC), so no simulated take carries sub-20 Hz power a real
pin mic would not record.
"""
from __future__ import annotations

import numpy as np

SAMPLE_RATE = 48_000   # Hz
STREAM = "pin_mic"     # the audio stream's name in the episodes both simulators write
CAPTURE_BLOCK = 1024   # samples per capture block
FULL_SCALE = 32767.0   # float 1.0 -> this int16 value
HIGHPASS_HZ = 30.0     # capsule vent + codec DC blocker corner


class HighPass:
    """Capsule/codec high-pass: two cascaded 1st-order sections at ``corner_hz`` (12 dB/octave below it,
    -6 dB at the corner), stateful so that a stream filtered in blocks of any length equals the whole
    stream filtered at once.

    ``process(x)`` takes float (n,) samples and returns the filtered (n,) float64. Each section is
    ``y[n] = a (y[n-1] + x[n] - x[n-1])`` with ``a = exp(-2 pi fc / sr)``, solved in closed form per
    chunk of at most 1024 samples (vectorised; ``a ** -1024`` stays small).
    """

    _CHUNK = 1024

    def __init__(self, sample_rate: int, corner_hz: float = HIGHPASS_HZ):
        self.a = float(np.exp(-2.0 * np.pi * corner_hz / sample_rate))
        self.state = np.zeros((2, 2))  # per section: (last input, last output)
        k = np.arange(self._CHUNK)
        self._pow = self.a ** (k + 1)       # a^(n+1)
        self._inv = self.a ** (-k)          # a^-n

    def _section(self, x: np.ndarray, i: int) -> np.ndarray:
        x_prev, y_prev = self.state[i]
        out = np.empty_like(x)
        for s in range(0, len(x), self._CHUNK):
            c = x[s:s + self._CHUNK]
            m = len(c)
            d = np.diff(c, prepend=x_prev)
            y = self._pow[:m] * (y_prev + np.cumsum(self._inv[:m] * d))
            out[s:s + m] = y
            x_prev, y_prev = c[-1], y[-1]
        self.state[i] = (x_prev, y_prev)
        return out

    def process(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64).reshape(-1)
        if not len(x):
            return x.copy()
        return self._section(self._section(x, 0), 1)


def to_int16(x: np.ndarray) -> np.ndarray:
    """Float full-scale samples (any shape) -> int16, rounded and hard-clipped at full scale."""
    return np.clip(np.round(x * FULL_SCALE), -32768, 32767).astype(np.int16)


def sample_time_ns(t0_ns: int, index: int, sample_rate: int) -> int:
    """Host time (ns) of sample ``index`` of a stream whose sample 0 is at ``t0_ns`` (exact integers)."""
    return t0_ns + (index * 10 ** 9) // sample_rate


class CaptureBlocks:
    """Cuts samples that arrive in pieces of any length into the driver's fixed blocks.

    ``push(samples)`` takes int16 (n, channels) and returns the blocks it completed, ``flush()`` the
    shorter rest; each block comes as (host time of its first sample in ns, samples (block, channels)).
    """

    def __init__(self, sample_rate: int, t0_ns: int, block: int = CAPTURE_BLOCK):
        self.sample_rate, self.t0_ns, self.block = int(sample_rate), int(t0_ns), int(block)
        self.first_sample = 0  # index of the next block's first sample
        self._pending: list[np.ndarray] = []
        self._n = 0

    def push(self, samples: np.ndarray) -> list[tuple[int, np.ndarray]]:
        self._pending.append(samples)
        self._n += len(samples)
        out = []
        while self._n >= self.block:
            buf = np.concatenate(self._pending)
            out.append((sample_time_ns(self.t0_ns, self.first_sample, self.sample_rate), buf[:self.block]))
            self.first_sample += self.block
            self._pending, self._n = [buf[self.block:]], self._n - self.block
        return out

    def flush(self) -> list[tuple[int, np.ndarray]]:
        if not self._n:
            return []
        out = [(sample_time_ns(self.t0_ns, self.first_sample, self.sample_rate), np.concatenate(self._pending))]
        self.first_sample += self._n
        self._pending, self._n = [], 0
        return out
