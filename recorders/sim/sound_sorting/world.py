"""The sound-sorting world: joints and their limits, the arm's kinematics, the table and the bins.

World frame: metres, origin at the robot base on the table top, +x forward (away from the robot), +y
to the robot's LEFT, +z up. Joints in degrees (gripper in percent), in ``JOINT_NAMES`` order; see the
package docstring for what each joint does.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

JOINT_NAMES = ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll", "gripper")

#: (lower, upper) per joint, deg (gripper: %). Targets outside are clipped, like servo limits.
JOINT_LIMITS = np.array([[-110, 110], [-100, 100], [-10, 170], [-60, 160], [-160, 160], [0, 100]], dtype=np.float64)

#: Servo speed limits per joint (deg/s, gripper %/s): an STS3215 runs about 300 deg/s unloaded.
MAX_SPEED = np.array([240.0, 240.0, 300.0, 330.0, 330.0, 400.0])

#: Rest pose: upper arm nearly upright, forearm forward, gripper pointing down, jaws half open.
HOME_POSE = np.array([0.0, -10.0, 100.0, 90.0, 0.0, 40.0])

SHOULDER_HEIGHT = 0.11   # shoulder-lift axis above the table
BASE_RADIUS = 0.045
BASE_HEIGHT = 0.05
UPPER_ARM = 0.116        # shoulder-lift axis -> elbow axis
FOREARM = 0.135          # elbow axis -> wrist-flex axis
PALM = 0.055             # wrist-flex axis -> where the jaws start
TOOL = 0.100             # wrist-flex axis -> tool point (between the jaw tips)
JAW_MAX_SPACING = 0.070  # distance between the jaws at gripper = 100 %

CAP_RADIUS = 0.017
CAP_HEIGHT = 0.022
#: Gripper opening (%) at which the jaws touch the cap: they cannot close further while holding it.
CAP_GRIP_OPENING = 100.0 * 2 * CAP_RADIUS / JAW_MAX_SPACING
RELEASE_MARGIN = 3.0     # % beyond CAP_GRIP_OPENING at which the jaws let go
GRASP_RADIUS = 0.014     # the tool point must be this close to the cap's centre to grasp it

TABLE_X = (-0.10, 0.40)
TABLE_Y = (-0.32, 0.32)
FLOOR_Z = -0.75          # below the table top: where a cap pushed off the table ends
BIN_CENTRES = {"left": (0.12, 0.165), "right": (0.12, -0.165)}
BIN_SIZE = (0.095, 0.085)  # outer (x, y) extent
BIN_WALL = 0.035           # wall height
BIN_FLOOR = 0.004          # the bin floor's thickness: a cap in a bin rests this high

CAP_START_X = (0.165, 0.210)  # where reset() places the cap (its centre)
CAP_START_Y = (-0.030, 0.030)

GRAVITY = 9.81

#: Labels every episode of this task carries (plus "condition").
LABELS_BASE = {"task": "sound_sorting", "object": "cap", "interaction": "shake"}


def forward_kinematics(q: Sequence[float]) -> dict[str, np.ndarray]:
    """Joint positions ``q`` (6,) in deg/% -> named world points (3,) in metres.

    Returns ``base_top``, ``shoulder``, ``elbow``, ``wrist``, ``palm``, ``tool``
    (the point between the jaw tips, where a grasped cap sits), ``jaw_base_a/b``,
    ``jaw_tip_a/b`` and the unit vectors ``tool_dir`` (palm -> tool) and ``spread``
    (jaw a -> jaw b direction, turned by wrist_roll).

    The pitch joints (lift, elbow, wrist) bend in the vertical plane at azimuth
    shoulder_pan; every angle is measured from vertical, so a link at absolute
    angle a points along (r, z) = (sin a, cos a).
    """
    pan, lift, elbow, wflex, roll = (math.radians(float(v)) for v in q[:5])
    grip = float(q[5])
    c, s = math.cos(pan), math.sin(pan)
    a1, a2 = lift, lift + elbow
    a3 = a2 + wflex
    er, ez = UPPER_ARM * math.sin(a1), SHOULDER_HEIGHT + UPPER_ARM * math.cos(a1)
    wr, wz = er + FOREARM * math.sin(a2), ez + FOREARM * math.cos(a2)
    tr, tz = math.sin(a3), math.cos(a3)

    def world(r: float, z: float) -> np.ndarray:
        return np.array([r * c, r * s, z])

    tool_dir = np.array([tr * c, tr * s, tz])
    lateral = np.array([-s, c, 0.0])                        # horizontal, normal to the arm plane
    in_plane = np.array([tz * c, tz * s, -tr])              # in the arm plane, normal to the tool
    spread = math.cos(roll) * lateral + math.sin(roll) * in_plane
    half = 0.5 * JAW_MAX_SPACING * min(max(grip, 0.0), 100.0) / 100.0
    palm = world(wr + PALM * tr, wz + PALM * tz)
    tool = world(wr + TOOL * tr, wz + TOOL * tz)
    return {
        "base_top": np.array([0.0, 0.0, BASE_HEIGHT]),
        "shoulder": np.array([0.0, 0.0, SHOULDER_HEIGHT]),
        "elbow": world(er, ez),
        "wrist": world(wr, wz),
        "palm": palm,
        "tool": tool,
        "jaw_base_a": palm - half * spread,
        "jaw_base_b": palm + half * spread,
        "jaw_tip_a": tool - half * spread,
        "jaw_tip_b": tool + half * spread,
        "tool_dir": tool_dir,
        "spread": spread,
    }


def inverse_kinematics(tool_xyz: Sequence[float], *, pitch_deg: float = 180.0, roll_deg: float = 0.0,
                       gripper: float = 50.0) -> np.ndarray:
    """Joint positions (6,) deg/% that put the tool point at ``tool_xyz`` (m).

    ``pitch_deg`` is the gripper's absolute angle from vertical (180 = pointing
    straight down). Elbow-up solution. Raises ``ValueError`` when out of reach.
    """
    x, y, z = (float(v) for v in tool_xyz)
    pan = math.atan2(y, x)
    r = math.hypot(x, y)
    p = math.radians(pitch_deg)
    # The wrist-flex axis lies TOOL behind the tool point along the gripper axis.
    wr, wz = r - TOOL * math.sin(p), z - TOOL * math.cos(p)
    dr, dz = wr, wz - SHOULDER_HEIGHT
    d2 = dr * dr + dz * dz
    cos_e = (d2 - UPPER_ARM ** 2 - FOREARM ** 2) / (2 * UPPER_ARM * FOREARM)
    if not -1.0 <= cos_e <= 1.0:
        raise ValueError(f"tool point {tool_xyz} is out of reach")
    elbow = math.acos(cos_e)  # > 0: bends forward, the elbow stays above the shoulder-wrist line
    beta = math.atan2(dr, dz)  # direction shoulder -> wrist, from vertical
    lift = beta - math.atan2(FOREARM * math.sin(elbow), UPPER_ARM + FOREARM * math.cos(elbow))
    wflex = p - lift - elbow
    q = np.degrees([pan, lift, elbow, wflex, 0.0, 0.0])
    q[4], q[5] = roll_deg, gripper
    return q


def bin_at(x: float, y: float) -> str | None:
    """Which bin's footprint contains (x, y), if any. A cap over a wall falls in (kept simple)."""
    for name, (bx, by) in BIN_CENTRES.items():
        if abs(x - bx) <= BIN_SIZE[0] / 2 and abs(y - by) <= BIN_SIZE[1] / 2:
            return name
    return None


def surface_z(x: float, y: float) -> float:
    """Height (m) of whatever a falling cap at (x, y) lands on: bin floor, table top or room floor."""
    if bin_at(x, y) is not None:
        return BIN_FLOOR
    if TABLE_X[0] <= x <= TABLE_X[1] and TABLE_Y[0] <= y <= TABLE_Y[1]:
        return 0.0
    return FLOOR_Z
