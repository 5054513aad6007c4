"""`miccheck eval act` is a recorded rollout: `miccheck rollout RUN OUT --sim sound-sorting` through the
dispatcher (the simulated rig, recorders.sim.sound_sorting.rig), the table computed from the recorded dataset."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from miccheck_data import Dataset
from miccheck_data.cli import main
from miccheck_data.errors import MicCheckError
from miccheck_data.validate import validate_path
from miccheck_models.act.config import ACTConfig
from miccheck_models.act.evaluate import evaluate_act_sim
from miccheck_models.act.policy import ACTPolicy

CLI = [sys.executable, "-m", "miccheck_data.cli"]




@pytest.fixture(scope="module")
def run(tmp_path_factory):
    config = ACTConfig.small(camera_names=("front",), audio_window_s=0.2, chunk_size=8, n_action_steps=4)
    stats = {"observation.state": {"mean": np.zeros(6), "std": np.ones(6)},
             "action": {"mean": np.zeros(6), "std": np.ones(6)},
             "observation.audio": {"mean": np.zeros(32), "std": np.ones(32)}}
    return ACTPolicy.from_config(config, stats).save(tmp_path_factory.mktemp("act") / "run")


def test_eval_records_rollouts_and_writes_the_table(run, tmp_path, sound_sorting_rig):
    out = tmp_path / "ev"
    s = evaluate_act_sim(run, episodes_per_condition=2, seed=3, max_seconds=0.3, out=out, n_action_steps=2)
    saved = json.loads((out / "eval_sound_sorting.json").read_text())
    assert saved["success_rate"] == s["success_rate"] and set(s["success_rate"]) == {"has_screw", "no_screw"}
    assert (s["n_action_steps"], s["seed"], s["episodes_per_condition"], s["use_audio"]) == (2, 3, 2, True)
    assert s["control_rate_hz"] == 50.0 and s["audio_rate"] == 48_000
    assert [(d["condition"], d["episode"]) for d in s["details"]] == [
        ("has_screw", 0), ("has_screw", 1), ("no_screw", 0), ("no_screw", 1)]
    assert all({"grasped", "outcome", "success", "episode_id"} <= set(d) for d in s["details"])
    assert s["successes"] == {"has_screw": 0, "no_screw": 0}  # 0.3 s: nothing is sorted
    assert s["table"]["scene_pairs"]["pairs"] == 2 and s["table"]["conditions"]["has_screw"]["grasp_missed"] == 2
    ds = Dataset.open(out / "rollouts")
    assert len(ds) == 4 and validate_path(out / "rollouts") == []
    ep = ds.reader(0)
    assert (ep.labels["condition"], ep.labels["scene"], ep.task) == ("has_screw", "0", "rollout:vision+audio")
    assert abs(len(ep.robot) - 15) <= 1  # 0.3 s at the run's 50 Hz
    assert (out / "rollout_has_screw.png").stat().st_size > 0 and (out / "rollout_no_screw.mp4").exists()
    with pytest.raises(MicCheckError, match="already holds 4 recorded rollouts"):
        evaluate_act_sim(run, episodes_per_condition=1, seed=3, max_seconds=0.1, out=out)


def test_eval_act_command_prints_the_table(run, tmp_path, sound_sorting_rig, capsys):
    assert main(["eval", "act", str(run), "--episodes", "1", "--seed", "5", "--max-seconds", "0.1",
                 "--out", str(tmp_path / "ev"), "--no-video"]) == 0
    text = capsys.readouterr().out
    assert "has_screw" in text and "no_screw" in text and "scene pairs" in text and "chance" in text
    assert not (tmp_path / "ev" / "rollout_has_screw.png").exists()
    assert main(["eval", "act", str(tmp_path), "--episodes", "1"]) == 2  # not an ACT run: one error line


def test_rollout_refuses_a_folder_no_policy_loads(tmp_path):
    (tmp_path / "run").mkdir()
    out = subprocess.run([*CLI, "rollout", str(tmp_path / "run"), str(tmp_path / "ro"), "--sim"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and "not a policy run that an installed policy loads" in out.stderr, out.stderr
    out = subprocess.run([*CLI, "rollout", str(tmp_path / "run"), str(tmp_path / "ro"), "--policy", "nope"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and "no miccheck.policies entry point 'nope'" in out.stderr, out.stderr


def test_eval_act_through_the_simulated_rig(run, tmp_path):
    ev = tmp_path / "ev"
    out = subprocess.run([*CLI, "eval", "act", str(run), "--episodes", "1", "--seed", "2", "--max-seconds", "0.5",
                          "--out", str(ev), "--no-video"], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "has_screw" in out.stdout and "scene pairs" in out.stdout
    s = json.loads((ev / "eval_sound_sorting.json").read_text())
    assert set(s["success_rate"]) == {"has_screw", "no_screw"} and len(s["details"]) == 2
    assert [d["episode"] for d in s["details"]] == [0, 0]
    ds = Dataset.open(ev / "rollouts")
    assert sorted(e["labels"]["condition"] for e in ds.entries) == ["has_screw", "no_screw"]
    assert all(e["labels"]["scene"] == "0" for e in ds.entries)
    assert validate_path(ev / "rollouts") == []
    info = subprocess.run([*CLI, "info", str(ev / "rollouts")], capture_output=True, text=True, timeout=120)
    assert info.returncode == 0 and "label condition: has_screw x1, no_screw x1" in info.stdout


def test_rollout_prints_the_table_as_json(run, tmp_path, sound_sorting_rig, capsys):
    assert main(["rollout", str(run), str(tmp_path / "ro"), "--sim", "sound-sorting", "--episodes", "1",
                 "--seconds", "0.1", "--seed", "4", "--json", "--n-action-steps", "3"]) == 0
    t = json.loads(capsys.readouterr().out)
    assert t["episodes"] == 2 and t["policy"]["n_action_steps"] == 3 and t["policy"]["policy"] == "act"
    assert t["scene_pairs"]["pairs"] == 1 and t["dataset"] == str(tmp_path / "ro")


def test_eval_act_swap_audio_feeds_the_other_condition(run, tmp_path, sound_sorting_rig, capsys):
    """`eval act --swap-audio` records the swapped-audio control into RUN/eval_seed<S>_swapped_audio."""
    import shutil

    copy = shutil.copytree(run, tmp_path / "run")
    assert main(["eval", "act", str(copy), "--episodes", "1", "--seed", "6", "--max-seconds", "0.1",
                 "--no-video", "--swap-audio"]) == 0
    assert "swapped audio: 2 rollouts fed the other condition's audio" in capsys.readouterr().out
    s = json.loads((copy / "eval_seed6_swapped_audio" / "eval_sound_sorting.json").read_text())
    assert s["swap_audio"] is True and s["swapped_audio"]["episodes"] == 2
    assert s["swapped_audio"]["grasped"] == 0 and s["swapped_audio"]["follow_rate"] is None  # 0.1 s: no grasp
    assert [(d["condition"], d["audio_condition"]) for d in s["details"]] == [
        ("has_screw", "no_screw"), ("no_screw", "has_screw")]
    assert s["scene_pairs"]["pairs"] == 1 and "vision_ceiling" in s["scene_pairs"]


def test_swap_audio_needs_the_sound_sorting_rig(run, tmp_path):
    out = subprocess.run([*CLI, "rollout", str(run), str(tmp_path / "ro"), "--sim", "--swap-audio"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and "--swap-audio: only with --sim TASK" in out.stderr, out.stderr


def test_the_ensembling_coefficient_may_be_negative_but_not_nan():
    from miccheck_data.cli import build_parser

    args = build_parser().parse_args(["eval", "act", "run", "--temporal-ensemble", "-0.05"])
    assert args.temporal_ensemble == -0.05
    assert build_parser().parse_args(["rollout", "run", "out", "--temporal-ensemble", "-0.1"]).temporal_ensemble == -0.1
    with pytest.raises(SystemExit):
        build_parser().parse_args(["eval", "act", "run", "--temporal-ensemble", "nan"])
