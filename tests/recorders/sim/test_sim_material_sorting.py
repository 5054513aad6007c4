"""Tests for the simulated material-sorting task (recorders.sim.material_sorting).

The claims under test: episodes follow from the seed; the camera cannot tell film from paper (pixel-identical
frames up to the decision) while the microphone can, and only while the pad slides; the informed expert
sorts both conditions; a listening expert is right most of the time but not always; a policy that does not
listen succeeds at most once per scene pair; with swapped audio the listening expert follows what it is fed;
and the whole path (synth, train, rollout --sim material-sorting) runs from the command line.
"""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np

from miccheck_data import Dataset
from miccheck_data.rollouts import success_table
from recorders.sim.material_sorting import MaterialSortingSim, PadExpert, scripted_demo, tonality
from recorders.sim.material_sorting.rig import MaterialSortingRig, PadExpertSource, rollout_plans
from recorders.sim.material_sorting.slides import slide_summary

SIZE = (24, 32)  # small frames: the tests here are about the task, not the pixels' detail


def _demo(seed, film, *, decision=None, render=True, size=SIZE):
    sim = MaterialSortingSim(seed, film, image_size=size)
    return sim, scripted_demo(sim, np.random.default_rng(1), decision=decision, render=render)


def _record(tmp_path, name, *, seed, scenes=1, decision=None, swap=False):
    rig = MaterialSortingRig(seed=seed, image_size=SIZE, swap_audio=swap)
    ds = Dataset.create(tmp_path / name)
    with rig.session(ds, PadExpertSource(rig, decision=decision)) as s:
        results = s.record(rollout_plans(episodes_per_condition=scenes, seed=seed), reset_seconds=0)
    return Dataset.open(ds.root), results


def test_episodes_follow_from_the_seed():
    _, a = _demo(3, True, render=False)
    _, b = _demo(3, True, render=False)
    _, c = _demo(4, True, render=False)
    np.testing.assert_array_equal(a["audio"], b["audio"])
    np.testing.assert_array_equal(a["actions"], b["actions"])
    assert not np.array_equal(a["actions"], c["actions"])


def test_film_and_paper_look_alike_and_differ_in_sound_only_while_sliding():
    # Both go left: every frame and joint state is identical; the audio differs from the slide's start to
    # a little after its end (squeak bursts and ticks ring on, the high-pass has a tail), nowhere else.
    sim_f, film = _demo(11, True, decision="left")
    _, paper = _demo(11, False, decision="left")
    np.testing.assert_array_equal(film["states"], paper["states"])
    np.testing.assert_array_equal(film["images"], paper["images"])
    s0, s1 = film["slide"]
    a, b = sim_f.samples_before_step(s0), sim_f.samples_before_step(s1)
    differs = film["audio"][:, 0] != paper["audio"][:, 0]
    assert differs[a:b].mean() > 0.9
    assert not differs[:a].any() and not differs[b + 36_000:].any()  # a burst rings up to 0.75 s on
    assert film["outcome"] == paper["outcome"] == "left"
    assert film["success"] and not paper["success"]
    # the pad was grasped, pressed and slid twice 3 cm, then landed in the bin
    kinds = [e["kind"] for e in film["events"]]
    assert kinds.count("grasp") == 1 and "slide_start" in kinds and "cap_landed" in kinds
    assert 0.055 < sim_f.slid_m < 0.07 and sim_f.drag.n_bursts > 0 and sim_f.drag.n_ticks == 0


def test_informed_expert_renders_identically_until_its_decision():
    _, f = _demo(12, True)
    _, p = _demo(12, False)
    decision = next(i for i, (x, y) in enumerate(zip(f["actions"], p["actions"])) if not np.array_equal(x, y))
    assert decision >= f["slide"][1]  # the trajectories part only after the slide
    np.testing.assert_array_equal(f["images"][:decision + 1], p["images"][:decision + 1])
    assert (f["outcome"], p["outcome"]) == ("left", "right") and f["success"] and p["success"]


def test_tonality_tells_a_tone_from_noise():
    rng = np.random.default_rng(0)
    t = np.arange(48_000) / 48_000
    noise = 0.01 * rng.standard_normal(len(t))
    assert tonality(noise, 48_000) < 0.8
    assert tonality(noise + 0.003 * np.sin(2 * np.pi * 1800 * t), 48_000) > 3.0
    assert tonality(noise[:100], 48_000) == 0.0


def test_listening_expert_hears_the_film_but_not_always():
    """Scenes (500, 0..7): the listening expert is right in 14 of 16 (a quiet squeak, a resonant paper);
    over 40 scenes per condition it is 0.9 / 0.925 (``TONALITY_THRESHOLD``'s comment)."""
    right, scores = [], {True: [], False: []}
    for i in range(8):
        for film in (True, False):
            sim = MaterialSortingSim((500, i), film)
            obs = sim.reset()
            expert = PadExpert(sim, np.random.default_rng([500, i, 1]), decision="audio")
            while expert.chosen is None:
                obs = sim.step(expert({**obs, "audio_block": obs["audio"]}), render=False)
            right.append(expert.chosen == sim.correct_bin)
            scores[film].append(expert.audio_score)
    assert 0.75 <= np.mean(right) < 1.0, right
    assert np.median(scores[True]) > 2 * np.median(scores[False])


def test_informed_expert_sorts_both_conditions_through_the_rig(tmp_path):
    ds, results = _record(tmp_path, "ro", seed=1000, scenes=2)
    t = success_table(ds)
    assert t["overall"]["successes"] == 4, [r.labels for r in results]
    assert t["conditions"]["film"]["successes"] == 2 and t["conditions"]["paper"]["successes"] == 2
    assert all(r.labels["grasped"] == "true" for r in results)
    out = [e.data for e in ds.reader(0).events("sim_outcome")][0]
    assert out["slid_m"] > 0.05 and out["squeak_bursts"] > 0  # episode 0: film
    slides = slide_summary(ds)  # the expert makes the sound it sorts by, in every rollout
    assert slides["overall"]["slid_enough"] == 4 and slides["conditions"]["film"]["rollouts"] == 2
    assert slides["overall"]["median_mm"] > 50


def test_a_policy_that_does_not_listen_succeeds_at_most_once_per_pair(tmp_path):
    # (over 20 pairs: benchmarks/results/material_sorting_sim_experts.json, arm not_listening)
    ds, _ = _record(tmp_path, "right", seed=1000, decision="right")
    t = success_table(ds)
    sp = t["scene_pairs"]
    assert (sp["pairs"], sp["same_bin"], sp["different_bin"]) == (1, 1, 0)
    assert t["conditions"]["film"]["wrong_bin"] == 1 and t["conditions"]["paper"]["successes"] == 1
    assert sp["vision_ceiling"] == {"max_successes": 1, "rate": 0.5, "successes_in_pairs": 1}


def test_swapped_audio_makes_the_listening_expert_follow_what_it_hears(tmp_path):
    # seed 12, scene 0: a pair the listening expert hears right under both conditions
    plain, _ = _record(tmp_path, "plain", seed=12, decision="audio")
    assert success_table(plain)["overall"]["successes"] == 2
    swapped, results = _record(tmp_path, "swapped", seed=12, decision="audio", swap=True)
    t = success_table(swapped)
    assert t["overall"]["successes"] == 0
    f = t["swapped_audio"]
    assert (f["grasped"], f["follows_audio"], f["follow_rate"]) == (2, 2, 1.0)
    assert [r.labels["audio_condition"] for r in results] == ["paper", "film"]
    [out] = [e.data for e in swapped.reader(0).events("sim_outcome")]
    assert out["swap_audio"] and out["twin_diverged_step"] is None
    assert out["squeak_bursts"] > 0 and out["fed_squeak_bursts"] == 0  # the real pad squeaked; it heard paper
    a, b = plain.reader(0), swapped.reader(0)
    np.testing.assert_array_equal(a.camera().frame(5), b.camera().frame(5))


CLI = [sys.executable, "-m", "miccheck_data.cli"]


def test_train_and_rollout_from_the_command_line(tmp_path):
    """The path a user takes: demonstrations (``miccheck synth material-sorting``'s function), a few ACT steps
    (small preset), then ``miccheck rollout --sim material-sorting`` in its own process, one short rollout per
    condition."""
    from miccheck_data.validate import validate_path
    from miccheck_models.act.train import ACTTrainConfig, train_act
    from recorders.sim.tasks import task

    demos, run, ro = tmp_path / "demos", tmp_path / "run", tmp_path / "ro"
    summary = task("material-sorting").rig().write_demonstrations(demos, episodes=2, seed=0, image_size=SIZE)
    assert [e["condition"] for e in summary["episodes"]] == ["film", "paper"] and summary["success_rate"] == 1.0
    config = ACTTrainConfig(preset="small", steps=2, batch_size=2, num_workers=0, log_every=1, cache_in_memory=False)
    train_act(demos, run, config, progress=False)
    r = subprocess.run([*CLI, "rollout", str(run), str(ro), "--sim", "material-sorting", "--episodes", "1",
                        "--seconds", "0.3", "--json"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    table = json.loads(r.stdout)
    assert list(table["conditions"]) == ["film", "paper"] and table["episodes"] == 2
    ds = Dataset.open(ro)
    assert {e["labels"]["task"] for e in ds.entries} == {"material_sorting"}
    assert all(e["labels"]["outcome"] == "none" for e in ds.entries)  # 0.3 s: no pad sorted yet
    slides = slide_summary(ro)  # nor slid
    assert (slides["overall"]["rollouts"], slides["overall"]["slid_enough"], slides["overall"]["median_mm"]) == (2, 0, 0.0)
    assert validate_path(demos) == [] and validate_path(ro) == []
