"""How the listening expert tells film from paper: the tonality of what the mic heard while the pad slid.

The film's squeak is a tone (and its harmonics) that comes and goes; paper's texture is broadband. The
score is the largest spectral peak's prominence over its neighbourhood: a Welch power spectrum
(``NFFT``-sample Hann frames, half overlapping: 23 Hz bins at 48 kHz) in ``BAND``, each bin's log power
minus the median log power of the bins within ``HALF_WIDTH_HZ`` of it, and the largest of those, in
nepers of power (ln units; 2.3 is 10 dB). Broadband noise scores about 0.3-0.6 whatever its level; a tone
well above the floor scores several units. Below 700 Hz lie the servos' gear tones (which follow the
motion, in both conditions), so the band starts above them; gear backlash ticks, jaw creaks and room
clanks are short and ring in the band, and raise the score in both conditions.
"""
from __future__ import annotations

import numpy as np

NFFT = 2048
BAND = (700.0, 7000.0)
HALF_WIDTH_HZ = 400.0


def tonality(x: np.ndarray, sample_rate: int) -> float:
    """Tonality score (ln power units, see the module docstring) of float or int16 samples ``x`` (n,) or
    (n, 1); 0.0 when shorter than one frame."""
    x = np.asarray(x, dtype=np.float64).reshape(-1)
    if len(x) < NFFT:
        return 0.0
    frames = np.lib.stride_tricks.sliding_window_view(x, NFFT)[::NFFT // 2]
    power = np.mean(np.abs(np.fft.rfft(frames * np.hanning(NFFT), axis=1)) ** 2, axis=0)
    f = np.fft.rfftfreq(NFFT, 1.0 / sample_rate)
    log_p = np.log(power + 1e-30)
    half = max(1, int(round(HALF_WIDTH_HZ / (f[1] - f[0]))))
    padded = np.pad(log_p, half, mode="edge")
    background = np.median(np.lib.stride_tricks.sliding_window_view(padded, 2 * half + 1), axis=1)
    band = (f >= BAND[0]) & (f <= BAND[1])
    return float(np.max((log_p - background)[band]))
