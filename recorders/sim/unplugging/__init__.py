"""Simulated unplugging task (the paper's task iii): pull a tightly seated connector out by the release sound.

The sound-sorting arm (a kinematic SO-101-like 6-joint arm, the same camera, the same pin mic in the
gripper) stands before a socket block; a connector's plug is seated in it horizontally. The robot grasps
the plug and pulls it toward itself. The pull rises through the foam pads as the arm moves on; the plug's
contacts creep in the socket with a rising scrape and, when the pull reaches the socket's holding force,
leave their detent with a click and the plug comes free. The holding force is the condition ("tight"
18-50 N or "loose" 3-15 N) and varies within each: the picture does not show it, so when the plug will
come free is heard, not seen. A policy that pulls on past the release yanks the plug (fails); one that
stops before it leaves the plug seated (gave up, fails). Success: the plug free, held and lifted clear.

One idea per module:

* ``world``: the socket, the plug and its holding force (the arm and its kinematics: ``..sound_sorting.world``)
* ``connector``: ``Connector``: grasp, the pull's force, release, yank, gave up, drop
* ``sounds``: ``ConnectorSounds``: the rising scrape, the release click, yank and drop sounds
* ``render``: ``UnplugRenderer``: the sound-sorting camera and arm with the socket and the plug
* ``env``: ``UnpluggingSim``: reset / step / observation / outcome / success
* ``expert``: ``UnplugExpert`` (listen / fixed / informed), ``click_score``, ``scripted_demo``
* ``rig``: ``UnpluggingRig``, ``ExpertSource``, ``run_rollouts``, ``record_demonstrations``: the simulator
  behind the recording session (``miccheck record|rollout --sim unplugging``, ``eval act --sim unplugging``)
* ``demos``: ``write_demonstrations`` (``miccheck synth unplugging``)

Randomness: ``UnpluggingSim(seed, condition)`` splits ``seed`` into five independent streams (scene,
pixels, mic, connector, room); the condition only scales the scene's holding-force draw, so both
conditions of one scene look the same and share every sound but the connector's. Only numpy and OpenCV.
"""
from __future__ import annotations

from .connector import Connector
from .demos import write_demonstrations
from .env import UnpluggingSim
from .expert import CLICK_THRESHOLD, PULL_SPEED, UnplugExpert, click_score, scripted_demo
from .world import CONDITIONS, HOLD_N, LABELS_BASE, YANK_TRAVEL, hold_force

# Which simulator a recorded result was measured on (result files carry it).
SIMULATOR_VERSION = 1

__all__ = ["SIMULATOR_VERSION", "CONDITIONS", "HOLD_N", "LABELS_BASE", "YANK_TRAVEL", "CLICK_THRESHOLD", "PULL_SPEED",
           "Connector", "UnpluggingSim", "UnplugExpert", "click_score", "hold_force", "scripted_demo",
           "write_demonstrations"]
