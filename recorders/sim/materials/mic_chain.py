"""The pin microphone chain of a take: pad and air coupling, noise, noise suppression, high-pass, AGC, int16.

Step 4 of the package docstring. Works on the whole take in the STFT domain; the int16 full-scale
convention and the capsule/codec high-pass (2nd order, 30 Hz) are the ones both simulated mics share
(``recorders.sim.pin_mic``). The mains hum starts at a random phase in every take (a take starts at
no particular point of the mains cycle); its frequency (50 or 60 Hz) is one per dataset when the caller
passes ``mains_hz`` (``write_materials_dataset`` does), since one lab has one mains grid.
"""
from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np

from ..pin_mic import HighPass, to_int16
from .dsp import CR, HOP, NFFT, NOISE_SCALE, add_tones_stft, istft, loguniform, stft, unit_noise_stft
from .plan import Plan

AGC_TARGET = 0.05   # AGC reference RMS level (about -26 dBFS)


@functools.lru_cache(maxsize=4)
def ns_bands(sr: int, n_bands: int = 40) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mel-spaced bands of the suppressor: band start bins, and for every bin
    the lower neighbouring band centre and the interpolation fraction.

    Consumer noise suppressors work on ~20-40 critical-band-like bands; band
    gains are linearly interpolated back to FFT bins.
    """
    nbins = NFFT // 2 + 1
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


def noise_suppressor(X: np.ndarray, sr: int) -> np.ndarray:
    """Per-frame, per-bin gains of a minimum-statistics downward expander."""
    nf = X.shape[0]
    starts, idx, frac = ns_bands(sr)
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


def mic_chain(y: np.ndarray | None, g_air: float, plan: Plan, rng: np.random.Generator,
              P: dict[str, Any], mains_hz: float | None = None) -> np.ndarray:
    """What the pin mic records of vibration ``y`` (float (n,), None for blank): int16 (n,).

    ``g_air`` is the object's airborne share. Draws from ``rng`` in a fixed order (pad, broadband
    noise, tones, AGC placement) and records the drawn parameters in ``P``. ``mains_hz``: the
    dataset's mains frequency; None draws 50 or 60 Hz for this take.
    """
    n, sr = plan.n, plan.sr
    fc0 = loguniform(rng, 1200.0, 2500.0)
    F0 = rng.uniform(1.0, 3.0)
    X = _pad_and_air(y, g_air, plan, fc0, F0)
    amb, mot = _add_broadband_noise(X, plan, rng)
    tones = _add_tonal_noise(X, plan, rng, mains_hz)
    P.update(pad_fc0_hz=fc0, pad_F0_n=F0, **tones, ambient_level=amb, motor_level=mot)
    x = HighPass(sr).process(istft(X * noise_suppressor(X, sr), n))  # capsule vent + codec DC blocker
    gs, place, mean_gain_db = _agc(x, sr, rng)
    P.update(placement_gain=place, agc_mean_gain_db=mean_gain_db)
    return to_int16(x * gs)


def _pad_and_air(y: np.ndarray | None, g_air: float, plan: Plan, fc0: float, F0: float) -> np.ndarray:
    """STFT (frames, bins) complex64 of the vibration heard through the air and, in contact, the pad.

    The pad is a compliance low-pass of corner ``fc0 (1 + F / F0)^0.6`` (compressed foam is stiffer).
    """
    sr, fr = plan.sr, plan.frames
    bins = np.fft.rfftfreq(NFFT, 1.0 / sr)
    c_fr = plan.contact[fr]
    F_fr = plan.force[fr]
    if y is None:
        return np.zeros((c_fr.size, bins.size), dtype=np.complex64)
    Y = stft(y).astype(np.complex64)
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
    return X


def _add_broadband_noise(X: np.ndarray, plan: Plan, rng: np.random.Generator) -> tuple[float, float]:
    """Add ambient (pink, occluded in contact), motor/gear and capsule self noise to ``X``;
    returns the drawn ambient and motor levels."""
    fr = plan.frames
    bins = np.fft.rfftfreq(NFFT, 1.0 / plan.sr)
    c_fr = plan.contact[fr]
    m_fr = np.minimum(plan.motor, 1.5)[fr]
    amb = loguniform(rng, 0.0008, 0.002)
    mot = loguniform(rng, 0.001, 0.003)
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
    mag *= np.float32(NOISE_SCALE)
    X += mag * unit_noise_stft(rng, X.shape)
    return amb, mot


def _add_tonal_noise(X: np.ndarray, plan: Plan, rng: np.random.Generator,
                     mains_hz: float | None = None) -> dict[str, float]:
    """Write gear whine (harmonics 1-3 of a mesh frequency following joint speed), servo PWM hum and
    mains hum (1st and 3rd harmonic, random phase) straight into the STFT ``X`` (phase-coherent);
    returns the draws."""
    sr, fr = plan.sr, plan.frames
    nf = X.shape[0]
    m = np.minimum(plan.motor, 1.5)
    m_fr = m[fr]
    cr = sr / CR
    f_gear = rng.uniform(700.0, 1400.0)     # gear mesh at nominal joint speed
    f_pwm = rng.uniform(1800.0, 3200.0)     # servo PWM / holding-torque hum
    mains_draw = 50.0 if rng.random() < 0.5 else 60.0  # drawn either way: the later draws keep their order
    mains = float(mains_hz) if mains_hz is not None else mains_draw
    whine_lvl = loguniform(rng, 0.0003, 0.0012)
    pwm_lvl = loguniform(rng, 0.0002, 0.0006)
    hum_lvl = loguniform(rng, 0.0001, 0.0006)
    mains_phase = rng.uniform(0.0, 2 * np.pi)  # where in the mains cycle the take starts
    fg = f_gear * (0.3 + 0.7 * m)           # mesh frequency follows joint speed
    ph = (2 * np.pi / cr) * np.concatenate([[0.0], np.cumsum(fg)[:-1]])[fr] + rng.uniform(0, 6.28)
    tf = np.arange(nf) * (HOP / sr)
    ones = np.ones(nf)
    pwm_amp = pwm_lvl * (0.2 + plan.load[fr] + 0.3 * np.minimum(m_fr, 1.0))
    # gear harmonics 1-3, PWM hum, mains 1st and 3rd harmonic
    freqs = np.stack([fg[fr], 2 * fg[fr], 3 * fg[fr], f_pwm * ones, mains * ones, 3 * mains * ones])
    amps = np.stack([whine_lvl * m_fr, 0.5 * whine_lvl * m_fr, 0.3 * whine_lvl * m_fr, pwm_amp,
                     hum_lvl * ones, 0.5 * hum_lvl * ones])
    phases = np.stack([ph, 2 * ph, 3 * ph, 2 * np.pi * f_pwm * tf, 2 * np.pi * mains * tf + mains_phase,
                       6 * np.pi * mains * tf + 3 * mains_phase])
    add_tones_stft(X, freqs, amps, phases, sr)
    return dict(gear_hz=f_gear, pwm_hz=f_pwm, mains_hz=mains, mains_phase=mains_phase, whine_level=whine_lvl)


def _agc(x: np.ndarray, sr: int, rng: np.random.Generator) -> tuple[np.ndarray, float, float]:
    """The AGC's gain per sample (n,): a 10 ms block RMS follower driving a 2:1 compression (-6..+12 dB)
    times a random placement gain, capped by a one-block look-ahead limiter, interpolated between block
    centres. Returns (gains, placement gain, mean block gain in dB)."""
    n = x.shape[0]
    blk = int(0.01 * sr)
    nbk = (n + blk - 1) // blk
    xb = np.concatenate([x, np.zeros(nbk * blk - n)]).reshape(nbk, blk)
    rms = np.sqrt((xb ** 2).mean(axis=1) + 1e-12)
    peak = np.abs(xb).max(axis=1) + 1e-12
    lvl = float(rms[:10].mean())
    gdb = np.empty(nbk)
    for i, r in enumerate(rms.tolist()):
        lvl += (0.5 if r > lvl else 0.012) * (r - lvl)     # ~15 ms attack, ~0.8 s release
        gdb[i] = -10.0 * math.log10(max(lvl, 1e-9) / AGC_TARGET)
    place = loguniform(rng, 0.7, 1.4)  # mic placement / capsule sensitivity
    gains = 10 ** (np.clip(gdb, -6.0, 12.0) / 20) * place
    # the DSP buffers a block: gains never push this or the next block past FS
    lim = 0.98 / peak
    lim = np.minimum(lim, np.minimum(np.r_[lim[1:], lim[-1]], np.r_[lim[0], lim[:-1]]))
    gains = np.minimum(gains, lim)
    gs = np.interp(np.arange(n), (np.arange(nbk) + 0.5) * blk, gains)
    return gs, place, float(20 * np.log10(gains.mean()))
