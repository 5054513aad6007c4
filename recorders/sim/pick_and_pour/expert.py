"""The pick-and-pour demonstrator: ``PourExpert`` and ``run_expert`` (the expert as an action source of the
recording session is ``rig.ExpertSource``).

The expert plans minimum-jerk joint trajectories through inverse kinematics (the sound-sorting
``min_jerk`` and ``inverse_kinematics``): approach the cap open, descend, close quickly to just wider
than any cap, then close slowly, **listening**, until it hears firm contact; then hold, lift, carry the
cap over the target container, tilt it to pour the screw out, tilt it back and hold it.

How it closes (``closing``):

* ``"listen"``: it stops once the pad's press noise (``firm_contact_level``: the RMS of the step's audio in
  the press band) stays above ``threshold`` for ``confirm`` steps in a row, as a teleoperator closing by
  ear would. The press noise grows with the grip force, so it stops near one force whatever the cap.
  It is not perfect, by design: the mic gain (+-1.6 dB) and the pad's level (+-3 dB) differ per episode, and a
  room sound in the band can stop it early; and a soft cap creaks more quietly per newton than a stiff
  one, so it squeezes soft caps harder (some buckle) and stiff ones more lightly (some slip).
* ``"fixed"``: it closes to ``fixed_width_mm`` of jaw setpoint and stops, deaf: what a controller that
  only sees can do, since the camera does not resolve the cap's size and stiffness.
* ``"oracle"``: it stops when the true grip force reaches ``firm_n`` (privileged; for tests).

All random choices are drawn in the constructor, in a fixed order, so the gesture does not depend on the
condition; only when it stops closing does (and that decides what follows).
"""
from __future__ import annotations

import numpy as np

from ..sound_sorting.expert import min_jerk
from ..sound_sorting.world import BIN_CENTRES, CAP_HEIGHT, HOME_POSE, inverse_kinematics
from .pad_sounds import PRESS_BAND_HZ
from .world import CAP_DIAMETER_MM, TARGET, width_to_pct

PRECLOSE_MM = CAP_DIAMETER_MM[1] + 3.0   # the fast close stops this wide: no cap is touched yet
MIN_WIDTH_MM = 18.0                      # a closing that hears nothing stops here
CLOSE_RATE_MM_S = (4.5, 5.5)             # the slow, listening close
FIRM_THRESHOLD = 0.0088                  # press-band RMS (full scale) that means firm contact (about 2 N)
FIRM_N = 2.0                             # the oracle's firm contact


def firm_contact_level(block, sample_rate: int) -> float:
    """RMS (float full scale) of int16 samples ``block`` (n,) or (n, 1) in the pad's press band."""
    x = np.asarray(block, dtype=np.float64).reshape(-1) / 32768.0
    if len(x) < 16:
        return 0.0
    spec = np.fft.rfft(x * np.hanning(len(x)))
    f = np.fft.rfftfreq(len(x), 1.0 / sample_rate)
    band = (f >= PRESS_BAND_HZ[0]) & (f <= PRESS_BAND_HZ[1])
    # Parseval with the Hann window's power (3/8): the band's share of the RMS.
    return float(np.sqrt(2.0 * np.sum(np.abs(spec[band]) ** 2) / (len(x) ** 2 * 0.375)))


class PourExpert:
    """The demonstrator (module docstring). Call it with an observation dict (``state``, and ``audio_block``
    or ``audio``: the last step's int16 samples) once per control step; it returns the joint targets (6,)
    float32. ``pop_events()`` gives its phase events (close_start, closed, tilt_start, tilt_end);
    ``done`` is True once it has tilted back and held; ``closed_width_mm`` is where it stopped closing."""

    def __init__(self, sim, rng=None, *, closing: str = "listen", fixed_width_mm: float | None = None,
                 threshold: float = FIRM_THRESHOLD, confirm: int = 2, firm_n: float = FIRM_N):
        if closing not in ("listen", "fixed", "oracle"):
            raise ValueError(f"closing must be 'listen', 'fixed' or 'oracle', got {closing!r}")
        if closing == "fixed" and fixed_width_mm is None:
            raise ValueError("closing='fixed' needs fixed_width_mm")
        rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self.sim, self.closing, self.fixed_width_mm = sim, closing, fixed_width_mm
        self.threshold, self.confirm, self.firm_n = float(threshold), int(confirm), float(firm_n)
        self.hz = hz = sim.control_rate_hz
        n = self._n
        u = rng.uniform
        cap = sim.cap_position
        q0 = sim.q.copy()
        self.roll = u(-8, 8)
        grip_open = u(75, 88)
        grasp_xy = cap[:2] + rng.normal(0, 0.0015, 2)
        grasp_z = CAP_HEIGHT / 2 + u(-0.002, 0.002)
        hover_z = u(0.065, 0.08)
        idle, t_approach, t_descend, t_preclose = u(0.15, 0.4), u(1.1, 1.4), u(0.6, 0.8), u(0.25, 0.35)
        self.close_rate = u(*CLOSE_RATE_MM_S)
        self.t_hold, self.t_lift, self.lift_z = u(0.25, 0.4), u(0.8, 1.0), u(0.10, 0.115)
        bx, by = BIN_CENTRES[TARGET]
        self.pour_xy = np.array([bx, by]) + u(-0.01, 0.01, 2)
        self.pour_z, self.t_carry = u(0.115, 0.13), u(1.2, 1.5)
        self.tilt_max, self.t_tilt, self.t_wait, self.t_back = u(82, 88), u(1.1, 1.4), u(0.5, 0.7), u(0.9, 1.1)
        self.home = HOME_POSE + u(-4, 4, 6) * np.array([1, 1, 1, 1, 2, 0])
        above = self._pose([*grasp_xy, hover_z], grip_open)
        self.at_cap = self._pose([*grasp_xy, grasp_z], grip_open)
        self.grasp_xy = grasp_xy
        pre = self.at_cap.copy()
        pre[5] = width_to_pct(PRECLOSE_MM)
        self._prefix = np.concatenate([np.repeat(q0[None], n(idle), axis=0), min_jerk(q0, above, n(t_approach)),
                                       min_jerk(above, self.at_cap, n(t_descend)),
                                       min_jerk(self.at_cap, pre, n(t_preclose))])
        self.close_start = len(self._prefix)
        self.width = PRECLOSE_MM               # the commanded jaw setpoint during the slow close
        self._loud = 0
        self.closed_width_mm: float | None = None
        self._suffix: np.ndarray | None = None
        self.k = 0
        self._events: list[tuple[str, dict]] = []

    def _n(self, seconds: float) -> int:
        return max(1, int(round(seconds * self.hz)))

    def _pose(self, xyz, grip: float, pitch: float = 180.0) -> np.ndarray:
        return inverse_kinematics(xyz, pitch_deg=pitch, roll_deg=self.roll, gripper=grip)

    @property
    def done(self) -> bool:
        return self._suffix is not None and self.k >= self.close_start + self._n_close + len(self._suffix)

    def _plan_rest(self) -> None:
        """Hold, lift, carry, tilt, wait, tilt back, hold, with the jaws at the setpoint where it stopped."""
        n, g = self._n, width_to_pct(self.closed_width_mm)
        closed = self.at_cap.copy()
        closed[5] = g
        lifted = self._pose([*self.grasp_xy, self.lift_z], g)
        over = self._pose([*self.pour_xy, self.pour_z], g)
        def tilt_path(seconds: float, start: float, end: float) -> np.ndarray:
            m = n(seconds)
            tau = np.arange(1, m + 1) / m
            s = 10 * tau ** 3 - 15 * tau ** 4 + 6 * tau ** 5
            return np.stack([self._pose([*self.pour_xy, self.pour_z], g, 180.0 - (start + (end - start) * v))
                             for v in s])
        tilt = tilt_path(self.t_tilt, 0.0, self.tilt_max)
        back = tilt_path(self.t_back, self.tilt_max, 0.0)
        parts = [np.repeat(closed[None], n(self.t_hold), axis=0), min_jerk(closed, lifted, n(self.t_lift)),
                 min_jerk(lifted, over, n(self.t_carry))]
        self.tilt_start = self.close_start + self._n_close + sum(len(p) for p in parts)
        parts += [tilt, np.repeat(tilt[-1][None], n(self.t_wait), axis=0)]
        self.tilt_end = self.close_start + self._n_close + sum(len(p) for p in parts)
        parts += [back, np.repeat(back[-1][None], n(0.4), axis=0)]
        self._suffix = np.concatenate(parts)

    def _stop_closing(self, obs: dict) -> bool:
        if self.closing == "fixed":
            return self.width <= self.fixed_width_mm
        if self.closing == "oracle":
            return self.sim.force >= self.firm_n
        block = obs.get("audio_block", obs.get("audio"))
        level = 0.0 if block is None else firm_contact_level(block, self.sim.audio_rate)
        self._loud = self._loud + 1 if level > self.threshold else 0
        return self._loud >= self.confirm

    def __call__(self, obs: dict) -> np.ndarray:
        k = self.k
        self.k += 1
        if k < self.close_start:
            return self._prefix[k].astype(np.float32)
        if self._suffix is None:
            if k == self.close_start:
                self._events.append(("close_start", {}))
            if self._stop_closing(obs) or self.width <= MIN_WIDTH_MM:
                self.closed_width_mm = float(self.width)
                self._n_close = k - self.close_start
                self._events.append(("closed", {"width_mm": round(self.width, 3), "by": self.closing,
                                                "gripper_pct": round(width_to_pct(self.width), 3)}))
                self._plan_rest()
            else:
                self.width = max(self.width - self.close_rate / self.hz, MIN_WIDTH_MM)
                a = self.at_cap.copy()
                a[5] = width_to_pct(self.width)
                return a.astype(np.float32)
        j = k - self.close_start - self._n_close
        if j == self.tilt_start - self.close_start - self._n_close:
            self._events.append(("tilt_start", {}))
        if k == self.tilt_end:
            self._events.append(("tilt_end", {}))
        return self._suffix[min(j, len(self._suffix) - 1)].astype(np.float32)

    def pop_events(self) -> list[tuple[str, dict]]:
        out, self._events = self._events, []
        return out


def run_expert(sim, rng=None, *, render: bool = False, max_steps: int = 2000, **expert_kwargs) -> dict:
    """Reset ``sim`` (its next scene) and run one expert episode without the session, stopping once it is
    done or the episode is decided and the expert finished. Returns ``sim.summary()`` plus ``events``
    (sim and expert events, time-ordered), ``closed_width_mm`` and ``images`` (with ``render``)."""
    obs = sim.reset()
    expert = PourExpert(sim, rng, **expert_kwargs)
    events, images = [], [obs["image"]] if render else None
    for _ in range(max_steps):
        if expert.done:
            break
        a = expert(obs)
        for kind, data in expert.pop_events():
            events.append({"time_ns": int(obs["time_ns"]), "kind": kind, "data": data})
        obs = sim.step(a, render=render)
        events.extend(sim.pop_events())
        if render:
            images.append(obs["image"])
    events.sort(key=lambda e: e["time_ns"])
    return {**sim.summary(), "events": events, "closed_width_mm": expert.closed_width_mm,
            "images": images, "expert": expert}


__all__ = ["PourExpert", "run_expert", "firm_contact_level"]
