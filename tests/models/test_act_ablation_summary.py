"""The closed-loop result files (benchmarks/reproduce_act_preset.py) carry the controls, and
benchmarks/ablation_summary.py pools them over demonstration seeds; results_table.py renders both."""
from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from benchmarks import ablation_summary, reproduce_act_preset, results_table  # noqa: E402
from miccheck_models.act.config import ACTConfig  # noqa: E402
from miccheck_models.act.evaluate import evaluate_act_sim  # noqa: E402
from miccheck_models.act.policy import ACTPolicy  # noqa: E402


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    """A tiny untrained ACT run evaluated plain and swapped (0.1 s rollouts), then reproduce_act_preset
    reading the evaluations back (--reuse-evals): a real result file, made in seconds."""
    tmp = tmp_path_factory.mktemp("repro")
    config = ACTConfig.small(camera_names=("front",), audio_window_s=0.2, chunk_size=8, n_action_steps=4)
    stats = {"observation.state": {"mean": np.zeros(6), "std": np.ones(6)},
             "action": {"mean": np.zeros(6), "std": np.ones(6)},
             "observation.audio": {"mean": np.zeros(32), "std": np.ones(32)}}
    run = ACTPolicy.from_config(config, stats).save(tmp / "run")
    for swap in (False, True):
        evaluate_act_sim(run, episodes_per_condition=1, seed=5, max_seconds=0.1, save_frames=False,
                         swap_audio=swap, out=run / ("eval_seed5" + ("_swapped_audio" if swap else "")))
    results = tmp / "results"
    assert reproduce_act_preset.main(["--run", str(run), "--scene-seeds", "5", "--episodes", "1", "--reuse-evals",
                                      "--results", str(results), "--demo-seed", "7"]) == 0
    [path] = results.glob("*.json")
    return json.loads(path.read_text()), results


def test_result_file_holds_the_controls(result):
    r, _ = result
    assert r["name"] == "act_sound-sorting_sim2_demos7_scenes5" and r["evaluation"].startswith("recorded rollouts") and r["simulator_version"] == 2
    assert (r["audio_window_s"], r["audio_tokens"]) == (0.2, 1)
    c = r["conditions"]["has_screw"]
    assert (c["episodes"], c["successes"], c["grasp_missed"], c["wrong_bin"], c["dropped"]) == (1, 0, 1, 0, 0)
    sp = r["scene_pairs"]
    assert (sp["pairs"], sp["same_bin"], sp["vision_ceiling"]["max_successes"]) == (1, 0, 1)
    assert sp["per_scene_set"]["5"]["pairs"] == 1
    f = r["swapped_audio"]
    assert (f["episodes"], f["grasped"], f["follow_rate"], f["successes"]) == (2, 0, None, 0)
    assert r["swapped_rollouts"][0].endswith("eval_seed5_swapped_audio/rollouts")


def test_study_arms_are_named_by_their_audio_window():
    assert reproduce_act_preset.variant_tag(None, None) == ""
    assert reproduce_act_preset.variant_tag(0.2, 1) == "_audio0.2s1tok"


def test_summary_pools_demonstration_seeds_with_their_spread(result, tmp_path, monkeypatch):
    r, results = result
    folder = tmp_path / "results"
    folder.mkdir()
    for seed, k in ((7, 1), (8, 0), (9, 1)):  # three demonstration seeds; has_screw right in two of them
        x = json.loads(json.dumps(r))
        x["demo_seed"], x["name"] = seed, f"act_sound-sorting_demos{seed}_scenes5"
        x["conditions"]["has_screw"].update(successes=k, grasp_missed=1 - k, success_rate=float(k))
        x["swapped_audio"].update(grasped=1, follows_audio=1 - k, against_audio=k, follow_rate=float(1 - k))
        (folder / f"{x['name']}.json").write_text(json.dumps(x))
    study = json.loads(json.dumps(r))
    study["name"], study["demo_seed"] = "act_sound-sorting_audio1s5tok_demos7_scenes5", 7
    (folder / "old_harness").mkdir()
    (folder / "old_harness" / "old.json").write_text(json.dumps({**r, "evaluation": "", "demo_seed": 10}))
    (folder / f"{study['name']}.json").write_text(json.dumps(study))  # a study arm: not the preset's own
    clean = {**json.loads(json.dumps(r)), "demo_seed": 11, "name": "act_sound-sorting_demos11_scenes5"}
    clean.pop("simulator_version")  # measured on the clean simulator (1): never pooled with version 2
    (folder / f"{clean['name']}.json").write_text(json.dumps(clean))
    assert ablation_summary.main(["--results", str(folder)]) == 0
    [path] = folder.glob("summary_*.json")
    s = json.loads(path.read_text())
    assert s["kind"] == "act_summary" and s["demo_seeds"] == [7, 8, 9] and s["demo_seeds_enough"]
    hs = s["conditions"]["has_screw"]
    assert (hs["successes"], hs["episodes"], hs["grasp_missed"]) == (2, 3, 1)
    assert hs["mean"] == round(2 / 3, 4) and (hs["min"], hs["max"]) == (0.0, 1.0) and hs["sd"] == 0.5774
    assert hs["ci95"] == [0.208, 0.939] and hs["per_demo_seed"] == {"7": 1.0, "8": 0.0, "9": 1.0}
    assert s["scene_pairs"]["pairs"] == 3 and s["scene_pairs"]["vision_ceiling"]["max_successes"] == 3
    assert (s["swapped_audio"]["follows_audio"], s["swapped_audio"]["grasped"]) == (1, 3)
    # results_table renders the per-seed files and the summary
    monkeypatch.setattr(results_table, "RESULTS", folder)
    text = results_table.render()
    assert "## ACT closed loop over demonstration seeds" in text and f"`{s['name']}`" in text
    assert "0.67 (sd 0.58, 0.00-1.00)" in text and "0/1 (at most 1 successes)" in text
    assert ablation_summary.main(["--results", str(folder), "--arm", "vision"]) == 2  # none of that arm
