"""``synthesize_take``: one take of an interaction on a material, as int16 audio plus ground truth."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..pin_mic import SAMPLE_RATE
from .contact import contact_sound
from .dsp import NFFT
from .mic_chain import mic_chain
from .plan import plan_motion
from .tables import INTERACTIONS, MATERIALS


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


def _as_json(x: Any) -> Any:
    """Drawn parameters as plain JSON values (numpy scalars and arrays converted, floats to 6 decimals)."""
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


def synthesize_take(material: str, interaction: str, rng: np.random.Generator, *,
                    sample_rate: int = SAMPLE_RATE, duration_s: float = 4.0,
                    mains_hz: float | None = None) -> SynthTake:
    """Synthesise one take of ``interaction`` on ``material``.

    Deterministic given the state of ``rng`` (which it advances).  For
    ``blank`` the robot performs the interaction's motion in the air.
    ``mains_hz``: the mains frequency of the lab (one per dataset); None draws it per take.
    """
    if material not in MATERIALS:
        raise ValueError(f"unknown material {material!r}; expected one of {MATERIALS}")
    if interaction not in INTERACTIONS:
        raise ValueError(f"unknown interaction {interaction!r}; expected one of {INTERACTIONS}")
    if sample_rate < 16000:
        raise ValueError("sample_rate must be >= 16000")
    n = int(round(duration_s * sample_rate))
    if n < 4 * NFFT:
        raise ValueError("duration_s too short")

    plan = plan_motion(interaction, n, sample_rate, rng)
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
        y, g_air = contact_sound(material, plan, rng, P)
        intervals = [(int(a), int(b)) for a, b in plan.intervals]
    pcm = mic_chain(y, g_air, plan, rng, P, mains_hz)
    return SynthTake(pcm=pcm.reshape(-1, 1), sample_rate=sample_rate,
                     contact_intervals=intervals, params=_as_json(P),
                     material=material, interaction=interaction)
