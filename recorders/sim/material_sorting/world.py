"""The material-sorting world: the sound-sorting arm, table and bins (``..sound_sorting.world``) with a
sticky-note pad where the cap was, and which bin each condition asks for.

World frame, joints and units are sound sorting's (metres; deg, gripper %). The pad is a mini sticky-note
pad, 34 mm square and 22 mm thick (about 250 sheets), bare paper or wrapped in clear plastic film. Its
width across the jaws and its height are the cap's (``CAP_RADIUS`` x 2, ``CAP_HEIGHT``), so the jaws
grasp, carry and let go of it exactly as they do the cap: ``SoundSortingSim``'s grasp, carry, release and
landing physics run unchanged, with ``sim.cap`` the pad's bottom centre.
"""
from __future__ import annotations

from ..sound_sorting.world import (  # noqa: F401  (re-exported: the task's world is sound sorting's)
    BIN_CENTRES,
    CAP_HEIGHT,
    CAP_RADIUS,
    HOME_POSE,
    JOINT_LIMITS,
    JOINT_NAMES,
    forward_kinematics,
    inverse_kinematics,
)

PAD_SIDE = 2 * CAP_RADIUS   # m: square footprint (the jaws close on two opposite sides)
# Where reset() places the pad's centre (m): a marked spot, +-7.5 mm x +-10 mm, inside the 14 mm grasp radius
# of its middle. Until 2026-12-18 it was sound sorting's 45 x 60 mm, over which ACT trained on 20
# demonstrations closed 16-22 mm (median) from pads on new scenes: the ablation measured localisation.
PAD_START_X = (0.180, 0.195)
PAD_START_Y = (-0.010, 0.010)
PAD_HEIGHT = CAP_HEIGHT     # m

CONDITIONS = ("film", "paper")
#: The bin each condition asks for: the paper's "plastic end" (film) is the left bin, its "normal end"
#: (bare paper) the right one.
CORRECT_BIN = {"film": "left", "paper": "right"}

#: Labels every episode of this task carries (plus "condition").
LABELS_BASE = {"task": "material_sorting", "object": "sticky_note_pad", "interaction": "drag"}

#: Normal force (N) of the held pad on the table: its weight plus the jaws' foam pressed down by
#: ``depth`` (m) below the table top, a linear spring up to ``MAX_PRESS_M``. The foam is soft (500 N/m):
#: the demonstrator pushes 3-5 mm past the touch (1.6-2.6 N), as a person pressing a pad onto a table
#: does. Until 2026-12-18 it was 1500 N/m pushed 0.5-2 mm, and ACT trained on 20 demonstrations held
#: the pad within a millimetre above the table on new scenes: 22 of 30 rollouts slid it less than 10 mm
#: pressed (the demonstrations 60 mm), so they never heard the face they were to sort by.
PAD_WEIGHT_N = 0.08
PRESS_N_PER_M = 500.0
MAX_PRESS_M = 0.008
EXPERT_PRESS = (0.003, 0.005)  # m: how far past the touch the demonstrator pushes (drawn per episode)


def press_force(depth_m: float) -> float:
    """Normal force (N) of a held pad whose unconstrained bottom would be ``depth_m`` below the table
    top (0 or less: resting lightly on it, weight only)."""
    return PAD_WEIGHT_N + PRESS_N_PER_M * min(max(depth_m, 0.0), MAX_PRESS_M)
