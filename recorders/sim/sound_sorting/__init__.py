"""Simulated sound-sorting task (the paper's task ii): sort a cap by whether it rattles.

A kinematic 6-joint arm shaped like the LeRobot SO-101 stands on a table with a
fixed camera behind, right of and above it. A cap lies on the table in front of the
robot; it hides a screw or it does not. The robot picks the cap, shakes it and
puts it in the LEFT bin if it rattled (screw inside) and in the RIGHT bin if it
did not. The screw is never visible and the shake looks the same either way:
**the rendering does not depend on the condition at all**, so only the pin
microphone clipped in the gripper tells the two conditions apart.

One idea per module:

* ``world``: joints, limits, geometry, ``forward_kinematics``, ``inverse_kinematics``, bins and surfaces
* ``render``: the camera (pinhole projection + cv2 drawing) and the episode's ``SceneRenderer``
* ``acoustics``: the pin mic in the gripper (noise floor, servo and gear noise that follows the motion,
  gripper creaks, cap contacts) and the screw, a point bouncing inside the cap whose wall impacts
  become metallic clicks, from loud to near the noise floor
* ``room``: ``RoomSounds``: knocks, clanks and bursts of the room at random times
* ``env``: ``SoundSortingSim``: reset / step / observation / outcome / success
* ``expert``: ``ScriptedExpert``, ``scripted_demo``: the demonstrator (and a listening expert)
* ``demos``: ``write_demonstrations``: expert episodes into a MicCheck dataset
* ``rig``: ``SoundSortingRig``, ``run_sound_sorting``, ``ExpertSource``: the simulator behind the
  recording session; closed-loop evaluation is a recorded rollout (``miccheck rollout``, ``eval act``)
* ``..media``: ``save_video``, ``frame_strip``: looking at rollouts

Frames and units
----------------
World frame: metres, origin at the robot base on the table top, +x forward
(away from the robot), +y to the robot's LEFT, +z up. The camera looks forward
over the robot's right shoulder, so the robot's left is also the image's left and
the "left" bin is on the left of the picture (the right bin is the nearer one).

Joints (degrees, gripper in percent), in ``JOINT_NAMES`` order:

* ``shoulder_pan``: azimuth of the arm plane, 0 = +x, positive turns left (+y).
* ``shoulder_lift``: upper-arm angle from vertical, positive leans forward.
* ``elbow_flex``: forearm angle relative to the upper arm, positive bends forward/down.
* ``wrist_flex``: gripper angle relative to the forearm, positive bends forward/down.
  The gripper points straight down when lift + elbow + wrist = 180.
* ``wrist_roll``: rotation of the gripper about its own axis (turns the jaws).
* ``gripper``: jaw opening, 0 = closed, 100 = fully open (70 mm between the jaws).

Randomness: ``SoundSortingSim(seed, ...)`` splits ``seed`` into independent
streams (scene, pixel noise, microphone, screw, room). Nothing the camera sees
and no sound but the rattle draws from a stream the screw touches, so two sims
with the same seed and the same actions render identical images whatever
``has_screw`` is, and their audio differs only near the screw's impacts.

Only numpy and OpenCV are used here.
"""
from __future__ import annotations

from ..media import frame_strip, save_video
from .demos import write_demonstrations
from .env import SoundSortingSim
from .expert import (
    SHAKE_AMPLITUDE_DEG,
    SHAKE_CYCLES,
    SHAKE_HZ,
    SHAKE_RISE_M_S,
    ScriptedExpert,
    scripted_demo,
)
from .world import (
    BASE_HEIGHT,
    BASE_RADIUS,
    BIN_CENTRES,
    BIN_FLOOR,
    BIN_SIZE,
    BIN_WALL,
    CAP_GRIP_OPENING,
    CAP_HEIGHT,
    CAP_RADIUS,
    CAP_START_X,
    CAP_START_Y,
    FLOOR_Z,
    FOREARM,
    GRASP_RADIUS,
    GRAVITY,
    HOME_POSE,
    JAW_MAX_SPACING,
    JOINT_LIMITS,
    JOINT_NAMES,
    LABELS_BASE,
    MAX_SPEED,
    PALM,
    RELEASE_MARGIN,
    SHOULDER_HEIGHT,
    TABLE_X,
    TABLE_Y,
    TOOL,
    UPPER_ARM,
    forward_kinematics,
    inverse_kinematics,
)

# Which acoustics a recorded result was measured on. 1: the clean world (the screw the only sound, up to
# d3e6c69); 2: condition-independent sounds (servo, gear, creaks, cap contacts, room), a range of screws
# and the 30 Hz mic high-pass. Result files carry it (benchmarks/reproduce_act_preset.py).
SIMULATOR_VERSION = 2

__all__ = [
    "SIMULATOR_VERSION",
    "JOINT_NAMES", "JOINT_LIMITS", "HOME_POSE", "LABELS_BASE",
    "forward_kinematics", "inverse_kinematics",
    "SoundSortingSim", "ScriptedExpert", "scripted_demo",
    "write_demonstrations",
    "save_video", "frame_strip",
]
