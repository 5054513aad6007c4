"""The simulated sound-sorting rig: the simulator behind the follower, camera and microphone interfaces.

:class:`SoundSortingRig` wraps :class:`SoundSortingSim` so that
:class:`~recorders.session.RecordingSession` drives it unchanged, as it drives
the SO-101 hardware rig or the stand-ins:

* ``rig.follower``: ``read_joints()`` the simulated joints (deg, gripper %),
  ``write_joints(goal)`` sets the joint targets of the next steps;
* ``rig.cameras[camera]``: frames at the camera's own rate (30 fps), each rendered
  at its own time (joints interpolated between control steps);
* ``rig.audio[mic]``: the pin mic in the driver's fixed blocks (1024 samples at
  48 kHz), each timed by ``sim.sample_time_ns`` of its first sample;
  ``latest_samples(s)`` is the newest ``s`` seconds up to the current step, oldest
  first, zero-padded at the episode start (what a listening policy sees);
* ``rig.clock``: a stepped clock whose time is the simulation's; ``sleep_until(t)``
  steps the simulation (with the follower's last targets) until ``t``, so an
  episode runs as fast as the computer allows;
* episode hooks (:class:`~recorders.sources.EpisodeHooks`): ``begin_episode`` builds
  the scene the plan's labels name (``condition``, ``scene``: seed ``(seed, scene)``,
  as the old ``evaluate_policy`` harness did and ``write_demonstrations`` do); ``episode_done`` ends the
  episode once the cap rests in a bin or fell (``stop_on_outcome``); ``pop_events``
  passes on the simulator's events (grasp, release, cap_landed, rattle_impact);
  ``end_episode`` stores ``success`` and the labels ``outcome`` (left, right or
  none) and ``grasped``.
* ``swap_audio`` (the swapped-audio control): a twin :class:`SoundSortingSim` of the same scene seed with
  the other condition runs in lockstep, stepped with the same joint targets; the camera, joints and
  outcome are the real episode's, the microphone delivers the twin's samples (recorded as the episode's
  audio: what the policy heard). Physics does not depend on the screw, so the twin moves as the real
  one (checked every step: ``twin_diverged_step`` in the ``sim_outcome`` event). Every episode is
  labelled ``audio_condition`` (the condition of the audio fed: the other one when swapped) and
  ``audio_bin`` (the bin that audio asks for), so the table counts whether decisions follow the audio.

Entry points:

* :func:`run_sound_sorting` ``(dataset, action_source, *, episodes_per_condition,
  seed, conditions, max_seconds, status)`` -> ``list[EpisodeResult]``: closed-loop
  rollouts of any action source (a policy), scene i of each condition from seed
  ``(seed, i)``, one action per control step, stopping on the outcome; every rollout
  is an episode labelled ``condition``, ``scene``, ``scene_seed``, ``outcome``,
  ``grasped``, ``audio_condition``, ``audio_bin``, with ``success`` set (``miccheck rollout RUN --sim
  sound-sorting``; ``swap_audio=True``: ``--swap-audio``).
* :func:`record_demonstrations` ``(dataset, *, episodes, seed)``: the scripted expert
  (:class:`ExpertSource`, an action source like the leader arm) recorded through the
  session; episode i has a screw when i is even and scene ``(seed, i)``; the same
  streams, labels and robot type as ``write_demonstrations`` (``miccheck record OUT
  --sim sound-sorting``).
"""
from __future__ import annotations

from fractions import Fraction

import numpy as np

from ...session import EpisodePlan, EpisodeResult, RecordingSession
from ..plans import ScriptedSource, alternating_plans, condition_plans, session_status
from .demos import write_demonstrations  # noqa: F401  (``miccheck synth sound-sorting``, recorders.sim.tasks)
from .env import SoundSortingSim
from .expert import ScriptedExpert
from .rig_devices import NS, SimCamera, SimClock, SimFollower, SimMicrophone
from .world import LABELS_BASE

__all__ = ["ExpertSource", "SoundSortingRig", "record_demonstrations", "run_sound_sorting", "run_rollouts",
           "rollout_plans"]

# What ``recorders.sim.tasks`` needs of a task's rig module.
CONDITIONS = ("has_screw", "no_screw")
BINS = ("left", "right")
DEMO_SECONDS = 30.0
ROLLOUT_SECONDS = 15.0  # the old harness's episode length
NOTES = "simulated; gripper joint in percent (0 closed, 100 open)"


class SoundSortingRig:
    """Follower, camera, microphone, clock and episode hooks over :class:`SoundSortingSim` (module docstring).

    ``seed``: scene ``i`` is ``SoundSortingSim((seed, i), ...)``. ``stop_on_outcome``: end an episode as
    soon as the cap rests in a bin or fell (rollouts); off, an episode ends when the action source is done
    or at the plan's length (expert demonstrations, which go on to retract the arm). ``swap_audio``: the
    microphone hears a twin of the scene with the other condition (the swapped-audio control).
    """

    SIM_SOURCE = "SoundSortingSim"  # what the devices' info (stored in every episode) names as the source

    def __init__(self, *, seed: int = 0, image_size: tuple[int, int] = (96, 128), camera_fps: float = 30.0,
                 control_rate_hz: float = 50.0, audio_rate: int = 48000, audio_block: int = 1024,
                 camera: str = "front", mic: str = "pin_mic", stop_on_outcome: bool = True,
                 log_impacts: bool = True, swap_audio: bool = False):
        self.seed = int(seed)
        self.swap_audio = bool(swap_audio)
        self.twin: SoundSortingSim | None = None  # the other condition's scene (swap_audio)
        self.twin_diverged_step: int | None = None
        self.image_size = (int(image_size[0]), int(image_size[1]))
        self.camera_fps, self.control_rate_hz, self.audio_rate = float(camera_fps), float(control_rate_hz), int(audio_rate)
        self.stop_on_outcome, self.log_impacts = stop_on_outcome, log_impacts
        self.camera_name, self.mic_name = camera, mic
        self.sim: SoundSortingSim | None = None
        self.scene: int | None = None
        self.condition: str | None = None
        self.clock = SimClock(self)
        self.follower = SimFollower(self)
        h, w = self.image_size
        self.cameras = {camera: SimCamera(camera, w, h, camera_fps, source=self.SIM_SOURCE)}
        self.audio = {mic: SimMicrophone(mic, audio_rate, audio_block, source=self.SIM_SOURCE)}
        self._t_ns = 0  # the clock before the first scene
        self._events: list[tuple[int, str, dict]] = []
        self._cam_t0 = 0
        self._cam_j = 0
        self._frame_ns = Fraction(NS) / Fraction(self.camera_fps)  # exact, as write_demonstrations

    # -- the clock
    def now_ns(self) -> int:
        return self._t_ns if self.sim is None else self.sim.time_at_step(self.sim.k)

    def advance_to(self, t_ns: int) -> None:
        """Step the simulation (holding the follower's targets) until its time is at least ``t_ns``."""
        if self.sim is None:
            self._t_ns = max(self._t_ns, int(t_ns))
            return
        while self.now_ns() < t_ns:
            self.step()

    def _frame_time(self, j: int) -> int:
        return self._cam_t0 + (j * self._frame_ns.numerator) // self._frame_ns.denominator

    def step(self) -> None:
        """One control step: the sim moves, the camera takes the frames now due, the mic gets the samples."""
        sim = self.sim
        obs = sim.step(self.follower.target, render=False)
        now = int(obs["time_ns"])
        cam = self.cameras[self.camera_name]
        while self._frame_time(self._cam_j) <= now:
            cam.publish(sim.render_at(self._frame_time(self._cam_j)), self._frame_time(self._cam_j))
            self._cam_j += 1
        audio = obs["audio"]
        if self.twin is not None:  # the same targets; the mic hears the twin
            twin_obs = self.twin.step(self.follower.target, render=False)
            audio = twin_obs["audio"]
            self.twin.pop_events()
            if self.twin_diverged_step is None and not (np.array_equal(self.twin.q, sim.q)
                                                         and np.array_equal(self.twin.cap, sim.cap)):
                self.twin_diverged_step = int(sim.k)
        self.audio[self.mic_name].push(audio, now)
        for ev in sim.pop_events():
            if ev["kind"] != "rattle_impact" or self.log_impacts:
                self._events.append((ev["time_ns"], ev["kind"], ev["data"]))

    # -- episode hooks
    def begin_episode(self, plan: EpisodePlan, index: int) -> None:
        """Build the scene ``plan.labels`` names: ``condition`` (has_screw | no_screw), ``scene`` (int)."""
        cond = plan.labels.get("condition")
        if cond not in CONDITIONS:
            raise ValueError(f"episode {index}: label condition must be has_screw or no_screw, not {cond!r}")
        self.scene, self.condition = int(plan.labels.get("scene", index)), cond
        start = self.now_ns() + NS  # the clock runs on: 1 s after the previous episode
        self.sim = SoundSortingSim((self.seed, self.scene), cond == "has_screw", image_size=self.image_size,
                                   control_rate_hz=self.control_rate_hz, audio_rate=self.audio_rate,
                                   start_time_ns=start)
        obs = self.sim.reset()
        t0 = int(obs["time_ns"])
        self.twin, self.twin_diverged_step = None, None
        if self.swap_audio:
            self.twin = SoundSortingSim((self.seed, self.scene), cond != "has_screw", image_size=self.image_size,
                                        control_rate_hz=self.control_rate_hz, audio_rate=self.audio_rate,
                                        start_time_ns=start)
            self.twin.reset()
        self.follower.target = self.sim.q.copy()  # holding: the goal is where it is
        self._events = []
        self._cam_t0, self._cam_j = t0, 1
        self.cameras[self.camera_name].publish(obs["image"], t0)  # frame 0 at the episode start
        self.audio[self.mic_name].reset(self.sim, t0)

    def episode_done(self) -> str | None:
        return "outcome" if self.stop_on_outcome and self.sim is not None and self.sim.done() else None

    def pop_events(self) -> list[tuple[int, str, dict]]:
        out, self._events = self._events, []
        return out

    def end_episode(self, end_reason: str) -> dict:
        sim = self.sim
        heard = self.twin or sim  # the scene whose audio the microphone delivered
        data = {"outcome": sim.outcome(), "success": sim.success(), "steps": sim.k, "grasped": sim.grasp_count > 0,
                "impacts": int(sim.n_impacts), "cap_state": sim.cap_state, "landed_in": sim.landed_in,
                "cap_xyz": [round(float(v), 4) for v in sim.cap]}
        if self.twin is not None:
            data.update(swap_audio=True, fed_impacts=int(self.twin.n_impacts),
                        twin_diverged_step=self.twin_diverged_step)
        self._events.append((self.now_ns(), "sim_outcome", data))
        return {"success": sim.success(),
                "labels": {"outcome": sim.outcome() or "none", "grasped": str(sim.grasp_count > 0).lower(),
                           "audio_condition": "has_screw" if heard.has_screw else "no_screw",
                           "audio_bin": heard.correct_bin}}

    def session(self, dataset, action_source, **kwargs) -> RecordingSession:
        """A :class:`RecordingSession` on this rig (its clock, its hooks, robot type ``so101_sim``)."""
        kwargs.setdefault("robot_type", "so101_sim")
        kwargs.setdefault("task", "sound_sorting")
        kwargs.setdefault("interactive", False)
        return RecordingSession(dataset, follower=self.follower, action_source=action_source,
                                cameras=self.cameras, audio=self.audio, rate_hz=self.control_rate_hz,
                                clock=self.clock, hooks=[self], **kwargs)


class ExpertSource(ScriptedSource):
    """The scripted expert as an action source (privileged: it reads the cap's position, and the
    condition unless ``decision`` says otherwise; see :class:`ScriptedExpert`). Its variation for
    scene i comes from ``rng([seed, i, 1])``, as in ``write_demonstrations``. Ends the episode
    (``"done"``) once its retract is finished; its phase events (shake_start, shake_end, decision)
    go into the episode."""

    def __init__(self, rig: SoundSortingRig, *, decision: str | None = None):
        super().__init__(rig)
        self.decision = decision

    def begin_episode(self, plan: EpisodePlan, index: int) -> None:
        self.expert = ScriptedExpert(self.rig.sim, self.scene_rng(), decision=self.decision)


def rollout_plans(*, episodes_per_condition: int, seed: int, conditions=CONDITIONS, max_seconds: float = 15.0,
                  task: str | None = None) -> list[EpisodePlan]:
    """Scene i of each condition (seed ``(seed, i)``), all of one condition first, as the old ``evaluate_policy`` harness did."""
    return condition_plans(conditions=conditions, known=CONDITIONS, episodes_per_condition=episodes_per_condition,
                           seed=seed, max_seconds=max_seconds, task=task, labels_base=LABELS_BASE, notes=NOTES)


def run_sound_sorting(dataset, action_source, *, episodes_per_condition: int = 10, seed: int = 1000,
                      conditions=CONDITIONS, max_seconds: float = 15.0, status=False, task: str | None = None,
                      image_size: tuple[int, int] = (96, 128), swap_audio: bool = False,
                      **rig_kwargs) -> list[EpisodeResult]:
    """Closed-loop rollouts of ``action_source`` on the simulated rig, one recorded episode each.

    ``swap_audio``: each episode's microphone hears the same scene under the other condition (the
    swapped-audio control; labels ``audio_condition`` / ``audio_bin`` say which).

    ``status``: False (quiet), True (status lines on stderr) or a stream. Returns the session's
    results (``success``, ``labels`` with ``condition``/``scene``/``outcome``, ``path``), in plan
    order: all episodes of the first condition, then the next.
    """
    rig = SoundSortingRig(seed=seed, image_size=image_size, stop_on_outcome=True, swap_audio=swap_audio,
                          **rig_kwargs)
    plans = rollout_plans(episodes_per_condition=episodes_per_condition, seed=seed, conditions=conditions,
                          max_seconds=max_seconds, task=task)
    with rig.session(dataset, action_source, **session_status(status)) as s:
        return s.record(plans, reset_seconds=0)


def record_demonstrations(dataset, *, episodes: int = 20, seed: int = 0, max_seconds: float = 30.0, status=False,
                          image_size: tuple[int, int] = (96, 128), paired: bool = False,
                          **rig_kwargs) -> list[EpisodeResult]:
    """Expert demonstrations through the session: episode i has a screw when i is even, scene ``(seed, i)``
    (``paired``: ``(seed, i // 2)``, as ``write_demonstrations(paired=True)``)."""
    rig = SoundSortingRig(seed=seed, image_size=image_size, stop_on_outcome=False, **rig_kwargs)
    plans = alternating_plans(conditions=CONDITIONS, episodes=episodes, seed=seed, max_seconds=max_seconds,
                              task="sound_sorting", labels_base=LABELS_BASE, notes=NOTES, paired=paired)
    with rig.session(dataset, ExpertSource(rig), **session_status(status)) as s:
        return s.record(plans, reset_seconds=0)


run_rollouts = run_sound_sorting  # the name every task's rig module gives it (``recorders.sim.tasks``)
