"""Signal helpers of the material synthesis: the STFT it works in, tones and noise written into it,
modal and resonator impulse responses, and small random curves.

Time bases: audio at ``sr``; the motion plan's curves at the control rate ``sr / CR``; STFT frames
every ``HOP`` samples (frame f is control index ``f * HOP // CR``).
"""
from __future__ import annotations

import functools
import math

import numpy as np

HOP = 256           # STFT hop (5.3 ms at 48 kHz)
NFFT = 1024         # STFT frame
CR = 64             # control-rate decimation: plan curves live at sr / 64


def fast_len(n: int) -> int:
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
def sine_window() -> np.ndarray:
    # sqrt-Hann (sine) analysis and synthesis windows: their product (Hann)
    # overlap-adds to a constant at hop N/4, so STFT -> ISTFT is transparent.
    return np.sin(np.pi * np.arange(NFFT) / NFFT)


def frame_count(n: int) -> int:
    return 1 + (n + HOP - 1) // HOP


@functools.lru_cache(maxsize=8)
def ola_norm(n_frames: int) -> np.ndarray:
    w2 = sine_window() ** 2
    acc = np.zeros((n_frames + 3, HOP))
    blocks = w2.reshape(4, HOP)
    for j in range(4):
        acc[j:j + n_frames] += blocks[j]
    return 1.0 / np.maximum(acc.ravel(), 1e-3)


def stft(x: np.ndarray) -> np.ndarray:
    """Frames centred on samples 0, HOP, 2 HOP, ... (frames x bins)."""
    n = x.shape[0]
    nf = frame_count(n)
    xp = np.zeros((nf - 1) * HOP + NFFT)
    xp[NFFT // 2:NFFT // 2 + n] = x
    frames = np.lib.stride_tricks.sliding_window_view(xp, NFFT)[::HOP][:nf]
    return np.fft.rfft(frames * sine_window(), axis=1)


def istft(X: np.ndarray, n: int, frames_idx: np.ndarray | None = None,
          n_frames: int | None = None) -> np.ndarray:
    """Inverse of stft.  With frames_idx, X holds only those frames (sparse)."""
    nf = X.shape[0] if frames_idx is None else int(n_frames)
    fr = np.fft.irfft(X, n=NFFT, axis=1) * sine_window()
    acc = np.zeros((nf + 3, HOP))
    for j in range(4):
        blk = fr[:, j * HOP:(j + 1) * HOP]
        if frames_idx is None:
            acc[j:j + nf] += blk
        else:
            acc[frames_idx + j] += blk   # indices unique within one j
    out = acc.ravel() * ola_norm(nf)
    return out[NFFT // 2:NFFT // 2 + n]


def unit_noise_stft(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    # Uniform real/imag parts (E|z|^2 = 1): ~5x cheaper than Gaussians and
    # indistinguishable after irfft + overlap-add (central limit theorem).
    u = rng.random(tuple(shape) + (2,), dtype=np.float32)
    u -= np.float32(0.5)
    u *= np.float32(math.sqrt(6.0))
    return u.view(np.complex64)[..., 0]


# A magnitude m per bin gives time-domain RMS m / sqrt(2 N) after istft.
NOISE_SCALE = math.sqrt(2.0 * NFFT)


def add_tones_stft(X: np.ndarray, freq: np.ndarray, amp: np.ndarray, phase: np.ndarray,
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
    delta = freq * (NFFT / sr)
    ks = np.floor(delta).astype(int)[..., None] + np.arange(-7, 9)

    def kern(nu: np.ndarray) -> np.ndarray:
        den = np.pi * (1.0 - 4.0 * nu * nu)
        small = np.abs(den) < 1e-6
        return np.where(small, 0.5, 2.0 * np.cos(np.pi * nu) / np.where(small, 1.0, den))

    coef = (amp * (NFFT / 2.0))[..., None] * (1 - 2 * (ks & 1))
    ep = np.exp(1j * phase)[..., None]
    val = -1j * coef * (ep * kern(ks - delta[..., None]) - np.conj(ep) * kern(ks + delta[..., None]))
    ok = (ks >= 0) & (ks < nb)
    rows = np.broadcast_to(np.arange(X.shape[0])[:, None], ks.shape[1:])
    for j in range(ks.shape[0]):   # (frame, bin) pairs are unique within a tone
        o = ok[j]
        X[rows[o], ks[j][o]] += val[j][o]


def loguniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def smooth_random(rng: np.random.Generator, n: int, n_knots: int) -> np.ndarray:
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


def add_at(buf: np.ndarray, start: int, pulse: np.ndarray) -> None:
    n = buf.shape[0]
    if start >= n or start + pulse.shape[0] <= 0:
        return
    a = max(0, start)
    b = min(n, start + pulse.shape[0])
    buf[a:b] += pulse[a - start:b - start]


def modal_ir(freqs, t60s, amps, sr: int, max_len: int) -> np.ndarray:
    """Impulse response of a bank of damped sinusoids (each cut at -60 dB)."""
    lens = np.minimum((np.asarray(t60s) * sr).astype(int) + 1, max_len)
    ir = np.zeros(int(lens.max()))
    for f, t60, a, Lk in zip(freqs, t60s, amps, lens):
        if f >= 0.48 * sr:
            continue
        t = np.arange(Lk)
        ir[:Lk] += a * np.exp(t * (-6.9078 / (t60 * sr))) * np.sin(t * (2 * np.pi * f / sr))
    return ir


def resonator_ir(f: float, q: float, sr: int) -> np.ndarray:
    """Unit-peak damped sinusoid with quality factor q (event resonator)."""
    tau = q / (np.pi * f)
    L = max(8, int(5 * tau * sr))
    t = np.arange(L)
    return np.exp(-t / (tau * sr)) * np.sin(2 * np.pi * f * t / sr)

