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
   gives control-rate (sr / 64) curves of normal force F(t), sliding speed
   v(t), contact indicator c(t), motor activity m(t) (robot joint speed) and
   servo load.  Discrete events (slips, ticks, crackle) are placed at sample
   resolution from these rates.  Blank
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
   contact damping.  The table has two impact-site variants: mid-panel (low
   panel modes dominate) and near a leg / edge (panel modes suppressed, the
   stiff local modes ring longer).  Compliant objects use the same machinery
   with 2-3 very low-Q body modes (case box, cover + page stack, stuffing,
   arm tissue).

4. Pin microphone chain.
   * Pad coupling: while in contact the object's vibration reaches the mic
     structurally through the foam pad, a compliance that acts as a
     2nd-order low-pass whose corner rises with normal force (compressed foam
     is stiffer): f_c = f_c0 (1 + F / F_0)^0.6.  Radiated sound also arrives
     through the air (weaker, no low-pass), which is all the mic hears of a
     ring after the pad lifts off.
   * Noise: servo gear whine (harmonics 1-3 of a mesh frequency proportional
     to joint speed) and holding-torque PWM hum (load dependent), broadband
     gear/motor noise scaled by motor activity, mains hum, pink ambient room
     noise and the capsule's white self noise.  The ambient path is partly
     occluded while the pad is pressed onto a surface.  Broadband noise is
     synthesised directly as STFT frames; tones are written into the STFT
     with the analytic window transform, so they stay phase-coherent.
   * Noise suppression (STFT, 1024 / 256): band powers in ~40 mel bands feed
     a minimum-statistics noise floor tracker (128 ms block minima over the
     last ~1 s, bias-compensated) and a downward expander: fully open 6 dB
     above the floor, below it the gain falls as (level / threshold)^1.5,
     floored at -20 dB; release 3 dB per frame, a 3-frame attack smoothing.
     Steady low-level noise (room, held servo hum, a steady soft hiss) is
     pushed down; the attack lag chops the first few milliseconds of quiet
     transients and the gain modulation adds a little "musical" distortion.
   * AGC: 10 ms block RMS follower (fast attack, ~0.8 s release) driving a
     compressive gain (ratio 2:1, -6..+12 dB) on top of a per-take random
     placement gain, followed by a one-block look-ahead peak limiter.  The
     AGC pumps: the noise floor drops right after a loud knock and creeps
     back up in quiet stretches.
   * 16-bit quantisation with hard clipping at full scale.

Class difficulty comes from physics, not from label noise: leather, notebook
and plush share low-Q body thumps and overlapping texture parameter ranges
(synthetic plush fur can creak like leather, and its fibre hiss is partly
removed by the noise suppressor), and the wooden table's stiff local modes
(impact near a leg or edge) overlap the plastic lid's and the mug's range,
while glass, steel and ceramic have long, distinct rings, skin is a very low,
soft thump without high frequencies, and blank has no contact at all.

Cost: one 4 s take at 48 kHz is a handful of FFTs of ~2^18 points plus a few
STFTs of 750 x 1024; about 30-60 ms of one core.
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
# newton before the AGC; they were tuned on spectrograms and with the
# benchmark classifier (a small log-Mel CNN, see the module docstring).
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
        k_obj=30.0, fill=(0.78, 1.0), g_air=0.45, gain=1.0,
        groups=[_G(f0=(1600.0, 2600.0), ratios=[1.0, 2.78, 5.30, 8.60, 12.7],
                   jitter=0.02, t60=(0.9, 2.0), p=0.35, slope=-0.15, gain=1.0,
                   doublet=(0.002, 0.008))],
        squeak=0.55,
    ),
    "steel_tumbler": dict(
        # Steel shell, thicker and larger: lower fundamental, dense bright
        # series (amplitude rising with frequency), plus axial (m=2) modes.
        k_obj=50.0, fill=(0.85, 1.0), g_air=0.5, gain=0.35,
        groups=[_G(f0=(450.0, 700.0), ratios=[1.0, 2.7, 5.15, 8.3, 12.2, 16.8],
                   jitter=0.02, t60=(1.1, 2.4), p=0.25, slope=0.25, gain=1.0,
                   doublet=(0.001, 0.005)),
                _G(f0=(450.0, 700.0), ratios=[1.62, 4.05, 7.1],
                   jitter=0.03, t60=(0.6, 1.2), p=0.3, slope=0.0, gain=0.3,
                   doublet=None)],
        squeak=0.5,
    ),
    "ceramic_mug": dict(
        # Thick-walled stoneware: shell series compressed (thick wall), a
        # handle-related mode, moderate damping (glaze/porosity).
        k_obj=30.0, fill=(0.85, 1.0), g_air=0.35, gain=0.9,
        groups=[_G(f0=(850.0, 1300.0), ratios=[1.0, 2.5, 4.45, 6.8],
                   jitter=0.025, t60=(0.18, 0.45), p=0.6, slope=-0.2, gain=1.0,
                   doublet=(0.003, 0.012)),
                _G(f0=(850.0, 1300.0), ratios=[1.45], jitter=0.05,
                   t60=(0.08, 0.2), p=0.5, slope=0.0, gain=0.5, doublet=None)],
        squeak=0.4,
    ),
    "plastic_lid": dict(
        # Clamped circular polymer plate: Bessel-root ratios, high internal
        # loss -> low Q; harder surface than the compliant objects, and a
        # polymer surface that squeaks under the foam when dragged.
        k_obj=15.0, fill=(0.85, 1.15), g_air=0.3, gain=0.35,
        groups=[_G(f0=(360.0, 650.0), ratios=[1.0, 2.09, 3.43, 3.91, 5.98, 6.7],
                   jitter=0.04, t60=(0.1, 0.22), p=0.5, slope=0.0, gain=1.0,
                   doublet=None)],
        squeak=0.6,
    ),
    "wooden_table": dict(
        # Large orthotropic plate: low heavily damped panel modes; near a leg
        # or edge the local stiffness brings in higher modes (600-1500 Hz)
        # whose weight depends on where the pad lands ("local" group).
        k_obj=12.0, fill=(0.85, 1.15), g_air=0.2, gain=0.25,
        groups=[_G(f0=(80.0, 170.0), ratios=[1.0, 1.8, 2.9, 4.1, 5.6, 7.3],
                   jitter=0.06, t60=(0.07, 0.18), p=0.8, slope=-0.2, gain=1.0,
                   doublet=None),
                _G(f0=(650.0, 1350.0), ratios=[1.0, 1.9, 2.75], jitter=0.05,
                   t60=(0.04, 0.14), p=0.7, slope=-0.3, gain=0.7, doublet=None)],
        # impact site: mostly mid-panel (panel modes dominate); sometimes
        # near a leg / edge (panel modes suppressed, stiff local modes ring
        # longer) where it sounds like a thick ceramic or plastic body
        variants=dict(panel=(0.82, dict(panel_weight=(0.7, 1.3), local_weight=(0.1, 0.6),
                                        local_t60_mult=(1.0, 1.0))),
                      leg=(0.18, dict(panel_weight=(0.12, 0.4), local_weight=(1.0, 1.8),
                                      local_t60_mult=(1.4, 2.2)))),
        squeak=0.1,
    ),
}

_COMPLIANT: dict[str, dict[str, Any]] = {
    "leather_case": dict(
        # Leather over a stiff-ish case: hollow box modes, low Q.
        k_obj=0.8, g_air=0.08, gain=0.6,
        groups=[_G(f0=(200.0, 380.0), ratios=[1.0, 2.3, 4.1], jitter=0.06,
                   t60=(0.02, 0.05), p=0.5, slope=-0.5, gain=1.0, doublet=None)],
    ),
    "notebook": dict(
        # Cardboard cover over a page stack: very damped bending modes.
        k_obj=1.2, g_air=0.08, gain=0.6,
        groups=[_G(f0=(100.0, 220.0), ratios=[1.0, 2.1, 3.6], jitter=0.07,
                   t60=(0.02, 0.05), p=0.5, slope=-0.5, gain=1.0, doublet=None)],
    ),
    "plush_toy": dict(
        # Stuffing: a single mushy low resonance.
        k_obj=0.12, g_air=0.04, gain=0.6,
        groups=[_G(f0=(80.0, 200.0), ratios=[1.0, 1.9], jitter=0.08,
                   t60=(0.012, 0.03), p=0.5, slope=-0.8, gain=1.0, doublet=None)],
    ),
    "human_skin": dict(
        # Soft tissue over bone: very low, very damped.
        k_obj=0.15, g_air=0.02, gain=2.5,
        groups=[_G(f0=(30.0, 70.0), ratios=[1.0, 2.2], jitter=0.08,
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
    "glass_cup":     dict(lam=(2e-4, 8e-4), beta=1.2, hf=(6000, 9000), level=0.012, gamma=0.8, k_struct=12.0),
    "steel_tumbler": dict(lam=(2e-4, 8e-4), beta=1.2, hf=(6000, 9000), level=0.012, gamma=0.8, k_struct=25.0),
    "ceramic_mug":   dict(lam=(3e-4, 1e-3), beta=1.1, hf=(5000, 8000), level=0.015, gamma=0.8, k_struct=12.0),
    "plastic_lid":   dict(lam=(1e-4, 4e-4), beta=1.0, hf=(4000, 7000), level=0.020, gamma=0.8, k_struct=8.0),
    "wooden_table":  dict(lam=(5e-4, 2e-3), beta=0.9, hf=(3000, 6000), level=0.012, gamma=0.9, k_struct=8.0),
    "leather_case":  dict(lam=(3e-4, 1.2e-3), beta=1.0, hf=(2500, 5000), level=0.012, gamma=0.9, k_struct=0.4),
    "notebook":      dict(lam=(5e-5, 2.5e-4), beta=0.8, hf=(4000, 8000), level=0.012, gamma=0.9, k_struct=0.3),
    "plush_toy":     dict(lam=(3e-4, 1.5e-3), beta=0.9, hf=(3500, 7000), level=0.008, gamma=0.8, k_struct=0.2),
    "human_skin":    dict(lam=(4e-4, 1e-3), beta=1.6, hf=(500, 900),   level=0.04,  gamma=0.9, k_struct=0.3),
}

# Discrete texture events (channel B).  kind: 'creak' (stick-slip pulse train),
# 'tick' (Poisson clicks per travelled distance), 'fibre' (dense micro-clicks).
# Each is a list: a material may have several mechanisms with a probability of
# being active in a take.
_EVENTS: dict[str, list[dict[str, Any]]] = {
    "leather_case": [dict(kind="creak", prob=1.0, d_slip=(0.8e-3, 3e-3), res=(700.0, 1800.0),
                          q=(6.0, 14.0), level=(0.03, 0.1)),
                     # stitching seams / case edges
                     dict(kind="tick", prob=0.2, spacing=(3e-3, 1e-2), res=(1500.0, 3500.0),
                          q=(1.5, 3.0), level=(0.05, 0.15))],
    "notebook": [dict(kind="tick", prob=0.95, spacing=(1.5e-3, 6e-3), res=(2000.0, 4500.0),
                      q=(1.5, 3.0), level=(0.08, 0.3)),
                 dict(kind="creak", prob=0.2, d_slip=(1.5e-3, 4e-3), res=(600.0, 1400.0),
                      q=(4.0, 9.0), level=(0.02, 0.08))],
    "plush_toy": [dict(kind="fibre", prob=1.0, rate=(400.0, 2500.0), res=(3000.0, 7000.0),
                       q=(1.0, 2.0), level=(0.05, 0.15)),
                  dict(kind="creak", prob=0.35, d_slip=(1e-3, 3e-3), res=(700.0, 1800.0),
                       q=(4.0, 10.0), level=(0.02, 0.1)),
                  dict(kind="tick", prob=0.08, spacing=(2e-3, 8e-3), res=(1800.0, 4000.0),
                       q=(1.5, 3.0), level=(0.04, 0.15))],
    "human_skin": [dict(kind="creak", prob=0.35, d_slip=(2e-3, 6e-3), res=(150.0, 400.0),
                        q=(1.5, 3.0), level=(0.02, 0.06))],
}

_HOP = 256          # STFT hop (5.3 ms at 48 kHz)
_NFFT = 1024        # STFT frame
_CR = 64            # control-rate decimation: plan curves live at sr / 64
_V_REF = 0.05       # m/s, reference approach / sliding speed
_T_REF = 1.8e-3     # s, pad-only Hertz contact duration at _V_REF
_F_REF = 2.0        # N, pad-only peak force at _V_REF
_MODAL_GAIN = 200.0 # full-scale units per (N s) of impulse per unit modal amplitude
_SLAP_GAIN = 0.0008 # full-scale units per N of direct pad slap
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


@functools.lru_cache(maxsize=1)
def _window() -> np.ndarray:
    # sqrt-Hann (sine) analysis and synthesis windows: their product (Hann)
    # overlap-adds to a constant at hop N/4, so STFT -> ISTFT is transparent.
    return np.sin(np.pi * np.arange(_NFFT) / _NFFT)


def _n_frames(n: int) -> int:
    return 1 + (n + _HOP - 1) // _HOP


@functools.lru_cache(maxsize=8)
def _ola_norm(n_frames: int) -> np.ndarray:
    w2 = _window() ** 2
    acc = np.zeros((n_frames + 3, _HOP))
    blocks = w2.reshape(4, _HOP)
    for j in range(4):
        acc[j:j + n_frames] += blocks[j]
    return 1.0 / np.maximum(acc.ravel(), 1e-3)


def _stft(x: np.ndarray) -> np.ndarray:
    """Frames centred on samples 0, HOP, 2 HOP, ... (frames x bins)."""
    n = x.shape[0]
    nf = _n_frames(n)
    xp = np.zeros((nf - 1) * _HOP + _NFFT)
    xp[_NFFT // 2:_NFFT // 2 + n] = x
    frames = np.lib.stride_tricks.sliding_window_view(xp, _NFFT)[::_HOP][:nf]
    return np.fft.rfft(frames * _window(), axis=1)


def _istft(X: np.ndarray, n: int, frames_idx: np.ndarray | None = None,
           n_frames: int | None = None) -> np.ndarray:
    """Inverse of _stft.  With frames_idx, X holds only those frames (sparse)."""
    nf = X.shape[0] if frames_idx is None else int(n_frames)
    fr = np.fft.irfft(X, n=_NFFT, axis=1) * _window()
    acc = np.zeros((nf + 3, _HOP))
    for j in range(4):
        blk = fr[:, j * _HOP:(j + 1) * _HOP]
        if frames_idx is None:
            acc[j:j + nf] += blk
        else:
            acc[frames_idx + j] += blk   # indices unique within one j
    out = acc.ravel() * _ola_norm(nf)
    return out[_NFFT // 2:_NFFT // 2 + n]


def _unit_noise_stft(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    # Uniform real/imag parts (E|z|^2 = 1): ~5x cheaper than Gaussians and
    # indistinguishable after irfft + overlap-add (central limit theorem).
    u = rng.random(tuple(shape) + (2,), dtype=np.float32)
    u -= np.float32(0.5)
    u *= np.float32(math.sqrt(6.0))
    return u.view(np.complex64)[..., 0]


# A magnitude m per bin gives time-domain RMS m / sqrt(2 N) after _istft.
_NOISE_SCALE = math.sqrt(2.0 * _NFFT)


def _add_tones_stft(X: np.ndarray, freq: np.ndarray, amp: np.ndarray, phase: np.ndarray,
                    sr: int) -> None:
    """Add sum_j A_j sin(phi_j) (slowly varying f_j, A_j) in the STFT domain.

    freq, amp, phase: (tones, frames), phase at the frame centres.  A windowed
    sinusoid's spectrum is the window transform shifted to the tone frequency.
    For the sine window of length N the transform at an offset of nu bins is
    N e^{-i pi nu} 2 cos(pi nu) / (pi (1 - 4 nu^2)); with frames centred on the
    phase reference this leaves (-1)^k times a real kernel (plus the mirror
    image from the negative frequency).  Only +-8 bins around each tone are
    written (side lobes are below -50 dB there).
    """
    nb = X.shape[1]
    delta = freq * (_NFFT / sr)
    ks = np.floor(delta).astype(int)[..., None] + np.arange(-7, 9)

    def kern(nu: np.ndarray) -> np.ndarray:
        den = np.pi * (1.0 - 4.0 * nu * nu)
        small = np.abs(den) < 1e-6
        return np.where(small, 0.5, 2.0 * np.cos(np.pi * nu) / np.where(small, 1.0, den))

    coef = (amp * (_NFFT / 2.0))[..., None] * (1 - 2 * (ks & 1))
    ep = np.exp(1j * phase)[..., None]
    val = -1j * coef * (ep * kern(ks - delta[..., None]) - np.conj(ep) * kern(ks + delta[..., None]))
    ok = (ks >= 0) & (ks < nb)
    rows = np.broadcast_to(np.arange(X.shape[0])[:, None], ks.shape[1:])
    for j in range(ks.shape[0]):   # (frame, bin) pairs are unique within a tone
        o = ok[j]
        X[rows[o], ks[j][o]] += val[j][o]


def _loguniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def _smooth_random(rng: np.random.Generator, n: int, n_knots: int) -> np.ndarray:
    """Zero-mean, roughly unit-variance smooth random curve of length n."""
    knots = rng.standard_normal(n_knots + 2)
    xs = np.linspace(0, n - 1, n_knots + 2)
    curve = np.interp(np.arange(n), xs, knots)
    k = max(1, n // (2 * (n_knots + 1)))
    if k > 1:  # moving average removes the kinks of linear interpolation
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
    """Impulse response of a bank of damped sinusoids (each cut at -60 dB)."""
    lens = np.minimum((np.asarray(t60s) * sr).astype(int) + 1, max_len)
    ir = np.zeros(int(lens.max()))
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


def _poisson_times(rng: np.random.Generator, rate_c: np.ndarray, sr: int, n: int) -> np.ndarray:
    """Sample indices of a Poisson process with control-rate intensity (1/s)."""
    cnt = rng.poisson(np.clip(rate_c, 0.0, None) * (_CR / sr))
    idx = np.repeat(np.arange(rate_c.size), cnt) * _CR + rng.integers(0, _CR, int(cnt.sum()))
    return idx[idx < n]


def _periodic_times(rng: np.random.Generator, rate_c: np.ndarray, sr: int, n: int,
                    irregularity: float) -> np.ndarray:
    """Sample indices of a quasi-periodic process (one event per unit phase)."""
    r = np.clip(rate_c, 0.0, None) * (1.0 + irregularity * rng.standard_normal(rate_c.size))
    phase = np.concatenate([[0.0], np.cumsum(np.clip(r, 0.0, None)) * (_CR / sr)])[:-1]
    if phase[-1] < 1.0:
        return np.zeros(0, dtype=int)
    j = np.arange(1, int(phase[-1]) + 1)
    pos = np.interp(j, phase, np.arange(rate_c.size) * float(_CR))
    idx = pos.astype(int)
    return idx[idx < n]


def _as_json(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _as_json(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_as_json(v) for v in x]
    if isinstance(x, np.ndarray):
        return [_as_json(v) for v in x.tolist()]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(round(float(x), 6))
    return x


# ----------------------------------------------------------------------------
# Motion plan (control rate sr / _CR; frame f of the STFT is control index 4f)
# ----------------------------------------------------------------------------

@dataclass
class _Plan:
    n: int
    sr: int
    interaction: str
    force: np.ndarray                 # N
    speed: np.ndarray                 # m/s sliding speed
    contact: np.ndarray               # 0/1
    motor: np.ndarray                 # motor activity (joint speed) 0..~1.5
    load: np.ndarray                  # servo load (holding torque) 0..1
    impacts: list[dict[str, Any]]     # touch-downs
    intervals: list[tuple[int, int]]  # contact sample ranges
    params: dict[str, Any] = field(default_factory=dict)

    @property
    def frames(self) -> slice:
        return slice(0, None, _HOP // _CR)


def _add_bump(buf: np.ndarray, sr: int, center_s: float, width_s: float, amp: float) -> None:
    """Add a Gaussian bump (control rate), evaluated only within +-4 widths."""
    cr = sr / _CR
    w = max(width_s, 1e-3)
    a = max(0, int((center_s - 4 * w) * cr))
    b = min(buf.shape[0], int((center_s + 4 * w) * cr) + 1)
    if b > a:
        t = np.arange(a, b) / cr
        buf[a:b] += amp * np.exp(-0.5 * ((t - center_s) / w) ** 2)


def _plan_motion(interaction: str, n: int, sr: int, rng: np.random.Generator) -> _Plan:
    dur = n / sr
    cr = sr / _CR
    nc = 4 * ((n + _HOP - 1) // _HOP) + 1      # covers every STFT frame centre
    force = np.zeros(nc)
    speed = np.zeros(nc)
    contact = np.zeros(nc)
    motor = np.zeros(nc)
    load = np.zeros(nc)
    impacts: list[dict[str, Any]] = []
    intervals: list[tuple[int, int]] = []
    params: dict[str, Any] = {}
    tc = np.arange(nc) / cr
    m1 = min(dur, 1.0)

    def c_idx(sample: int) -> int:
        return int(round(sample / _CR))

    if interaction in ("tap", "knock"):
        knock = interaction == "knock"
        # One impact per slot so that they are spread over the take.
        rate = rng.uniform(1.6, 2.5)
        n_ev = max(1, int(round(dur * rate)))
        lo, hi = 0.08 * m1, dur - (0.12 if knock else 0.2) * m1
        edges = np.linspace(lo, hi, n_ev + 1)
        times, vels, durs, holds = [], [], [], []
        for k in range(n_ev):
            a, b = edges[k], edges[k + 1]
            t0 = rng.uniform(a + 0.1 * (b - a), b - 0.35 * (b - a))
            if knock:
                v = _loguniform(rng, 0.12, 0.35)
                d = rng.uniform(0.008, 0.03)          # bounces straight back
                f_hold = 0.0
            else:
                v = _loguniform(rng, 0.03, 0.1)
                d = rng.uniform(0.04, 0.16)           # rests lightly, then lifts
                f_hold = rng.uniform(0.2, 1.2)
            s0 = int(t0 * sr)
            s1 = min(n, s0 + max(2, int(d * sr)))
            times.append(t0); vels.append(v); durs.append(d); holds.append(f_hold)
            intervals.append((s0, s1))
            impacts.append(dict(sample=s0, v=v, release=s1))
            a_c, b_c = c_idx(s0), max(c_idx(s1), c_idx(s0) + 1)
            contact[a_c:b_c] = 1.0
            if knock:   # short, decaying press as the gripper rebounds
                seg = np.arange(b_c - a_c) / cr
                force[a_c:b_c] = np.maximum(force[a_c:b_c], 4.0 * (v / 0.3) * np.exp(-seg / 0.004))
            else:
                force[a_c:b_c] = np.maximum(force[a_c:b_c], f_hold)
            # approach before / retreat after: joint motion
            w = 0.09 if knock else 0.14
            amp = (1.0 if knock else 0.55) * rng.uniform(0.8, 1.2)
            _add_bump(motor, sr, t0 - 1.3 * w, w, amp)
            _add_bump(motor, sr, s1 / sr + 1.3 * w, w, amp)
        params.update(n_events=n_ev, event_times_s=times, approach_speed_mps=vels,
                      contact_dur_s=durs, tap_hold_force_n=holds)
    elif interaction == "slow_press":
        n_cyc = 1 if rng.random() < 0.6 else 2
        span0, span1 = rng.uniform(0.08, 0.3) * m1, dur - rng.uniform(0.08, 0.3) * m1
        bounds = np.linspace(span0, span1, n_cyc + 1)
        cyc = []
        for k in range(n_cyc):
            gap = 0.0 if k == 0 else rng.uniform(0.08, 0.2)
            t_on, t_off = bounds[k] + gap, bounds[k + 1]
            L = t_off - t_on
            t_ramp = min(rng.uniform(0.3, 1.0), 0.4 * L)
            t_rel = min(rng.uniform(0.15, 0.45), 0.25 * L)
            f_hold = _loguniform(rng, 1.5, 12.0)
            v_app = _loguniform(rng, 0.004, 0.02)
            f_j = rng.uniform(6.0, 25.0)           # servo hold limit cycle
            jit = rng.uniform(0.01, 0.05)
            s_on, s_off = int(t_on * sr), min(n, int(t_off * sr))
            a_c, b_c = c_idx(s_on), c_idx(s_off)
            tt = tc[a_c:b_c] - t_on
            up = 0.5 - 0.5 * np.cos(np.pi * np.clip(tt / t_ramp, 0, 1))
            down = 0.5 - 0.5 * np.cos(np.pi * np.clip((L - tt) / t_rel, 0, 1))
            prof = f_hold * np.minimum(up, down)
            sq = np.sign(np.sin(2 * np.pi * f_j * tt + rng.uniform(0, 2 * np.pi)))
            prof *= 1.0 + jit * sq * (np.minimum(up, down) > 0.99)
            force[a_c:b_c] = prof
            contact[a_c:b_c] = 1.0
            intervals.append((s_on, s_off))
            impacts.append(dict(sample=s_on, v=v_app, release=s_off, press=True))
            _add_bump(motor, sr, t_on - 0.15, 0.12, 0.6)
            _add_bump(motor, sr, t_off + 0.15, 0.12, 0.6)
            motor[a_c:b_c] += 0.25 * np.clip(np.gradient(prof) * cr * t_ramp / f_hold, 0, 1.0)
            load[a_c:b_c] = prof / 12.0
            cyc.append(dict(t_on=t_on, t_off=t_off, ramp_s=t_ramp, release_s=t_rel,
                            hold_force_n=f_hold, approach_speed_mps=v_app,
                            jitter_hz=f_j, jitter_rel=jit))
        params.update(n_cycles=n_cyc, cycles=cyc)
    elif interaction == "drag":
        t_on = rng.uniform(0.08, 0.3) * m1
        t_off = dur - rng.uniform(0.08, 0.3) * m1
        s_on, s_off = int(t_on * sr), min(n, int(t_off * sr))
        a_c, b_c = c_idx(s_on), c_idx(s_off)
        L = b_c - a_c
        v0 = _loguniform(rng, 0.02, 0.2)
        f0 = _loguniform(rng, 0.8, 8.0)
        n_rev = int(rng.integers(0, 4))
        tt = np.arange(L) / cr
        Ls = L / cr
        # speed ramps at both ends and dips to zero at each direction reversal
        env = np.minimum(np.clip(tt / 0.15, 0, 1), np.clip((Ls - tt) / 0.15, 0, 1))
        rev_t = np.sort(rng.uniform(0.15 * Ls, 0.85 * Ls, n_rev)) if n_rev else np.zeros(0)
        for r in rev_t:
            env = env * (1.0 - np.exp(-0.5 * ((tt - r) / 0.06) ** 2))
        fluct = 1.0 + 0.25 * _smooth_random(rng, L, max(2, int(Ls * 3)))
        v = v0 * env * np.clip(fluct, 0.3, 2.0)
        fprof = f0 * np.clip(1.0 + 0.2 * _smooth_random(rng, L, max(2, int(Ls * 4))), 0.3, 2.0)
        fprof *= np.minimum(np.clip(tt / 0.05, 0, 1), np.clip((Ls - tt) / 0.05, 0, 1)) * 0.9 + 0.1
        speed[a_c:b_c] = v
        force[a_c:b_c] = fprof
        contact[a_c:b_c] = 1.0
        intervals.append((s_on, s_off))
        impacts.append(dict(sample=s_on, v=_loguniform(rng, 0.01, 0.05), release=s_off, press=True))
        _add_bump(motor, sr, t_on - 0.15, 0.12, 0.5)
        _add_bump(motor, sr, t_off + 0.15, 0.12, 0.5)
        motor[a_c:b_c] += 0.2 + 4.0 * v
        load[a_c:b_c] = fprof / 12.0
        params.update(speed_mps=v0, normal_force_n=f0, n_reversals=n_rev,
                      reversal_times_s=(rev_t + t_on).tolist(), t_on=t_on, t_off=t_off,
                      mean_speed_mps=float(v.mean()) if L else 0.0)
    else:  # pragma: no cover - validated by the caller
        raise ValueError(interaction)

    return _Plan(n=n, sr=sr, interaction=interaction, force=force, speed=speed,
                 contact=contact, motor=motor, load=load, impacts=impacts,
                 intervals=intervals, params=params)


# ----------------------------------------------------------------------------
# Object / contact sound
# ----------------------------------------------------------------------------

def _draw_modes(spec: dict[str, Any], rng: np.random.Generator) -> dict[str, Any]:
    fill = rng.uniform(*spec.get("fill", (0.92, 1.08)))   # size / fill level
    pos = rng.uniform(0.05, 0.95)                          # where the pad lands
    t60_mult = _loguniform(rng, 0.75, 1.35)                # grip / support damping
    # group weights / damping per impact-site variant (wooden table)
    variant, g_w, g_t = "", [1.0] * len(spec["groups"]), [1.0] * len(spec["groups"])
    if "variants" in spec:
        names = list(spec["variants"])
        probs = np.array([spec["variants"][k][0] for k in names])
        variant = names[int(rng.choice(len(names), p=probs / probs.sum()))]
        v = spec["variants"][variant][1]
        g_w = [rng.uniform(*v["panel_weight"]), rng.uniform(*v["local_weight"])]
        g_t = [1.0, rng.uniform(*v["local_t60_mult"])]
    freqs, t60s, amps = [], [], []
    for gi, g in enumerate(spec["groups"]):
        f0 = _loguniform(rng, *g["f0"]) * fill
        t60_0 = _loguniform(rng, *g["t60"]) * t60_mult * g_t[gi]
        g_gain = g["gain"] * g_w[gi]
        for k, r in enumerate(g["ratios"]):
            ratio = max(r * (1.0 + g["jitter"] * rng.standard_normal()), 0.2)
            f = f0 * ratio
            t60 = t60_0 * ratio ** (-g["p"]) * _loguniform(rng, 0.8, 1.25)
            # mode-shape factor at the landing point times a random coupling
            shape = 0.25 + 0.75 * abs(math.sin(math.pi * (k + 1) * pos + gi))
            a = g_gain * ratio ** g["slope"] * shape * _loguniform(rng, 0.5, 1.6)
            if g.get("doublet"):
                # imperfect axisymmetry splits shell modes into beating pairs
                split = _loguniform(rng, *g["doublet"])
                share = rng.uniform(0.3, 0.7)
                freqs += [f * (1 - split / 2), f * (1 + split / 2)]
                t60s += [t60, t60 * _loguniform(rng, 0.8, 1.25)]
                amps += [a * share, a * (1 - share)]
            else:
                freqs.append(f); t60s.append(t60); amps.append(a)
    return dict(freqs=np.array(freqs), t60s=np.array(t60s), amps=np.array(amps),
                fill=fill, landing_pos=pos, t60_mult=t60_mult, site=variant,
                group_weights=g_w)


_V_GRID = np.geomspace(5e-4, 1.0, 72)   # speed quantisation for texture spectra


def _texture_table(bins: np.ndarray, lam: float, beta: float, hf: float) -> np.ndarray:
    """Interface-noise amplitude spectra (speeds x bins) for _V_GRID."""
    fp = _V_GRID[:, None] / lam                       # texture peak f = v / lambda
    x = bins[None, :] / fp
    # bump at the texture peak with a power-law roll-off above it, plus a weak
    # broadband floor from sub-texture roughness
    shape = 2.0 * x / (1.0 + x * x) ** (0.5 + beta / 2.0)
    shape += 0.15 * (1.0 + (x / 4.0) ** 2) ** (-beta / 2.0)
    lp = 1.0 / np.sqrt(1.0 + (bins / hf) ** 4)         # material/pad HF loss
    hp = bins / np.sqrt(bins ** 2 + 40.0 ** 2)        # no DC
    return (shape * (lp * hp)[None, :]).astype(np.float32)


def _contact_sound(material: str, plan: _Plan, rng: np.random.Generator,
                   P: dict[str, Any]) -> tuple[np.ndarray, float]:
    """Object + interface vibration before the pad/air coupling; also g_air."""
    n, sr = plan.n, plan.sr
    cr = sr / _CR
    rigid = material in _RIGID
    spec = _RIGID[material] if rigid else _COMPLIANT[material]
    tex = _TEXTURE[material]
    inter = plan.interaction

    modes = _draw_modes(spec, rng)
    freqs, t60s, amps = modes["freqs"], modes["t60s"], modes["amps"]
    if inter == "tap":
        # the pad rests on the object for ~0.1 s: contact damping of the modes
        cd = rng.uniform(0.45, 0.8)
        t60s = t60s * cd
        P["contact_damping"] = cd
    P.update(mode_freqs_hz=freqs, mode_t60_s=t60s, mode_amps=amps, fill_factor=modes["fill"],
             landing_pos=modes["landing_pos"], group_weights=modes["group_weights"])
    if modes["site"]:
        P["impact_site"] = modes["site"]

    eA = np.zeros(n)   # structural force into the object (-> modal bank)
    eC = np.zeros(n)   # direct interface sound (-> pad only)
    k_obj = spec["k_obj"] * _loguniform(rng, 0.8, 1.25)
    k_pad = _loguniform(rng, 0.8, 1.25)      # foam batch / wear
    k_soft = _k_series(k_pad, k_obj)
    k_hard = _k_series(40.0 * k_pad, k_obj)  # pad bottomed out on its backing
    v_bottom = _loguniform(rng, 0.08, 0.16)  # approach speed that bottoms the pad
    P.update(k_obj=k_obj, k_pad=k_pad, v_bottom_mps=v_bottom)

    # --- touch-downs and impacts (Hertz) ---
    pulse_T = []
    for imp in plan.impacts:
        v = imp["v"]
        T, F = _hertz_params(k_soft, v)
        pulse_T.append(T)
        s0 = int(imp["sample"])
        p = _hertz_pulse(T, F, sr)
        _add_at(eA, s0, p)
        _add_at(eC, s0, _SLAP_GAIN * p)   # direct "slap" through the pad
        if v > v_bottom:
            # the rest of the kinetic energy goes through the stiff backing:
            # a short, hard pulse in the middle of the soft one
            frac = min((v - v_bottom) / v_bottom, 2.0)
            Th, Fh = _hertz_params(k_hard, v)
            Fh *= 0.3 * frac * (F / max(Fh, 1e-9)) ** 0.5
            _add_at(eA, s0 + int(0.45 * T * sr), _hertz_pulse(Th, Fh, sr))
        if not imp.get("press"):
            # lift-off: the foam's small adhesive "unstick"
            Tr = rng.uniform(0.002, 0.006)
            _add_at(eA, int(imp["release"]), -_hertz_pulse(Tr, 0.05 * F + 0.1, sr))
    P["hertz_pulse_ms"] = [1000 * t for t in pulse_T]

    fz = plan.force
    fmax = max(float(fz.max()), 1e-6)
    dF = np.gradient(fz)
    dF[np.abs(dF) > 0.01] = 0.0     # drop the servo-jitter steps: ramp rate only
    dF *= cr                        # N/s, control rate

    if inter == "slow_press":
        # foam cell buckling while the pad is being compressed: fine crackle
        idx = _poisson_times(rng, np.clip(dF, 0, None) * rng.uniform(15.0, 40.0), sr, n)
        np.add.at(eC, idx, 0.003 * rng.lognormal(0.0, 0.6, idx.size)
                  * rng.choice([-1.0, 1.0], idx.size))
        # hold-phase servo limit cycle: force steps smeared by the pad (~2 ms)
        step = np.diff(fz, prepend=0.0)
        st = np.nonzero(np.abs(step) > 0.02)[0]          # ramp steps are tiny
        ker = np.hanning(int(0.002 * sr) + 2)
        ker /= ker.sum()
        for i in st.tolist():
            _add_at(eA, i * _CR + int(rng.integers(0, _CR)), 100.0 * step[i] * ker)

    if material == "human_skin":
        # A living arm is never still: muscle sound (mechanomyogram, broadband
        # force noise modulated by the 8-12 Hz physiological tremor) enters
        # the tissue whenever the pad touches it; the soft-tissue body modes
        # (30-70 Hz) turn it into a low rumble.
        c_s = np.repeat(plan.contact, _CR)[:n]
        if c_s.any():
            f_tr = rng.uniform(8.0, 12.0)
            lvl = _loguniform(rng, 0.4, 1.2) * (1.0 + 0.15 * np.repeat(fz, _CR)[:n])
            t = np.arange(n) / sr
            mod = 1.0 + 0.6 * np.sin(2 * np.pi * f_tr * t + rng.uniform(0, 2 * np.pi))
            eA += lvl * c_s * mod * rng.standard_normal(n)
            P["mmg_tremor_hz"] = f_tr

    # --- friction / texture noise (STFT synthesis, only where active) ---
    fr = plan.frames
    c_fr, F_fr, v_fr = plan.contact[fr], fz[fr].copy(), plan.speed[fr].copy()
    nf = c_fr.size
    if inter == "slow_press":
        # micro-slip: the pad spreads laterally while the force changes
        v_fr = 0.004 * np.abs(dF[fr]) / fmax + 0.002 * (F_fr > 0.2)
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
        table = _texture_table(bins, lam, tex["beta"], hf)
        vi = np.clip(np.searchsorted(_V_GRID, v_fr[active]), 0, _V_GRID.size - 1)
        mag = table[vi] * (_NOISE_SCALE * level_fr[active, None]).astype(np.float32)
        fric = _istft(mag * _unit_noise_stft(rng, mag.shape), n, frames_idx=active, n_frames=nf)
        eC += fric
        eA += tex["k_struct"] * fric

    # --- stick-slip squeak on smooth rigid surfaces (drag): drives the modes ---
    if rigid and inter == "drag" and rng.random() < spec.get("squeak", 0.0):
        d_slip = _loguniform(rng, 1e-4, 6e-4)
        gate = _smooth_random(rng, plan.speed.size, 6) > rng.uniform(-0.3, 0.6)  # intermittent
        idx = _periodic_times(rng, plan.speed / d_slip * gate, sr, n, 0.05)
        np.add.at(eA, idx, 0.02 * fz[idx // _CR] * rng.lognormal(0.0, 0.3, idx.size))
        P.update(squeak_slip_m=d_slip, squeak_events=int(idx.size))

    # --- discrete texture events (compliant): creak, ticks, fibres ---
    events_used = []
    ev_bufs: list[tuple[np.ndarray, np.ndarray]] = []
    for ev in _EVENTS.get(material, []):
        if rng.random() >= ev["prob"]:
            continue
        level = _loguniform(rng, *ev["level"])
        res = _loguniform(rng, *ev["res"])
        q = rng.uniform(*ev["q"])
        if inter == "drag":
            vel = plan.speed.copy()
        elif inter == "slow_press":
            vel = 0.01 * np.abs(dF) / fmax + 0.0015 * (fz > 0.2)
        else:
            vel = np.zeros_like(plan.speed)
            for imp in plan.impacts:
                c0 = int(imp["sample"]) // _CR
                vel[c0:c0 + int(0.02 * cr) + 1] = 0.3 * imp["v"] + 0.01
        vel *= plan.contact
        buf = np.zeros(n)
        if ev["kind"] == "creak":
            # stick-slip: one slip per d of travel, slip size grows with load
            d = _loguniform(rng, *ev["d_slip"])
            idx = _periodic_times(rng, vel / d, sr, n, 0.15)
            np.add.at(buf, idx, level * (0.3 + fz[idx // _CR]) * rng.lognormal(0, 0.35, idx.size))
            extra = dict(d_slip_m=d)
        elif ev["kind"] == "tick":
            # page edges (or stray fibres) crossed at random positions
            sp = _loguniform(rng, *ev["spacing"])
            idx = _poisson_times(rng, vel / sp, sr, n)
            np.add.at(buf, idx, level * (0.3 + 0.3 * fz[idx // _CR])
                      * rng.lognormal(0, 0.5, idx.size) * rng.choice([-1.0, 1.0], idx.size))
            extra = dict(spacing_m=sp)
        else:
            # fibre snaps: dense micro-clicks whose rate grows with speed
            r = _loguniform(rng, *ev["rate"])
            idx = _poisson_times(rng, r * (vel / _V_REF) ** 0.7, sr, n)
            np.add.at(buf, idx, level * (0.2 + 0.2 * fz[idx // _CR])
                      * rng.lognormal(0, 0.6, idx.size) * rng.choice([-1.0, 1.0], idx.size))
            extra = dict(rate_hz=r)
        if idx.size:
            ev_bufs.append((buf, _resonator_ir(res, q, sr)))
        events_used.append(dict(kind=ev["kind"], level=level, res_hz=res, q=q,
                                events=int(idx.size), **extra))
    P["texture_events"] = events_used

    # --- object response: modal bank on A, event resonators; one inverse FFT ---
    # eA is a force (N) per sample: dividing by sr makes the convolution an
    # impulse (N s) response
    ir_A = _modal_ir(freqs, t60s, amps, sr, max_len=int(2.0 * sr)) * (spec["gain"] * _MODAL_GAIN / sr)
    L = _fast_len(n + max([ir_A.size] + [ir.size for _, ir in ev_bufs]))
    Yf = np.fft.rfft(eA, L) * np.fft.rfft(ir_A, L)
    for buf, ir in ev_bufs:
        Yf += np.fft.rfft(buf, L) * np.fft.rfft(ir, L)
    y = np.fft.irfft(Yf, L)[:n]
    y += eC
    return y, spec["g_air"]


# ----------------------------------------------------------------------------
# Microphone chain
# ----------------------------------------------------------------------------

@functools.lru_cache(maxsize=4)
def _ns_bands(sr: int, n_bands: int = 40) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mel-spaced bands of the suppressor: band start bins, and for every bin
    the lower neighbouring band centre and the interpolation fraction.

    Consumer noise suppressors work on ~20-40 critical-band-like bands; band
    gains are linearly interpolated back to FFT bins.
    """
    nbins = _NFFT // 2 + 1
    fmax = sr / 2.0
    mel_edges = np.linspace(0.0, 2595.0 * np.log10(1.0 + fmax / 700.0), n_bands + 1)
    f_edges = 700.0 * (10 ** (mel_edges / 2595.0) - 1.0)
    starts = np.unique(np.round(f_edges[:-1] / fmax * (nbins - 1)).astype(int))
    ends = np.r_[starts[1:], nbins]
    centers = 0.5 * (starts + ends - 1)
    b = np.arange(nbins)
    idx = np.clip(np.searchsorted(centers, b) - 1, 0, centers.size - 2)
    frac = np.clip((b - centers[idx]) / (centers[idx + 1] - centers[idx]), 0.0, 1.0)
    return starts, idx, frac.astype(np.float32)


def _noise_suppressor(X: np.ndarray, sr: int) -> np.ndarray:
    """Per-frame, per-bin gains of a minimum-statistics downward expander."""
    nf = X.shape[0]
    starts, idx, frac = _ns_bands(sr)
    Pw = X.real * X.real + X.imag * X.imag
    Pb = np.add.reduceat(Pw, starts, axis=1).astype(np.float64) / np.diff(np.r_[starts, Pw.shape[1]])
    # ~20 ms smoothing (causal FIR)
    k = 4
    cc = np.cumsum(np.concatenate([np.repeat(Pb[:1], k, axis=0), Pb]), axis=0)
    Ps = (cc[k:] - cc[:-k]) / k
    # causal minimum statistics: 24-frame (128 ms) block minima tracked over
    # the last 8 blocks (~1 s), times a bias compensation factor
    B = 24
    nb = (nf + B - 1) // B
    pad = nb * B - nf
    Pm = np.concatenate([Ps, np.repeat(Ps[-1:], pad, axis=0)]).reshape(nb, B, -1).min(axis=1)
    floor = np.empty_like(Pm)
    for i in range(nb):
        floor[i] = Pm[max(0, i - 7):i + 1].min(axis=0)
    floor = np.repeat(floor, B, axis=0)[:nf] * 2.5
    # expander: fully open 6 dB above the floor; below, the gain falls with an
    # amplitude slope of 1.5 (1:2.5 expansion), at most -20 dB
    thr = 4.0
    g_db = np.clip(15.0 * np.log10((Ps + 1e-20) / (thr * floor + 1e-20)), -20.0, 0.0)
    # release at a constant 3 dB per frame (peak-hold trick: no Python loop),
    # then a 3-frame attack smoothing that lags the opening by ~10 ms
    r = 3.0
    ramp = r * np.arange(nf)[:, None]
    held = np.maximum.accumulate(g_db + ramp, axis=0) - ramp
    att = held.copy()
    att[1:] = 0.5 * held[1:] + 0.5 * held[:-1]
    att[2:] = 0.6 * att[2:] + 0.4 * held[:-2]
    gb = (10.0 ** (att / 20.0)).astype(np.float32)
    lo = gb[:, idx]
    return lo + (gb[:, idx + 1] - lo) * frac


def _mic_chain(y: np.ndarray | None, g_air: float, plan: _Plan, rng: np.random.Generator,
               P: dict[str, Any]) -> np.ndarray:
    n, sr = plan.n, plan.sr
    fr = plan.frames
    bins = np.fft.rfftfreq(_NFFT, 1.0 / sr)
    c_fr = plan.contact[fr]
    F_fr = plan.force[fr]
    nf = c_fr.size

    # --- pad (structure-borne) and air paths ---
    fc0 = _loguniform(rng, 1200.0, 2500.0)
    F0 = rng.uniform(1.0, 3.0)
    if y is not None:
        Y = _stft(y).astype(np.complex64)
        X = Y * np.float32(g_air)
        # compressed foam is stiffer: the compliance low-pass opens with force.
        # The foam touches progressively (~5 ms).  Low-pass gains come from a
        # table over log(fc) (64 steps) instead of per-frame evaluation.
        cs = np.convolve(c_fr, np.ones(3) / 3, mode="same")
        cf = np.nonzero(cs > 0)[0]
        if cf.size:
            fc = fc0 * (1.0 + F_fr[cf] / F0) ** 0.6
            grid = np.geomspace(fc0, fc0 * 8.0, 64)
            r2 = (bins[None, :] / grid[:, None]) ** 2
            table = (1.0 / np.sqrt(1.0 + r2 * r2)).astype(np.float32)
            q = np.clip(np.searchsorted(grid, fc), 0, 63)
            X[cf] += Y[cf] * (table[q] * cs[cf, None].astype(np.float32))
    else:
        X = np.zeros((nf, bins.size), dtype=np.complex64)

    # --- broadband noise: ambient (pink), motor/gears, capsule self noise ---
    m = np.minimum(plan.motor, 1.5)
    m_fr = m[fr]
    amb = _loguniform(rng, 0.0008, 0.002)
    mot = _loguniform(rng, 0.001, 0.003)
    self_n = 0.00025
    f = np.maximum(bins, 20.0)
    pink = (1000.0 / f) ** 0.5 * (f / np.sqrt(f ** 2 + 60.0 ** 2))
    mot_shape = 1.0 / np.sqrt(1.0 + ((f - 1500.0) / 1500.0) ** 2) / np.sqrt(1 + (f / 6000.0) ** 2)
    occl = 1.0 - 0.5 * c_fr   # the pad pressed on a surface occludes room noise
    a1 = ((amb * occl)[:, None] * pink[None, :]).astype(np.float32)
    a2 = ((mot * m_fr)[:, None] * mot_shape[None, :]).astype(np.float32)
    a1 *= a1
    a2 *= a2
    a1 += a2
    a1 += np.float32(self_n ** 2)
    mag = np.sqrt(a1)
    mag *= np.float32(_NOISE_SCALE)
    X += mag * _unit_noise_stft(rng, X.shape)

    # --- tonal noise, written straight into the STFT (phase-coherent) ---
    cr = sr / _CR
    f_gear = rng.uniform(700.0, 1400.0)     # gear mesh at nominal joint speed
    f_pwm = rng.uniform(1800.0, 3200.0)     # servo PWM / holding-torque hum
    mains = 50.0 if rng.random() < 0.5 else 60.0
    whine_lvl = _loguniform(rng, 0.0003, 0.0012)
    pwm_lvl = _loguniform(rng, 0.0002, 0.0006)
    hum_lvl = _loguniform(rng, 0.0001, 0.0006)
    fg = f_gear * (0.3 + 0.7 * m)           # mesh frequency follows joint speed
    ph = (2 * np.pi / cr) * np.concatenate([[0.0], np.cumsum(fg)[:-1]])[fr] + rng.uniform(0, 6.28)
    tf = np.arange(nf) * (_HOP / sr)
    ones = np.ones(nf)
    pwm_amp = pwm_lvl * (0.2 + plan.load[fr] + 0.3 * np.minimum(m_fr, 1.0))
    # gear harmonics 1-3, PWM hum, mains 1st and 3rd harmonic
    freqs = np.stack([fg[fr], 2 * fg[fr], 3 * fg[fr], f_pwm * ones, mains * ones, 3 * mains * ones])
    amps = np.stack([whine_lvl * m_fr, 0.5 * whine_lvl * m_fr, 0.3 * whine_lvl * m_fr, pwm_amp,
                     hum_lvl * ones, 0.5 * hum_lvl * ones])
    phases = np.stack([ph, 2 * ph, 3 * ph, 2 * np.pi * f_pwm * tf, 2 * np.pi * mains * tf,
                       6 * np.pi * mains * tf])
    _add_tones_stft(X, freqs, amps, phases, sr)
    P.update(pad_fc0_hz=fc0, pad_F0_n=F0, gear_hz=f_gear, pwm_hz=f_pwm, mains_hz=mains,
             whine_level=whine_lvl, ambient_level=amb, motor_level=mot)

    # --- noise suppression ---
    x = _istft(X * _noise_suppressor(X, sr), n)

    # --- AGC (block RMS follower, 2:1 compression) + look-ahead limiter ---
    blk = int(0.01 * sr)
    nbk = (n + blk - 1) // blk
    xb = np.concatenate([x, np.zeros(nbk * blk - n)]).reshape(nbk, blk)
    rms = np.sqrt((xb ** 2).mean(axis=1) + 1e-12)
    peak = np.abs(xb).max(axis=1) + 1e-12
    lvl = float(rms[:10].mean())
    gdb = np.empty(nbk)
    for i, r in enumerate(rms.tolist()):
        lvl += (0.5 if r > lvl else 0.012) * (r - lvl)     # ~15 ms attack, ~0.8 s release
        gdb[i] = -10.0 * math.log10(max(lvl, 1e-9) / _AGC_TARGET)
    place = _loguniform(rng, 0.7, 1.4)  # mic placement / capsule sensitivity
    gains = 10 ** (np.clip(gdb, -6.0, 12.0) / 20) * place
    # the DSP buffers a block: gains never push this or the next block past FS
    lim = 0.98 / peak
    lim = np.minimum(lim, np.minimum(np.r_[lim[1:], lim[-1]], np.r_[lim[0], lim[:-1]]))
    gains = np.minimum(gains, lim)
    gs = np.interp(np.arange(n), (np.arange(nbk) + 0.5) * blk, gains)
    P.update(placement_gain=place, agc_mean_gain_db=float(20 * np.log10(gains.mean())))
    return np.clip(np.round(x * gs * 32767.0), -32768, 32767).astype(np.int16)


# ----------------------------------------------------------------------------
# Public API
# ----------------------------------------------------------------------------

def synthesize_take(material: str, interaction: str, rng: np.random.Generator, *,
                    sample_rate: int = 48000, duration_s: float = 4.0) -> SynthTake:
    """Synthesise one take of ``interaction`` on ``material``.

    Deterministic given the state of ``rng`` (which it advances).  For
    ``blank`` the robot performs the interaction's motion in the air.
    """
    if material not in MATERIALS:
        raise ValueError(f"unknown material {material!r}; expected one of {MATERIALS}")
    if interaction not in INTERACTIONS:
        raise ValueError(f"unknown interaction {interaction!r}; expected one of {INTERACTIONS}")
    if sample_rate < 16000:
        raise ValueError("sample_rate must be >= 16000")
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
        plan.load *= 0.3   # no reaction force: the servos are barely loaded
    else:
        y, g_air = _contact_sound(material, plan, rng, P)
        intervals = [(int(a), int(b)) for a, b in plan.intervals]
    pcm = _mic_chain(y, g_air, plan, rng, P)
    return SynthTake(pcm=pcm.reshape(-1, 1), sample_rate=sample_rate,
                     contact_intervals=intervals, params=_as_json(P),
                     material=material, interaction=interaction)
