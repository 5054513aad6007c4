"""The sound-sorting demonstrator: ``ScriptedExpert`` and ``scripted_demo`` (the expert as an action
source of the recording session is ``rig.ExpertSource``).

The expert plans minimum-jerk joint trajectories through inverse kinematics: approach, grasp, lift,
shake, listen, carry to a bin, release, retract. Every random choice is drawn when it is built, so
the gesture does not depend on the condition; only the bin it heads for does.
"""
from __future__ import annotations

import numpy as np

from .env import SoundSortingSim
from .world import BIN_CENTRES, CAP_HEIGHT, HOME_POSE, inverse_kinematics

# The expert's shake (wrist flex, with the elbow at 0.45 of the amplitude).
SHAKE_HZ = 3.0
SHAKE_CYCLES = 4
SHAKE_AMPLITUDE_DEG = 12.0
SHAKE_RISE_M_S = 0.02  # the cap rises at this rate while shaken


def min_jerk(q0: np.ndarray, q1: np.ndarray, n: int) -> np.ndarray:
    """(n, 6) poses from just after q0 to q1 along a minimum-jerk profile."""
    tau = np.arange(1, n + 1) / n
    s = 10 * tau ** 3 - 15 * tau ** 4 + 6 * tau ** 5
    return q0 + (q1 - q0) * s[:, None]


class ScriptedExpert:
    """The demonstrator: approach, grasp, lift, shake, listen, carry to a bin, release, retract.

    All of its random choices (timing, heights, drop point, final pose; the
    shake itself is fixed: ``SHAKE_HZ``, ``SHAKE_CYCLES``, ``SHAKE_AMPLITUDE_DEG``)
    are drawn in the constructor in a fixed order, so they do not depend on the
    condition; only the bin it heads for does.

    Parameters
    ----------
    sim : SoundSortingSim
        Right after ``reset()``; the expert reads the cap's position (privileged).
    rng : numpy Generator, int or None
        Variation of the demonstration.
    decision : None, "left", "right" or "audio"
        None: the expert knows the condition (screw -> left). "left"/"right":
        always that bin (a policy that ignores the sound). "audio": decide from
        what the microphone heard during the shake and the pause after it (mean
        power of the first difference, a crude high-pass, above
        ``audio_threshold``): an expert that listens instead of knowing.

    The listening expert is not perfect, by design: servo and gear noise, jaw
    creaks and room sounds raise the score without a screw, and light screws in
    lined caps click near the noise floor. Measured (48 kHz, 50 Hz control, the
    expert's variation ``rng([seed, i, 1])``): over scenes (500, 0..39) of both
    conditions the score runs 1.4e-5 to 3.1e-4 with a screw and 3.9e-6 to 2.9e-5
    without (ROC AUC 0.96); the default threshold 1.8e-5 is the best one there
    (accuracy 0.90: 36/40 with, 36/40 without). On scenes (1000, 0..39), never
    used to set it: scores 7.8e-6 to 2.5e-4 with, 3.6e-6 to 2.6e-5 without, ROC
    AUC 0.92, accuracy 0.825 (32/40 with, 34/40 without). Scene by scene the
    screw only adds sound (score with > without in 40/40 pairs, median ratio
    4.2), so what the expert misses is the spread between episodes. Before these
    sounds (the old simulator) it was AUC 1.0 and accuracy 1.0 on the same
    scenes, the smallest score with a screw 2.7x the largest without.

    Call it with an observation dict, once per control step; it returns the
    joint targets (6,) float32. ``pop_events()`` gives the phase events
    (shake_start, shake_end, decision) issued at the last call; ``done`` is
    True once the retract is finished.
    """

    def __init__(self, sim: SoundSortingSim, rng=None, *, decision: str | None = None,
                 audio_threshold: float = 1.8e-5):
        if decision not in (None, "left", "right", "audio"):
            raise ValueError(f"decision must be None, 'left', 'right' or 'audio', got {decision!r}")
        rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self.sim, self.decision_mode, self.audio_threshold = sim, decision, audio_threshold
        hz = sim.control_rate_hz
        n = lambda seconds: max(1, int(round(seconds * hz)))  # noqa: E731 - steps for a duration
        u = rng.uniform
        cap = sim.cap_position
        q0 = sim.q.copy()
        roll = u(-12, 12)
        grip_open, grip_close = u(75, 90), u(0, 8)
        pose = lambda xyz, grip: inverse_kinematics(xyz, roll_deg=roll, gripper=grip)  # noqa: E731
        grasp_xy = cap[:2] + rng.normal(0, 0.002, 2)
        grasp_z = CAP_HEIGHT / 2 + u(-0.002, 0.002)
        hover_z, lift_z = u(0.065, 0.08), u(0.095, 0.105)
        idle, t_approach, t_descend = u(0.15, 0.5), u(1.1, 1.5), u(0.6, 0.8)
        # The lift and the shake are one practised gesture: a policy sees one frame, and it cannot tell the
        # phase of an oscillation whose start, frequency or length vary between demonstrations; fitting all
        # of them at once averages the shake flat (too weak to rattle). Their ranges are narrow, the shake's
        # frequency, cycles and amplitude fixed; the variation is in the positions and the other timings.
        t_close, t_hold, t_lift = u(0.35, 0.5), u(0.15, 0.3), u(0.8, 0.9)
        shake_hz, shake_cycles = SHAKE_HZ, SHAKE_CYCLES
        shake_amp, elbow_share = SHAKE_AMPLITUDE_DEG, 0.45
        t_listen = u(0.25, 0.5)
        drop_jitter = u(-0.012, 0.012, 2)
        drop_hover_z, drop_z = u(0.095, 0.11), u(0.07, 0.085)
        t_carry, t_lower, t_open, t_wait, t_retract = u(1.1, 1.5), u(0.35, 0.5), u(0.3, 0.4), u(0.2, 0.3), u(1.0, 1.3)
        home = HOME_POSE + u(-4, 4, 6) * np.array([1, 1, 1, 1, 2, 0])
        # ------------------------------------------------ the common prefix
        above = pose([*grasp_xy, hover_z], grip_open)
        at_cap = pose([*grasp_xy, grasp_z], grip_open)
        closed = at_cap.copy()
        closed[5] = grip_close
        lifted = pose([*grasp_xy, lift_z], grip_close)
        parts = [np.repeat(q0[None], n(idle), axis=0),
                 min_jerk(q0, above, n(t_approach)),
                 min_jerk(above, at_cap, n(t_descend)),
                 min_jerk(at_cap, closed, n(t_close)),
                 np.repeat(closed[None], n(t_hold), axis=0),
                 min_jerk(closed, lifted, n(t_lift))]
        self.shake_start = sum(len(p) for p in parts)
        # Shake: wrist and elbow oscillate together; a half-cosine fade over the
        # first and last half cycle keeps velocity continuous at both ends.
        ns = n(shake_cycles / shake_hz)
        t = np.arange(1, ns + 1) / hz
        fade_n = max(1, int(round(hz / shake_hz / 2)))
        window = np.ones(ns)
        ramp = 0.5 - 0.5 * np.cos(np.pi * np.arange(1, fade_n + 1) / fade_n)
        window[:fade_n] = ramp
        window[-fade_n:] = np.minimum(window[-fade_n:], ramp[::-1])
        wave = np.sin(2 * np.pi * shake_hz * t) * window
        # The shake rises slowly: shaking in place returns to the same pose every cycle, and a policy that
        # sees one frame could not tell the first cycle from the last; the height says how far it is.
        rise = lambda k: pose([*grasp_xy, lift_z + SHAKE_RISE_M_S * k / hz], grip_close)  # noqa: E731
        shake = np.stack([rise(k) for k in range(1, ns + 1)])
        shake[:, 3] += shake_amp * wave
        shake[:, 2] += elbow_share * shake_amp * wave
        top = rise(ns)
        self.shake_end = self.shake_start + ns
        parts += [shake, np.repeat(top[None], n(t_listen), axis=0)]
        self._prefix = np.concatenate(parts)
        # ------------------------------------------- one suffix per bin
        self._suffix = {}
        for name, (bx, by) in BIN_CENTRES.items():
            xy = np.array([bx, by]) + drop_jitter
            over = pose([*xy, drop_hover_z], grip_close)
            low = pose([*xy, drop_z], grip_close)
            opened = low.copy()
            opened[5] = grip_open
            self._suffix[name] = np.concatenate([
                min_jerk(top, over, n(t_carry)),
                min_jerk(over, low, n(t_lower)),
                min_jerk(low, opened, n(t_open)),
                np.repeat(opened[None], n(t_wait), axis=0),
                min_jerk(opened, home, n(t_retract)),
                np.repeat(home[None], n(0.3), axis=0),
            ])
        self.k = 0
        self.chosen: str | None = None
        self.audio_score = 0.0
        self._score_sum, self._score_n = 0.0, 0
        self._events: list[tuple[str, dict]] = []

    @property
    def n_steps(self) -> int:
        """Planned length of the demonstration in control steps."""
        return len(self._prefix) + len(self._suffix["left"])

    @property
    def done(self) -> bool:
        return self.k >= self.n_steps

    def _decide(self) -> str:
        if self.decision_mode in ("left", "right"):
            return self.decision_mode
        if self.decision_mode == "audio":
            self.audio_score = self._score_sum / max(self._score_n, 1)
            return "left" if self.audio_score > self.audio_threshold else "right"
        return self.sim.correct_bin

    def __call__(self, obs: dict) -> np.ndarray:
        k = self.k
        if self.decision_mode == "audio" and self.shake_start < k <= len(self._prefix):
            # Listen during the shake (and the pause after it, for the ringing tail):
            # mean power of the first difference, a crude high-pass that favours
            # the metallic clicks over the lower-pitched servo noise.
            block = obs.get("audio_block", obs.get("audio"))
            if block is not None and len(block) > 1:
                x = np.asarray(block, dtype=np.float64).reshape(-1) / 32768.0
                self._score_sum += float(np.sum(np.diff(x) ** 2))
                self._score_n += len(x) - 1
        if k == self.shake_start:
            self._events.append(("shake_start", {}))
        if k == self.shake_end:
            self._events.append(("shake_end", {}))
        if k < len(self._prefix):
            a = self._prefix[k]
        else:
            if self.chosen is None:
                self.chosen = self._decide()
                self._events.append(("decision", {"bin": self.chosen}))
            suffix = self._suffix[self.chosen]
            a = suffix[min(k - len(self._prefix), len(suffix) - 1)]
        self.k += 1
        return a.astype(np.float32)

    def pop_events(self) -> list[tuple[str, dict]]:
        out, self._events = self._events, []
        return out


def scripted_demo(sim: SoundSortingSim, rng=None, *, decision: str | None = None,
                  render: bool = True) -> dict:
    """Reset ``sim`` (next scene of its seed) and run one expert episode; returns the rollout.

    Returns a dict: ``states`` float32 (T, 6) observed before each action,
    ``actions`` float32 (T, 6), ``images`` uint8 (T+1, H, W, 3) (or None),
    ``audio`` int16 (N, 1) the whole episode, ``times_ns`` int64 (T+1,),
    ``events`` list of dicts (sim and expert events, time-ordered),
    ``shake`` (first shake step, first step after it), ``outcome``, ``success``
    and ``expert`` (the ScriptedExpert, e.g. for its ``audio_score``).
    """
    obs = sim.reset()
    expert = ScriptedExpert(sim, rng, decision=decision)
    states, actions, images, audio, times, events = [], [], [obs["image"]], [], [obs["time_ns"]], []
    while not expert.done:
        a = expert(obs)
        for kind, data in expert.pop_events():
            events.append({"time_ns": int(obs["time_ns"]), "kind": kind, "data": data})
        states.append(obs["state"])
        actions.append(a)
        obs = sim.step(a, render=render)
        events.extend(sim.pop_events())
        images.append(obs["image"])
        audio.append(obs["audio"])
        times.append(obs["time_ns"])
    events.sort(key=lambda e: e["time_ns"])
    return {
        "states": np.asarray(states, np.float32), "actions": np.asarray(actions, np.float32),
        "images": np.asarray(images) if render else None, "audio": np.concatenate(audio),
        "times_ns": np.asarray(times, np.int64), "events": events,
        "shake": (expert.shake_start, expert.shake_end), "outcome": sim.outcome(), "success": sim.success(),
        "expert": expert,
    }
