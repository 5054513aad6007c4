"""The gripper's contact with the cap: squeeze, grip force, slip and crush (the physics the sound follows).

The gripper servo is position controlled through a compliant foam pad: closing on the cap to a
setpoint ``w_set`` (mm of jaw spacing) below its diameter ``D`` compresses pad and cap, two springs in
series with the servo's own stiffness ``JAW_K_N_MM``. At rest the jaws stand at

    w = (JAW_K * w_set + k * D) / (JAW_K + k),   force F = k * (D - w) <= JAW_F_MAX_N

(``k``: the episode's cap + pad stiffness). The squeeze ``D - w`` and the force decide the grasp:

* **crush**: a squeeze past the cap's buckling depth, or a force past its ejection force, pops the cap
  out of the jaws (soft caps buckle, stiff ones squirt out);
* **slip**: a held, lifted cap needs ``F >= need``; ``need`` is the cap's hold force times its load:
  ``(1 + |a| / g)`` for the acceleration and ``(1 + TILT_LOAD * sin(tilt))`` as the cap tilts (its
  weight and the sliding screw shear the pads). Below it the cap slips out (a drop); within
  ``SLIP_MARGIN`` of it the cap creeps in the pads once per phase (a micro-slip, heard, not dropped).

So the right setpoint depends on ``D`` and ``k``, neither of which the camera resolves.
"""
from __future__ import annotations

import math

from .world import CapProperties

JAW_K_N_MM = 2.0      # servo + linkage stiffness toward its setpoint (N per mm of jaw spacing)
JAW_F_MAX_N = 8.0     # the gripper servo's stall force at the jaws
TILT_LOAD = 0.8       # extra load at 90 deg of tilt, as a share of the hanging load
SLIP_MARGIN = 1.2     # force / need below which a held cap creeps in the pads


def jaw_width(cap: CapProperties, w_set: float) -> tuple[float, float]:
    """Jaw spacing (mm) and grip force (N) at rest for servo setpoint ``w_set`` (mm), the cap between the jaws."""
    d, k = cap.diameter_mm, cap.stiffness_n_mm
    if w_set >= d:
        return float(w_set), 0.0
    w = (JAW_K_N_MM * w_set + k * d) / (JAW_K_N_MM + k)
    f = k * (d - w)
    if f > JAW_F_MAX_N:
        f = JAW_F_MAX_N
        w = d - f / k
    return float(w), float(f)


def crushed(cap: CapProperties, width_mm: float, force_n: float) -> str | None:
    """"buckled" / "ejected" when this squeeze or force pops the cap out, else None."""
    if cap.diameter_mm - width_mm > cap.buckle_mm:
        return "buckled"
    if force_n > cap.eject_n:
        return "ejected"
    return None


def hold_need(cap: CapProperties, accel_m_s2: float, tilt_deg: float) -> float:
    """Grip force (N) the lifted cap needs at acceleration ``accel_m_s2`` and tilt ``tilt_deg``."""
    tilt = math.radians(min(max(tilt_deg, 0.0), 90.0))
    return cap.hold_n * (1.0 + accel_m_s2 / 9.81) * (1.0 + TILT_LOAD * math.sin(tilt))
