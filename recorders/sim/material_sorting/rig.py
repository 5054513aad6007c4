"""The simulated material-sorting rig: ``MaterialSortingSim`` behind the follower, camera and microphone
interfaces, so that :class:`~recorders.session.RecordingSession` drives it unchanged.

It is sound sorting's rig (:class:`~recorders.sim.sound_sorting.rig.SoundSortingRig`: stepped clock,
follower, camera at its own rate, pin mic in the driver's blocks, ``stop_on_outcome``, the swapped-audio
twin run in lockstep) with this task's scenes: ``begin_episode`` builds ``MaterialSortingSim((seed,
scene), film)`` for the plan's ``condition`` (``film`` | ``paper``); ``end_episode`` stores ``success``
and the labels ``outcome`` (left, right or none), ``grasped``, ``audio_condition`` and ``audio_bin``, and
a ``sim_outcome`` event with the slide (``slid_m``, ``squeak_bursts``, ``fibre_ticks`` of the real and,
swapped, the fed scene). The left bin is the paper's "plastic end" (film), the right one its "normal
end" (bare paper), so ``miccheck_data.rollouts``' table (wrong_bin, dropped, grasp_missed, the vision
ceiling of scene pairs, the swapped-audio follow rate) reads these rollouts as it reads sound sorting's.

``swap_audio``: the twin is the same scene with the other face; physics does not depend on the face, so
the twin moves as the real one (``twin_diverged_step`` stays None) and only the slide sounds differ.

Entry points (``recorders.sim.tasks``' contract): :func:`run_rollouts` (``miccheck rollout RUN OUT --sim
material-sorting [--swap-audio]``, ``miccheck eval act RUN --sim material-sorting``),
:func:`record_demonstrations` (``miccheck record OUT --sim material-sorting``) and
:func:`write_demonstrations` (``miccheck synth material-sorting OUT``).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ...session import EpisodePlan, EpisodeResult
from ..plans import alternating_plans, condition_plans, session_status, write_demonstrations_with
from ..sound_sorting.rig import ExpertSource, SoundSortingRig
from ..sound_sorting.rig_devices import NS
from .env import MaterialSortingSim
from .expert import PadExpert
from .world import CONDITIONS, CORRECT_BIN, LABELS_BASE

__all__ = ["MaterialSortingRig", "PadExpertSource", "record_demonstrations", "rollout_plans", "run_rollouts",
           "write_demonstrations"]

BINS = ("left", "right")
DEMO_SECONDS = 30.0
ROLLOUT_SECONDS = 15.0
NOTES = "simulated; gripper joint in percent (0 closed, 100 open)"
TASK = "material_sorting"


class MaterialSortingRig(SoundSortingRig):
    """Sound sorting's rig over :class:`MaterialSortingSim` (module docstring); the same keywords."""

    def begin_episode(self, plan: EpisodePlan, index: int) -> None:
        """Build the scene ``plan.labels`` names: ``condition`` (film | paper), ``scene`` (int)."""
        cond = plan.labels.get("condition")
        if cond not in CONDITIONS:
            raise ValueError(f"episode {index}: label condition must be film or paper, not {cond!r}")
        self.scene, self.condition = int(plan.labels.get("scene", index)), cond
        start = self.now_ns() + NS  # the clock runs on: 1 s after the previous episode

        def scene(film: bool) -> MaterialSortingSim:
            return MaterialSortingSim((self.seed, self.scene), film, image_size=self.image_size,
                                      control_rate_hz=self.control_rate_hz, audio_rate=self.audio_rate,
                                      start_time_ns=start)
        self.sim = scene(cond == "film")
        obs = self.sim.reset()
        t0 = int(obs["time_ns"])
        self.twin, self.twin_diverged_step = None, None
        if self.swap_audio:
            self.twin = scene(cond != "film")
            self.twin.reset()
        self.follower.target = self.sim.q.copy()  # holding: the goal is where it is
        self._events = []
        self._cam_t0, self._cam_j = t0, 1
        self.cameras[self.camera_name].publish(obs["image"], t0)  # frame 0 at the episode start
        self.audio[self.mic_name].reset(self.sim, t0)

    def end_episode(self, end_reason: str) -> dict:
        sim = self.sim
        heard = self.twin or sim  # the scene whose audio the microphone delivered
        data = {"outcome": sim.outcome(), "success": sim.success(), "steps": sim.k, "grasped": sim.grasp_count > 0,
                "pad_state": sim.cap_state, "landed_in": sim.landed_in, "slid_m": round(sim.slid_m, 4),
                "squeak_bursts": sim.drag.n_bursts, "fibre_ticks": sim.drag.n_ticks,
                "pad_xyz": [round(float(v), 4) for v in sim.cap]}
        if self.twin is not None:
            data.update(swap_audio=True, fed_squeak_bursts=self.twin.drag.n_bursts,
                        fed_fibre_ticks=self.twin.drag.n_ticks, twin_diverged_step=self.twin_diverged_step)
        self._events.append((self.now_ns(), "sim_outcome", data))
        return {"success": sim.success(),
                "labels": {"outcome": sim.outcome() or "none", "grasped": str(sim.grasp_count > 0).lower(),
                           "audio_condition": heard.condition, "audio_bin": CORRECT_BIN[heard.condition]}}

    def session(self, dataset, action_source, **kwargs):
        kwargs.setdefault("task", TASK)
        return super().session(dataset, action_source, **kwargs)


class PadExpertSource(ExpertSource):
    """The scripted expert (:class:`PadExpert`) as an action source: privileged (it reads the pad's
    position, and the condition unless ``decision`` says otherwise); its variation for scene i from
    ``rng([seed, i, 1])``; ends the episode once its retract is done; its phase events (slide_start,
    slide_end, decision) go into the episode."""

    def begin_episode(self, plan: EpisodePlan, index: int) -> None:
        rig = self.rig
        self.expert = PadExpert(rig.sim, np.random.default_rng([rig.seed, rig.scene, 1]), decision=self.decision)


def rollout_plans(*, episodes_per_condition: int, seed: int, conditions=CONDITIONS, max_seconds: float = ROLLOUT_SECONDS,
                  task: str | None = None) -> list[EpisodePlan]:
    """Scene i of each condition (seed ``(seed, i)``), all of one condition first."""
    return condition_plans(conditions=conditions, known=CONDITIONS, episodes_per_condition=episodes_per_condition,
                           seed=seed, max_seconds=max_seconds, task=task, labels_base=LABELS_BASE, notes=NOTES)


def run_rollouts(dataset, action_source, *, episodes_per_condition: int = 10, seed: int = 1000,
                 conditions=CONDITIONS, max_seconds: float = ROLLOUT_SECONDS, status=False, task: str | None = None,
                 image_size: tuple[int, int] = (96, 128), swap_audio: bool = False,
                 **rig_kwargs) -> list[EpisodeResult]:
    """Closed-loop rollouts of ``action_source`` (a policy), one recorded episode each, scene i of each
    condition from seed ``(seed, i)``, stopping once the pad rests in a bin or fell; ``swap_audio``: the
    microphone hears the same scene with the other face. Returns the session's results in plan order."""
    rig = MaterialSortingRig(seed=seed, image_size=image_size, stop_on_outcome=True, swap_audio=swap_audio,
                             **rig_kwargs)
    plans = rollout_plans(episodes_per_condition=episodes_per_condition, seed=seed, conditions=conditions,
                          max_seconds=max_seconds, task=task)
    with rig.session(dataset, action_source, **session_status(status)) as s:
        return s.record(plans, reset_seconds=0)


def record_demonstrations(dataset, *, episodes: int = 20, seed: int = 0, max_seconds: float = DEMO_SECONDS,
                          status=False, image_size: tuple[int, int] = (96, 128), decision: str | None = None,
                          paired: bool = False, **rig_kwargs) -> list[EpisodeResult]:
    """Expert demonstrations through the session: episode i has the film when i is even (the paper's
    protocol: 20 demonstrations, 10 per condition), scene ``(seed, i)``. ``decision``: ``PadExpert``'s
    (None: the expert knows the face). ``paired``: episodes 2j and 2j+1 share scene ``(seed, j)``
    (``alternating_plans``)."""
    rig = MaterialSortingRig(seed=seed, image_size=image_size, stop_on_outcome=False, **rig_kwargs)
    plans = alternating_plans(conditions=CONDITIONS, episodes=episodes, seed=seed, max_seconds=max_seconds,
                              task=TASK, labels_base=LABELS_BASE, notes=NOTES, paired=paired)
    with rig.session(dataset, PadExpertSource(rig, decision=decision), **session_status(status)) as s:
        return s.record(plans, reset_seconds=0)


def write_demonstrations(dataset_root: str | Path, *, episodes: int = 20, seed: int = 0,
                         image_size: tuple[int, int] = (96, 128), name: str = "material-sorting", **rig_kwargs) -> dict:
    """``record_demonstrations`` into a dataset folder (created, or appended to): the same episodes
    ``miccheck record OUT --sim material-sorting`` writes. Returns a summary: ``root``, ``episodes``
    (episode_id, condition, success, outcome, duration_s) and ``success_rate``."""
    return write_demonstrations_with(record_demonstrations, dataset_root, name=name, episodes=episodes, seed=seed,
                                     image_size=image_size, **rig_kwargs)
