"""The unplugging world: the socket block, the connector and its holding force, on the sound-sorting table.

The arm, its joints, limits and kinematics are the sound-sorting ones (``..sound_sorting.world``); this
module adds what lies on the table. World frame as there: metres, origin at the robot base on the table
top, +x forward, +y to the robot's left, +z up.

A socket block stands on the table in front of the robot, its socket facing the robot (-x). The
connector's plug sits in it horizontally, its body sticking out toward the robot; the gripper, pointing
down, grasps the body from above (the jaws close across it, along y) and pulls it out along -x
(``PULL_AXIS``). How hard the socket holds the plug is the task's condition (``HOLD_N``): it does not
show in the picture.
"""
from __future__ import annotations

import numpy as np

from ..sound_sorting.world import (  # noqa: F401  (re-exported: the unplugging arm is the sound-sorting one)
    GRAVITY,
    HOME_POSE,
    JAW_MAX_SPACING,
    JOINT_LIMITS,
    JOINT_NAMES,
    MAX_SPEED,
    forward_kinematics,
    inverse_kinematics,
)

# ------------------------------------------------------------------ the socket block (a box on the table)
SOCKET_SIZE = (0.040, 0.060, 0.045)   # (x depth, y width, z height), m
# The block's front face (the socket) x and the socket's centre y, drawn per scene: the block clamped at a
# marked spot, +-3 mm x +-6 mm (inside the 8 mm grasp radius of its middle; until 2026-12-18 20 x 50 mm,
# which made a 20-demonstration policy's grasp, not its listening, the thing measured).
SOCKET_X = (0.222, 0.228)
SOCKET_Y = (-0.006, 0.006)

# ------------------------------------------------------------------ the plug
PLUG_SIZE = (0.028, 0.016, 0.012)     # (length along x, width across the jaws, height), m
PLUG_Z = 0.022                        # height of the plug's axis above the table while seated
INSERTED = 0.008                      # how far the seated plug reaches into the socket
#: Gripper opening (%) at which the jaws touch the plug's sides: they cannot close further on it.
PLUG_GRIP_OPENING = 100.0 * PLUG_SIZE[1] / JAW_MAX_SPACING
RELEASE_MARGIN = 3.0                  # % beyond PLUG_GRIP_OPENING at which the jaws let go
GRASP_RADIUS = 0.008                  # the tool point must be this close to the grip point to grasp

#: Direction of a pull (unit, world): out of the socket, toward the robot.
PULL_AXIS = np.array([-1.0, 0.0, 0.0])

# ------------------------------------------------------------------ mechanics (``connector``)
PAD_STIFFNESS = 4000.0   # N/m: the foam pads and jaws between the tool point and a seated plug
GRIP_LIMIT_N = 65.0      # the jaws' friction on the plug: a harder pull slides them off it
SLIP_OFFSET = 0.006      # m: the tool moved this far across the pull axis from a seated plug slides off it
YANK_TRAVEL = 0.0025     # m: pulling on this far past the release point is a yank (the arm overshoots,
                         # the cable behind the socket whips taut and tears the plug from the jaws)
LIFT_CLEAR = 0.020       # m: a free plug held this far above its seated height is unplugged (success)

#: The holding force of each condition, N: scene draw u in [0, 1) gives ``lo + u (hi - lo)``, the same u
#: under both conditions (so a scene's twin under the other condition is the same socket, tighter or looser).
HOLD_N = {"tight": (18.0, 50.0), "loose": (3.0, 15.0)}
CONDITIONS = tuple(HOLD_N)
#: The golden ratio's fractional part: the step of the spread scene draws (``spread_hold_u``).
GOLDEN = (5 ** 0.5 - 1) / 2

#: Labels every episode of this task carries (plus "condition").
LABELS_BASE = {"task": "unplugging", "object": "connector", "interaction": "pull"}


def hold_force(condition: str, u: float) -> float:
    """Holding force (N) of a socket of ``condition`` at scene draw ``u`` in [0, 1)."""
    if condition not in HOLD_N:
        raise ValueError(f"condition must be one of {CONDITIONS}, not {condition!r}")
    lo, hi = HOLD_N[condition]
    return lo + float(u) * (hi - lo)


def spread_hold_u(seed: int, scene: int) -> float:
    """Scene ``scene``'s holding-force draw u in [0, 1) under spread scenes (``miccheck synth unplugging
    --spread-scenes``): ``frac(u0 + scene * GOLDEN)``, u0 from the seed. Any n consecutive scenes then lie
    near the n quantiles, one in each 1/n of the range give or take one, where n independent uniform
    draws leave gaps (ten demonstrations can miss the top fifth of the range); scenes skipped because a
    demonstration failed leave the rest spread."""
    u0 = float(np.random.default_rng([int(seed), 0x5EED]).uniform())
    return float((u0 + int(scene) * GOLDEN) % 1.0)


def seated_grip_point(socket_xy) -> np.ndarray:
    """Where the tool point grasps a seated plug (3,) m: the middle of the part outside the socket."""
    out = PLUG_SIZE[0] - INSERTED
    return np.array([float(socket_xy[0]) - out / 2, float(socket_xy[1]), PLUG_Z])


def plug_corners(grip: np.ndarray) -> np.ndarray:
    """(8, 3) corners of the plug's body whose grip point is ``grip`` (3,): bottom four, then top four."""
    out = PLUG_SIZE[0] - INSERTED
    x0, x1 = grip[0] - out / 2, grip[0] - out / 2 + PLUG_SIZE[0]   # front end (robot side), rear end
    hy, hz = PLUG_SIZE[1] / 2, PLUG_SIZE[2] / 2
    ys = (grip[1] - hy, grip[1] + hy)
    return np.array([[x, y, grip[2] + dz] for dz in (-hz, hz) for x, y in ((x0, ys[0]), (x1, ys[0]), (x1, ys[1]), (x0, ys[1]))])
