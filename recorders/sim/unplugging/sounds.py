"""The connector's sounds at the pin mic: the rising scrape of a pull, the release click, a yank, a drop.

The rest of what the mic hears is the sound-sorting gripper mic (``..sound_sorting.acoustics.GripperMic``:
noise floor, servo and gear noise following the motion, backlash ticks, jaw creaks, the hold hum, the
grasp click) and the room (``..sound_sorting.room.RoomSounds``). Everything here draws from the episode's
connector stream, never the mic's or the room's, so two conditions of one scene share every other sound
sample for sample until the arms move differently.

Levels (peaks in dBFS before the mic gain; "per episode" draws from the connector stream):

=================  =============  ==================================================================
sound              level (dBFS)   what and why
=================  =============  ==================================================================
friction scrape    -50 .. -30     the plug's contacts creeping in the socket while the pull force
                                  rises: stick-slip bursts (1.2-3 kHz, 2-10 ms) at up to 40 /s and a
                                  faint friction hiss, both growing with force / holding force, so
                                  the scrape rises toward the release and stops when the force does
release click      -26 .. -10     the contacts leaving their detent: 2.5-5 kHz modes, 3-6 ms decay
yank               about -12      the cable whipping taut (140-900 Hz thwack) through the jaws
plug landing       -45 .. -30     a yanked or dropped plug on the table, through the air
jaws opening       about -26      the jaws leaving the plug
=================  =============  ==================================================================
"""
from __future__ import annotations

import numpy as np

from ..sound_sorting.acoustics import AIR_COUPLING, GripperMic

_BURST_LEN = 2048        # samples per synthesised scrape burst (43 ms at 48 kHz)
SCRAPE_RATE = 40.0       # stick-slip bursts per second at the release force


def _loguniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))


class ConnectorSounds:
    """One episode's connector sounds. ``rng``: the connector stream; ``mic``: the gripper mic (its
    ``modal`` synthesis and its clock; nothing is drawn from its stream)."""

    def __init__(self, rng: np.random.Generator, mic: GripperMic):
        self.rng, self.mic, self.sr = rng, mic, mic.sr
        self.scrape_level = _loguniform(rng, 0.003, 0.03)    # -50 .. -30 dBFS burst peaks at the release
        self.scrape_hz = rng.uniform(1200.0, 3000.0)
        self.click_level = _loguniform(rng, 0.05, 0.32)      # -26 .. -10 dBFS
        self.click_hz = rng.uniform(2500.0, 5000.0)
        self.click_decay = rng.uniform(0.003, 0.006)
        self._t = np.arange(_BURST_LEN) / self.sr

    def burst(self, amplitude: float) -> np.ndarray:
        """One stick-slip burst: a few ms of noise through a resonance near ``scrape_hz``."""
        rng = self.rng
        n = int(rng.uniform(0.002, 0.010) * self.sr)
        f0 = self.scrape_hz * rng.uniform(0.8, 1.2)
        ring = np.sin(2 * np.pi * f0 * self._t + rng.uniform(0, 2 * np.pi)) * np.exp(-self._t / 0.003)
        y = np.convolve(rng.standard_normal(n) * np.hanning(n), ring)[:_BURST_LEN]
        y[-64:] *= np.linspace(1.0, 0.0, 64)
        return y * amplitude / (np.max(np.abs(y)) + 1e-12)

    def scrape(self, n: int, ratio: float, rising: bool) -> tuple[np.ndarray, list[tuple[int, np.ndarray]]]:
        """A step of ``n`` samples of pulling at ``ratio`` = force / holding force (0..1); only a rising
        force creeps the contacts (``rising``). Returns (the hiss, float (n,); bursts as (offset, signal))."""
        if not rising or ratio <= 0.0:
            return np.zeros(n), []
        rng = self.rng
        r = min(ratio, 1.0)
        hiss = rng.standard_normal(n) * self.scrape_level * 0.08 * r
        bursts = []
        for _ in range(int(rng.poisson(SCRAPE_RATE * r ** 1.5 * n / self.sr))):
            bursts.append((int(rng.integers(0, n)), self.burst(self.scrape_level * (0.3 + 0.7 * r) * rng.uniform(0.5, 1.0))))
        return hiss, bursts

    def click(self) -> np.ndarray:
        """The release click (detent snap) at this episode's level."""
        f0, d = self.click_hz * self.rng.uniform(0.97, 1.03), self.click_decay
        return self.mic.modal(self.rng, [f0, 1.52 * f0, 2.3 * f0, 800.0], [d, 0.7 * d, 0.5 * d, 0.01],
                              [1.0, 0.6, 0.4, 0.3], self.click_level * self.rng.uniform(0.85, 1.15))

    def event_sound(self, kind: str, strength: float = 0.0) -> list[tuple[int, np.ndarray]]:
        """Transients of a connector event as (delay in samples, signal): ``yank``, ``plug_landed``
        (``strength``: its speed, m/s), ``jaws_open``."""
        rng, modal = self.rng, self.mic.modal
        if kind == "yank":
            return [(0, modal(rng, [140.0, 380.0, 900.0], [0.02, 0.012, 0.006], [1.0, 0.7, 0.4], 0.25 * rng.uniform(0.8, 1.2)))]
        if kind == "plug_landed":
            amp = min(1.0, 0.4 + strength) * AIR_COUPLING * 2.0 * rng.uniform(0.5, 1.2)
            return [(0, modal(rng, [350.0, 900.0, 2200.0], [0.015, 0.008, 0.004], [1.0, 0.6, 0.3], amp))]
        if kind == "jaws_open":
            return [(0, modal(rng, [1100.0, 2600.0], [0.004, 0.003], [1.0, 0.5], 0.05))]
        return []
