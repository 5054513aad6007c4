"""Simulated material sorting (the paper's task iv): sort a sticky-note pad by the sound of dragging it.

Sound sorting's arm, table, bins, camera and microphone (``..sound_sorting``) with a mini sticky-note pad
where the cap was, bare paper or wrapped in clear plastic film. The robot grasps the pad, presses it onto
the table and slides it towards itself and back, then carries it to the LEFT bin (the paper's "plastic
end") if it squeaked like film and to the RIGHT bin ("normal end") if it rustled like paper. The film does
not show at 96x128: **the rendering does not depend on the condition**, so only the pin microphone tells
the two apart, and only while the pad slides.

One idea per module:

* ``world``: the pad's size (the cap's grasp geometry), the conditions and their bins, the press force
* ``render``: ``PadRenderer``: sound sorting's scene renderer with the pad drawn under the arm
* ``drag_sound``: ``DragSound``: the film's stick-slip squeak, paper's texture noise and fibre ticks
* ``env``: ``MaterialSortingSim``: ``SoundSortingSim`` with the pad, its renderer and its slide sound
* ``listen``: ``tonality``: what the listening expert hears (spectral peak prominence)
* ``expert``: ``PadExpert``, ``scripted_demo``: the demonstrator (and a listening expert)
* ``rig``: ``MaterialSortingRig``, ``run_rollouts``, ``record_demonstrations``, ``write_demonstrations``
  (``recorders.sim.tasks``' contract, ``--sim material-sorting``)

Condition-independent sounds are sound sorting's: the noise floor, servo and gear noise following the
motion, backlash ticks, jaw creaks under the held pad's acceleration, grasp and release clicks, the pad
pressed onto and lifted off the table, landing thuds, room knocks, clanks and bursts.
"""
from __future__ import annotations

from .env import MaterialSortingSim
from .expert import PadExpert, scripted_demo
from .listen import tonality
from .rig import MaterialSortingRig, PadExpertSource, record_demonstrations, run_rollouts, write_demonstrations
from .world import CONDITIONS, CORRECT_BIN, LABELS_BASE

# Which acoustics a recorded result was measured on (result files carry it).
SIMULATOR_VERSION = 1

__all__ = ["SIMULATOR_VERSION", "CONDITIONS", "CORRECT_BIN", "LABELS_BASE", "MaterialSortingSim", "PadExpert",
           "scripted_demo", "tonality", "MaterialSortingRig", "PadExpertSource", "record_demonstrations",
           "run_rollouts", "write_demonstrations"]
