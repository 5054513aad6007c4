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

from miccheck_data import Dataset
from recorders.sim import sound_sorting as ss
from recorders.sim.sound_sorting.rig import ExpertSource, SoundSortingRig, rollout_plans, run_sound_sorting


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
    # The same seed and the same actions (both go left): every frame and state is identical pixel for
    # pixel, and so is every sound but the rattle (servo noise, creaks, cap contacts, room sounds).
    sim_s, with_screw = _demo(11, True, decision="left")
    sim_n, without = _demo(11, False, decision="left")
    np.testing.assert_array_equal(with_screw["actions"], without["actions"])
    np.testing.assert_array_equal(with_screw["states"], without["states"])
    np.testing.assert_array_equal(with_screw["images"], without["images"])
    assert not np.array_equal(with_screw["audio"], without["audio"])
    # The audio differs only from a screw impact to 0.15 s after it (the click and the high-pass's tail).
    t0 = int(with_screw["times_ns"][0])
    impacts = [(e["time_ns"] - t0) * 48000 // 10 ** 9 for e in with_screw["events"] if e["kind"] == "rattle_impact"]
    near = np.zeros(len(without["audio"]), bool)
    for i in impacts:
        near[max(i - 2, 0):i + 7200] = True
    differs = with_screw["audio"][:, 0] != without["audio"][:, 0]
    assert differs.any() and not differs[~near].any()
    assert near.mean() < 0.5  # most of the episode is far from any impact
    # Without a screw the episode is not silent: the shake makes servo and gear noise.
    s0, s1 = with_screw["shake"]
    a, b = sim_s.samples_before_step(s0), sim_s.samples_before_step(s1)
    assert _high_band_power(without["audio"][a:b]) > 2 * _high_band_power(without["audio"][:sim_s.samples_before_step(5)])
    assert _high_band_power(with_screw["audio"][a:b]) > _high_band_power(without["audio"][a:b])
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
def _rollouts(tmp_path, source, *, scenes, seed=1000, **kwargs):
    """Recorded closed-loop rollouts on the simulated rig (what ``run_sound_sorting`` records); ``source``
    is an action source or a function of the rig returning one (``ExpertSource`` needs the rig)."""
    rig = SoundSortingRig(seed=seed)
    src = source(rig) if callable(source) and not hasattr(source, "next_action") else source
    ds = Dataset.create(tmp_path / "ro")
    with rig.session(ds, src, status=False) as s:
        results = s.record(rollout_plans(episodes_per_condition=scenes, seed=seed, **kwargs), reset_seconds=0)
    outcomes = {r.episode_id: next(e for e in ds.reader(r.episode_id).events("sim_outcome")).data for r in results}
    return results, outcomes


def _rate(results, condition):
    rs = [r for r in results if r.labels["condition"] == condition]
    return sum(bool(r.success) for r in rs) / len(rs)


def test_expert_succeeds_in_both_conditions(tmp_path):
    results, outcomes = _rollouts(tmp_path, lambda rig: ExpertSource(rig), scenes=2)
    assert _rate(results, "has_screw") >= 0.95 and _rate(results, "no_screw") >= 0.95, [r.labels for r in results]
    # ~8-12 s episodes: the cap lands in the bin after 6-10 s of the demonstration.
    assert all(250 <= o["steps"] <= 600 for o in outcomes.values())


def test_the_jaws_closing_on_the_cap_record_how_far_off_they_closed():
    sim = ss.SoundSortingSim((3, 1), True)
    obs = sim.reset()
    expert = ss.ScriptedExpert(sim, np.random.default_rng([3, 1, 1]))
    events = []
    while sim.grasp_count == 0 and not expert.done:
        obs = sim.step(expert(obs), render=False)
        events += sim.pop_events()
    kinds = [e["kind"] for e in events]
    assert kinds[-2:] == ["jaws_closed", "grasp"], kinds
    close = events[-2]["data"]
    assert close["radius_mm"] == 1e3 * ss.GRASP_RADIUS and 0.0 <= close["miss_mm"] < close["radius_mm"]


def test_always_right_policy_succeeds_only_without_screw(tmp_path):
    results, outcomes = _rollouts(tmp_path, lambda rig: ExpertSource(rig, decision="right"), scenes=1)
    assert (_rate(results, "has_screw"), _rate(results, "no_screw")) == (0.0, 1.0)
    assert [r.labels["outcome"] for r in results] == ["right"] * 2
    impacts = {c: [outcomes[r.episode_id]["impacts"] for r in results if r.labels["condition"] == c]
               for c in ("has_screw", "no_screw")}
    assert min(impacts["has_screw"]) > 0 and impacts["no_screw"] == [0]  # the rattle, per episode


def _listening_scores(seed: int, scenes: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The listening expert's score and decision on scenes (seed, 0..scenes-1) of both conditions, run
    up to its decision (nothing rendered): (scores with screw, without, chose left with, without)."""
    out = {True: ([], []), False: ([], [])}
    for i in range(scenes):
        for cond in (True, False):
            sim = ss.SoundSortingSim((seed, i), cond)
            obs = sim.reset()
            expert = ss.ScriptedExpert(sim, np.random.default_rng([seed, i, 1]), decision="audio")
            while expert.chosen is None:
                obs = sim.step(expert(obs), render=False)
            out[cond][0].append(expert.audio_score)
            out[cond][1].append(expert.chosen == "left")
    return (np.array(out[True][0]), np.array(out[False][0]), np.array(out[True][1]), np.array(out[False][1]))


def test_listening_expert_hears_the_screw_but_not_always():
    """The condition is audible, but servo noise, creaks, room sounds and quiet screws make it hard:
    over 8 scenes per condition the listening decision is above chance and below 1.0 (over 40 scenes
    it is 0.825, ``ScriptedExpert``'s docstring)."""
    h, n, left_h, left_n = _listening_scores(1000, 8)
    auc = float(np.mean(h[:, None] > n[None, :]))
    accuracy = (left_h.sum() + (~left_n).sum()) / 16
    assert 0.6 <= accuracy < 1.0, accuracy
    assert auc >= 0.8, auc
    assert np.all(h > n)  # scene by scene the screw only adds sound: the rest is the same


def test_listening_expert_decides_through_the_rig(tmp_path):
    """In a recorded rollout the listening expert hears the samples the simulator made: its decision and
    its episode are those of the same expert driven on SoundSortingSim directly."""
    results, outcomes = _rollouts(tmp_path, lambda rig: ExpertSource(rig, decision="audio"), scenes=1, seed=7)
    for r in results:
        sim = ss.SoundSortingSim((7, 0), r.labels["condition"] == "has_screw")
        obs = sim.reset()
        expert = ss.ScriptedExpert(sim, np.random.default_rng([7, 0, 1]), decision="audio")
        while not sim.done() and sim.k < 750:
            obs = sim.step(expert(obs), render=False)
        assert r.labels["outcome"] == (sim.outcome() or "none")
        assert outcomes[r.episode_id]["steps"] == sim.k and outcomes[r.episode_id]["impacts"] == sim.n_impacts


class RandomJoints:
    """An action source that sends random joint targets (a policy that knows nothing)."""

    def __init__(self, seed):
        self.rng = np.random.default_rng(seed)

    def next_action(self, observation):
        return self.rng.uniform(ss.JOINT_LIMITS[:, 0], ss.JOINT_LIMITS[:, 1])


def test_random_policy_fails(tmp_path):
    ds = Dataset.create(tmp_path / "ro")
    results = run_sound_sorting(ds, RandomJoints(0), episodes_per_condition=1, seed=1000, max_seconds=6.0)
    assert [r.success for r in results] == [False, False]


def test_frame_strip_and_video(tmp_path):
    _, demo = _demo(4, False, decision="right")
    frames = list(demo["images"][::20])
    strip = ss.frame_strip(frames, tmp_path / "strip.png", n=4)
    assert strip.shape[0] == 192 and (tmp_path / "strip.png").stat().st_size > 0
    ss.save_video(frames, tmp_path / "roll.mp4")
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
