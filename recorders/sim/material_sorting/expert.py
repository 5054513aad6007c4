"""The material-sorting demonstrator: ``PadExpert`` and ``scripted_demo`` (the expert as an action source
of the recording session is ``rig.PadExpertSource``).

The expert plans minimum-jerk joint trajectories through inverse kinematics (``..sound_sorting.expert``'s
``min_jerk``): approach, grasp the pad, press it onto the table, slide it towards the robot and back (the
drag: its face on the wood), hold still a moment, then lift and carry it to a bin, release, retract.
Every random choice is drawn when it is built, so the gesture does not depend on the condition; only
the bin it heads for does. The bin-specific motion starts right after the slide, so the slide's sound
is still in a 1 s audio window when a policy must choose.
"""
from __future__ import annotations

import numpy as np

from ..sound_sorting.expert import min_jerk
from .env import MaterialSortingSim
from .listen import tonality
from .world import BIN_CENTRES, EXPERT_PRESS, HOME_POSE, PAD_HEIGHT, inverse_kinematics

# The slide: one practised gesture (fixed, as sound sorting's shake): towards the robot and back.
SLIDE_M = 0.03          # stroke length, m
SLIDE_STROKE_S = 0.6    # seconds per stroke (min-jerk: peak 94 mm/s, mean 50 mm/s)
SLIDE_STROKES = 2
#: Tonality (``listen.tonality``) above which the listening expert says "film". Chosen on scenes
#: (500, 0..39) of both conditions, the best there (film 36/40, paper 37/40); scored on others by
#: ``benchmarks/bench_material_sorting_sim.py``.
TONALITY_THRESHOLD = 1.2


class PadExpert:
    """The demonstrator: approach, grasp, press, slide and back, hold, carry to a bin, release, retract.

    Parameters
    ----------
    sim : MaterialSortingSim
        Right after ``reset()``; the expert reads the pad's position (privileged).
    rng : numpy Generator, int or None
        Variation of the demonstration (positions, timings, press depth, drop point, final pose).
    decision : None, "left", "right" or "audio"
        None: the expert knows the condition (film -> left). "left"/"right": always that bin (a policy
        that ignores the sound). "audio": decide from what the microphone heard from the start of the
        slide to the end of the pause after it (``listen.tonality`` above ``threshold``: film).

    Call it with an observation dict once per control step (``audio_block``: the samples of the step
    just taken); it returns the joint targets (6,) float32. ``pop_events()`` gives the phase events
    (slide_start, slide_end, decision) of the last call; ``done`` is True once the retract is finished;
    ``audio_score`` is the tonality it heard (audio decisions).
    """

    def __init__(self, sim: MaterialSortingSim, rng=None, *, decision: str | None = None,
                 threshold: float = TONALITY_THRESHOLD):
        if decision not in (None, "left", "right", "audio"):
            raise ValueError(f"decision must be None, 'left', 'right' or 'audio', got {decision!r}")
        rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self.sim, self.decision_mode, self.threshold = sim, decision, float(threshold)
        hz = sim.control_rate_hz
        n = lambda seconds: max(1, int(round(seconds * hz)))  # noqa: E731 - steps for a duration
        u = rng.uniform
        pad = sim.pad_position
        q0 = sim.q.copy()
        roll = u(-12, 12)
        grip_open, grip_close = u(75, 90), u(0, 8)
        pose = lambda xyz, grip: inverse_kinematics(xyz, roll_deg=roll, gripper=grip)  # noqa: E731
        grasp_xy = pad[:2] + rng.normal(0, 0.002, 2)
        grasp_z = PAD_HEIGHT / 2 + u(-0.002, 0.002)
        press = u(*EXPERT_PRESS)         # m the jaws push the pad's face into the table (world.press_force)
        hover_z = u(0.065, 0.08)
        idle, t_approach, t_descend = u(0.15, 0.5), u(1.1, 1.5), u(0.6, 0.8)
        t_close, t_hold, t_press = u(0.35, 0.5), u(0.15, 0.3), u(0.2, 0.3)
        t_listen = u(0.15, 0.3)
        drop_jitter = u(-0.012, 0.012, 2)
        drop_hover_z, drop_z = u(0.095, 0.11), u(0.07, 0.085)
        t_carry, t_lower, t_open, t_wait, t_retract = u(1.3, 1.7), u(0.35, 0.5), u(0.3, 0.4), u(0.2, 0.3), u(1.0, 1.3)
        home = HOME_POSE + u(-4, 4, 6) * np.array([1, 1, 1, 1, 2, 0])
        # ------------------------------------------------ the common prefix
        radial = grasp_xy / np.linalg.norm(grasp_xy)       # towards the robot: -radial
        above = pose([*grasp_xy, hover_z], grip_open)
        at_pad = pose([*grasp_xy, grasp_z], grip_open)
        closed = at_pad.copy()
        closed[5] = grip_close
        pressed = pose([*grasp_xy, grasp_z - press], grip_close)
        near = pose([*(grasp_xy - SLIDE_M * radial), grasp_z - press], grip_close)
        parts = [np.repeat(q0[None], n(idle), axis=0),
                 min_jerk(q0, above, n(t_approach)),
                 min_jerk(above, at_pad, n(t_descend)),
                 min_jerk(at_pad, closed, n(t_close)),
                 np.repeat(closed[None], n(t_hold), axis=0),
                 min_jerk(closed, pressed, n(t_press))]
        self.slide_start = sum(len(p) for p in parts)
        ends = [near, pressed] * SLIDE_STROKES
        a = pressed
        for b in ends[:SLIDE_STROKES]:
            parts.append(min_jerk(a, b, n(SLIDE_STROKE_S)))
            a = b
        self.slide_end = sum(len(p) for p in parts)
        parts.append(np.repeat(a[None], n(t_listen), axis=0))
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
                min_jerk(a, over, n(t_carry)),
                min_jerk(over, low, n(t_lower)),
                min_jerk(low, opened, n(t_open)),
                np.repeat(opened[None], n(t_wait), axis=0),
                min_jerk(opened, home, n(t_retract)),
                np.repeat(home[None], n(0.3), axis=0),
            ])
        self.k = 0
        self.chosen: str | None = None
        self.audio_score = 0.0
        self._heard: list[np.ndarray] = []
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
            heard = np.concatenate(self._heard) if self._heard else np.zeros(0)
            self.audio_score = tonality(heard, self.sim.audio_rate)
            return "left" if self.audio_score > self.threshold else "right"
        return self.sim.correct_bin

    def __call__(self, obs: dict) -> np.ndarray:
        k = self.k
        if self.decision_mode == "audio" and self.slide_start < k <= len(self._prefix):
            block = obs.get("audio_block", obs.get("audio"))
            if block is not None and len(block):
                self._heard.append(np.asarray(block, dtype=np.float64).reshape(-1) / 32768.0)
        if k == self.slide_start:
            self._events.append(("slide_start", {}))
        if k == self.slide_end:
            self._events.append(("slide_end", {}))
        if k < len(self._prefix):
            a = self._prefix[k]
        else:
            if self.chosen is None:
                self.chosen = self._decide()
                data = {"bin": self.chosen}
                if self.decision_mode == "audio":
                    data["tonality"] = round(self.audio_score, 4)
                self._events.append(("decision", data))
            suffix = self._suffix[self.chosen]
            a = suffix[min(k - len(self._prefix), len(suffix) - 1)]
        self.k += 1
        return a.astype(np.float32)

    def pop_events(self) -> list[tuple[str, dict]]:
        out, self._events = self._events, []
        return out


def scripted_demo(sim: MaterialSortingSim, rng=None, *, decision: str | None = None, render: bool = True) -> dict:
    """Reset ``sim`` (next scene of its seed) and run one expert episode; returns the rollout: ``states``
    float32 (T, 6), ``actions`` float32 (T, 6), ``images`` uint8 (T+1, H, W, 3) (or None), ``audio``
    int16 (N, 1), ``times_ns`` int64 (T+1,), ``events`` (time-ordered dicts), ``slide`` (first slide step,
    first step after it), ``outcome``, ``success`` and ``expert``."""
    obs = sim.reset()
    expert = PadExpert(sim, rng, decision=decision)
    states, actions, images, audio, times, events = [], [], [obs["image"]], [], [obs["time_ns"]], []
    while not expert.done:
        a = expert({**obs, "audio_block": obs["audio"]})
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
    return {"states": np.asarray(states, np.float32), "actions": np.asarray(actions, np.float32),
            "images": np.asarray(images) if render else None, "audio": np.concatenate(audio),
            "times_ns": np.asarray(times, np.int64), "events": events,
            "slide": (expert.slide_start, expert.slide_end), "outcome": sim.outcome(), "success": sim.success(),
            "expert": expert}
