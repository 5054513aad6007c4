"""The simulated unplugging rig: :class:`UnpluggingSim` behind the follower, camera and microphone interfaces.

:class:`UnpluggingRig` is the sound-sorting rig (``..sound_sorting.rig.SoundSortingRig``: its stepped
clock, follower, 30 fps camera, pin mic in 1024-sample blocks, lockstep twin for the swapped-audio
control) with the unplugging scene: ``begin_episode`` builds the scene the plan's labels name
(``condition`` tight | loose, ``scene``: seed ``(seed, scene)``); ``episode_done`` ends a rollout once the
plug is unplugged, yanked or dropped (``stop_on_outcome``); ``end_episode`` stores ``success`` and the
labels ``outcome`` (unplugged, held, seated, yanked, dropped), ``failure`` (grasp_missed, gave_up, yanked,
dropped, not_lifted; absent on success), ``grasped``, ``audio_condition``.

``swap_audio``: a twin :class:`UnpluggingSim` of the same scene seed under the other condition runs in
lockstep with the same joint targets; the camera, joints and outcome are the real episode's, the mic
delivers the twin's samples. The twin's plug comes free at its own holding force, so a policy that
listens stops at the twin's release: too early in a tight socket fed loose audio (gave up), too late in
a loose one fed tight audio (yank). The ``sim_outcome`` event carries ``twin_diverged_step`` (the first
step the twin's plug or arm differs: from its release on, by design).

Entry points (the contract of ``recorders.sim.tasks``): :func:`run_rollouts` (``miccheck rollout RUN OUT
--sim unplugging``), :func:`record_demonstrations` (``miccheck record OUT --sim unplugging``: the
listening expert through the session, episode i tight when i is even, scene ``(seed, i)``) and
``write_demonstrations`` (``miccheck synth unplugging``).
"""
from __future__ import annotations

from ...session import EpisodePlan, EpisodeResult
from ..plans import ScriptedSource, alternating_plans, condition_plans, other_condition, session_status
from ..sound_sorting.rig import SoundSortingRig
from ..sound_sorting.rig_devices import NS
from .demos import write_demonstrations  # noqa: F401  (``miccheck synth unplugging``)
from .env import UnpluggingSim
from .expert import UnplugExpert
from .world import CONDITIONS, LABELS_BASE, spread_hold_u

__all__ = ["ExpertSource", "UnpluggingRig", "record_demonstrations", "run_rollouts", "rollout_plans",
           "CONDITIONS", "BINS", "DEMO_SECONDS", "ROLLOUT_SECONDS"]

#: The episode label holding a spread scene's holding-force draw (``spread_scenes``): the successful
#: demonstrations keep one scene per tenth of the range by it (``successful_demos``).
SPREAD_LABEL = "hold_u"
BINS = ()                # no decision between bins: the outcome is whether the plug came out right
DEMO_SECONDS = 15.0      # the expert's longest demonstration is about 10 s
ROLLOUT_SECONDS = 12.0
NOTES = "simulated unplugging; gripper joint in percent (0 closed, 100 open)"
TASK = "unplugging"


class UnpluggingRig(SoundSortingRig):
    """The sound-sorting rig's devices and clock over :class:`UnpluggingSim` (module docstring)."""

    SIM_SOURCE = "UnpluggingSim"  # the devices' info, stored in every episode, names this simulator

    def __init__(self, *, spread_scenes: bool = False, **kwargs):
        """``kwargs``: ``SoundSortingRig``'s. ``spread_scenes``: scene i's holding-force draw is
        ``world.spread_hold_u(seed, i)`` (consecutive scenes spread over the range) instead of its own."""
        super().__init__(**kwargs)
        self.spread_scenes = bool(spread_scenes)

    def begin_episode(self, plan: EpisodePlan, index: int) -> None:
        cond = plan.labels.get("condition")
        if cond not in CONDITIONS:
            raise ValueError(f"episode {index}: label condition must be one of {CONDITIONS}, not {cond!r}")
        self.scene, self.condition = int(plan.labels.get("scene", index)), cond
        start = self.now_ns() + NS

        hold_u = spread_hold_u(self.seed, self.scene) if self.spread_scenes else None

        def make(condition: str) -> UnpluggingSim:
            return UnpluggingSim((self.seed, self.scene), condition, image_size=self.image_size,
                                 control_rate_hz=self.control_rate_hz, audio_rate=self.audio_rate, start_time_ns=start,
                                 hold_u=hold_u)
        self.sim = make(cond)
        obs = self.sim.reset()
        t0 = int(obs["time_ns"])
        self.twin, self.twin_diverged_step = None, None
        if self.swap_audio:
            self.twin = make(other_condition(CONDITIONS, cond))
            self.twin.reset()
        self.follower.target = self.sim.q.copy()
        self._events = []
        self._cam_t0, self._cam_j = t0, 1
        self.cameras[self.camera_name].publish(obs["image"], t0)
        self.audio[self.mic_name].reset(self.sim, t0)

    def end_episode(self, end_reason: str) -> dict:
        sim = self.sim
        heard = self.twin or sim
        c = sim.connector
        data = {"outcome": sim.outcome(), "failure": sim.failure(), "success": sim.success(), "steps": sim.k,
                "grasped": c.grasps > 0, "hold_n": round(c.hold_n, 2), "peak_force_n": round(c.peak_force, 2),
                "plug_xyz": [round(float(v), 4) for v in c.grip], "spread_scenes": self.spread_scenes}
        if self.twin is not None:
            data.update(swap_audio=True, fed_hold_n=round(self.twin.connector.hold_n, 2),
                        twin_diverged_step=self.twin_diverged_step)
        self._events.append((self.now_ns(), "sim_outcome", data))
        labels = {"outcome": sim.outcome(), "grasped": str(c.grasps > 0).lower(), "audio_condition": heard.condition}
        if sim.failure():
            labels["failure"] = sim.failure()
        if self.spread_scenes:
            labels[SPREAD_LABEL] = f"{sim.hold_u:.6f}"
        return {"success": sim.success(), "labels": labels}

    def session(self, dataset, action_source, **kwargs):
        kwargs.setdefault("task", TASK)
        return super().session(dataset, action_source, **kwargs)


class ExpertSource(ScriptedSource):
    """The scripted expert as an action source (privileged: it reads the plug's position; ``mode`` and
    ``pull_seconds`` as :class:`UnplugExpert`; it hears the rig's microphone, the twin's when swapped).
    Its variation for scene i comes from ``rng([seed, i, 1])``, as in ``write_demonstrations``."""

    def __init__(self, rig: UnpluggingRig, *, mode: str = "listen", pull_seconds: float | None = None):
        super().__init__(rig)
        self.mode, self.pull_seconds = mode, pull_seconds

    def begin_episode(self, plan: EpisodePlan, index: int) -> None:
        self.expert = UnplugExpert(self.rig.sim, self.scene_rng(), mode=self.mode, pull_seconds=self.pull_seconds)


def rollout_plans(*, episodes_per_condition: int, seed: int, conditions=CONDITIONS, max_seconds: float = ROLLOUT_SECONDS,
                  task: str | None = None) -> list[EpisodePlan]:
    """Scene i of each condition (seed ``(seed, i)``), all of one condition first."""
    return condition_plans(conditions=conditions, known=CONDITIONS, episodes_per_condition=episodes_per_condition,
                           seed=seed, max_seconds=max_seconds, task=task, labels_base=LABELS_BASE, notes=NOTES)


def run_rollouts(dataset, action_source, *, episodes_per_condition: int = 10, seed: int = 1000,
                 conditions=CONDITIONS, max_seconds: float = ROLLOUT_SECONDS, status=False, task: str | None = None,
                 image_size: tuple[int, int] = (96, 128), swap_audio: bool = False, **rig_kwargs) -> list[EpisodeResult]:
    """Closed-loop rollouts of ``action_source`` (a policy), one recorded episode each, stopping on the
    outcome (scene i of each condition from seed ``(seed, i)``). ``swap_audio``: the mic hears the scene under the other condition. Returns the session's
    results in plan order (all of the first condition, then the next)."""
    rig = UnpluggingRig(seed=seed, image_size=image_size, stop_on_outcome=True, swap_audio=swap_audio, **rig_kwargs)
    plans = rollout_plans(episodes_per_condition=episodes_per_condition, seed=seed, conditions=conditions,
                          max_seconds=max_seconds, task=task)
    with rig.session(dataset, action_source, **session_status(status)) as s:
        return s.record(plans, reset_seconds=0)


def record_demonstrations(dataset, *, episodes: int = 20, seed: int = 0, max_seconds: float = DEMO_SECONDS, status=False,
                          image_size: tuple[int, int] = (96, 128), paired: bool = False,
                          **rig_kwargs) -> list[EpisodeResult]:
    """The listening expert through the session: episode i tight when i is even, scene ``(seed, i)``
    (``paired``: ``(seed, i // 2)``, each scene once per condition). ``rig_kwargs``: ``UnpluggingRig``'s
    (``spread_scenes=True``: holding forces spread over each condition's range, ``miccheck synth unplugging
    --spread-scenes``)."""
    rig = UnpluggingRig(seed=seed, image_size=image_size, stop_on_outcome=False, **rig_kwargs)
    plans = alternating_plans(conditions=CONDITIONS, episodes=episodes, seed=seed, max_seconds=max_seconds,
                              task=TASK, labels_base=LABELS_BASE, notes=NOTES, paired=paired)
    with rig.session(dataset, ExpertSource(rig), **session_status(status)) as s:
        return s.record(plans, reset_seconds=0)
