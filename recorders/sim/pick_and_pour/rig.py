"""The simulated pick-and-pour rig: ``PickAndPourSim`` behind the follower, camera and microphone interfaces.

:class:`PickAndPourRig` is the sound-sorting rig (``..sound_sorting.rig.SoundSortingRig``: its clock,
follower, 30 fps camera, pin mic in 1024-sample blocks, stepping, swapped-audio twin) with this task's
simulator, so :class:`~recorders.session.RecordingSession` drives it unchanged:

* ``begin_episode`` builds the scene the plan's labels name (``condition``: soft | stiff, ``scene``: seed
  ``(seed, scene)``); ``episode_done`` ends a rollout once it is decided (the screw landed, the cap not in
  the air: ``stop_on_outcome``); ``pop_events`` passes on the simulator's events (grasp, lift_off, slip,
  crush, pour, screw_landed, cap_landed, release, rattle_impact);
* ``end_episode`` stores ``success`` (the screw in the target container, the cap still held) and the labels
  ``bins`` (``none``: no bin decision, for the success table), ``outcome`` (poured, spilled, slipped,
  crushed or none), ``failure`` (empty on success, else grasp_missed, crushed, slipped, spilled, released
  or no_pour), ``grasped`` and what the grasp was, for comparing
  policies: ``closing_mm`` (jaw setpoint past the cap's diameter at lift-off), ``max_closing_mm`` (the
  deepest while touching), ``squeeze_mm``, ``grip_force_n``, ``slips_lift`` / ``slips_carry`` /
  ``slips_tilt`` (slips per phase, a drop or a creep), ``dropped_in``, ``crush``, ``peak_tilt_deg`` and the
  hidden cap (``cap_diameter_mm``, ``cap_stiffness_n_mm``); the same in a ``sim_outcome`` event;
* ``swap_audio``: a twin simulator of the same scene with the other cap (soft <-> stiff) runs in lockstep
  with the same joint targets and the microphone delivers its samples. Here physics depends on the
  condition, so the twin follows the real episode only until the jaws touch the cap (``twin_diverged_step``):
  the policy hears a cap it does not hold. Labels ``audio_condition`` say which audio was fed.

Entry points (``recorders.sim.tasks``): :func:`run_rollouts` (``miccheck rollout RUN OUT --sim
pick-and-pour``), :func:`record_demonstrations` (``miccheck record OUT --sim pick-and-pour``: the
listening expert through the session, episode i soft when i is even, scene ``(seed, i)``) and
:func:`write_demonstrations` (``miccheck synth pick-and-pour``: the same episodes into a new folder).
"""
from __future__ import annotations

from ...session import EpisodePlan, EpisodeResult
from ..plans import (ScriptedSource, alternating_plans, condition_plans, other_condition, session_status,
                     write_demonstrations_with)
from ..sound_sorting.rig import SoundSortingRig
from ..sound_sorting.rig_devices import NS
from .env import PHASES, PickAndPourSim
from .expert import PourExpert
from .world import CONDITIONS, LABELS_BASE

__all__ = ["CONDITIONS", "BINS", "DEMO_SECONDS", "ROLLOUT_SECONDS", "PickAndPourRig", "ExpertSource",
           "rollout_plans", "run_rollouts", "record_demonstrations", "write_demonstrations"]

# What ``recorders.sim.tasks`` needs of a task's rig module. Pouring makes no bin decision: no BINS.
BINS: tuple[str, ...] = ()
DEMO_SECONDS = 20.0     # the expert takes 9.5-11 s
ROLLOUT_SECONDS = 15.0
TASK = "pick_and_pour"
NOTES = "simulated pick-and-pour; gripper joint in percent (0 closed, 100 open = 70 mm)"


class PickAndPourRig(SoundSortingRig):
    """The sound-sorting rig's devices and stepping over :class:`PickAndPourSim` (module docstring)."""

    SIM_SOURCE = "PickAndPourSim"

    def _sim(self, condition: str, start_ns: int) -> PickAndPourSim:
        return PickAndPourSim((self.seed, self.scene), condition, image_size=self.image_size,
                              control_rate_hz=self.control_rate_hz, audio_rate=self.audio_rate,
                              start_time_ns=start_ns)

    def begin_episode(self, plan: EpisodePlan, index: int) -> None:
        """Build the scene ``plan.labels`` names: ``condition`` (soft | stiff), ``scene`` (int)."""
        cond = plan.labels.get("condition")
        if cond not in CONDITIONS:
            raise ValueError(f"episode {index}: label condition must be one of {CONDITIONS}, not {cond!r}")
        self.scene, self.condition = int(plan.labels.get("scene", index)), cond
        start = self.now_ns() + NS  # the clock runs on: 1 s after the previous episode
        self.sim = self._sim(cond, start)
        obs = self.sim.reset()
        t0 = int(obs["time_ns"])
        self.twin, self.twin_diverged_step = None, None
        if self.swap_audio:
            self.twin = self._sim(other_condition(CONDITIONS, cond), start)
            self.twin.reset()
        self.follower.target = self.sim.q.copy()
        self._events = []
        self._cam_t0, self._cam_j = t0, 1
        self.cameras[self.camera_name].publish(obs["image"], t0)
        self.audio[self.mic_name].reset(self.sim, t0)

    def end_episode(self, end_reason: str) -> dict:
        sim = self.sim
        heard = self.twin or sim
        s = sim.summary()
        data = {k: v for k, v in s.items()}
        if self.twin is not None:
            data.update(swap_audio=True, twin_diverged_step=self.twin_diverged_step)
        self._events.append((self.now_ns(), "sim_outcome", data))
        g = s["grasp"] or {}

        def num(v):
            return "" if v is None else f"{v:g}"
        labels = {"outcome": s["outcome"], "failure": s["failure"] or "", "grasped": str(s["grasped"]).lower(),
                  "bins": "none",  # no bin decision (miccheck_data.rollouts: no chance column, no bin ceiling)
                  "audio_condition": heard.condition,
                  "closing_mm": num(g.get("closing_mm")), "max_closing_mm": num(s["max_closing_mm"]),
                  "squeeze_mm": num(g.get("squeeze_mm")), "grip_force_n": num(g.get("force_n")),
                  **{f"slips_{p}": str(s["slips"][p]) for p in PHASES},
                  "dropped_in": s["dropped_in"] or "", "crush": s["crush"] or "",
                  "peak_tilt_deg": num(s["peak_tilt_deg"]), "cap_diameter_mm": num(s["cap"]["diameter_mm"]),
                  "cap_stiffness_n_mm": num(s["cap"]["stiffness_n_mm"])}
        return {"success": sim.success(), "labels": labels}

    def session(self, dataset, action_source, **kwargs):
        kwargs.setdefault("task", TASK)
        return super().session(dataset, action_source, **kwargs)


class ExpertSource(ScriptedSource):
    """The scripted expert (:class:`PourExpert`) as an action source: it hears the last control step's
    samples through the session's observation, as a policy does. ``closing``: ``listen`` (default),
    ``fixed`` (with ``fixed_width_mm``) or ``oracle``. Its variation for scene i comes from
    ``rng([seed, i, 1])``. Ends the episode (``"done"``) once it has tilted back; its phase events
    (close_start, closed, tilt_start, tilt_end) go into the episode."""

    def __init__(self, rig: PickAndPourRig, *, closing: str = "listen", fixed_width_mm: float | None = None):
        super().__init__(rig)
        self.closing, self.fixed_width_mm = closing, fixed_width_mm

    def begin_episode(self, plan: EpisodePlan, index: int) -> None:
        self.expert = PourExpert(self.rig.sim, self.scene_rng(), closing=self.closing,
                                 fixed_width_mm=self.fixed_width_mm)


def rollout_plans(*, episodes_per_condition: int, seed: int, conditions=CONDITIONS,
                  max_seconds: float = ROLLOUT_SECONDS, task: str | None = None) -> list[EpisodePlan]:
    """Scene i of each condition (seed ``(seed, i)``), all of one condition first."""
    return condition_plans(conditions=conditions, known=CONDITIONS, episodes_per_condition=episodes_per_condition,
                           seed=seed, max_seconds=max_seconds, task=task, labels_base=LABELS_BASE, notes=NOTES)


def _record(rig, dataset, source, plans, status) -> list[EpisodeResult]:
    with rig.session(dataset, source, **session_status(status)) as s:
        return s.record(plans, reset_seconds=0)


def run_rollouts(dataset, action_source, *, episodes_per_condition: int = 10, seed: int = 1000,
                 conditions=CONDITIONS, max_seconds: float = ROLLOUT_SECONDS, status=False, task: str | None = None,
                 image_size: tuple[int, int] = (96, 128), swap_audio: bool = False,
                 **rig_kwargs) -> list[EpisodeResult]:
    """Closed-loop rollouts of ``action_source`` (a policy), one recorded episode each, stopping once decided.
    ``swap_audio``: the microphone hears the same scene with the other cap. Returns the session's results."""
    rig = PickAndPourRig(seed=seed, image_size=image_size, stop_on_outcome=True, swap_audio=swap_audio, **rig_kwargs)
    plans = rollout_plans(episodes_per_condition=episodes_per_condition, seed=seed, conditions=conditions,
                          max_seconds=max_seconds, task=task)
    return _record(rig, dataset, action_source, plans, status)


def demonstration_plans(*, episodes: int, seed: int, max_seconds: float = DEMO_SECONDS,
                        paired: bool = False) -> list[EpisodePlan]:
    """Episode i: a soft cap when i is even, a stiff one when odd (10 each of the paper's 20), scene ``(seed, i)``
    (``paired``: ``(seed, i // 2)``, each scene once per condition)."""
    return alternating_plans(conditions=CONDITIONS, episodes=episodes, seed=seed, max_seconds=max_seconds,
                             task=TASK, labels_base=LABELS_BASE, notes=NOTES, paired=paired)


def record_demonstrations(dataset, *, episodes: int = 20, seed: int = 0, max_seconds: float = DEMO_SECONDS,
                          status=False, image_size: tuple[int, int] = (96, 128), closing: str = "listen",
                          paired: bool = False, **rig_kwargs) -> list[EpisodeResult]:
    """The listening expert recorded through the session (``demonstration_plans``); each episode runs until the
    expert has tilted back (a failed one too: ``success`` says which)."""
    rig = PickAndPourRig(seed=seed, image_size=image_size, stop_on_outcome=False, **rig_kwargs)
    return _record(rig, dataset, ExpertSource(rig, closing=closing),
                   demonstration_plans(episodes=episodes, seed=seed, max_seconds=max_seconds, paired=paired), status)


def write_demonstrations(dataset_root, *, episodes: int = 20, seed: int = 0, image_size: tuple[int, int] = (96, 128),
                         name: str = "pick-and-pour", **kwargs) -> dict:
    """``record_demonstrations`` into the dataset folder ``dataset_root`` (created, or appended to). Unlike
    sound sorting there is no second writer: the session writes these too. Returns ``root``, ``episodes``
    (episode_id, condition, success, outcome, duration_s) and ``success_rate``."""
    return write_demonstrations_with(record_demonstrations, dataset_root, name=name, episodes=episodes, seed=seed,
                                     image_size=image_size, **kwargs)
