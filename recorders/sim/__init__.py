"""Simulated rigs: where simulated episodes come from.

* ``recorders.sim.sound_sorting``: the paper's task ii, a kinematic SO-101-like arm that sorts a cap
  by whether it rattles (environment, camera, pin mic, scripted expert, demonstrations).
* ``recorders.sim.materials``: the simulated material benchmark, synthesised contact sounds of the
  paper's 9 objects + blank under four interactions.
* ``recorders.sim.pin_mic``: what both simulated pin microphones share (int16 full scale, capture blocks).
* ``recorders.sim.media``: videos and frame strips of rollouts.

Only numpy and OpenCV are needed; episodes are written through ``miccheck_data``'s writer.
"""
