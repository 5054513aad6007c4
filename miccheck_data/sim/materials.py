"""Physically-motivated synthesis of the MicCheck simulated material benchmark.

A cheap wireless pin microphone (48 kHz / 16 bit, built-in noise suppression
on) is clipped into a robot gripper whose foam pad is the contact surface.  The
gripper taps, knocks, slowly presses or drags the pad on one of nine objects
(or moves in the air: ``blank``).  This module turns a (material, interaction,
rng) triple into a 16-bit take plus ground-truth contact intervals and the
drawn physical parameters.  Everything is numpy only and vectorised; one 4 s
take costs a few tens of milliseconds on one core.

Signal model (all linear filtering is done with FFTs)
=====================================================

1. Motion plan.  The interaction fixes a schedule of contacts: taps and knocks
   are 1..N brief impacts spread over the take (one per slot so that most 1 s
   windows hold one); a slow press is one or two long press-hold-release
   cycles; a drag is one long sliding contact with speed reversals.  The plan
   gives sample-rate curves of normal force F(t), sliding speed v(t), contact
   indicator c(t) and motor activity m(t) (robot joint speed / load).  Blank
   takes draw the same plan (the robot performs the motion in the air) but
   produce no contact sound.

2. Excitation at the contact.  Three channels of force-like signals:

   * A -- structural force into the object.  Impacts are Hertzian pulses
     F(t) = F_max sin(pi t / T)^1.5, 0 <= t <= T.  For an impactor of mass m
     hitting with velocity v a contact of stiffness k (F = k d^1.5) Hertz gives
     T ~ (m^2 / (k^2 v))^(1/5) and F_max ~ k^(2/5) (m v^2)^(3/5).  The foam pad
     and the object surface act in series, k_eff^(-2/3) = k_pad^(-2/3) +
     k_obj^(-2/3), so on rigid objects the soft pad dominates and a tap is a
     dull ~2-4 ms push that only excites the low modes.  A knock compresses
     the pad to the bottom: the remaining energy is delivered through the
     stiff backing (k_pad x 40) as a second, sub-millisecond pulse that is
     what excites the high, bright modes.  On compliant objects k_obj itself
     is small, so pulses stay long (5-60 ms) whatever the speed: low thumps.
     Friction during sliding (and micro-slip during pressing) is also fed in
     here with a material-dependent coupling, as are stick-slip "squeak"
     pulses on smooth rigid surfaces and the servo's position-hold jitter
     (a position-controlled servo pressing on an object limit-cycles, making
     periodic micro force steps).
   * B -- discrete texture events, each filtered by a material "event
     resonator": stick-slip creak of leather (quasi-periodic slips at rate
     v / d_slip exciting the grain/hide resonance), page-edge ticks of the
     notebook (Poisson clicks at rate v / edge spacing) and fibre snaps of the
     plush toy (dense micro-clicks -> a granular "fibrous" hiss).
   * C -- direct interface noise heard through the pad without exciting the
     object: friction noise whose spectrum is the surface roughness spectrum
     mapped to time frequency by the sliding speed.  A surface with spatial
     roughness spectrum S(k) slid over at speed v yields temporal frequencies
     f = v k, so the spectrum has a texture peak at v / lambda (lambda = the
     dominant texture wavelength: leather grain, weave, paper fibre, skin
     ridges), a power-law roll-off above it, and a level that grows like
     mu F v^gamma.  It is synthesised frame by frame in the STFT domain from
     that time-varying magnitude spectrum.

3. Object response.  Channel A is convolved with a bank of damped modes
   h(t) = sum_k a_k exp(-6.91 t / T60_k) sin(2 pi f_k t).  Each object has its
   own inharmonic ratio set (thin-shell n(n^2-1)/sqrt(n^2+1)-like series for
   the glass cup and steel tumbler, a thick-walled mug with a handle mode,
   clamped-plate ratios for the plastic lid, low heavily damped plate modes
   plus stiffer "local" modes for the table), T60 falling with frequency
   (T60_k = T60_0 (f_k / f_0)^-p, p grows with internal friction: glass and
   steel barely, wood a lot), and per-take variation: a global frequency
   factor (object size, fill level, grip position), per-mode ratio jitter,
   doublet splitting of shell modes (imperfect axisymmetry -> beating),
   amplitude jitter scaled by a mode-shape factor for where the pad lands,
   and damping jitter.  The gripper resting on the object during a tap adds
   contact damping.  Compliant objects use the same machinery with 2-3 very
   low-Q body modes (case box, cover + page stack, stuffing, arm tissue).

4. Pin microphone chain.
   * Pad coupling: while in contact the object's vibration reaches the mic
     structurally through the foam pad, a compliance that acts as a
     2nd-order low-pass whose corner rises with normal force (compressed foam
     is stiffer): f_c = f_c0 (1 + F / F_0)^0.6.  Radiated sound also arrives
     through the air (weaker, no low-pass), which is all the mic hears of a
     ring after the pad lifts off.
   * Noise: servo gear whine (harmonics of a frequency proportional to joint
     speed) and holding-torque PWM hum (load dependent), broadband gear/motor
     noise scaled by motor activity, mains hum, pink ambient room noise and
     the capsule's white self noise.  The ambient path is partly occluded
     while the pad is pressed onto a surface.
   * Noise suppression: a minimum-statistics noise floor tracker per STFT bin
     feeds a downward expander (below ~6 dB above the floor the gain falls
     as (level / threshold)^1.5, floored at -20 dB) with fast-attack /
     slower-release gain smoothing.  Steady low-level noise (room, held servo
     hum, a steady soft hiss) is pushed down; the attack lag chops the first
     few milliseconds of quiet transients and the gain modulation adds a
     little "musical" distortion.
   * AGC: block RMS follower (fast attack, slow release) driving a
     compressive gain (ratio 2:1, -6..+12 dB) on top of a per-take random
     placement gain.
   * 16-bit quantisation with hard clipping at full scale.

Class difficulty comes from physics, not from label noise: leather, notebook
and plush share low-Q body thumps and overlapping texture parameter ranges
(synthetic plush fur can creak, and its fibre hiss is partly removed by the
noise suppressor), and the wooden table's stiff local modes (impact near a
leg or edge) overlap the plastic lid's and the mug's range, while glass,
steel and ceramic have long, distinct rings, and blank has no contact at all.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["MATERIALS", "INTERACTIONS", "RIGID_MATERIALS", "COMPLIANT_MATERIALS",
           "SynthTake", "synthesize_take"]

MATERIALS: list[str] = [
    "plastic_lid", "glass_cup", "ceramic_mug", "steel_tumbler", "wooden_table",
    "leather_case", "plush_toy", "notebook", "human_skin", "blank",
]
INTERACTIONS: tuple[str, ...] = ("tap", "knock", "slow_press", "drag")
RIGID_MATERIALS: tuple[str, ...] = ("plastic_lid", "glass_cup", "ceramic_mug",
                                    "steel_tumbler", "wooden_table")
COMPLIANT_MATERIALS: tuple[str, ...] = ("leather_case", "plush_toy", "notebook",
                                        "human_skin")


@dataclass
class SynthTake:
    """One synthesised take.

    pcm: int16 array (samples, 1).  contact_intervals: [(start, end)) sample
    ranges where the pad touches the object (empty for blank).  params: the
    drawn physical parameters (JSON-serialisable).
    """

    pcm: np.ndarray
    sample_rate: int
    contact_intervals: list[tuple[int, int]]
    params: dict[str, Any]
    material: str = ""
    interaction: str = ""

    @property
    def duration_s(self) -> float:
        return self.pcm.shape[0] / float(self.sample_rate)


# ----------------------------------------------------------------------------
# Material specifications.  Units: frequencies Hz, T60 s, lambda m, stiffness
# relative to the foam pad (k_pad = 1).  Levels are in full-scale units per
# newton before the AGC and were tuned by listening to spectra and by the
# benchmark classifier (see module docstring).
# ----------------------------------------------------------------------------

# One "mode group": f0 range (log-uniform), ratio list, ratio jitter (relative
# std), T60 at f0 range, damping exponent p, amplitude slope vs ratio, group
# gain, and whether modes come as split doublets (shells).
_G = dict

_RIGID: dict[str, dict[str, Any]] = {
    "glass_cup": dict(
        # Thin cylindrical shell: (n=2..6) circumferential modes, ratio series
        # close to n(n^2-1)/sqrt(n^2+1) normalised; glass has tiny loss factor
        # so even the upper modes ring for a second -> bell-like.
        k_obj=30.0, fill=(0.78, 1.0), g_air=0.45, gain=0.8,
        groups=[_G(f0=(1150.0, 1750.0), ratios=[1.0, 2.78, 5.30, 8.60, 12.7],
                   jitter=0.02, t60=(0.9, 2.0), p=0.35, slope=-0.15, gain=1.0,
                   doublet=(0.002, 0.008))],
        squeak=0.55,
    ),
    "steel_tumbler": dict(
        # Steel shell, thicker and larger: lower fundamental, dense bright
        # series (amplitude rising with frequency), plus axial (m=2) modes.
        k_obj=50.0, fill=(0.85, 1.0), g_air=0.5, gain=0.75,
        groups=[_G(f0=(520.0, 820.0), ratios=[1.0, 2.7, 5.15, 8.3, 12.2, 16.8],
                   jitter=0.02, t60=(1.1, 2.4), p=0.25, slope=0.25, gain=1.0,
                   doublet=(0.001, 0.005)),
                _G(f0=(520.0, 820.0), ratios=[1.62, 4.05, 7.1],
                   jitter=0.03, t60=(0.6, 1.2), p=0.3, slope=0.0, gain=0.45,
                   doublet=None)],
        squeak=0.5,
    ),
    "ceramic_mug": dict(
        # Thick-walled stoneware: shell series compressed (thick wall), a
        # handle-related mode, moderate damping (glaze/porosity).
        k_obj=30.0, fill=(0.85, 1.0), g_air=0.35, gain=0.9,
        groups=[_G(f0=(950.0, 1450.0), ratios=[1.0, 2.5, 4.45, 6.8],
                   jitter=0.025, t60=(0.18, 0.45), p=0.6, slope=-0.2, gain=1.0,
                   doublet=(0.003, 0.012)),
                _G(f0=(950.0, 1450.0), ratios=[1.45], jitter=0.05,
                   t60=(0.08, 0.2), p=0.5, slope=0.0, gain=0.5, doublet=None)],
        squeak=0.4,
    ),
    "plastic_lid": dict(
        # Clamped circular polymer plate: Bessel-root ratios, high internal
        # loss -> low Q; light so it rattles a little (extra low-Q mode).
        k_obj=6.0, fill=(0.85, 1.15), g_air=0.3, gain=1.0,
        groups=[_G(f0=(260.0, 480.0), ratios=[1.0, 2.09, 3.43, 3.91, 5.98, 6.7],
                   jitter=0.04, t60=(0.05, 0.13), p=0.5, slope=-0.3, gain=1.0,
                   doublet=None)],
        squeak=0.15,
    ),
    "wooden_table": dict(
        # Large orthotropic plate: low heavily damped panel modes; near a leg
        # or edge the local stiffness brings in higher modes (600-1500 Hz)
        # whose weight depends on where the pad lands ("local" group).
        k_obj=12.0, fill=(0.85, 1.15), g_air=0.2, gain=1.1,
        groups=[_G(f0=(90.0, 190.0), ratios=[1.0, 1.8, 2.9, 4.1, 5.6, 7.3],
                   jitter=0.06, t60=(0.07, 0.18), p=0.8, slope=-0.2, gain=1.0,
                   doublet=None),
                _G(f0=(650.0, 1350.0), ratios=[1.0, 1.9, 2.75], jitter=0.05,
                   t60=(0.04, 0.14), p=0.7, slope=-0.3, gain=0.7, doublet=None)],
        local_weight=(0.1, 1.4),
        squeak=0.1,
    ),
}

_COMPLIANT: dict[str, dict[str, Any]] = {
    "leather_case": dict(
        # Leather over a stiff-ish case: hollow box modes, low Q.
        k_obj=0.8, g_air=0.08, gain=1.0,
        groups=[_G(f0=(170.0, 320.0), ratios=[1.0, 2.3, 4.1], jitter=0.06,
                   t60=(0.025, 0.06), p=0.5, slope=-0.5, gain=1.0, doublet=None)],
    ),
    "notebook": dict(
        # Cardboard cover over a page stack: very damped bending modes.
        k_obj=1.2, g_air=0.08, gain=1.0,
        groups=[_G(f0=(130.0, 280.0), ratios=[1.0, 2.1, 3.6], jitter=0.07,
                   t60=(0.02, 0.05), p=0.5, slope=-0.5, gain=1.0, doublet=None)],
    ),
    "plush_toy": dict(
        # Stuffing: a single mushy low resonance.
        k_obj=0.12, g_air=0.04, gain=1.0,
        groups=[_G(f0=(55.0, 120.0), ratios=[1.0, 1.9], jitter=0.08,
                   t60=(0.012, 0.03), p=0.5, slope=-0.8, gain=1.0, doublet=None)],
    ),
    "human_skin": dict(
        # Soft tissue over bone: very low, very damped.
        k_obj=0.25, g_air=0.02, gain=1.0,
        groups=[_G(f0=(35.0, 80.0), ratios=[1.0, 2.2], jitter=0.08,
                   t60=(0.01, 0.025), p=0.5, slope=-0.8, gain=1.0, doublet=None)],
    ),
}

# Surface texture / friction parameters (channel C and its structural share).
#   lam: dominant texture wavelength range (m) -> peak at v / lam
#   beta: roll-off exponent of the amplitude spectrum above the peak
#   hf: high-frequency cut (Hz) of the interface noise (material damping)
#   level: friction noise amplitude per N at v_ref; gamma: speed exponent
#   k_struct: share of friction force entering the object's modes
_TEXTURE: dict[str, dict[str, Any]] = {
    "glass_cup":     dict(lam=(2e-4, 8e-4), beta=1.2, hf=(6000, 9000), level=0.004, gamma=0.8, k_struct=1.0),
    "steel_tumbler": dict(lam=(2e-4, 8e-4), beta=1.2, hf=(6000, 9000), level=0.004, gamma=0.8, k_struct=1.0),
    "ceramic_mug":   dict(lam=(3e-4, 1e-3), beta=1.1, hf=(5000, 8000), level=0.005, gamma=0.8, k_struct=1.0),
    "plastic_lid":   dict(lam=(3e-4, 1e-3), beta=1.0, hf=(4000, 7000), level=0.006, gamma=0.8, k_struct=1.0),
    "wooden_table":  dict(lam=(5e-4, 2e-3), beta=0.9, hf=(3000, 6000), level=0.010, gamma=0.9, k_struct=0.8),
    "leather_case":  dict(lam=(3e-4, 1.2e-3), beta=1.0, hf=(2500, 5000), level=0.012, gamma=0.9, k_struct=0.4),
    "notebook":      dict(lam=(5e-5, 2.5e-4), beta=0.8, hf=(4000, 8000), level=0.012, gamma=0.9, k_struct=0.3),
    "plush_toy":     dict(lam=(3e-4, 1.5e-3), beta=0.9, hf=(3500, 7000), level=0.008, gamma=0.8, k_struct=0.2),
    "human_skin":    dict(lam=(4e-4, 1e-3), beta=1.6, hf=(500, 900),   level=0.010, gamma=0.9, k_struct=0.3),
}

# Discrete texture events (channel B).  kind: 'creak' (stick-slip pulse train),
# 'tick' (Poisson clicks per travelled distance), 'fibre' (dense micro-clicks).
# Each is a list: a material may have several mechanisms with a probability of
# being active in a take.
_EVENTS: dict[str, list[dict[str, Any]]] = {
    "leather_case": [dict(kind="creak", prob=0.9, d_slip=(0.8e-3, 3e-3), res=(700.0, 1800.0),
                          q=(6.0, 14.0), level=(0.05, 0.2))],
    "notebook": [dict(kind="tick", prob=0.95, spacing=(1.5e-3, 6e-3), res=(2000.0, 4500.0),
                      q=(1.5, 3.0), level=(0.08, 0.3)),
                 dict(kind="creak", prob=0.25, d_slip=(1.5e-3, 4e-3), res=(600.0, 1400.0),
                      q=(4.0, 9.0), level=(0.02, 0.08))],
    "plush_toy": [dict(kind="fibre", prob=1.0, rate=(400.0, 2500.0), res=(3000.0, 7000.0),
                       q=(1.0, 2.0), level=(0.02, 0.07)),
                  dict(kind="creak", prob=0.3, d_slip=(1e-3, 3e-3), res=(600.0, 1500.0),
                       q=(4.0, 10.0), level=(0.02, 0.1)),
                  dict(kind="tick", prob=0.2, spacing=(2e-3, 8e-3), res=(1800.0, 4000.0),
                       q=(1.5, 3.0), level=(0.04, 0.15))],
    "human_skin": [dict(kind="creak", prob=0.35, d_slip=(2e-3, 6e-3), res=(150.0, 400.0),
                        q=(1.5, 3.0), level=(0.02, 0.06))],
}

_HOP = 256
_NFFT = 1024
_V_REF = 0.05      # m/s, reference approach / sliding speed
_T_REF = 3.0e-3    # s, pad-only Hertz contact duration at _V_REF
_F_REF = 2.0       # N, pad-only peak force at _V_REF
_MODAL_GAIN = 0.05  # full-scale units per (N x unit modal amplitude)
_AGC_TARGET = 0.05  # AGC reference RMS level (about -26 dBFS)


# ----------------------------------------------------------------------------
# Small numerical helpers
# ----------------------------------------------------------------------------

def _fast_len(n: int) -> int:
    """Smallest 2^a 3^b 5^c >= n (pocketfft is fastest on such sizes)."""
    best = 1 << (int(n - 1).bit_length())
    p5 = 1
    while p5 < best:
        p35 = p5
        while p35 < best:
            m = p35
            while m < n:
                m *= 2
            best = min(best, m)
            p35 *= 3
        p5 *= 5
    return best


@functools.lru_cache(maxsize=8)
def _window() -> np.ndarray:
    # sqrt-Hann analysis and synthesis windows: their product (Hann) overlaps
    # to a constant at hop N/4, so STFT -> ISTFT is transparent.
    w = np.sin(np.pi * np.arange(_NFFT) / _NFFT)
    return w


def _n_frames(n: int) -> int:
    return 1 + (n + _HOP - 1) // _HOP


@functools.lru_cache(maxsize=8)
def _ola_norm(n_frames: int) -> np.ndarray:
    w2 = _window() ** 2
    acc = np.zeros((n_frames + 3, _HOP))
    blocks = w2.reshape(4, _HOP)
    for j in range(4):
        acc[j:j + n_frames] += blocks[j]
    acc = acc.ravel()
    return 1.0 / np.maximum(acc, 1e-3)


def _stft(x: np.ndarray) -> np.ndarray:
    n = x.shape[0]
    nf = _n_frames(n)
    xp = np.zeros((nf - 1) * _HOP + _NFFT)
    xp[_NFFT // 2:_NFFT // 2 + n] = x
    frames = np.lib.stride_tricks.sliding_window_view(xp, _NFFT)[::_HOP][:nf]
    return np.fft.rfft(frames * _window(), axis=1)


def _istft(X: np.ndarray, n: int) -> np.ndarray:
    nf = X.shape[0]
    frames = np.fft.irfft(X, n=_NFFT, axis=1) * _window()
    acc = np.zeros((nf + 3, _HOP))
    for j in range(4):
        acc[j:j + nf] += frames[:, j * _HOP:(j + 1) * _HOP]
    out = acc.ravel() * _ola_norm(nf)
    return out[_NFFT // 2:_NFFT // 2 + n]


def _unit_noise_stft(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    # Uniform real/imag parts (variance 1 after scaling): ~5x cheaper than
    # Gaussians and indistinguishable after irfft + overlap-add (CLT).
    u = rng.random((2,) + shape, dtype=np.float32)
    u = (u - 0.5) * np.float32(math.sqrt(6.0))  # var 1/2 each -> E|z|^2 = 1
    return u[0] + 1j * u[1]


# Magnitude m per bin gives time-domain RMS m / sqrt(2 N) after _istft.
_NOISE_SCALE = math.sqrt(2.0 * _NFFT)


def _loguniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def _smooth_random(rng: np.random.Generator, n: int, n_knots: int) -> np.ndarray:
    """Zero-mean unit-ish smooth random curve of length n (cubic-ish interp)."""
    knots = rng.standard_normal(n_knots + 2)
    xs = np.linspace(0, n - 1, n_knots + 2)
    curve = np.interp(np.arange(n), xs, knots)
    # one pass of moving average to remove the kinks of linear interpolation
    k = max(1, n // (2 * (n_knots + 1)))
    if k > 1:
        c = np.cumsum(np.concatenate([[0.0], curve]))
        sm = (c[k:] - c[:-k]) / k
        curve = np.concatenate([sm, np.full(k - 1, sm[-1])])
    return curve


def _hertz_pulse(T_s: float, F: float, sr: int) -> np.ndarray:
    L = max(2, int(math.ceil(T_s * sr)))
    t = (np.arange(L) + 0.5) / L
    return F * np.sin(np.pi * t) ** 1.5


def _k_series(k_a: float, k_b: float) -> float:
    # Hertz contacts in series: compliances add as k^(-2/3).
    return (k_a ** (-2.0 / 3.0) + k_b ** (-2.0 / 3.0)) ** -1.5


def _hertz_params(k_eff: float, v: float) -> tuple[float, float]:
    """Contact duration (s) and peak force (N) for approach speed v (m/s)."""
    T = _T_REF * k_eff ** -0.4 * (v / _V_REF) ** -0.2
    F = _F_REF * k_eff ** 0.4 * (v / _V_REF) ** 1.2
    return T, F


def _add_at(buf: np.ndarray, start: int, pulse: np.ndarray) -> None:
    n = buf.shape[0]
    if start >= n or start + pulse.shape[0] <= 0:
        return
    a = max(0, start)
    b = min(n, start + pulse.shape[0])
    buf[a:b] += pulse[a - start:b - start]


def _modal_ir(freqs, t60s, amps, sr: int, max_len: int) -> np.ndarray:
    """Impulse response of a bank of damped sinusoids (each truncated at -60 dB)."""
    lens = np.minimum((np.asarray(t60s) * sr).astype(int) + 1, max_len)
    L = int(lens.max())
    ir = np.zeros(L)
    for f, t60, a, Lk in zip(freqs, t60s, amps, lens):
        if f >= 0.48 * sr:
            continue
        t = np.arange(Lk)
        ir[:Lk] += a * np.exp(t * (-6.9078 / (t60 * sr))) * np.sin(t * (2 * np.pi * f / sr))
    return ir


def _resonator_ir(f: float, q: float, sr: int) -> np.ndarray:
    """Unit-peak damped sinusoid with quality factor q (event resonator)."""
    tau = q / (np.pi * f)
    L = max(8, int(5 * tau * sr))
    t = np.arange(L)
    return np.exp(-t / (tau * sr)) * np.sin(2 * np.pi * f * t / sr)


def _as_json(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _as_json(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_as_json(v) for v in x]
    if isinstance(x, np.ndarray):
        return [_as_json(v) for v in x.tolist()]
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(round(float(x), 6))
    return x


# ----------------------------------------------------------------------------
# Motion plan
# ----------------------------------------------------------------------------

@dataclass
class _Plan:
    n: int
    sr: int
    interaction: str
    force: np.ndarray                 # N, sample rate
    speed: np.ndarray                 # m/s sliding speed, sample rate
    contact: np.ndarray               # 0/1 sample rate
    motor: np.ndarray                 # motor activity 0..~1.5, sample rate
    load: np.ndarray                  # servo load (holding torque) 0..1
    impacts: list[dict[str, float]]   # touch-downs: sample, v, dur
    intervals: list[tuple[int, int]]
    params: dict[str, Any] = field(default_factory=dict)


def _bump(n: int, sr: int, center_s: float, width_s: float) -> tuple[int, np.ndarray]:
    """Gaussian bump evaluated only where it is non-negligible (+-4 widths)."""
    w = max(width_s, 1e-3)
    a = max(0, int((center_s - 4 * w) * sr))
    b = min(n, int((center_s + 4 * w) * sr) + 1)
    t = np.arange(a, max(a, b)) / sr
    return a, np.exp(-0.5 * ((t - center_s) / w) ** 2)


def _add_bump(buf: np.ndarray, sr: int, center_s: float, width_s: float, amp: float) -> None:
    a, b = _bump(buf.shape[0], sr, center_s, width_s)
    buf[a:a + b.shape[0]] += amp * b


def _plan_motion(interaction: str, n: int, sr: int, rng: np.random.Generator) -> _Plan:
    dur = n / sr
    force = np.zeros(n)
    speed = np.zeros(n)
    contact = np.zeros(n)
    motor = np.zeros(n)
    load = np.zeros(n)
    impacts: list[dict[str, float]] = []
    intervals: list[tuple[int, int]] = []
    params: dict[str, Any] = {}
    t_axis = None

    if interaction in ("tap", "knock"):
        knock = interaction == "knock"
        # Events one per slot so they are spread over the take; ~1.2-2 per s.
        rate = rng.uniform(1.2, 2.0)
        n_ev = max(1, int(round(dur * rate)))
        lo, hi = 0.08 * min(dur, 1.0), dur - (0.12 if knock else 0.2) * min(dur, 1.0)
        edges = np.linspace(lo, hi, n_ev + 1)
        times, vels, durs, holds = [], [], [], []
        for k in range(n_ev):
            a, b = edges[k], edges[k + 1]
            t0 = rng.uniform(a + 0.1 * (b - a), b - 0.35 * (b - a))
            if knock:
                v = _loguniform(rng, 0.18, 0.6)
                d = rng.uniform(0.008, 0.03)          # bounces straight back
                f_hold = 0.0
            else:
                v = _loguniform(rng, 0.02, 0.09)
                d = rng.uniform(0.04, 0.16)           # rests lightly, lifts
                f_hold = rng.uniform(0.2, 1.2)
            s0 = int(t0 * sr)
            s1 = min(n, s0 + max(2, int(d * sr)))
            times.append(t0); vels.append(v); durs.append(d); holds.append(f_hold)
            intervals.append((s0, s1))
            impacts.append(dict(sample=s0, v=v, dur=d, release=s1))
            contact[s0:s1] = 1.0
            # force: light hold for taps; for knocks a short decaying press
            if knock:
                seg = np.arange(s1 - s0) / sr
                force[s0:s1] = np.maximum(force[s0:s1], 4.0 * (v / 0.3) * np.exp(-seg / 0.004))
            else:
                force[s0:s1] = np.maximum(force[s0:s1], f_hold)
            # approach before and retreat after: motor activity bumps
            w = 0.09 if knock else 0.14
            amp = (1.0 if knock else 0.55) * rng.uniform(0.8, 1.2)
            _add_bump(motor, sr, t0 - 1.3 * w, w, amp)
            _add_bump(motor, sr, s1 / sr + 1.3 * w, w, amp)
        params.update(n_events=n_ev, event_times_s=times, approach_speed_mps=vels,
                      contact_dur_s=durs, tap_hold_force_n=holds)
    elif interaction == "slow_press":
        n_cyc = 1 if rng.random() < 0.6 else 2
        span0, span1 = rng.uniform(0.08, 0.3) * min(dur, 1.0), dur - rng.uniform(0.08, 0.3) * min(dur, 1.0)
        bounds = np.linspace(span0, span1, n_cyc + 1)
        cyc = []
        t_axis = np.arange(n) / sr
        for k in range(n_cyc):
            a, b = bounds[k], bounds[k + 1]
            gap = 0.0 if k == 0 else rng.uniform(0.08, 0.2)
            t_on = a + gap
            t_off = b
            L = t_off - t_on
            t_ramp = min(rng.uniform(0.3, 1.0), 0.4 * L)
            t_rel = min(rng.uniform(0.15, 0.45), 0.25 * L)
            f_hold = _loguniform(rng, 1.5, 12.0)
            v_app = _loguniform(rng, 0.004, 0.02)
            s_on, s_off = int(t_on * sr), min(n, int(t_off * sr))
            tt = t_axis[s_on:s_off] - t_on
            up = 0.5 - 0.5 * np.cos(np.pi * np.clip(tt / t_ramp, 0, 1))
            down = 0.5 - 0.5 * np.cos(np.pi * np.clip((L - tt) / t_rel, 0, 1))
            prof = f_hold * np.minimum(up, down)
            # servo position-hold jitter: periodic force steps of a few %
            f_j = rng.uniform(6.0, 25.0)
            jit = rng.uniform(0.01, 0.05)
            prof *= 1.0 + jit * np.sign(np.sin(2 * np.pi * f_j * tt + rng.uniform(0, 6.28))) * (up > 0.99)
            force[s_on:s_off] = prof
            contact[s_on:s_off] = 1.0
            intervals.append((s_on, s_off))
            impacts.append(dict(sample=s_on, v=v_app, dur=t_ramp, release=s_off, press=True,
                                jitter_hz=f_j, jitter=jit))
            # motor: approach bump, slow pressing motion, holding load
            _add_bump(motor, sr, t_on - 0.15, 0.12, 0.6)
            _add_bump(motor, sr, t_off + 0.15, 0.12, 0.6)
            motor[s_on:s_off] += 0.25 * np.clip(np.gradient(prof) * sr / (f_hold / t_ramp), 0, 1.0)
            load[s_on:s_off] = prof / 12.0
            cyc.append(dict(t_on=t_on, t_off=t_off, ramp_s=t_ramp, release_s=t_rel,
                            hold_force_n=f_hold, approach_speed_mps=v_app,
                            jitter_hz=f_j, jitter_rel=jit))
        params.update(n_cycles=n_cyc, cycles=cyc)
    elif interaction == "drag":
        t_on = rng.uniform(0.08, 0.3) * min(dur, 1.0)
        t_off = dur - rng.uniform(0.08, 0.3) * min(dur, 1.0)
        s_on, s_off = int(t_on * sr), min(n, int(t_off * sr))
        L = s_off - s_on
        v0 = _loguniform(rng, 0.02, 0.2)
        f0 = _loguniform(rng, 0.8, 8.0)
        n_rev = int(rng.integers(0, 4))
        tt = np.arange(L) / sr
        Ls = L / sr
        # speed: smooth accel/decel at the ends, dips to zero at reversals
        env = np.minimum(np.clip(tt / 0.15, 0, 1), np.clip((Ls - tt) / 0.15, 0, 1))
        if n_rev:
            rev_t = np.sort(rng.uniform(0.15 * Ls, 0.85 * Ls, n_rev))
            for r in rev_t:
                env = env * (1.0 - np.exp(-0.5 * ((tt - r) / 0.06) ** 2))
        else:
            rev_t = np.zeros(0)
        fluct = 1.0 + 0.25 * _smooth_random(rng, L, max(2, int(Ls * 3)))
        v = v0 * env * np.clip(fluct, 0.3, 2.0)
        fprof = f0 * np.clip(1.0 + 0.2 * _smooth_random(rng, L, max(2, int(Ls * 4))), 0.3, 2.0)
        fprof *= np.minimum(np.clip(tt / 0.05, 0, 1), np.clip((Ls - tt) / 0.05, 0, 1)) * 0.9 + 0.1
        speed[s_on:s_off] = v
        force[s_on:s_off] = fprof
        contact[s_on:s_off] = 1.0
        intervals.append((s_on, s_off))
        impacts.append(dict(sample=s_on, v=_loguniform(rng, 0.01, 0.05), dur=0.05, release=s_off))
        _add_bump(motor, sr, t_on - 0.15, 0.12, 0.5)
        _add_bump(motor, sr, t_off + 0.15, 0.12, 0.5)
        motor[s_on:s_off] += 0.2 + 4.0 * v
        load[s_on:s_off] = fprof / 12.0
        params.update(speed_mps=v0, normal_force_n=f0, n_reversals=n_rev,
                      reversal_times_s=(rev_t + t_on).tolist(), t_on=t_on, t_off=t_off,
                      mean_speed_mps=float(v.mean()))
    else:  # pragma: no cover - validated by caller
        raise ValueError(interaction)

    return _Plan(n=n, sr=sr, interaction=interaction, force=force, speed=speed,
                 contact=contact, motor=motor, load=load, impacts=impacts,
                 intervals=intervals, params=params)


# ----------------------------------------------------------------------------
# Object / contact sound
# ----------------------------------------------------------------------------

def _draw_modes(spec: dict[str, Any], rng: np.random.Generator, rigid: bool) -> dict[str, Any]:
    fill = rng.uniform(*spec.get("fill", (0.92, 1.08)))
    freqs, t60s, amps = [], [], []
    pos = rng.uniform(0.05, 0.95)  # where on the object the pad lands
    t60_mult = _loguniform(rng, 0.75, 1.35)
    local_w = rng.uniform(*spec["local_weight"]) if "local_weight" in spec else 1.0
    for gi, g in enumerate(spec["groups"]):
        f0 = _loguniform(rng, *g["f0"]) * fill
        t60_0 = _loguniform(rng, *g["t60"]) * t60_mult
        g_gain = g["gain"] * (local_w if gi == 1 and "local_weight" in spec else 1.0)
        for k, r in enumerate(g["ratios"]):
            ratio = r * (1.0 + g["jitter"] * rng.standard_normal())
            f = f0 * max(ratio, 0.2)
            t60 = t60_0 * (f / f0) ** (-g["p"]) * _loguniform(rng, 0.8, 1.25)
            # mode-shape factor for the landing position + random excitation
            shape = 0.25 + 0.75 * abs(math.sin(math.pi * (k + 1) * pos + gi))
            a = g_gain * max(ratio, 0.2) ** g["slope"] * shape * _loguniform(rng, 0.5, 1.6)
            if g.get("doublet"):
                split = _loguniform(rng, *g["doublet"])
                share = rng.uniform(0.3, 0.7)
                freqs += [f * (1 - split / 2), f * (1 + split / 2)]
                t60s += [t60, t60 * _loguniform(rng, 0.8, 1.25)]
                amps += [a * share, a * (1 - share)]
            else:
                freqs.append(f); t60s.append(t60); amps.append(a)
    return dict(freqs=np.array(freqs), t60s=np.array(t60s), amps=np.array(amps),
                fill=fill, landing_pos=pos, t60_mult=t60_mult, local_weight=local_w)


def _texture_spectrum(freqs: np.ndarray, v: np.ndarray, lam: float, beta: float,
                      hf: float) -> np.ndarray:
    """Interface noise amplitude spectrum, frames x bins, for speeds v (frames)."""
    fp = np.maximum(v, 1e-3)[:, None] / lam                    # texture peak v/lambda
    x = freqs[None, :] / fp
    # band-pass-ish bump at the texture peak + power-law roll-off above it
    shape = x / (1.0 + x * x) ** (0.5 + beta / 2.0) * 2.0
    shape = shape + 0.15 * (1.0 + (freqs[None, :] / (4 * fp)) ** 2) ** (-beta / 2.0)
    lp = 1.0 / np.sqrt(1.0 + (freqs / hf) ** 4)
    hp = freqs / np.sqrt(freqs ** 2 + 40.0 ** 2)                # no DC
    return shape * (lp * hp)[None, :]


def _contact_sound(material: str, plan: _Plan, rng: np.random.Generator,
                   P: dict[str, Any]) -> tuple[np.ndarray, float]:
    """Returns the object/contact vibration (before pad/air coupling), g_air."""
    n, sr = plan.n, plan.sr
    rigid = material in _RIGID
    spec = _RIGID[material] if rigid else _COMPLIANT[material]
    tex = _TEXTURE[material]
    inter = plan.interaction

    modes = _draw_modes(spec, rng, rigid)
    freqs, t60s, amps = modes["freqs"], modes["t60s"], modes["amps"]
    if inter == "tap":
        # the pad resting on the object damps its modes (contact damping)
        cd = rng.uniform(0.45, 0.8)
        t60s = t60s * cd
        P["contact_damping"] = cd
    P.update(mode_freqs_hz=freqs, mode_t60_s=t60s, mode_amps=amps, fill_factor=modes["fill"],
             landing_pos=modes["landing_pos"], local_weight=modes["local_weight"])

    eA = np.zeros(n)   # structural force into the object
    eC = np.zeros(n)   # direct interface noise / slaps
    k_obj = spec["k_obj"] * _loguniform(rng, 0.8, 1.25)
    k_pad = _loguniform(rng, 0.8, 1.25)     # pad wear / exact foam
    k_soft = _k_series(k_pad, k_obj)
    k_hard = _k_series(40.0 * k_pad, k_obj)
    v_bottom = _loguniform(rng, 0.08, 0.16)  # speed at which the pad bottoms out
    P.update(k_obj=k_obj, k_pad=k_pad, v_bottom_mps=v_bottom)

    # --- impacts / touch-downs (Hertz) ---
    pulse_T = []
    for imp in plan.impacts:
        v = imp["v"]
        T, F = _hertz_params(k_soft, v)
        pulse_T.append(T)
        s0 = int(imp["sample"])
        p = _hertz_pulse(T, F, sr)
        _add_at(eA, s0, p)
        _add_at(eC, s0, 0.15 * p)   # direct slap through the pad
        if v > v_bottom:
            # pad bottoms out: the remaining energy goes through the stiff backing
            frac = min((v - v_bottom) / v_bottom, 2.0)
            Th, Fh = _hertz_params(k_hard, v)
            Fh *= 0.5 * frac * (F / max(Fh, 1e-9)) ** 0.5  # partial energy share
            ph = _hertz_pulse(Th, Fh, sr)
            _add_at(eA, s0 + int(0.45 * T * sr), ph)
        if not imp.get("press") and inter != "drag":
            # release: small adhesive "unstick" of the foam
            rel = int(imp["release"])
            Tr = rng.uniform(0.002, 0.006)
            _add_at(eA, rel, -_hertz_pulse(Tr, 0.05 * F + 0.1, sr))
    P["hertz_pulse_ms"] = [1000 * t for t in pulse_T]

    # --- pad foam crackle during pressing (common to all materials) ---
    if inter == "slow_press":
        dF = np.clip(np.gradient(plan.force) * sr, 0, None)
        lam_cr = dF * rng.uniform(15.0, 40.0) / sr          # events per sample
        cnt = rng.poisson(np.minimum(lam_cr, 0.5))
        idx = np.nonzero(cnt)[0]
        amp = 0.003 * rng.lognormal(0.0, 0.6, idx.size)
        np.add.at(eC, idx, amp * rng.choice([-1.0, 1.0], idx.size))
        # hold-phase servo jitter: force steps (structural micro-knocks)
        # (the smooth ramp changes by < 1e-3 N per sample; jitter steps are
        # >= 0.03 N, so a threshold separates them)
        f_step = np.diff(plan.force, prepend=0.0)
        sm = f_step * (np.abs(f_step) > 0.005)
        # micro-steps are smeared over ~1 ms by the pad
        ker = np.hanning(int(0.002 * sr) + 2)
        ker /= ker.sum()
        eA += 0.6 * np.convolve(sm, ker, mode="same")

    # --- friction / texture noise (drag, and micro-slip during press) ---
    nf = _n_frames(n)
    frame_idx = np.minimum(np.arange(nf) * _HOP, n - 1)
    F_fr = plan.force[frame_idx]
    v_fr = plan.speed[frame_idx]
    c_fr = plan.contact[frame_idx]
    if inter == "slow_press":
        # micro-slip: the pad spreads laterally while the force changes
        dF_fr = np.abs(np.gradient(plan.force))[frame_idx] * sr
        v_fr = 0.004 * dF_fr / max(plan.force.max(), 1e-6) + 0.002 * (F_fr > 0.2)
    elif inter in ("tap", "knock"):
        v_fr = np.zeros(nf)
        for imp in plan.impacts:
            f0i = int(imp["sample"]) // _HOP
            v_fr[f0i:f0i + 4] = 0.2 * imp["v"] + 0.005
        F_fr = np.maximum(F_fr, 0.3 * c_fr)
    level_fr = tex["level"] * F_fr * (np.maximum(v_fr, 0) / _V_REF) ** tex["gamma"] * c_fr
    lam = _loguniform(rng, *tex["lam"])
    hf = _loguniform(rng, *tex["hf"])
    P.update(texture_lambda_m=lam, texture_hf_hz=hf)
    active = np.nonzero(level_fr > 1e-7)[0]
    if active.size:
        bins = np.fft.rfftfreq(_NFFT, 1.0 / sr)
        mag = np.zeros((nf, bins.size), dtype=np.float32)
        mag[active] = (_NOISE_SCALE * level_fr[active, None]) * _texture_spectrum(
            bins, v_fr[active], lam, tex["beta"], hf)
        Z = np.zeros((nf, bins.size), dtype=np.complex64)
        Z[active] = _unit_noise_stft(rng, (active.size, bins.size))
        fric = _istft(mag * Z, n)
        eC += fric
        eA += tex["k_struct"] * fric

    # --- stick-slip squeak on smooth rigid surfaces (drag): drives the modes ---
    if rigid and inter == "drag" and rng.random() < spec.get("squeak", 0.0):
        d_slip = _loguniform(rng, 1e-4, 6e-4)
        rate = plan.speed / d_slip                               # slips per s
        # intermittent: squeak only in some stretches
        gate = _smooth_random(rng, n, 6) > rng.uniform(-0.3, 0.6)
        phase = np.cumsum(rate * gate) / sr
        slips = np.nonzero(np.diff(np.floor(phase)) > 0)[0]
        amp = 0.02 * plan.force[slips] * rng.lognormal(0.0, 0.3, slips.size)
        np.add.at(eA, slips, amp)
        P["squeak_slip_m"] = d_slip
        P["squeak_events"] = int(slips.size)
    # --- discrete texture events (compliant) ---
    events_used = []
    ev_bufs: list[tuple[np.ndarray, np.ndarray]] = []
    for ev in _EVENTS.get(material, []):
        if rng.random() >= ev["prob"]:
            continue
        level = _loguniform(rng, *ev["level"])
        res = _loguniform(rng, *ev["res"])
        q = rng.uniform(*ev["q"])
        if inter == "drag":
            vel = plan.speed
        elif inter == "slow_press":
            vel = 0.01 * np.abs(np.gradient(plan.force)) * sr / max(plan.force.max(), 1e-6) \
                + 0.0015 * (plan.force > 0.2)
        else:
            vel = np.zeros(n)
            for imp in plan.impacts:
                s0 = int(imp["sample"])
                vel[s0:s0 + int(0.02 * sr)] = 0.3 * imp["v"] + 0.01
        vel = vel * plan.contact
        buf = np.zeros(n)
        if ev["kind"] == "creak":
            d = _loguniform(rng, *ev["d_slip"])
            # stick-slip: slip every d of travel; slips grow with normal force
            phase = np.cumsum(vel / d * (1.0 + 0.15 * rng.standard_normal(n))) / sr
            slips = np.nonzero(np.diff(np.floor(phase)) > 0)[0]
            buf[slips] = level * (0.3 + plan.force[slips]) * rng.lognormal(0, 0.35, slips.size)
            extra = dict(d_slip_m=d, events=int(slips.size))
        elif ev["kind"] == "tick":
            sp = _loguniform(rng, *ev["spacing"])
            lamb = np.minimum(vel / sp / sr, 0.5)
            cnt = rng.random(n) < lamb
            idx = np.nonzero(cnt)[0]
            buf[idx] = level * (0.3 + 0.3 * plan.force[idx]) * rng.lognormal(0, 0.5, idx.size) \
                * rng.choice([-1.0, 1.0], idx.size)
            extra = dict(spacing_m=sp, events=int(idx.size))
        else:  # fibre
            r = _loguniform(rng, *ev["rate"])
            lamb = np.minimum(r * (vel / _V_REF) ** 0.7 / sr, 0.5)
            idx = np.nonzero(rng.random(n) < lamb)[0]
            buf[idx] = level * (0.2 + 0.2 * plan.force[idx]) * rng.lognormal(0, 0.6, idx.size) \
                * rng.choice([-1.0, 1.0], idx.size)
            extra = dict(rate_hz=r, events=int(idx.size))
        if buf.any():
            ev_bufs.append((buf, _resonator_ir(res, q, sr)))
        events_used.append(dict(kind=ev["kind"], level=level, res_hz=res, q=q, **extra))
    P["texture_events"] = events_used

    # --- object response: modal bank on channel A, event resonators on B ---
    # All convolutions share one FFT length and one inverse transform.
    ir_A = _modal_ir(freqs, t60s, amps, sr, max_len=int(2.0 * sr))
    L = _fast_len(n + max([ir_A.size] + [ir.size for _, ir in ev_bufs]))
    # modal IR units: per-object gain keeps the levels comparable
    Yf = np.fft.rfft(eA, L) * np.fft.rfft(ir_A * (spec["gain"] * _MODAL_GAIN), L)
    for buf, ir in ev_bufs:
        Yf += np.fft.rfft(buf, L) * np.fft.rfft(ir, L)
    y = np.fft.irfft(Yf, L)[:n]
    y += eC
    return y, spec["g_air"]


# ----------------------------------------------------------------------------
# Microphone chain
# ----------------------------------------------------------------------------

@functools.lru_cache(maxsize=4)
def _ns_bands(sr: int, n_bands: int = 40) -> np.ndarray:
    """Triangular, partition-of-unity band weights (bins x bands), mel-spaced.

    Consumer noise suppressors work on ~20-40 critical-band-like bands; the
    band gains are interpolated back to FFT bins by the same weights.
    """
    bins = np.fft.rfftfreq(_NFFT, 1.0 / sr)
    mel = 2595.0 * np.log10(1.0 + bins / 700.0)
    centers = np.linspace(mel[1], mel[-1], n_bands)
    W = np.zeros((bins.size, n_bands))
    idx = np.clip(np.searchsorted(centers, mel) - 1, 0, n_bands - 2)
    frac = np.clip((mel - centers[idx]) / (centers[idx + 1] - centers[idx]), 0.0, 1.0)
    W[np.arange(bins.size), idx] = 1.0 - frac
    W[np.arange(bins.size), idx + 1] += frac
    return W


def _noise_suppressor(X: np.ndarray, sr: int) -> np.ndarray:
    """Per-frame, per-bin gains of a min-statistics downward expander."""
    nf = X.shape[0]
    W = _ns_bands(sr)
    Pw = (X.real ** 2 + X.imag ** 2) @ (W / W.sum(axis=0))          # band power
    # ~20 ms smoothing of band power (causal FIR via cumsum)
    k = 4
    c = np.cumsum(np.concatenate([np.repeat(Pw[:1], k, axis=0), Pw]), axis=0)
    Ps = (c[k:] - c[:-k]) / k
    # causal minimum statistics: block minima (24 frames ~ 128 ms) tracked
    # over the last 8 blocks (~1 s), times a bias compensation factor
    B = 24
    nb = (nf + B - 1) // B
    pad = nb * B - nf
    Pb = np.concatenate([Ps, np.repeat(Ps[-1:], pad, axis=0)]).reshape(nb, B, -1).min(axis=1)
    floor = np.empty_like(Pb)
    for i in range(nb):
        floor[i] = Pb[max(0, i - 7):i + 1].min(axis=0)
    floor = np.repeat(floor, B, axis=0)[:nf] * 2.5
    thr = 4.0  # power ratio (6 dB) above the floor where the gain is fully open
    g_raw = np.clip((Ps / (thr * floor + 1e-20)) ** 0.75, 0.1, 1.0)   # amp ratio^1.5
    # fast attack (gain opening, ~10 ms), slower release (~25 ms): the lag is
    # what clips the onset of quiet transients
    g = np.empty_like(g_raw)
    g[0] = g_raw[0]
    att, rel = 0.55, 0.25
    prev = g[0]
    for i in range(1, nf):
        d = g_raw[i] - prev
        prev = prev + np.where(d > 0, att, rel) * d
        g[i] = prev
    return g @ W.T


def _mic_chain(y: np.ndarray | None, g_air: float, plan: _Plan, rng: np.random.Generator,
               P: dict[str, Any]) -> np.ndarray:
    n, sr = plan.n, plan.sr
    nf = _n_frames(n)
    bins = np.fft.rfftfreq(_NFFT, 1.0 / sr)
    frame_idx = np.minimum(np.arange(nf) * _HOP, n - 1)

    # --- tonal motor noise (time domain: phase-coherent) ---
    t = np.arange(n) / sr
    m = np.minimum(plan.motor, 1.5)
    f_gear = rng.uniform(700.0, 1400.0)          # gear mesh at nominal speed
    f_pwm = rng.uniform(1800.0, 3200.0)          # servo PWM / holding hum
    mains = 50.0 if rng.random() < 0.5 else 60.0
    whine_lvl = _loguniform(rng, 0.0015, 0.005)
    pwm_lvl = _loguniform(rng, 0.0004, 0.0015)
    hum_lvl = _loguniform(rng, 0.0001, 0.0006)
    # gear mesh frequency follows the joint speed; harmonics 2, 3 from the
    # Chebyshev identities (phase-locked, as for a real gear train)
    ph = np.cumsum(f_gear * (0.3 + 0.7 * m)) * (2 * np.pi / sr)
    s1 = np.sin(ph)
    c1 = np.cos(ph)
    tones = (s1 + 0.5 * (2 * s1 * c1) + 0.3 * s1 * (3 - 4 * s1 * s1)) * (whine_lvl * m)
    tones += pwm_lvl * (0.2 + plan.load + 0.3 * np.minimum(m, 1.0)) * np.sin((2 * np.pi * f_pwm) * t)
    sm = np.sin((2 * np.pi * mains) * t)
    tones += hum_lvl * (sm + 0.5 * sm * (3 - 4 * sm * sm))

    # --- signal through pad (structure) and air ---
    X = _stft(tones)
    fc0 = _loguniform(rng, 1200.0, 2500.0)
    F0 = rng.uniform(1.0, 3.0)
    P.update(pad_fc0_hz=fc0, pad_F0_n=F0, gear_hz=f_gear, pwm_hz=f_pwm, mains_hz=mains,
             whine_level=whine_lvl)
    c_fr = plan.contact[frame_idx]
    F_fr = plan.force[frame_idx]
    if y is not None:
        Y = _stft(y)
        fc = fc0 * (1.0 + F_fr / F0) ** 0.6
        lp = 1.0 / np.sqrt(1.0 + (bins[None, :] / fc[:, None]) ** 4)
        # smooth contact (the foam touches progressively, ~5 ms)
        cs = np.convolve(c_fr, np.ones(3) / 3, mode="same")
        X += Y * (g_air + cs[:, None] * lp)

    # --- broadband noise: ambient (pink), motor, capsule self noise ---
    amb = _loguniform(rng, 0.0008, 0.002)
    mot = _loguniform(rng, 0.002, 0.006)
    self_n = 0.00025
    f = np.maximum(bins, 20.0)
    pink = (1000.0 / f) ** 0.5 * (f / np.sqrt(f ** 2 + 60.0 ** 2))
    mot_shape = 1.0 / np.sqrt(1.0 + ((f - 1500.0) / 1500.0) ** 2) / np.sqrt(1 + (f / 6000.0) ** 2)
    m_fr = m[frame_idx]
    occl = 1.0 - 0.5 * c_fr  # pad pressed on a surface occludes room noise
    mag2 = (amb * occl[:, None] * pink[None, :]) ** 2 \
        + (mot * m_fr[:, None] * mot_shape[None, :]) ** 2 + self_n ** 2
    X += (_NOISE_SCALE * np.sqrt(mag2)).astype(np.float32) * _unit_noise_stft(rng, X.shape)
    P.update(ambient_level=amb, motor_level=mot)

    # --- noise suppression ---
    x = _istft(X * _noise_suppressor(X, sr), n)

    # --- AGC (block RMS follower, compressive 2:1) + output limiter ---
    blk = int(0.01 * sr)
    nbk = (n + blk - 1) // blk
    xb = np.concatenate([x, np.zeros(nbk * blk - n)]).reshape(nbk, blk)
    rms = np.sqrt((xb ** 2).mean(axis=1) + 1e-12)
    peak = np.abs(xb).max(axis=1) + 1e-12
    target = _AGC_TARGET
    lvl = float(rms[:10].mean())
    gdb = np.empty(nbk)
    for i, r in enumerate(rms.tolist()):
        lvl += (0.5 if r > lvl else 0.012) * (r - lvl)
        gdb[i] = -10.0 * math.log10(max(lvl, 1e-9) / target)
    place = _loguniform(rng, 0.7, 1.4)  # mic placement / capsule sensitivity
    gains = 10 ** (np.clip(gdb, -6.0, 12.0) / 20) * place
    # limiter with one block of look-ahead (the DSP buffers a few ms): the
    # gain of a block and its neighbours never pushes a block peak past FS
    lim = 0.98 / peak
    lim = np.minimum(lim, np.minimum(np.r_[lim[1:], lim[-1]], np.r_[lim[0], lim[:-1]]))
    gains = np.minimum(gains, lim)
    gs = np.interp(np.arange(n), (np.arange(nbk) + 0.5) * blk, gains)
    P.update(placement_gain=place, agc_mean_gain_db=float(20 * np.log10(gains.mean())))
    pcm = np.clip(np.round(x * gs * 32767.0), -32768, 32767).astype(np.int16)
    return pcm


# ----------------------------------------------------------------------------
# Public API
# ----------------------------------------------------------------------------

def synthesize_take(material: str, interaction: str, rng: np.random.Generator, *,
                    sample_rate: int = 48000, duration_s: float = 4.0) -> SynthTake:
    """Synthesise one take of ``interaction`` on ``material``.

    Deterministic given the state of ``rng`` (which it advances).
    """
    if material not in MATERIALS:
        raise ValueError(f"unknown material {material!r}; expected one of {MATERIALS}")
    if interaction not in INTERACTIONS:
        raise ValueError(f"unknown interaction {interaction!r}; expected one of {INTERACTIONS}")
    if sample_rate < 8000:
        raise ValueError("sample_rate must be >= 8000")
    n = int(round(duration_s * sample_rate))
    if n < 4 * _NFFT:
        raise ValueError("duration_s too short")

    plan = _plan_motion(interaction, n, sample_rate, rng)
    P: dict[str, Any] = dict(material=material, interaction=interaction,
                             sample_rate=sample_rate, duration_s=duration_s)
    P.update(plan.params)
    if material == "blank":
        y, g_air = None, 0.0
        intervals: list[tuple[int, int]] = []
        plan.contact[:] = 0.0
        plan.force[:] = 0.0
        plan.load[:] *= 0.3   # no reaction force: servos barely loaded
    else:
        y, g_air = _contact_sound(material, plan, rng, P)
        intervals = [(int(a), int(b)) for a, b in plan.intervals]
    pcm = _mic_chain(y, g_air, plan, rng, P)
    return SynthTake(pcm=pcm.reshape(-1, 1), sample_rate=sample_rate,
                     contact_intervals=intervals, params=_as_json(P),
                     material=material, interaction=interaction)
