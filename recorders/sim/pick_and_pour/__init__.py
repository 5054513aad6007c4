"""Simulated pick-and-pour (the paper's task i): pick a deformable cap holding a screw, pour the screw out.

The robot picks a plastic cap from the table, lifts it, carries it over the target container (the left
bin) and tilts it until the screw slides out. The cap's diameter and stiffness vary per episode in ways
the 96x128 camera cannot resolve (the condition: a ``soft`` or a ``stiff`` cap), so the closing that
holds it securely differs from cap to cap: too little and it slips during the lift or the tilt, too much
and it buckles or squirts out of the jaws. The pin mic hears the true contact state (the pads' touch, a
press noise that grows with the grip force), so a grasp that listens can stop closing at firm contact;
one that only sees has to guess. Success: the screw in the container and the cap still held.

One idea per module; the arm, camera, microphone, room and screw are the sound-sorting simulator's
(``..sound_sorting``), imported, not copied:

* ``world``: the cap's hidden properties (``CapProperties``, ``draw_cap``), the target, jaw units
* ``grip``: the gripper's contact physics: squeeze, force, slip, crush
* ``pad_sounds``: ``PadSounds``: the sounds of the contact (touch, press, slip, crush, screw out and landing)
* ``render``: ``PourRenderer``: the sound-sorting scene with the cap at any tilt
* ``env``: ``PickAndPourSim``: the simulator (a ``SoundSortingSim`` with this task's cap, grip and sounds)
* ``expert``: ``PourExpert``, ``run_expert``: the demonstrator (listening, fixed or oracle closing)
* ``rig``: ``PickAndPourRig``, ``ExpertSource``, ``run_rollouts``, ``record_demonstrations``,
  ``write_demonstrations``: the task behind the recording session (``recorders.sim.tasks``: ``pick-and-pour``)
* ``grasp_table``: how far each arm closed, how hard it held, where it slipped (recorded rollouts)

Randomness: ``PickAndPourSim(seed, condition)`` uses the sound-sorting streams (scene, pixels, mic, screw,
room) plus one for the cap's condition-dependent properties, so both conditions of a scene look and
sound the same until the jaws touch the cap. Only numpy and OpenCV are used here.
"""
from __future__ import annotations

from .env import PickAndPourSim
from .expert import PourExpert, run_expert
from .world import CONDITIONS, CapProperties

__all__ = ["CONDITIONS", "CapProperties", "PickAndPourSim", "PourExpert", "run_expert"]
