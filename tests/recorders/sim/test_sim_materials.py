"""Tests for the simulated material benchmark synthesis (recorders.sim.materials)."""

import json

import numpy as np
import pytest

from recorders.sim.materials import (
    COMPLIANT_MATERIALS,
    INTERACTIONS,
    MATERIALS,
    RIGID_MATERIALS,
    SynthTake,
    synthesize_take,
)

SR = 48000
DUR = 4.0
N = int(SR * DUR)


def _take(material, interaction, seed, **kw):
    return synthesize_take(material, interaction, np.random.default_rng(seed), **kw)


@pytest.fixture(scope="module")
def grid():
    """One take per (material, interaction): 40 takes x 4 s."""
    return {(m, it): _take(m, it, 1000 + 10 * i + j)
            for i, m in enumerate(MATERIALS) for j, it in enumerate(INTERACTIONS)}


def _rms(take):
    x = take.pcm[:, 0].astype(np.float64) / 32768.0
    return float(np.sqrt(np.mean(x ** 2)))


def test_constants():
    assert MATERIALS == ["plastic_lid", "glass_cup", "ceramic_mug", "steel_tumbler",
                         "wooden_table", "leather_case", "plush_toy", "notebook",
                         "human_skin", "blank"]
    assert INTERACTIONS == ("tap", "knock", "slow_press", "drag")
    assert set(RIGID_MATERIALS) | set(COMPLIANT_MATERIALS) | {"blank"} == set(MATERIALS)


def test_determinism_by_seed():
    for m, it in [("glass_cup", "knock"), ("plush_toy", "drag"), ("blank", "slow_press"),
                  ("notebook", "tap")]:
        a, b = _take(m, it, 7), _take(m, it, 7)
        np.testing.assert_array_equal(a.pcm, b.pcm)
        assert a.contact_intervals == b.contact_intervals
        assert json.dumps(a.params, sort_keys=True) == json.dumps(b.params, sort_keys=True)
        c = _take(m, it, 8)
        assert not np.array_equal(a.pcm, c.pcm)


def test_rng_is_advanced_not_reset():
    rng = np.random.default_rng(3)
    a = synthesize_take("leather_case", "drag", rng)
    b = synthesize_take("leather_case", "drag", rng)
    assert not np.array_equal(a.pcm, b.pcm)


def test_shapes_dtypes_params(grid):
    for (m, it), tk in grid.items():
        assert isinstance(tk, SynthTake)
        assert tk.pcm.dtype == np.int16
        assert tk.pcm.shape == (N, 1)
        assert tk.sample_rate == SR
        assert tk.material == m and tk.interaction == it
        # params are plain JSON
        s = json.dumps(tk.params)
        assert json.loads(s)["material"] == m
        assert tk.params["interaction"] == it
        assert np.abs(tk.pcm.astype(np.int32)).max() > 0


def test_contact_intervals(grid):
    for (m, it), tk in grid.items():
        iv = tk.contact_intervals
        if m == "blank":
            assert iv == []
            continue
        assert len(iv) >= 1
        prev_end = -1
        for a, b in iv:
            assert isinstance(a, int) and isinstance(b, int)
            assert 0 <= a < b <= N
            assert a >= prev_end  # sorted, non-overlapping
            prev_end = b
        covered = sum(b - a for a, b in iv) / N
        if it in ("drag", "slow_press"):
            assert covered > 0.6, (m, it, covered)
        else:
            assert len(iv) >= 3, (m, it, len(iv))
        # most 1 s windows (hop 0.5 s) contain or follow closely a contact
        starts = np.arange(0, N - SR + 1, SR // 2)
        hit = [any(a < s + SR and b > s for a, b in iv) for s in starts]
        assert np.mean(hit) >= 0.7, (m, it, hit)


def test_params_physics(grid):
    for m in RIGID_MATERIALS + COMPLIANT_MATERIALS:
        p = grid[(m, "knock")].params
        f = np.array(p["mode_freqs_hz"])
        t60 = np.array(p["mode_t60_s"])
        assert f.size >= 2 and np.all(f > 0) and np.all(t60 > 0)
        assert len(p["approach_speed_mps"]) == p["n_events"]
    p = grid[("plush_toy", "drag")].params
    assert p["speed_mps"] > 0 and p["normal_force_n"] > 0
    # glass rings much longer than the wooden table
    g = np.max(grid[("glass_cup", "knock")].params["mode_t60_s"])
    w = np.max(grid[("wooden_table", "knock")].params["mode_t60_s"])
    assert g > 3 * w


def test_no_clipping_storms(grid):
    for (m, it), tk in grid.items():
        clipped = np.mean(np.abs(tk.pcm.astype(np.int32)) >= 32767)
        assert clipped < 1e-3, (m, it, clipped)


def test_blank_quieter_than_contact(grid):
    for it in INTERACTIONS:
        blank = _rms(grid[("blank", it)])
        contact = [_rms(grid[(m, it)]) for m in MATERIALS if m != "blank"]
        assert blank < np.median(contact), (it, blank, contact)
    blank_all = np.mean([_rms(grid[("blank", it)]) for it in INTERACTIONS])
    contact_all = np.mean([_rms(tk) for (m, _), tk in grid.items() if m != "blank"])
    assert contact_all > 2.0 * blank_all


def test_knock_louder_than_tap(grid):
    def peak_db(tk):
        return 20 * np.log10(np.abs(tk.pcm.astype(np.float64)).max() / 32768.0 + 1e-9)

    mats = [m for m in MATERIALS if m != "blank"]
    knock = np.mean([_rms(grid[(m, "knock")]) for m in mats])
    tap = np.mean([_rms(grid[(m, "tap")]) for m in mats])
    assert knock > tap
    assert np.mean([peak_db(grid[(m, "knock")]) for m in mats]) > \
        np.mean([peak_db(grid[(m, "tap")]) for m in mats])


def _dominant_freq(tk, lo=60.0, hi=10000.0):
    x = tk.pcm[:, 0].astype(np.float64)
    X = np.abs(np.fft.rfft(x * np.hanning(x.size)))
    f = np.fft.rfftfreq(x.size, 1.0 / tk.sample_rate)
    band = (f >= lo) & (f <= hi)
    return float(f[band][np.argmax(X[band])])


def _centroid(tk, lo=60.0, hi=12000.0):
    x = tk.pcm[:, 0].astype(np.float64)
    P = np.abs(np.fft.rfft(x)) ** 2
    f = np.fft.rfftfreq(x.size, 1.0 / tk.sample_rate)
    band = (f >= lo) & (f <= hi)
    return float((P[band] * f[band]).sum() / P[band].sum())


def test_rigid_resonances_in_different_bands():
    dom = {m: [_dominant_freq(_take(m, "knock", s)) for s in range(3)]
           for m in ("glass_cup", "wooden_table", "steel_tumbler")}
    glass, wood, steel = (np.median(dom[k]) for k in ("glass_cup", "wooden_table", "steel_tumbler"))
    # glass cup: bell-like fundamental ~1-1.8 kHz; table: low panel modes;
    # steel tumbler: ~0.45-0.7 kHz shell fundamental
    assert glass > 850.0, dom
    assert wood < 450.0, dom
    assert glass > 1.4 * steel, dom
    assert 350.0 < steel < 900.0, dom
    # brightness ordering: the glass cup's spectrum sits above the table's
    cg = np.median([_centroid(_take("glass_cup", "knock", s)) for s in range(3)])
    cw = np.median([_centroid(_take("wooden_table", "knock", s)) for s in range(3)])
    assert cg > cw


def test_skin_has_little_high_frequency_energy():
    def hf_ratio(tk):
        x = tk.pcm[:, 0].astype(np.float64)
        P = np.abs(np.fft.rfft(x)) ** 2
        f = np.fft.rfftfreq(x.size, 1.0 / SR)
        return P[(f > 3000)].sum() / P[(f > 40) & (f < 1000)].sum()

    skin = np.median([hf_ratio(_take("human_skin", "drag", s)) for s in range(3)])
    note = np.median([hf_ratio(_take("notebook", "drag", s)) for s in range(3)])
    assert skin < note


def test_other_rates_and_durations():
    tk = synthesize_take("ceramic_mug", "tap", np.random.default_rng(0), sample_rate=16000,
                         duration_s=2.0)
    assert tk.pcm.shape == (32000, 1) and tk.sample_rate == 16000
    assert all(0 <= a < b <= 32000 for a, b in tk.contact_intervals)
    tk = synthesize_take("notebook", "drag", np.random.default_rng(0), duration_s=1.5)
    assert tk.pcm.shape == (72000, 1)


def test_bad_arguments():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError):
        synthesize_take("granite", "tap", rng)
    with pytest.raises(ValueError):
        synthesize_take("glass_cup", "poke", rng)
