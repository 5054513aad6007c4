"""The unplugging demonstrator: ``UnplugExpert`` (and ``click_score``, how it hears the release).

The expert approaches the plug, grasps it, pulls it slowly along the socket's axis and, when it decides
the plug came free, stops, lifts it away and holds it. When to stop is the whole task:

* ``mode="listen"`` (the demonstrator, and what a policy must learn): stop at the first control step
  whose audio holds a click (``click_score`` above ``click_threshold``), as a person teleoperating with
  the sound would;
* ``mode="fixed"``: stop after ``pull_seconds`` of pulling whatever it hears (an open-loop puller);
* ``mode="informed"``: stop one step after the plug came free (privileged: reads the simulator).

The threshold was set on scenes (500, 0-19) of both conditions: the largest score while pulling before the
release was 0.0071 (scrape bursts, room clanks, gear ticks), the smallest in the two steps after it 0.0093;
``CLICK_THRESHOLD`` lies between. It can be fooled (a loud room clank stops the pull early: gave up; a
quiet click missed: yank); on scenes (2000, 0-19), never used to set it, it unplugged 40 of 40
(``benchmarks/bench_unplugging_sim.py``).

Every random choice is drawn in the constructor in a fixed order, so the gesture up to the stop is the same
under both conditions of a scene and in every mode; only when it stops differs.
"""
from __future__ import annotations

import numpy as np

from ..sound_sorting.expert import min_jerk
from .env import UnpluggingSim
from .world import HOME_POSE, PULL_AXIS, inverse_kinematics

PULL_SPEED = 0.003      # m/s along the socket's axis
PULL_LIMIT_S = 6.0      # the longest pull the expert tries (past the jaws' grip limit for any socket)
CLICK_FRAME = 48        # samples per frame of ``click_score`` (1 ms at 48 kHz)
CLICK_THRESHOLD = 0.008  # ``click_score`` above which a step holds a click (benchmarks/bench_unplugging_sim.py)
LISTEN_AFTER_S = 0.1    # the expert starts listening this long into the pull (the grasp's creaks fade)


def click_score(block) -> float:
    """How click-like a block of int16 samples (n,) or (n, 1) is: the largest RMS of its first difference
    (a crude high-pass) over 1 ms frames, full scale 1.0. A sharp high-pitched click scores high; the
    servo hum, knocks and the friction hiss, low and slow, score little."""
    x = np.asarray(block, dtype=np.float64).reshape(-1) / 32768.0
    if len(x) < 2:
        return 0.0
    d = np.diff(x)
    m = len(d) // CLICK_FRAME * CLICK_FRAME
    if m == 0:
        return float(np.sqrt(np.mean(d * d)))
    return float(np.sqrt(np.mean(d[:m].reshape(-1, CLICK_FRAME) ** 2, axis=1)).max())


class UnplugExpert:
    """Approach, grasp, pull until the release, stop, lift, hold (module docstring for ``mode``).

    ``sim``: right after ``reset()`` (the expert reads the plug's position: privileged). ``rng``: the
    demonstration's variation (Generator, int or None). Call it with an observation dict once per control
    step (``audio_block``, else ``audio``: the samples of the step just taken); it returns joint targets
    (6,) float32. ``pop_events()`` gives its phase events (pull_start, pull_stop with ``reason``: heard,
    informed, fixed, limit; lift_start); ``done`` once the final hold is over; ``stop_step`` the control
    step it stopped pulling at (None before), ``pull_steps`` how many pull steps it took.
    """

    def __init__(self, sim: UnpluggingSim, rng=None, *, mode: str = "listen", pull_seconds: float | None = None,
                 click_threshold: float = CLICK_THRESHOLD):
        if mode not in ("listen", "fixed", "informed"):
            raise ValueError(f"mode must be 'listen', 'fixed' or 'informed', got {mode!r}")
        if mode == "fixed" and (pull_seconds is None or pull_seconds < 0):
            raise ValueError("mode 'fixed' needs pull_seconds >= 0")
        rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self.sim, self.mode, self.click_threshold = sim, mode, float(click_threshold)
        self.pull_seconds = None if pull_seconds is None else float(pull_seconds)
        hz = sim.control_rate_hz
        self.hz = hz
        n = lambda seconds: max(1, int(round(seconds * hz)))  # noqa: E731 - steps for a duration
        u = rng.uniform
        grip = sim.plug_position
        q0 = sim.q.copy()
        self.roll = u(-8, 8)
        grip_open, self.grip_close = u(55, 75), u(0, 8)
        self.grasp = np.array([grip[0] + rng.normal(0, 0.0015), grip[1] + rng.normal(0, 0.0015), grip[2] + u(-0.0015, 0.0015)])
        hover_z = u(0.06, 0.075)
        idle, t_approach, t_descend, t_close, t_hold = u(0.15, 0.5), u(1.1, 1.5), u(0.6, 0.8), u(0.3, 0.45), u(0.2, 0.35)
        self.t_pause, self.lift_z, self.t_lift, self.t_end = u(0.1, 0.2), u(0.035, 0.05), u(0.7, 0.9), u(0.4, 0.6)
        self.home = HOME_POSE + u(-4, 4, 6) * np.array([1, 1, 1, 1, 2, 0])   # drawn for symmetry with sound sorting
        pose = self._pose
        above = pose([self.grasp[0], self.grasp[1], hover_z], grip_open)
        at = pose(self.grasp, grip_open)
        closed = at.copy()
        closed[5] = self.grip_close
        parts = [np.repeat(q0[None], n(idle), axis=0), min_jerk(q0, above, n(t_approach)),
                 min_jerk(above, at, n(t_descend)), min_jerk(at, closed, n(t_close)),
                 np.repeat(closed[None], n(t_hold), axis=0)]
        self._prefix = np.concatenate(parts)
        self.pull_start = len(self._prefix)
        steps = int(round(PULL_LIMIT_S * hz))
        self._pull = np.stack([pose(self.grasp + PULL_AXIS * PULL_SPEED * (j + 1) / hz, self.grip_close)
                               for j in range(steps)])
        self._suffix: np.ndarray | None = None
        self.k = 0
        self.stop_step: int | None = None
        self.pull_steps = 0
        self.scores: list[float] = []
        self._events: list[tuple[str, dict]] = []

    def _pose(self, xyz, grip: float) -> np.ndarray:
        return inverse_kinematics(xyz, roll_deg=self.roll, gripper=grip)

    @property
    def done(self) -> bool:
        return self._suffix is not None and self.k >= self.stop_step + len(self._suffix)

    def _should_stop(self, obs: dict) -> str | None:
        j = self.k - self.pull_start   # pull steps taken so far
        if j >= len(self._pull):
            return "limit"
        if self.mode == "fixed":
            return "fixed" if j >= int(round(self.pull_seconds * self.hz)) else None
        if self.mode == "informed":
            return "informed" if self.sim.connector.state != "seated" else None
        block = obs.get("audio_block", obs.get("audio"))
        score = click_score(block) if block is not None else 0.0
        self.scores.append(score)
        if j >= LISTEN_AFTER_S * self.hz and score > self.click_threshold:
            return "heard"
        return None

    def _stop(self, reason: str) -> None:
        hz = self.hz
        n = lambda seconds: max(1, int(round(seconds * hz)))  # noqa: E731
        j = self.k - self.pull_start
        here = self._pull[j - 1] if j > 0 else self._prefix[-1]
        at = self.grasp + PULL_AXIS * PULL_SPEED * j / hz
        up = self._pose([at[0], at[1], at[2] + self.lift_z], self.grip_close)
        self._suffix = np.concatenate([np.repeat(here[None], n(self.t_pause), axis=0), min_jerk(here, up, n(self.t_lift)),
                                       np.repeat(up[None], n(self.t_end), axis=0)])
        self.stop_step, self.pull_steps = self.k, j
        self._events.append(("pull_stop", {"reason": reason, "pull_s": round(j / hz, 3)}))

    def __call__(self, obs: dict) -> np.ndarray:
        k = self.k
        if k < self.pull_start:
            a = self._prefix[k]
        else:
            if k == self.pull_start:
                self._events.append(("pull_start", {}))
            if self._suffix is None:
                reason = self._should_stop(obs)
                if reason is not None:
                    self._stop(reason)
            if self._suffix is None:
                a = self._pull[k - self.pull_start]
            else:
                i = k - self.stop_step
                if i == int(round(self.t_pause * self.hz)):
                    self._events.append(("lift_start", {}))
                a = self._suffix[min(i, len(self._suffix) - 1)]
        self.k += 1
        return a.astype(np.float32)

    def pop_events(self) -> list[tuple[str, dict]]:
        out, self._events = self._events, []
        return out


def scripted_demo(sim: UnpluggingSim, rng=None, *, mode: str = "listen", pull_seconds: float | None = None,
                  render: bool = False, max_steps: int = 2000) -> dict:
    """Reset ``sim`` (its next scene) and run one expert episode. Returns ``states`` float32 (T, 6),
    ``actions`` (T, 6), ``images`` (T+1, H, W, 3) or None, ``audio`` int16 (N, 1), ``events`` (sim and
    expert, time-ordered), ``outcome``, ``failure``, ``success``, ``expert``."""
    obs = sim.reset()
    expert = UnplugExpert(sim, rng, mode=mode, pull_seconds=pull_seconds)
    states, actions, images, audio, events = [], [], [obs["image"]], [], []
    while not expert.done and len(actions) < max_steps:
        a = expert(obs)
        events += [{"time_ns": int(obs["time_ns"]), "kind": kd, "data": d} for kd, d in expert.pop_events()]
        states.append(obs["state"])
        actions.append(a)
        obs = sim.step(a, render=render)
        events += sim.pop_events()
        images.append(obs["image"])
        audio.append(obs["audio"])
    events.sort(key=lambda e: e["time_ns"])
    return {"states": np.asarray(states, np.float32), "actions": np.asarray(actions, np.float32),
            "images": np.asarray(images) if render else None, "audio": np.concatenate(audio),
            "events": events, "outcome": sim.outcome(), "failure": sim.failure(), "success": sim.success(),
            "expert": expert}
