"""The simulated tasks, by the name the command line gives them (``--sim NAME``, ``synth NAME``).

Each task is a package under ``recorders.sim`` whose module ``rig`` provides the same four things, so
``miccheck record --sim``, ``miccheck rollout --sim``, ``miccheck synth`` and ``miccheck eval act --task``
drive every task through one path:

* ``CONDITIONS``: the task's conditions (e.g. ``("has_screw", "no_screw")``); rollouts record
  ``episodes_per_condition`` scenes of each, scene i from seed ``(seed, i)`` under every condition;
* ``record_demonstrations(dataset, *, episodes, seed, max_seconds, status, image_size)`` ->
  ``list[EpisodeResult]``: the scripted expert recorded through the session;
* ``write_demonstrations(root, *, episodes, seed, image_size)`` -> a summary dict: the same demonstrations
  written straight into a new dataset folder, without the session (``miccheck synth TASK``);
* ``run_rollouts(dataset, action_source, *, episodes_per_condition, seed, max_seconds, status, task,
  swap_audio, image_size, control_rate_hz, audio_rate)`` -> ``list[EpisodeResult]``: closed-loop
  rollouts of any action source (a policy), each a recorded episode labelled ``condition``, ``scene``,
  ``outcome``, with ``success`` set (the table: ``miccheck_data.rollouts``).

A task also names ``DEMO_SECONDS`` and ``ROLLOUT_SECONDS`` (its episode length limits) and ``BINS`` (the
outcomes that are a decision, for the success table). The registry imports a task only when it runs.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass

__all__ = ["SimTask", "TASKS", "task", "task_names"]


@dataclass(frozen=True)
class SimTask:
    name: str  # what the command line calls it
    package: str  # the package under recorders.sim
    help: str
    #: What ``miccheck synth TASK --spread-scenes`` spreads over its range, scene by scene (the rig takes
    #: ``spread_scenes=True``); empty: the task has no such option.
    spread: str = ""

    def rig(self):
        """The task's ``rig`` module (imported now)."""
        return importlib.import_module(f"recorders.sim.{self.package}.rig")


TASKS: dict[str, SimTask] = {t.name: t for t in (
    SimTask("sound-sorting", "sound_sorting",
            "the paper's task (ii): pick a cap, shake it, left bin if it rattles (a screw inside), right bin if not"),
    SimTask("material-sorting", "material_sorting", "the paper's task (iv): slide a sticky-note pad, left bin if it squeaks (film), right if not"),
    SimTask("unplugging", "unplugging", "the paper's task (iii): pull a seated connector until the release click, then lift it",
            spread="the socket's holding force"),
    SimTask("pick-and-pour", "pick_and_pour", "the paper's task (i): pick a deformable cap, pour the screw inside into a container"),
)}


def task_names() -> tuple[str, ...]:
    return tuple(TASKS)


def task(name: str) -> SimTask:
    if name not in TASKS:
        raise ValueError(f"unknown simulated task {name!r} (known: {', '.join(TASKS)})")
    return TASKS[name]
