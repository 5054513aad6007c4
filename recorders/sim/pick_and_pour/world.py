"""The pick-and-pour world: the cap (its hidden size and stiffness), the target container, the screw's pour.

The arm, its joints and kinematics, the table and the two containers are the sound-sorting world's
(``..sound_sorting.world``: metres, +x forward, +y left, +z up; joints in deg, gripper in %). Here the
LEFT bin is the target container the screw is poured into; the right one is only another container on
the table.

Per episode the cap differs in ways a 96x128 camera cannot resolve: its diameter ranges over
``CAP_DIAMETER_MM`` (+-3.5 mm: about +-0.7 px at the cap's distance, and the camera draws every cap at
the nominal size) and its stiffness (``CapProperties``) depends on the condition, soft or stiff, with
a spread inside each. What the grasp needs follows from both (``grip``).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..sound_sorting.world import JAW_MAX_SPACING

CONDITIONS = ("soft", "stiff")

#: Labels every episode of this task carries (plus "condition", "scene").
LABELS_BASE = {"task": "pick_and_pour", "object": "cap_with_screw", "interaction": "pick_and_pour"}

TARGET = "left"                      # the container the screw must end in (a ``BIN_CENTRES`` key)
CAP_DIAMETER_MM = (30.5, 37.5)       # outer diameter across the jaws; the camera draws 2 * CAP_RADIUS = 34 mm
# Where reset() places the cap's centre (m): a marked spot, as an operator lays the cap down for 20
# demonstrations, +-7.5 mm x +-10 mm (within the 14 mm grasp radius of its middle). Until 2026-12-18 it was
# 35 x 50 mm: with 20 demonstrations ACT then closed where the training caps had been (median 16-22 mm off
# on new scenes), so the ablation measured localisation, not what the sound of the grip is worth.
CAP_START_X = (0.180, 0.195)
CAP_START_Y = (-0.010, 0.010)

#: Per condition: stiffness of cap + foam pad across the jaws (N/mm), the squeeze (mm) at which the cap
#: buckles and pops out, and the force (N) at which it squirts out of the jaws.
STIFFNESS_N_MM = {"soft": (0.45, 0.70), "stiff": (1.10, 1.80)}
BUCKLE_MM = {"soft": (5.0, 6.0), "stiff": (3.6, 4.6)}
EJECT_N = {"soft": (5.5, 6.5), "stiff": (3.0, 3.8)}
#: Grip force (N) the cap needs hanging still in the jaws (its friction and weight with the screw).
HOLD_N = (0.60, 0.90)
#: Tilt (deg from upright) at which the screw slides over the lip and out.
POUR_TILT_DEG = (55.0, 75.0)


@dataclass(frozen=True)
class CapProperties:
    """One episode's cap: ``diameter_mm``, ``stiffness_n_mm``, ``buckle_mm``, ``eject_n``, ``hold_n``,
    ``pour_tilt_deg`` (see the module constants)."""

    condition: str
    diameter_mm: float
    stiffness_n_mm: float
    buckle_mm: float
    eject_n: float
    hold_n: float
    pour_tilt_deg: float

    def to_dict(self) -> dict:
        return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in asdict(self).items()}


def draw_cap(scene_rng: np.random.Generator, cap_rng: np.random.Generator, condition: str) -> CapProperties:
    """The episode's cap. The size comes from the scene stream (the same in both conditions); the cap
    stream makes the same draws whatever the condition (uniforms mapped into the condition's ranges),
    so only the condition changes the stiffness, buckling and ejection values."""
    if condition not in CONDITIONS:
        raise ValueError(f"condition must be one of {CONDITIONS}, not {condition!r}")
    d = float(scene_rng.uniform(*CAP_DIAMETER_MM))
    u = cap_rng.uniform(size=5)

    def pick(rng_range, x):
        lo, hi = rng_range
        return float(lo + (hi - lo) * x)
    return CapProperties(condition=condition, diameter_mm=d,
                         stiffness_n_mm=pick(STIFFNESS_N_MM[condition], u[0]),
                         buckle_mm=pick(BUCKLE_MM[condition], u[1]), eject_n=pick(EJECT_N[condition], u[2]),
                         hold_n=pick(HOLD_N, u[3]), pour_tilt_deg=pick(POUR_TILT_DEG, u[4]))


def width_to_pct(mm: float) -> float:
    """Jaw spacing (mm) -> gripper joint (%)."""
    return 100.0 * mm / (1000.0 * JAW_MAX_SPACING)


def pct_to_width(pct: float) -> float:
    """Gripper joint (%) -> jaw spacing (mm)."""
    return float(pct) * 1000.0 * JAW_MAX_SPACING / 100.0
