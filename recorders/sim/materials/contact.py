"""Object and contact sound of a take: excitation at the contact and the object's response.

Steps 2 and 3 of the package docstring: Hertzian impacts, press and skin excitation, friction and
texture noise, squeak and discrete texture events, all driving the object's modal bank; the result is
the vibration before the pad/air coupling of the mic chain.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from .dsp import (
    CR,
    HOP,
    NFFT,
    NOISE_SCALE,
    add_at,
    fast_len,
    istft,
    loguniform,
    modal_ir,
    resonator_ir,
    smooth_random,
    unit_noise_stft,
)
from .plan import Plan, periodic_times, poisson_times
from .tables import COMPLIANT, EVENTS, RIGID, TEXTURE

V_REF = 0.05        # m/s, reference approach / sliding speed
T_REF = 1.8e-3      # s, pad-only Hertz contact duration at V_REF
F_REF = 2.0         # N, pad-only peak force at V_REF
MODAL_GAIN = 200.0  # full-scale units per (N s) of impulse per unit modal amplitude
SLAP_GAIN = 0.0008  # full-scale units per N of direct pad slap


def hertz_pulse(T_s: float, F: float, sr: int) -> np.ndarray:
    L = max(2, int(math.ceil(T_s * sr)))
    t = (np.arange(L) + 0.5) / L
    return F * np.sin(np.pi * t) ** 1.5


def k_series(k_a: float, k_b: float) -> float:
    # Hertz contacts in series: compliances add as k^(-2/3).
    return (k_a ** (-2.0 / 3.0) + k_b ** (-2.0 / 3.0)) ** -1.5


def hertz_params(k_eff: float, v: float) -> tuple[float, float]:
    """Contact duration (s) and peak force (N) for approach speed v (m/s)."""
    T = T_REF * k_eff ** -0.4 * (v / V_REF) ** -0.2
    F = F_REF * k_eff ** 0.4 * (v / V_REF) ** 1.2
    return T, F


def draw_modes(spec: dict[str, Any], rng: np.random.Generator) -> dict[str, Any]:
    fill = rng.uniform(*spec.get("fill", (0.92, 1.08)))   # size / fill level
    pos = rng.uniform(0.05, 0.95)                          # where the pad lands
    t60_mult = loguniform(rng, 0.75, 1.35)                # grip / support damping
    # group weights / damping per impact-site variant (wooden table)
    variant, g_w, g_t = "", [1.0] * len(spec["groups"]), [1.0] * len(spec["groups"])
    if "variants" in spec:
        names = list(spec["variants"])
        probs = np.array([spec["variants"][k][0] for k in names])
        variant = names[int(rng.choice(len(names), p=probs / probs.sum()))]
        v = spec["variants"][variant][1]
        g_w = [rng.uniform(*v["panel_weight"]), rng.uniform(*v["local_weight"])]
        g_t = [1.0, rng.uniform(*v["local_t60_mult"])]
    freqs, t60s, amps = [], [], []
    for gi, g in enumerate(spec["groups"]):
        f0 = loguniform(rng, *g["f0"]) * fill
        t60_0 = loguniform(rng, *g["t60"]) * t60_mult * g_t[gi]
        g_gain = g["gain"] * g_w[gi]
        for k, r in enumerate(g["ratios"]):
            ratio = max(r * (1.0 + g["jitter"] * rng.standard_normal()), 0.2)
            f = f0 * ratio
            t60 = t60_0 * ratio ** (-g["p"]) * loguniform(rng, 0.8, 1.25)
            # mode-shape factor at the landing point times a random coupling
            shape = 0.25 + 0.75 * abs(math.sin(math.pi * (k + 1) * pos + gi))
            a = g_gain * ratio ** g["slope"] * shape * loguniform(rng, 0.5, 1.6)
            if g.get("doublet"):
                # imperfect axisymmetry splits shell modes into beating pairs
                split = loguniform(rng, *g["doublet"])
                share = rng.uniform(0.3, 0.7)
                freqs += [f * (1 - split / 2), f * (1 + split / 2)]
                t60s += [t60, t60 * loguniform(rng, 0.8, 1.25)]
                amps += [a * share, a * (1 - share)]
            else:
                freqs.append(f); t60s.append(t60); amps.append(a)
    return dict(freqs=np.array(freqs), t60s=np.array(t60s), amps=np.array(amps),
                fill=fill, landing_pos=pos, t60_mult=t60_mult, site=variant,
                group_weights=g_w)


V_GRID = np.geomspace(5e-4, 1.0, 72)   # speed quantisation for texture spectra


def texture_table(bins: np.ndarray, lam: float, beta: float, hf: float) -> np.ndarray:
    """Interface-noise amplitude spectra (speeds x bins) for V_GRID."""
    fp = V_GRID[:, None] / lam                       # texture peak f = v / lambda
    x = bins[None, :] / fp
    # bump at the texture peak with a power-law roll-off above it, plus a weak
    # broadband floor from sub-texture roughness
    shape = 2.0 * x / (1.0 + x * x) ** (0.5 + beta / 2.0)
    shape += 0.15 * (1.0 + (x / 4.0) ** 2) ** (-beta / 2.0)
    lp = 1.0 / np.sqrt(1.0 + (bins / hf) ** 4)         # material/pad HF loss
    hp = bins / np.sqrt(bins ** 2 + 40.0 ** 2)        # no DC
    return (shape * (lp * hp)[None, :]).astype(np.float32)


def contact_sound(material: str, plan: Plan, rng: np.random.Generator,
                  P: dict[str, Any]) -> tuple[np.ndarray, float]:
    """Object + interface vibration before the pad/air coupling, float (n,); also the object's airborne
    share g_air.

    Two excitations are summed: ``eA``, the structural force into the object (rings its modal bank), and
    ``eC``, interface sound heard through the pad only. Draws from ``rng`` in a fixed order (modes,
    stiffness, impacts, press, muscle, friction, squeak, texture events) and records the draws in ``P``.
    """
    n, sr = plan.n, plan.sr
    rigid = material in RIGID
    spec = RIGID[material] if rigid else COMPLIANT[material]
    freqs, t60s, amps = _object_modes(spec, plan.interaction, rng, P)
    eA = np.zeros(n)   # structural force into the object (-> modal bank)
    eC = np.zeros(n)   # direct interface sound (-> pad only)
    _impacts(eA, eC, spec, plan, rng, P)
    dF = np.gradient(plan.force)
    dF[np.abs(dF) > 0.01] = 0.0     # drop the servo-jitter steps: ramp rate only
    dF *= sr / CR                   # N/s, control rate
    if plan.interaction == "slow_press":
        _press_excitation(eA, eC, plan, dF, rng)
    if material == "human_skin":
        _muscle_sound(eA, plan, rng, P)
    _friction_noise(eA, eC, TEXTURE[material], plan, dF, rng, P)
    # stick-slip squeak on smooth rigid surfaces (drag): drives the modes
    if rigid and plan.interaction == "drag" and rng.random() < spec.get("squeak", 0.0):
        _squeak(eA, plan, rng, P)
    ev_bufs = _texture_events(EVENTS.get(material, []), plan, dF, rng, P)

    # --- object response: modal bank on A, event resonators; one inverse FFT ---
    # eA is a force (N) per sample: dividing by sr makes the convolution an
    # impulse (N s) response
    ir_A = modal_ir(freqs, t60s, amps, sr, max_len=int(2.0 * sr)) * (spec["gain"] * MODAL_GAIN / sr)
    L = fast_len(n + max([ir_A.size] + [ir.size for _, ir in ev_bufs]))
    Yf = np.fft.rfft(eA, L) * np.fft.rfft(ir_A, L)
    for buf, ir in ev_bufs:
        Yf += np.fft.rfft(buf, L) * np.fft.rfft(ir, L)
    y = np.fft.irfft(Yf, L)[:n]
    y += eC
    return y, spec["g_air"]


def _object_modes(spec: dict[str, Any], inter: str, rng: np.random.Generator,
                  P: dict[str, Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """This take's modes (frequencies Hz, T60 s, amplitudes); a tap's resting pad damps them."""
    modes = draw_modes(spec, rng)
    freqs, t60s, amps = modes["freqs"], modes["t60s"], modes["amps"]
    if inter == "tap":
        # the pad rests on the object for ~0.1 s: contact damping of the modes
        cd = rng.uniform(0.45, 0.8)
        t60s = t60s * cd
        P["contact_damping"] = cd
    P.update(mode_freqs_hz=freqs, mode_t60_s=t60s, mode_amps=amps, fill_factor=modes["fill"],
             landing_pos=modes["landing_pos"], group_weights=modes["group_weights"])
    if modes["site"]:
        P["impact_site"] = modes["site"]
    return freqs, t60s, amps


def _impacts(eA: np.ndarray, eC: np.ndarray, spec: dict[str, Any], plan: Plan, rng: np.random.Generator,
             P: dict[str, Any]) -> None:
    """Hertzian touch-downs through the foam pad (plus a hard pulse once the pad bottoms out) and the
    foam's adhesive unstick at lift-off."""
    sr = plan.sr
    k_obj = spec["k_obj"] * loguniform(rng, 0.8, 1.25)
    k_pad = loguniform(rng, 0.8, 1.25)      # foam batch / wear
    k_soft = k_series(k_pad, k_obj)
    k_hard = k_series(40.0 * k_pad, k_obj)  # pad bottomed out on its backing
    v_bottom = loguniform(rng, 0.08, 0.16)  # approach speed that bottoms the pad
    P.update(k_obj=k_obj, k_pad=k_pad, v_bottom_mps=v_bottom)
    pulse_T = []
    for imp in plan.impacts:
        v = imp["v"]
        T, F = hertz_params(k_soft, v)
        pulse_T.append(T)
        s0 = int(imp["sample"])
        p = hertz_pulse(T, F, sr)
        add_at(eA, s0, p)
        add_at(eC, s0, SLAP_GAIN * p)   # direct "slap" through the pad
        if v > v_bottom:
            # the rest of the kinetic energy goes through the stiff backing:
            # a short, hard pulse in the middle of the soft one
            frac = min((v - v_bottom) / v_bottom, 2.0)
            Th, Fh = hertz_params(k_hard, v)
            Fh *= 0.3 * frac * (F / max(Fh, 1e-9)) ** 0.5
            add_at(eA, s0 + int(0.45 * T * sr), hertz_pulse(Th, Fh, sr))
        if not imp.get("press"):
            # lift-off: the foam's small adhesive "unstick"
            Tr = rng.uniform(0.002, 0.006)
            add_at(eA, int(imp["release"]), -hertz_pulse(Tr, 0.05 * F + 0.1, sr))
    P["hertz_pulse_ms"] = [1000 * t for t in pulse_T]


def _press_excitation(eA: np.ndarray, eC: np.ndarray, plan: Plan, dF: np.ndarray,
                      rng: np.random.Generator) -> None:
    """A slow press: foam crackle while the force rises (``dF`` N/s) and the servo's hold limit cycle."""
    n, sr, fz = plan.n, plan.sr, plan.force
    # foam cell buckling while the pad is being compressed: fine crackle
    idx = poisson_times(rng, np.clip(dF, 0, None) * rng.uniform(15.0, 40.0), sr, n)
    np.add.at(eC, idx, 0.003 * rng.lognormal(0.0, 0.6, idx.size)
              * rng.choice([-1.0, 1.0], idx.size))
    # hold-phase servo limit cycle: force steps smeared by the pad (~2 ms)
    step = np.diff(fz, prepend=0.0)
    st = np.nonzero(np.abs(step) > 0.02)[0]          # ramp steps are tiny
    ker = np.hanning(int(0.002 * sr) + 2)
    ker /= ker.sum()
    for i in st.tolist():
        add_at(eA, i * CR + int(rng.integers(0, CR)), 100.0 * step[i] * ker)


def _muscle_sound(eA: np.ndarray, plan: Plan, rng: np.random.Generator, P: dict[str, Any]) -> None:
    """A living arm is never still: muscle sound (mechanomyogram, broadband force noise modulated by the
    8-12 Hz physiological tremor) enters the tissue whenever the pad touches it; the soft-tissue body
    modes (30-70 Hz) turn it into a low rumble."""
    n, sr = plan.n, plan.sr
    c_s = np.repeat(plan.contact, CR)[:n]
    if c_s.any():
        f_tr = rng.uniform(8.0, 12.0)
        lvl = loguniform(rng, 0.4, 1.2) * (1.0 + 0.15 * np.repeat(plan.force, CR)[:n])
        t = np.arange(n) / sr
        mod = 1.0 + 0.6 * np.sin(2 * np.pi * f_tr * t + rng.uniform(0, 2 * np.pi))
        eA += lvl * c_s * mod * rng.standard_normal(n)
        P["mmg_tremor_hz"] = f_tr


def _friction_noise(eA: np.ndarray, eC: np.ndarray, tex: dict[str, Any], plan: Plan, dF: np.ndarray,
                    rng: np.random.Generator, P: dict[str, Any]) -> None:
    """Friction / texture noise, synthesised in the STFT only where active: heard through the pad and,
    by its ``k_struct`` share, driving the object."""
    n, sr, inter = plan.n, plan.sr, plan.interaction
    fz = plan.force
    fmax = max(float(fz.max()), 1e-6)
    fr = plan.frames
    c_fr, F_fr, v_fr = plan.contact[fr], fz[fr].copy(), plan.speed[fr].copy()
    nf = c_fr.size
    if inter == "slow_press":
        # micro-slip: the pad spreads laterally while the force changes
        v_fr = 0.004 * np.abs(dF[fr]) / fmax + 0.002 * (F_fr > 0.2)
    elif inter in ("tap", "knock"):
        v_fr = np.zeros(nf)
        for imp in plan.impacts:
            f0i = int(imp["sample"]) // HOP
            v_fr[f0i:f0i + 4] = 0.2 * imp["v"] + 0.005
        F_fr = np.maximum(F_fr, 0.3 * c_fr)
    level_fr = tex["level"] * F_fr * (np.maximum(v_fr, 0) / V_REF) ** tex["gamma"] * c_fr
    lam = loguniform(rng, *tex["lam"])
    hf = loguniform(rng, *tex["hf"])
    P.update(texture_lambda_m=lam, texture_hf_hz=hf)
    active = np.nonzero(level_fr > 1e-7)[0]
    if active.size:
        bins = np.fft.rfftfreq(NFFT, 1.0 / sr)
        table = texture_table(bins, lam, tex["beta"], hf)
        vi = np.clip(np.searchsorted(V_GRID, v_fr[active]), 0, V_GRID.size - 1)
        mag = table[vi] * (NOISE_SCALE * level_fr[active, None]).astype(np.float32)
        fric = istft(mag * unit_noise_stft(rng, mag.shape), n, frames_idx=active, n_frames=nf)
        eC += fric
        eA += tex["k_struct"] * fric


def _squeak(eA: np.ndarray, plan: Plan, rng: np.random.Generator, P: dict[str, Any]) -> None:
    """Intermittent stick-slip of the pad on a smooth rigid surface while dragging."""
    n, sr, fz = plan.n, plan.sr, plan.force
    d_slip = loguniform(rng, 1e-4, 6e-4)
    gate = smooth_random(rng, plan.speed.size, 6) > rng.uniform(-0.3, 0.6)  # intermittent
    idx = periodic_times(rng, plan.speed / d_slip * gate, sr, n, 0.05)
    np.add.at(eA, idx, 0.02 * fz[idx // CR] * rng.lognormal(0.0, 0.3, idx.size))
    P.update(squeak_slip_m=d_slip, squeak_events=int(idx.size))


def _texture_events(mechanisms: list[dict[str, Any]], plan: Plan, dF: np.ndarray, rng: np.random.Generator,
                    P: dict[str, Any]) -> list[tuple[np.ndarray, np.ndarray]]:
    """Discrete texture events of a compliant material (creak, ticks, fibres), each mechanism active in a
    take with its probability; returns (event train (n,), resonator impulse response) pairs."""
    n, sr, inter = plan.n, plan.sr, plan.interaction
    cr = sr / CR
    fz = plan.force
    fmax = max(float(fz.max()), 1e-6)
    events_used = []
    ev_bufs: list[tuple[np.ndarray, np.ndarray]] = []
    for ev in mechanisms:
        if rng.random() >= ev["prob"]:
            continue
        level = loguniform(rng, *ev["level"])
        res = loguniform(rng, *ev["res"])
        q = rng.uniform(*ev["q"])
        if inter == "drag":
            vel = plan.speed.copy()
        elif inter == "slow_press":
            vel = 0.01 * np.abs(dF) / fmax + 0.0015 * (fz > 0.2)
        else:
            vel = np.zeros_like(plan.speed)
            for imp in plan.impacts:
                c0 = int(imp["sample"]) // CR
                vel[c0:c0 + int(0.02 * cr) + 1] = 0.3 * imp["v"] + 0.01
        vel *= plan.contact
        buf, idx, extra = _event_train(ev, level, vel, fz, rng, sr, n)
        if idx.size:
            ev_bufs.append((buf, resonator_ir(res, q, sr)))
        events_used.append(dict(kind=ev["kind"], level=level, res_hz=res, q=q,
                                events=int(idx.size), **extra))
    P["texture_events"] = events_used
    return ev_bufs


def _event_train(ev: dict[str, Any], level: float, vel: np.ndarray, fz: np.ndarray, rng: np.random.Generator,
                 sr: int, n: int) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
    """One mechanism's impulses (n,) at sliding speed ``vel`` (control rate, m/s): (train, sample indices,
    drawn parameters)."""
    buf = np.zeros(n)
    if ev["kind"] == "creak":
        # stick-slip: one slip per d of travel, slip size grows with load
        d = loguniform(rng, *ev["d_slip"])
        idx = periodic_times(rng, vel / d, sr, n, 0.15)
        np.add.at(buf, idx, level * (0.3 + fz[idx // CR]) * rng.lognormal(0, 0.35, idx.size))
        return buf, idx, dict(d_slip_m=d)
    if ev["kind"] == "tick":
        # page edges (or stray fibres) crossed at random positions
        sp = loguniform(rng, *ev["spacing"])
        idx = poisson_times(rng, vel / sp, sr, n)
        np.add.at(buf, idx, level * (0.3 + 0.3 * fz[idx // CR])
                  * rng.lognormal(0, 0.5, idx.size) * rng.choice([-1.0, 1.0], idx.size))
        return buf, idx, dict(spacing_m=sp)
    # fibre snaps: dense micro-clicks whose rate grows with speed
    r = loguniform(rng, *ev["rate"])
    idx = poisson_times(rng, r * (vel / V_REF) ** 0.7, sr, n)
    np.add.at(buf, idx, level * (0.2 + 0.2 * fz[idx // CR])
              * rng.lognormal(0, 0.6, idx.size) * rng.choice([-1.0, 1.0], idx.size))
    return buf, idx, dict(rate_hz=r)
