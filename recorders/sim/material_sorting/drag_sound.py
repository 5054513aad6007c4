"""The sound of the held pad sliding on the table: the film's stick-slip squeak, bare paper's texture.

The jaws hold the pad and drag it a few centimetres across the table top, its face pressed on the wood;
the pin mic in the gripper hears the contact through the jaws. What it hears depends on the face:

* **paper** (bare sheets): broadband texture noise, band-limited noise whose level follows the normal
  force and the sliding speed (``level * F / F_REF * (v / V_REF) ** gamma``), plus fibre ticks (short
  noise bursts, a number per metre slid), the way ``..materials.contact``'s friction noise and texture
  events model a compliant material dragged;
* **film** (clear plastic wrap): stick-slip bursts, each a tone with two harmonics that starts and stops
  as the film sticks and slips (a few per second, 30-200 ms each, pitch rising slowly with speed), over a
  faint smooth rustle (film is smoother than paper, so its broadband noise is lower). This is the
  intermittent squeak of ``..materials.contact._squeak``, here tonal at the film's own pitch.

Levels are drawn per episode from the surface stream (``MaterialSortingSim``: the condition's stream,
which nothing else touches), from clear to near the noise floor (peaks / RMS in dBFS at the reference
force and speed, before the mic gain):

==================  ==================  ===============================================
sound               level (dBFS)        draw (log-uniform unless said)
==================  ==================  ===============================================
paper texture       -58 .. -30 RMS      band 200 Hz .. 2-8 kHz, gamma 0.7-1.2
paper fibre ticks   -50 .. -30 peak     100-600 per metre slid
paper stack mode    +2.3 .. +12 dB      a resonance at 0.8-3 kHz, Q 1.5-6, in the texture
film rustle         -66 .. -44 RMS      band 200 Hz .. 1.5-4 kHz
film squeak         -50 .. -22 peak     pitch 0.9-3.5 kHz, 2-12 bursts/s
==================  ==================  ===============================================

Nothing sounds unless the held pad is pressed on the table and sliding (``speed`` > 2 mm/s). Float
full-scale units, as ``..sound_sorting.acoustics``.
"""
from __future__ import annotations

import math

import numpy as np

F_REF = 1.5     # N: the reference normal force (the expert presses 1.6-2.6 N)
V_REF = 0.05    # m/s: the reference sliding speed
V_MIN = 0.002   # m/s: slower is sticking, silent
V_SQUEAK = 0.01  # m/s: the film squeaks only above this speed
_TICK_LEN = 192  # samples per fibre tick (4 ms at 48 kHz)


def _loguniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def _db(db: float) -> float:
    return 10.0 ** (db / 20.0)


class DragSound:
    """One episode's pad face (``film`` or not) and its sliding sound, one control step at a time.

    ``block(n, speed, force)`` -> (float (n,) the step's continuous sound, list of (offset in samples,
    float signal) transients that start in this step and may ring on past it), given the sliding speed
    at the step's start and end ``speed`` (2,) m/s and the normal force ``force`` (2,) N (0: no contact).
    """

    def __init__(self, rng: np.random.Generator, sample_rate: int, film: bool):
        self.rng, self.sr, self.film = rng, int(sample_rate), bool(film)
        self._env: dict[int, np.ndarray] = {}
        if self.film:
            self.noise_level = _loguniform(rng, _db(-66), _db(-44))
            self.noise_hf = _loguniform(rng, 1500.0, 4000.0)
            self.gamma = rng.uniform(0.7, 1.0)
            self.squeak_level = _loguniform(rng, _db(-50), _db(-22))
            self.squeak_hz = _loguniform(rng, 900.0, 3500.0)
            self.squeak_rate = _loguniform(rng, 2.0, 12.0)        # bursts per second while sliding
            self.harmonics = (1.0, rng.uniform(0.2, 0.7), rng.uniform(0.05, 0.4))
            self.tick_rate, self.tick_level = 0.0, 0.0
            self.mode_hz, self.mode_q, self.mode_gain = 1000.0, 1.0, 0.0
        else:
            self.noise_level = _loguniform(rng, _db(-58), _db(-30))
            self.noise_hf = _loguniform(rng, 2000.0, 8000.0)
            self.gamma = rng.uniform(0.7, 1.2)
            self.squeak_level = 0.0
            self.tick_rate = _loguniform(rng, 100.0, 600.0)        # ticks per metre slid
            self.tick_level = _loguniform(rng, _db(-50), _db(-30))
            # the sheet stack's bending mode, excited by the texture: a broad bump in its spectrum
            self.mode_hz, self.mode_q = _loguniform(rng, 800.0, 3000.0), _loguniform(rng, 1.5, 6.0)
            self.mode_gain = _loguniform(rng, 0.3, 3.0)
        self.n_bursts = 0
        self.n_ticks = 0

    def _envelope(self, n: int) -> np.ndarray:
        """rfft magnitude of the texture band for n samples (unit RMS for unit white input)."""
        if n not in self._env:
            f = np.fft.rfftfreq(n, 1.0 / self.sr)
            e = (f / 200.0) ** 2 / (1.0 + (f / 200.0) ** 2) / (1.0 + (f / self.noise_hf) ** 2)
            e = e * (1.0 + self.mode_gain / (1.0 + (self.mode_q * (f / self.mode_hz - self.mode_hz / np.maximum(f, 1.0))) ** 2))
            self._env[n] = e / math.sqrt(float(np.mean(e ** 2)))
        return self._env[n]

    def block(self, n: int, speed, force) -> tuple[np.ndarray, list[tuple[int, np.ndarray]]]:
        rng, sr = self.rng, self.sr
        v0, v1 = (float(v) for v in speed)
        f0, f1 = (float(v) for v in force)
        out = np.zeros(n)
        transients: list[tuple[int, np.ndarray]] = []
        sliding = (v0 > V_MIN or v1 > V_MIN) and (f0 > 0.0 or f1 > 0.0)
        if not sliding or n == 0:
            return out, transients
        ramp = np.arange(1, n + 1) / n
        v = v0 + (v1 - v0) * ramp
        fz = f0 + (f1 - f0) * ramp
        level = self.noise_level * (fz / F_REF) * (np.maximum(v, 0.0) / V_REF) ** self.gamma
        out += level * np.fft.irfft(np.fft.rfft(rng.standard_normal(n)) * self._envelope(n), n)
        v_mid, f_mid, dt = 0.5 * (v0 + v1), 0.5 * (f0 + f1), n / sr
        if self.film and v_mid > V_SQUEAK:
            for _ in range(int(rng.poisson(self.squeak_rate * dt))):
                transients.append((int(rng.integers(0, n)), self._burst(v_mid, f_mid)))
        if self.tick_rate > 0.0:
            for _ in range(int(rng.poisson(self.tick_rate * v_mid * dt))):
                amp = self.tick_level * math.sqrt(f_mid / F_REF) * rng.uniform(0.3, 1.0)
                t = np.arange(_TICK_LEN) / sr
                tick = rng.standard_normal(_TICK_LEN) * np.exp(-t / rng.uniform(3e-4, 1.2e-3))
                transients.append((int(rng.integers(0, n)), tick * amp / (np.max(np.abs(tick)) + 1e-12)))
                self.n_ticks += 1
        return out, transients

    def _burst(self, v: float, fz: float) -> np.ndarray:
        """One stick-slip squeak: a tone at the film's pitch (rising slowly with speed, a small wobble
        and drift within the burst) with two harmonics, a few ms of attack and release; peak about
        ``squeak_level * sqrt(F / F_REF) * sqrt(v / V_REF)``."""
        rng, sr = self.rng, self.sr
        n = int(_loguniform(rng, 0.03, 0.2) * sr)
        t = np.arange(n) / sr
        f = self.squeak_hz * (v / V_REF) ** 0.2 * rng.uniform(0.97, 1.03)
        inst = f * (1.0 + 0.008 * np.sin(2 * np.pi * rng.uniform(4.0, 12.0) * t) + rng.uniform(-0.03, 0.03) * t / t[-1])
        phase = 2 * np.pi * np.cumsum(inst) / sr + rng.uniform(0, 2 * np.pi)
        y = sum(a * np.sin((k + 1) * phase) for k, a in enumerate(self.harmonics))
        edge = min(int(0.004 * sr), n // 3)
        env = np.ones(n)
        env[:edge] = np.linspace(0.0, 1.0, edge)
        env[n - edge:] = np.linspace(1.0, 0.0, edge)
        y = y * env
        self.n_bursts += 1
        amp = self.squeak_level * math.sqrt(min(fz / F_REF, 3.0)) * math.sqrt(min(v / V_REF, 3.0))
        return y * amp / (np.max(np.abs(y)) + 1e-12)
