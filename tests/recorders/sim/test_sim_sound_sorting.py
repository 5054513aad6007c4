"""Tests for the simulated sound-sorting task (recorders.sim.sound_sorting).

The claims under test: episodes follow from the seed; the scripted expert sorts
both conditions; the camera cannot tell the conditions apart (pixel-identical
renders) while the microphone can (rattle energy); audio sample accounting is
exact; policies that ignore the sound, or act at random, fail as they should.
"""
from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from recorders.sim import sound_sorting as ss


def _demo(seed, has_screw, *, decision=None, render=True, expert_seed=1):
    sim = ss.SoundSortingSim(seed, has_screw)
    return sim, ss.scripted_demo(sim, np.random.default_rng(expert_seed), decision=decision, render=render)


def _high_band_power(pcm: np.ndarray) -> float:
    """Mean power of the first difference (a crude high-pass), full scale = 1."""
    x = pcm.reshape(-1).astype(np.float64) / 32768.0
    return float(np.mean(np.diff(x) ** 2))


# ----------------------------------------------------------------- basics
def test_observation_layout():
    sim = ss.SoundSortingSim(0, True)
    obs = sim.reset()
    assert obs["state"].dtype == np.float32 and obs["state"].shape == (6,)
    assert obs["image"].dtype == np.uint8 and obs["image"].shape == (96, 128, 3)
    assert obs["audio"].dtype == np.int16 and obs["audio"].shape == (0, 1)
    assert isinstance(obs["time_ns"], np.int64)
    obs2 = sim.step(obs["state"])
    assert obs2["audio"].shape == (960, 1)
    assert obs2["time_ns"] - obs["time_ns"] == 20_000_000
    assert obs2["audio_time_ns"] == obs["time_ns"]  # the block covers the step just taken
    assert sim.outcome() is None and not sim.success() and not sim.done()
    with pytest.raises(ValueError):
        sim.step(np.zeros(5))


def test_kinematics_round_trip_and_every_joint_matters():
    q = ss.inverse_kinematics([0.19, 0.02, 0.011], roll_deg=10.0, gripper=80.0)
    fk = ss.forward_kinematics(q)
    np.testing.assert_allclose(fk["tool"], [0.19, 0.02, 0.011], atol=1e-9)
    np.testing.assert_allclose(fk["tool_dir"], [0, 0, -1], atol=1e-9)  # pointing down
    with pytest.raises(ValueError):
        ss.inverse_kinematics([0.6, 0.0, 0.1])
    sim = ss.SoundSortingSim(0, False, pixel_noise=0.0)
    sim.reset()
    base_img = sim._render(ss.HOME_POSE, sim.cap)
    base_fk = ss.forward_kinematics(ss.HOME_POSE)
    for j in range(6):
        q = ss.HOME_POSE.copy()
        q[j] += 25.0
        fk = ss.forward_kinematics(q)
        moved = max(np.abs(fk[k] - base_fk[k]).max() for k in ("tool", "jaw_tip_a", "jaw_tip_b"))
        assert moved > 1e-3, ss.JOINT_NAMES[j]
        assert not np.array_equal(sim._render(q, sim.cap), base_img), ss.JOINT_NAMES[j]


def test_render_is_fast():
    import time

    sim = ss.SoundSortingSim(0, True)
    sim.reset()
    sim.render()
    t = time.perf_counter()
    for _ in range(50):
        sim.render()
    assert (time.perf_counter() - t) / 50 < 2e-3


# ---------------------------------------------------------- determinism
def test_determinism_by_seed():
    _, a = _demo(5, True)
    _, b = _demo(5, True)
    np.testing.assert_array_equal(a["images"], b["images"])
    np.testing.assert_array_equal(a["audio"], b["audio"])
    np.testing.assert_array_equal(a["states"], b["states"])
    assert a["events"] == b["events"]
    _, c = _demo(6, True)
    assert not np.array_equal(a["images"][0], c["images"][0])  # another scene


def test_successive_resets_draw_new_scenes_on_a_monotonic_clock():
    sim = ss.SoundSortingSim(3, False)
    o1 = sim.reset()
    cap1 = sim.cap_position
    for _ in range(10):
        o = sim.step(o1["state"])
    o2 = sim.reset()
    assert not np.allclose(cap1, sim.cap_position)
    assert o2["time_ns"] > o["time_ns"]


# ------------------------------------------- vision blind, audio informative
def test_conditions_render_identically_but_sound_different():
    # The same seed and the same actions (both go left): every frame is identical
    # pixel for pixel, the audio is not.
    sim_s, with_screw = _demo(11, True, decision="left")
    sim_n, without = _demo(11, False, decision="left")
    np.testing.assert_array_equal(with_screw["actions"], without["actions"])
    np.testing.assert_array_equal(with_screw["images"], without["images"])
    assert not np.array_equal(with_screw["audio"], without["audio"])
    # Before the grasp the screw lies still in the still cap: the audio is bit-identical.
    grasp_ns = next(e["time_ns"] for e in without["events"] if e["kind"] == "grasp")
    n_before = (grasp_ns - int(with_screw["times_ns"][0])) * 48000 // 10 ** 9 - 960
    np.testing.assert_array_equal(with_screw["audio"][:n_before], without["audio"][:n_before])
    # During the shake the rattle dominates the high band.
    s0, s1 = with_screw["shake"]
    a, b = sim_s.samples_before_step(s0), sim_s.samples_before_step(s1)
    ratio = _high_band_power(with_screw["audio"][a:b]) / _high_band_power(without["audio"][a:b])
    assert ratio > 5, ratio
    kinds = [e["kind"] for e in with_screw["events"]]
    assert kinds.count("rattle_impact") >= 4 and "rattle_impact" not in [e["kind"] for e in without["events"]]


def test_informed_expert_renders_identically_until_its_decision():
    _, s = _demo(12, True)
    _, n = _demo(12, False)
    decision_step = next(i for i, (x, y) in enumerate(zip(s["actions"], n["actions"])) if not np.array_equal(x, y))
    assert decision_step > s["shake"][1]  # the trajectories part only after the shake
    np.testing.assert_array_equal(s["images"][:decision_step + 1], n["images"][:decision_step + 1])
    assert s["outcome"] == "left" and n["outcome"] == "right"


# -------------------------------------------------------- audio accounting
def test_audio_sample_accounting_is_exact_over_a_long_episode():
    rate, sr, steps = 48.0, 44100, 6000  # 918.75 samples per step: no integer block size
    sim = ss.SoundSortingSim(2, True, control_rate_hz=rate, audio_rate=sr)
    obs = sim.reset()
    t0 = int(obs["time_ns"])
    total, sizes = 0, set()
    rng = np.random.default_rng(0)
    target = obs["state"].astype(np.float64)
    for k in range(1, steps + 1):
        if k % 50 == 0:
            target = ss.HOME_POSE + rng.uniform(-20, 20, 6)
        obs = sim.step(target, render=False)
        assert obs["audio_start_sample"] == total
        assert obs["audio_time_ns"] == t0 + total * 10 ** 9 // sr
        total += len(obs["audio"])
        sizes.add(len(obs["audio"]))
    assert sizes == {918, 919}
    assert total == steps * sr * 4 // 192  # floor(steps * 44100 / 48) exactly
    assert total == int(Fraction(steps) * sr / Fraction(rate))
    assert int(obs["time_ns"]) - t0 == steps * 10 ** 9 * 4 // 192


# -------------------------------------------------------- closed-loop policies
def test_expert_succeeds_in_both_conditions():
    policy, reset = ss.make_expert_policy()
    res = ss.evaluate_policy(policy, reset_fn=reset, episodes_per_condition=10)
    assert res["success_rate"]["has_screw"] >= 0.95, res["outcomes"]
    assert res["success_rate"]["no_screw"] >= 0.95, res["outcomes"]
    assert res["episodes"] == {"has_screw": 10, "no_screw": 10}
    # ~8-12 s episodes: the cap lands in the bin after 6-10 s of the demonstration.
    assert all(250 <= s <= 600 for s in res["steps"]["has_screw"] + res["steps"]["no_screw"])


def test_always_right_policy_succeeds_only_without_screw():
    policy, reset = ss.make_expert_policy(decision="right")
    res = ss.evaluate_policy(policy, reset_fn=reset, episodes_per_condition=3)
    assert res["success_rate"] == {"has_screw": 0.0, "no_screw": 1.0}
    assert res["outcomes"]["has_screw"] == ["right"] * 3
    impacts = {c: [d["impacts"] for d in res["details"] if d["condition"] == c] for c in ("has_screw", "no_screw")}
    assert min(impacts["has_screw"]) > 0 and impacts["no_screw"] == [0, 0, 0]  # the rattle, per episode


def test_listening_expert_sorts_from_audio_alone():
    policy, reset = ss.make_expert_policy(decision="audio")
    res = ss.evaluate_policy(policy, reset_fn=reset, episodes_per_condition=4)
    assert res["success_rate"] == {"has_screw": 1.0, "no_screw": 1.0}


def test_random_policy_fails():
    rng = np.random.default_rng(0)
    lo, hi = ss.JOINT_LIMITS[:, 0], ss.JOINT_LIMITS[:, 1]
    res = ss.evaluate_policy(lambda obs: rng.uniform(lo, hi), episodes_per_condition=2, max_steps=300)
    assert res["overall_success_rate"] == 0.0


def test_evaluate_policy_observations_hooks_and_helpers(tmp_path):
    seen, frames, resets = [], [], []

    def policy(obs):
        seen.append((obs["audio_history"].shape, obs["audio_history"].dtype, obs["image"].shape,
                     obs["audio_block"].dtype, int(obs["time_ns"])))
        return obs["state"]

    res = ss.evaluate_policy(policy, episodes_per_condition=1, max_steps=20, record_frames=True,
                             reset_fn=resets.append, on_frame=lambda img, info: frames.append(info))
    assert [r["condition"] for r in resets] == ["has_screw", "no_screw"]
    assert len(seen) == 40 and len(frames) == 40
    assert all(s[0] == (24000, 1) and s[1] == np.int16 and s[2] == (96, 128, 3) and s[3] == np.int16 for s in seen)
    assert len(res["frames"]["has_screw"]) == 21
    strip = ss.frame_strip(res["frames"]["has_screw"], tmp_path / "strip.png", n=4)
    assert strip.shape[0] == 192 and (tmp_path / "strip.png").stat().st_size > 0
    ss.save_video(res["frames"]["has_screw"], tmp_path / "roll.mp4")
    assert (tmp_path / "roll.mp4").stat().st_size > 0


# ------------------------------------------------------------- dataset
def test_write_demonstrations_round_trip(tmp_path):
    md = pytest.importorskip("miccheck_data")
    if not hasattr(md, "Dataset"):
        pytest.skip("miccheck_data writer API not available")
    summary = ss.write_demonstrations(tmp_path / "ds", episodes=2, seed=0)
    assert [e["condition"] for e in summary["episodes"]] == ["has_screw", "no_screw"]
    assert summary["success_rate"] == 1.0
    ds = md.Dataset.open(tmp_path / "ds")
    assert len(ds) == 2
    for ep, info in zip(ds, summary["episodes"]):
        assert ep.labels["condition"] == info["condition"] and ep.labels["interaction"] == "shake"
        assert ep.labels["task"] == "sound_sorting" and ep.success is True
        mic, cam, robot = ep.audio("pin_mic"), ep.camera("front"), ep.robot
        assert len(robot) == info["steps"]
        assert mic.n_samples == info["steps"] * 960
        assert abs(len(cam) - info["duration_s"] * 30) <= 1.5  # 30 fps, not one per control step
        kinds = [e.kind for e in ep.events()]
        for kind in ("grasp", "release", "shake_start", "shake_end"):
            assert kinds.count(kind) == 1, kind
        assert (kinds.count("rattle_impact") > 0) == (info["condition"] == "has_screw")


def test_paired_demonstrations_differ_only_after_listening(tmp_path):
    md = pytest.importorskip("miccheck_data")
    summary = ss.write_demonstrations(tmp_path / "ds", episodes=4, seed=0, paired=True, log_impacts=False)
    assert [e["condition"] for e in summary["episodes"]] == ["has_screw", "no_screw"] * 2
    assert summary["success_rate"] == 1.0
    ds = md.Dataset.open(tmp_path / "ds")
    eps = [ds.reader(i) for i in range(4)]
    for a, b in (eps[0:2], eps[2:4]):
        k = int(a.robot.index_at(a.events("decision")[0].time_ns))  # control step of the decision
        assert np.array_equal(a.robot.action(0, k), b.robot.action(0, k))  # same scene, same gesture
        assert np.array_equal(a.camera("front").frame(0), b.camera("front").frame(0))
        assert not np.array_equal(a.robot.action(k, k + 50), b.robot.action(k, k + 50))  # then other bins
        assert not np.array_equal(a.audio("pin_mic").read(), b.audio("pin_mic").read())
    assert not np.array_equal(eps[0].robot.action(0, 10), eps[2].robot.action(0, 10))  # pairs differ
