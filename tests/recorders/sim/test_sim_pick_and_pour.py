"""The simulated pick-and-pour task: deterministic, blind to the condition until the jaws touch the cap, a
listening expert that mostly pours, a deaf fixed grasp that fails both ways (slip and crush), the rig
through the session and a tiny train-and-rollout through the command line."""
from __future__ import annotations

import collections
import json
import subprocess
import sys

import numpy as np

from miccheck_data import Dataset
from miccheck_data.rollouts import success_table
from miccheck_data.validate import validate_path
from recorders.sim.pick_and_pour.env import PickAndPourSim
from recorders.sim.pick_and_pour.expert import PourExpert, run_expert
from recorders.sim.pick_and_pour.grasp_table import grasp_summary, rows_from_dataset
from recorders.sim.pick_and_pour.grip import crushed, jaw_width
from recorders.sim.pick_and_pour.rig import ExpertSource, PickAndPourRig, rollout_plans
from recorders.sim.pick_and_pour.world import CONDITIONS

SIZE = (24, 32)
CLI = [sys.executable, "-m", "miccheck_data.cli"]


def episode(seed, condition, *, closing="listen", steps=None, render=True, **kw):
    """Step the expert on a fresh sim; returns (sim, images, audio (N,), events, actions)."""
    sim = PickAndPourSim(seed, condition, image_size=SIZE, audio=closing == "listen")
    obs = sim.reset()
    expert = PourExpert(sim, np.random.default_rng([*np.atleast_1d(seed), 1]), closing=closing, **kw)
    images, audio, events, actions = [obs["image"]], [], [], []
    while not expert.done and (steps is None or len(actions) < steps):
        a = expert(obs)
        actions.append(a)
        obs = sim.step(a, render=render)
        images.append(obs["image"])
        audio.append(obs["audio"][:, 0])
        events += sim.pop_events()
    return sim, images, np.concatenate(audio), events, np.asarray(actions)


def test_the_same_seed_gives_the_same_episode():
    a, b = episode((7, 0), "soft", steps=260), episode((7, 0), "soft", steps=260)  # past the touch
    np.testing.assert_array_equal(a[2], b[2])
    assert all(np.array_equal(x, y) for x, y in zip(a[1], b[1]))
    assert a[3] == b[3] and a[0].summary() == b[0].summary() and "grasp" in [e["kind"] for e in a[3]]
    c = episode((7, 1), "soft", steps=150)  # another scene looks and sounds different
    assert not np.array_equal(a[1][0], c[1][0]) and not np.array_equal(a[2], c[2])


def test_conditions_look_and_sound_the_same_until_the_jaws_touch():
    soft, stiff = episode((11, 3), "soft", steps=260), episode((11, 3), "stiff", steps=260)
    touch = [e for e in soft[3] if e["kind"] == "grasp"]
    assert touch and [e["time_ns"] for e in stiff[3] if e["kind"] == "grasp"] == [touch[0]["time_ns"]]
    k = next(i for i in range(len(soft[4])) if soft[0].time_at_step(i + 1) >= touch[0]["time_ns"])  # the touch step
    assert k > 50
    for i in range(k + 1):  # images 0..k: up to the step before the touch
        np.testing.assert_array_equal(soft[1][i], stiff[1][i])
    np.testing.assert_array_equal(soft[4][:k + 1], stiff[4][:k + 1])
    n = soft[0].samples_before_step(k)
    np.testing.assert_array_equal(soft[2][:n], stiff[2][:n])
    assert not np.array_equal(soft[2][n:n + 48000], stiff[2][n:n + 48000])  # the squeeze sounds differ


def test_grip_physics_squeeze_force_and_crush():
    sim = PickAndPourSim(0, "soft", image_size=SIZE, audio=False)
    sim.reset()
    cap = sim.props
    assert jaw_width(cap, cap.diameter_mm + 1) == (cap.diameter_mm + 1, 0.0)  # not touching
    w1, f1 = jaw_width(cap, cap.diameter_mm - 2)
    w2, f2 = jaw_width(cap, cap.diameter_mm - 4)
    assert w2 < w1 < cap.diameter_mm and 0 < f1 < f2  # closing further squeezes harder
    assert crushed(cap, w1, f1) is None and crushed(cap, cap.diameter_mm - cap.buckle_mm - 0.1, 1.0) == "buckled"


def test_listening_expert_pours_on_most_scenes():
    results = [run_expert(PickAndPourSim((21, i), c), np.random.default_rng([21, i, 1])) for i in range(2)
               for c in CONDITIONS]
    assert sum(r["success"] for r in results) >= 3, [(r["outcome"], r["grasp"]) for r in results]
    ok = next(r for r in results if r["success"])
    kinds = [e["kind"] for e in ok["events"]]
    for kind in ("close_start", "grasp", "closed", "lift_off", "tilt_start", "pour", "screw_landed"):
        assert kind in kinds
    assert kinds.index("grasp") < kinds.index("closed") < kinds.index("lift_off") < kinds.index("pour")
    assert "rattle_impact" in kinds and ok["screw_in"] == "left" and ok["peak_tilt_deg"] > 60


def test_a_fixed_grasp_that_does_not_listen_fails_both_ways():
    # the same jaw setpoint for every cap: slips on some (too little), crushes others (too much)
    out = collections.Counter()
    for i in range(10):
        for c in CONDITIONS:
            r = run_expert(PickAndPourSim((31, i), c, audio=False), np.random.default_rng([31, i, 1]),
                           closing="fixed", fixed_width_mm=30.0)
            out[r["outcome"]] += 1
            if r["outcome"] == "slipped":
                assert sum(r["slips"].values()) >= 1 and r["dropped_in"] in r["slips"]
    assert out["slipped"] >= 1 and out["crushed"] >= 1 and out["poured"] >= 1, out


def test_rig_labels_the_grasp_and_the_swapped_twin(tmp_path):
    rig = PickAndPourRig(seed=4, image_size=SIZE, swap_audio=True)
    ds = Dataset.create(tmp_path / "ro")
    plans = rollout_plans(episodes_per_condition=1, seed=4, max_seconds=6.5)  # grasped and lifted, not poured
    with rig.session(ds, ExpertSource(rig)) as s:
        results = s.record(plans, reset_seconds=0)
    assert validate_path(ds.root) == []
    for res in results:
        lab = res.labels
        assert lab["audio_condition"] != lab["condition"] and lab["outcome"] in ("slipped", "crushed", "none")
        assert lab["grasped"] == "true" and float(lab["max_closing_mm"]) > 0 and not res.success
        assert lab["failure"] in ("slipped", "crushed", "no_pour") and lab["bins"] == "none"
        assert {f"slips_{p}" for p in ("lift", "carry", "tilt")} <= set(lab)
    ep = Dataset.open(ds.root).reader(0)
    [out] = [e.data for e in ep.events() if e.kind == "sim_outcome"]
    assert out["swap_audio"] and out["twin_diverged_step"] is not None  # the twin's cap is another cap
    t = success_table(ds.root)  # the episodes say they have no bin decision: no chance, no bin ceiling
    assert t["episodes"] == 2 and set(t["conditions"]) == set(CONDITIONS)
    assert t["chance"] is None and "vision_ceiling" not in t["scene_pairs"] and t["swapped_audio"] == {"episodes": 2}
    g = grasp_summary(rows_from_dataset(ds.root))  # the per-arm grasp table reads the same labels
    assert g["overall"]["episodes"] == 2 and g["overall"]["max_closing_mm"]["n"] == 2
    assert g["overall"]["successes"] == t["overall"]["successes"] == 0
    assert [r["failure"] for r in t["details"]] == [x.labels["failure"] for x in results]  # the task's own kinds
    assert t["overall"]["wrong_bin"] == t["overall"]["dropped"] == 0  # never mislabelled as a bin task's failure


def test_tiny_train_and_rollout_through_the_command_line(tmp_path):
    demos, run, ro = tmp_path / "demos", tmp_path / "run", tmp_path / "ro"
    r = subprocess.run([*CLI, "record", str(demos), "--sim", "pick-and-pour", "--episodes", "2", "--seconds", "3",
                        "--quiet"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    assert [e["labels"]["condition"] for e in Dataset.open(demos).entries] == ["soft", "stiff"]
    from miccheck_models.act.train import ACTTrainConfig, train_act  # in-process: one torch start-up fewer

    train_act(demos, run, ACTTrainConfig(preset="small", steps=2, batch_size=2, num_workers=0, log_every=1,
                                         cache_in_memory=False), progress=False)
    r = subprocess.run([*CLI, "rollout", str(run), str(ro), "--sim", "pick-and-pour", "--episodes", "1",
                        "--seconds", "0.4", "--seed", "9", "--json"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    table = json.loads(r.stdout)
    assert table["episodes"] == 2 and set(table["conditions"]) == set(CONDITIONS)
    ds = Dataset.open(ro)
    assert validate_path(ro) == [] and len(ds) == 2
    lab = ds.reader(0).labels
    assert (lab["task"], lab["scene"], lab["outcome"]) == ("pick_and_pour", "0", "none")  # 0.4 s: nothing poured


def test_the_session_feeds_the_expert_what_the_simulator_hears(tmp_path):
    # a demonstration through RecordingSession stops closing where the expert stepping the simulator does
    from recorders.sim.pick_and_pour.rig import record_demonstrations

    ds = Dataset.create(tmp_path / "demo")
    [res] = record_demonstrations(ds, episodes=1, seed=5, image_size=SIZE, max_seconds=6.0)  # closed and lifted
    [closed] = [e.data for e in ds.reader(0).events() if e.kind == "closed"]
    direct = run_expert(PickAndPourSim((5, 0), "soft", image_size=SIZE), np.random.default_rng([5, 0, 1]),
                        max_steps=300)
    assert closed["width_mm"] == round(direct["closed_width_mm"], 3)
    assert res.labels["closing_mm"] == f"{direct['grasp']['closing_mm']:g}"
