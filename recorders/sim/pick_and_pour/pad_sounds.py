"""What the pin mic hears of the foam pad and the cap: the contact sounds that follow the true contact state.

The microphone itself (noise floor, servo and gear noise following the motion, creaks under the held
cap's acceleration, hold hum) is the sound-sorting ``GripperMic``, the room is ``RoomSounds`` and the
screw's rattle is the sound-sorting ``Screw``; this module adds the sounds of the grasp, all drawn from
the microphone's stream. Levels (peaks or RMS before the per-episode mic gain, float full scale):

==============  =======================  =================================================
sound           level                    what and why
==============  =======================  =================================================
touch           0.02 .. 0.15 peak        the pads meeting the cap: louder for a faster
                                         closing and a stiffer cap (a dull thud when soft)
press           0.0045 F k^0.3 RMS          the foam pad and cap rim stick-slipping while the
                                         squeeze grows (F in N, k in N/mm; silent once the
                                         jaws stop),
                                         900-2600 Hz, with creaks on top
creep / slip    0.02 .. 0.06 peak        the cap sliding in the pads (a micro-slip, a drop)
crush           0.25 peak                the cap buckling or squirting out of the jaws
slide-out       0.3 * screw loudness     the screw scraping over the lip at the pour, 2-6 kHz
screw landing   air-coupled              a metallic clink in the container or on the table
==============  =======================  =================================================

The pad's own character (``PadSounds``: level +-3 dB, band) is drawn once per episode, before any
contact, so it is the same under both conditions.
"""
from __future__ import annotations

import numpy as np

from ..sound_sorting.acoustics import AIR_COUPLING, GripperMic

PRESS_RMS_PER_N = 0.0045   # press noise RMS per newton of grip force
PRESS_BAND_HZ = (900.0, 2600.0)
PRESS_STIFFNESS_EXP = 0.3  # a soft cap creaks more quietly per newton than a stiff one


class PadSounds:
    """The foam pad's sounds for ``mic`` (a ``GripperMic``): each method returns (delay, signal) pairs for
    ``mic.add``, or a whole step of samples (``press``)."""

    def __init__(self, mic: GripperMic):
        self.mic = mic
        rng = mic.rng
        self.level = float(10 ** (rng.uniform(-3.0, 3.0) / 20.0))
        self.band = (PRESS_BAND_HZ[0] * rng.uniform(0.9, 1.1), PRESS_BAND_HZ[1] * rng.uniform(0.9, 1.1))
        self._masks: dict[int, np.ndarray] = {}

    def _band(self, n: int) -> np.ndarray:
        if n not in self._masks:
            f = np.fft.rfftfreq(n, 1.0 / self.mic.sr)
            m = ((f >= self.band[0]) & (f <= self.band[1])).astype(np.float64)
            self._masks[n] = m / np.sqrt(max(m.mean(), 1e-9))  # unit RMS for unit white input
        return self._masks[n]

    def touch(self, speed_mm_s: float, stiffness_n_mm: float) -> list[tuple[int, np.ndarray]]:
        """The pads meeting the cap at closing speed ``speed_mm_s``."""
        amp = min(0.15, (0.02 + 0.0015 * speed_mm_s) * np.sqrt(stiffness_n_mm / 0.6)) * self.level
        f0 = 450.0 + 350.0 * stiffness_n_mm
        return [(0, self.mic.modal(self.mic.rng, [f0, 2.3 * f0, 5.1 * f0], [0.006, 0.003, 0.0015],
                                   [1.0, 0.5, 0.25], amp))]

    def press(self, n: int, force_n: float, rising: float, stiffness_n_mm: float) -> np.ndarray:
        """``n`` samples of the squeeze's stick-slip noise: RMS ``PRESS_RMS_PER_N * force_n``, times
        ``(stiffness / 1 N/mm) ** PRESS_STIFFNESS_EXP`` (a soft cap's plastic damps its own creak), scaled by
        how much the squeeze grows this step (``rising`` in 0..1; 0 once the jaws stand still)."""
        if force_n <= 0.0 or rising <= 0.0:
            return np.zeros(n)
        rng = self.mic.rng
        y = np.fft.irfft(np.fft.rfft(rng.standard_normal(n)) * self._band(n), n)
        return y * (PRESS_RMS_PER_N * force_n * min(rising, 1.0) * self.level * stiffness_n_mm ** PRESS_STIFFNESS_EXP)

    def creaks(self, n: int, force_n: float, rising: float) -> list[tuple[int, np.ndarray]]:
        """Creaks of the rim in the pad while the squeeze grows: more and louder for a harder squeeze."""
        rng = self.mic.rng
        lam = 0.08 * force_n * min(rising, 1.0)
        return [(int(rng.integers(0, n)), self.mic.creak(min(0.08, 0.006 * force_n) * rng.uniform(0.5, 1.2)))
                for _ in range(int(rng.poisson(lam)))]

    def slip(self, dropped: bool) -> list[tuple[int, np.ndarray]]:
        """The cap sliding in the pads: a scrape, longer when it slides all the way out."""
        rng, sr = self.mic.rng, self.mic.sr
        n = int(rng.uniform(0.03, 0.06 if not dropped else 0.12) * sr)
        y = np.fft.irfft(np.fft.rfft(rng.standard_normal(n)) * self._band(n), n) * np.hanning(n)
        return [(0, y * rng.uniform(0.02, 0.06) / (np.max(np.abs(y)) + 1e-12))]

    def crush(self) -> list[tuple[int, np.ndarray]]:
        """The cap buckling or squirting out of the jaws: a crack."""
        mic = self.mic
        return [(0, mic.modal(mic.rng, [650.0, 1500.0, 3300.0], [0.010, 0.006, 0.003], [1.0, 0.7, 0.4], 0.25))]

    def slide_out(self, loudness: float) -> list[tuple[int, np.ndarray]]:
        """The screw scraping over the lip as it leaves the cap (metal on plastic, 2-6 kHz)."""
        rng, sr = self.mic.rng, self.mic.sr
        n = int(rng.uniform(0.08, 0.15) * sr)
        f = np.fft.rfftfreq(n, 1.0 / sr)
        spec = np.fft.rfft(rng.standard_normal(n))
        spec[(f < 2000.0) | (f > 6000.0)] = 0.0
        y = np.fft.irfft(spec, n) * np.hanning(n)
        return [(0, y * min(0.3, 0.3 * loudness + 0.01) / (np.max(np.abs(y)) + 1e-12))]

    def screw_lands(self, loudness: float, ring_hz: float, speed: float) -> list[tuple[int, np.ndarray]]:
        """The screw landing (a clink and a smaller bounce), heard through the air."""
        mic, rng = self.mic, self.mic.rng
        amp = min(0.7, 0.6 * loudness * min(speed / 0.5, 2.0)) * AIR_COUPLING * 3.0
        modes = [ring_hz, 1.73 * ring_hz, 2.56 * ring_hz], [0.012, 0.008, 0.005], [1.0, 0.7, 0.5]
        return [(0, mic.modal(rng, *modes, amp)),
                (int(rng.uniform(0.02, 0.06) * mic.sr), mic.modal(rng, *modes, amp * rng.uniform(0.2, 0.4)))]
