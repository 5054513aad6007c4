"""The motion plan of a take: when and how hard the pad touches, slides and presses.

An interaction fixes a schedule of contacts (see the package docstring, step 1). The plan holds
control-rate (``sr / CR``) curves of normal force, sliding speed, contact, motor activity and servo
load; ``poisson_times`` and ``periodic_times`` turn control-rate intensities into event positions at
sample resolution.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .dsp import CR, HOP, loguniform, smooth_random


def poisson_times(rng: np.random.Generator, rate_c: np.ndarray, sr: int, n: int) -> np.ndarray:
    """Sample indices of a Poisson process with control-rate intensity (1/s)."""
    cnt = rng.poisson(np.clip(rate_c, 0.0, None) * (CR / sr))
    idx = np.repeat(np.arange(rate_c.size), cnt) * CR + rng.integers(0, CR, int(cnt.sum()))
    return idx[idx < n]


def periodic_times(rng: np.random.Generator, rate_c: np.ndarray, sr: int, n: int,
                   irregularity: float) -> np.ndarray:
    """Sample indices of a quasi-periodic process (one event per unit phase)."""
    r = np.clip(rate_c, 0.0, None) * (1.0 + irregularity * rng.standard_normal(rate_c.size))
    phase = np.concatenate([[0.0], np.cumsum(np.clip(r, 0.0, None)) * (CR / sr)])[:-1]
    if phase[-1] < 1.0:
        return np.zeros(0, dtype=int)
    j = np.arange(1, int(phase[-1]) + 1)
    pos = np.interp(j, phase, np.arange(rate_c.size) * float(CR))
    idx = pos.astype(int)
    return idx[idx < n]


@dataclass
class Plan:
    """A take's motion: curves at the control rate ``sr / CR`` (length covers every STFT frame centre),
    the touch-downs (``impacts``: sample, approach speed ``v`` m/s, release sample, ``press``) and the
    contact intervals in samples."""

    n: int
    sr: int
    interaction: str
    force: np.ndarray                 # N
    speed: np.ndarray                 # m/s sliding speed
    contact: np.ndarray               # 0/1
    motor: np.ndarray                 # motor activity (joint speed) 0..~1.5
    load: np.ndarray                  # servo load (holding torque) 0..1
    impacts: list[dict[str, Any]]     # touch-downs
    intervals: list[tuple[int, int]]  # contact sample ranges
    params: dict[str, Any] = field(default_factory=dict)

    @property
    def frames(self) -> slice:
        return slice(0, None, HOP // CR)


def add_bump(buf: np.ndarray, sr: int, center_s: float, width_s: float, amp: float) -> None:
    """Add a Gaussian bump (control rate), evaluated only within +-4 widths."""
    cr = sr / CR
    w = max(width_s, 1e-3)
    a = max(0, int((center_s - 4 * w) * cr))
    b = min(buf.shape[0], int((center_s + 4 * w) * cr) + 1)
    if b > a:
        t = np.arange(a, b) / cr
        buf[a:b] += amp * np.exp(-0.5 * ((t - center_s) / w) ** 2)


def plan_motion(interaction: str, n: int, sr: int, rng: np.random.Generator) -> Plan:
    """The motion of one take of ``interaction`` lasting ``n`` samples at ``sr``, drawn from ``rng``."""
    nc = 4 * ((n + HOP - 1) // HOP) + 1      # covers every STFT frame centre
    plan = Plan(n=n, sr=sr, interaction=interaction, force=np.zeros(nc), speed=np.zeros(nc),
                contact=np.zeros(nc), motor=np.zeros(nc), load=np.zeros(nc), impacts=[], intervals=[])
    if interaction in ("tap", "knock"):
        _plan_impacts(plan, rng, knock=interaction == "knock")
    elif interaction == "slow_press":
        _plan_presses(plan, rng)
    elif interaction == "drag":
        _plan_drag(plan, rng)
    else:  # pragma: no cover - validated by the caller
        raise ValueError(interaction)
    return plan


def _c_idx(sample: int) -> int:
    """Control index of a sample."""
    return int(round(sample / CR))


def _plan_impacts(plan: Plan, rng: np.random.Generator, *, knock: bool) -> None:
    """Taps (rest lightly, then lift) or knocks (bounce straight back): 1..N brief impacts, one per slot
    so that they are spread over the take, with the joints moving before and after each."""
    n, sr = plan.n, plan.sr
    dur, cr = n / sr, sr / CR
    m1 = min(dur, 1.0)               # the first second, or the whole of a shorter take
    force, contact, motor = plan.force, plan.contact, plan.motor
    impacts, intervals, params = plan.impacts, plan.intervals, plan.params
    # One impact per slot so that they are spread over the take.
    rate = rng.uniform(1.6, 2.5)
    n_ev = max(1, int(round(dur * rate)))
    lo, hi = 0.08 * m1, dur - (0.12 if knock else 0.2) * m1
    edges = np.linspace(lo, hi, n_ev + 1)
    times, vels, durs, holds = [], [], [], []
    for k in range(n_ev):
        a, b = edges[k], edges[k + 1]
        t0 = rng.uniform(a + 0.1 * (b - a), b - 0.35 * (b - a))
        if knock:
            v = loguniform(rng, 0.12, 0.35)
            d = rng.uniform(0.008, 0.03)          # bounces straight back
            f_hold = 0.0
        else:
            v = loguniform(rng, 0.03, 0.1)
            d = rng.uniform(0.04, 0.16)           # rests lightly, then lifts
            f_hold = rng.uniform(0.2, 1.2)
        s0 = int(t0 * sr)
        s1 = min(n, s0 + max(2, int(d * sr)))
        times.append(t0); vels.append(v); durs.append(d); holds.append(f_hold)
        intervals.append((s0, s1))
        impacts.append(dict(sample=s0, v=v, release=s1))
        a_c, b_c = _c_idx(s0), max(_c_idx(s1), _c_idx(s0) + 1)
        contact[a_c:b_c] = 1.0
        if knock:   # short, decaying press as the gripper rebounds
            seg = np.arange(b_c - a_c) / cr
            force[a_c:b_c] = np.maximum(force[a_c:b_c], 4.0 * (v / 0.3) * np.exp(-seg / 0.004))
        else:
            force[a_c:b_c] = np.maximum(force[a_c:b_c], f_hold)
        # approach before / retreat after: joint motion
        w = 0.09 if knock else 0.14
        amp = (1.0 if knock else 0.55) * rng.uniform(0.8, 1.2)
        add_bump(motor, sr, t0 - 1.3 * w, w, amp)
        add_bump(motor, sr, s1 / sr + 1.3 * w, w, amp)
    params.update(n_events=n_ev, event_times_s=times, approach_speed_mps=vels,
                  contact_dur_s=durs, tap_hold_force_n=holds)


def _plan_presses(plan: Plan, rng: np.random.Generator) -> None:
    """One or two slow press-hold-release cycles; the servo limit-cycles while holding."""
    n, sr = plan.n, plan.sr
    dur, cr = n / sr, sr / CR
    m1 = min(dur, 1.0)               # the first second, or the whole of a shorter take
    force, contact, motor, load = plan.force, plan.contact, plan.motor, plan.load
    impacts, intervals, params = plan.impacts, plan.intervals, plan.params
    tc = np.arange(force.size) / cr
    n_cyc = 1 if rng.random() < 0.6 else 2
    span0, span1 = rng.uniform(0.08, 0.3) * m1, dur - rng.uniform(0.08, 0.3) * m1
    bounds = np.linspace(span0, span1, n_cyc + 1)
    cyc = []
    for k in range(n_cyc):
        gap = 0.0 if k == 0 else rng.uniform(0.08, 0.2)
        t_on, t_off = bounds[k] + gap, bounds[k + 1]
        L = t_off - t_on
        t_ramp = min(rng.uniform(0.3, 1.0), 0.4 * L)
        t_rel = min(rng.uniform(0.15, 0.45), 0.25 * L)
        f_hold = loguniform(rng, 1.5, 12.0)
        v_app = loguniform(rng, 0.004, 0.02)
        f_j = rng.uniform(6.0, 25.0)           # servo hold limit cycle
        jit = rng.uniform(0.01, 0.05)
        s_on, s_off = int(t_on * sr), min(n, int(t_off * sr))
        a_c, b_c = _c_idx(s_on), _c_idx(s_off)
        tt = tc[a_c:b_c] - t_on
        up = 0.5 - 0.5 * np.cos(np.pi * np.clip(tt / t_ramp, 0, 1))
        down = 0.5 - 0.5 * np.cos(np.pi * np.clip((L - tt) / t_rel, 0, 1))
        prof = f_hold * np.minimum(up, down)
        sq = np.sign(np.sin(2 * np.pi * f_j * tt + rng.uniform(0, 2 * np.pi)))
        prof *= 1.0 + jit * sq * (np.minimum(up, down) > 0.99)
        force[a_c:b_c] = prof
        contact[a_c:b_c] = 1.0
        intervals.append((s_on, s_off))
        impacts.append(dict(sample=s_on, v=v_app, release=s_off, press=True))
        add_bump(motor, sr, t_on - 0.15, 0.12, 0.6)
        add_bump(motor, sr, t_off + 0.15, 0.12, 0.6)
        motor[a_c:b_c] += 0.25 * np.clip(np.gradient(prof) * cr * t_ramp / f_hold, 0, 1.0)
        load[a_c:b_c] = prof / 12.0
        cyc.append(dict(t_on=t_on, t_off=t_off, ramp_s=t_ramp, release_s=t_rel,
                        hold_force_n=f_hold, approach_speed_mps=v_app,
                        jitter_hz=f_j, jitter_rel=jit))
    params.update(n_cycles=n_cyc, cycles=cyc)


def _plan_drag(plan: Plan, rng: np.random.Generator) -> None:
    """One long sliding contact whose speed ramps at both ends and dips to zero at each reversal."""
    n, sr = plan.n, plan.sr
    dur, cr = n / sr, sr / CR
    m1 = min(dur, 1.0)               # the first second, or the whole of a shorter take
    force, speed, contact, motor, load = plan.force, plan.speed, plan.contact, plan.motor, plan.load
    impacts, intervals, params = plan.impacts, plan.intervals, plan.params
    t_on = rng.uniform(0.08, 0.3) * m1
    t_off = dur - rng.uniform(0.08, 0.3) * m1
    s_on, s_off = int(t_on * sr), min(n, int(t_off * sr))
    a_c, b_c = _c_idx(s_on), _c_idx(s_off)
    L = b_c - a_c
    v0 = loguniform(rng, 0.02, 0.2)
    f0 = loguniform(rng, 0.8, 8.0)
    n_rev = int(rng.integers(0, 4))
    tt = np.arange(L) / cr
    Ls = L / cr
    # speed ramps at both ends and dips to zero at each direction reversal
    env = np.minimum(np.clip(tt / 0.15, 0, 1), np.clip((Ls - tt) / 0.15, 0, 1))
    rev_t = np.sort(rng.uniform(0.15 * Ls, 0.85 * Ls, n_rev)) if n_rev else np.zeros(0)
    for r in rev_t:
        env = env * (1.0 - np.exp(-0.5 * ((tt - r) / 0.06) ** 2))
    fluct = 1.0 + 0.25 * smooth_random(rng, L, max(2, int(Ls * 3)))
    v = v0 * env * np.clip(fluct, 0.3, 2.0)
    fprof = f0 * np.clip(1.0 + 0.2 * smooth_random(rng, L, max(2, int(Ls * 4))), 0.3, 2.0)
    fprof *= np.minimum(np.clip(tt / 0.05, 0, 1), np.clip((Ls - tt) / 0.05, 0, 1)) * 0.9 + 0.1
    speed[a_c:b_c] = v
    force[a_c:b_c] = fprof
    contact[a_c:b_c] = 1.0
    intervals.append((s_on, s_off))
    impacts.append(dict(sample=s_on, v=loguniform(rng, 0.01, 0.05), release=s_off, press=True))
    add_bump(motor, sr, t_on - 0.15, 0.12, 0.5)
    add_bump(motor, sr, t_off + 0.15, 0.12, 0.5)
    motor[a_c:b_c] += 0.2 + 4.0 * v
    load[a_c:b_c] = fprof / 12.0
    params.update(speed_mps=v0, normal_force_n=f0, n_reversals=n_rev,
                  reversal_times_s=(rev_t + t_on).tolist(), t_on=t_on, t_off=t_off,
                  mean_speed_mps=float(v.mean()) if L else 0.0)
