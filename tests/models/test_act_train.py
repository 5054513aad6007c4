"""ACT end to end at a tiny size: synth demos -> train (also two gloo processes) -> closed-loop eval (recorded
rollouts; the ``sound_sorting_rig`` fixture of conftest.py)."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from miccheck_data import Dataset
from miccheck_models.act.evaluate import evaluate_act_sim
from miccheck_models.act.policy import ACTPolicy
from miccheck_models.act.runtime import ObservationEncoder
from miccheck_models.act.train import ACTTrainConfig, train_act


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    from recorders.sim.sound_sorting import write_demonstrations

    root = tmp_path_factory.mktemp("ss") / "demos"
    write_demonstrations(root, episodes=2, seed=0)
    return root


@pytest.mark.parametrize("use_audio", [True, False])
def test_train_and_evaluate_closed_loop(demos, tmp_path, use_audio, sound_sorting_rig):
    run = tmp_path / "run"
    r = train_act(demos, run, ACTTrainConfig(preset="small", steps=12, batch_size=4, num_workers=0, use_audio=use_audio,
                                             save_every=6, log_every=3), progress=False)
    assert r["steps"] == 12 and np.isfinite(r["final_loss"])
    for name in ("config.json", "model.safetensors", "stats.safetensors", "loss.png", "history.json"):
        assert (run / name).exists(), name
    policy = ACTPolicy.load(run)
    assert policy.config.use_audio is use_audio
    enc = ObservationEncoder(policy)
    obs = enc.encode({"front": np.zeros((96, 128, 3), np.uint8)}, np.zeros(6, np.float32),
                     np.zeros((24_000, 1), np.int16) if use_audio else None)
    assert policy.select_action(obs).shape == (6,)
    s = evaluate_act_sim(run, episodes_per_condition=1, save_frames=use_audio, max_seconds=2.0)
    assert set(s["success_rate"]) == {"has_screw", "no_screw"}
    saved = json.loads((run / "eval_seed1000" / "eval_sound_sorting.json").read_text())
    assert saved["use_audio"] is use_audio
    assert len(saved["details"]) == 2 and {"grasped", "outcome", "episode_id"} <= set(saved["details"][0])
    assert len(Dataset.open(run / "eval_seed1000" / "rollouts")) == 2
    if use_audio:
        assert (run / "eval_seed1000" / "rollout_has_screw.png").exists()


@pytest.mark.parametrize("cache", [True, False])
def test_resume_continues(demos, tmp_path, cache):
    run = tmp_path / "run"
    kw = dict(batch_size=4, num_workers=0, log_every=2, cache_in_memory=cache)
    train_act(demos, run, ACTTrainConfig(preset="small", steps=4, **kw), progress=False)
    r = train_act(demos, run, ACTTrainConfig(preset="small", steps=8, **kw), resume=True, progress=False)
    assert r["steps"] == 8 and r["cached_in_memory"] is cache and r["device"] == "cpu"
    assert json.loads((run / "train_config.json").read_text())["train"]["device"] == "cpu"
    assert json.loads((run / "history.json").read_text())["step"] == [2, 4, 6, 8]


def test_two_gloo_processes_with_torchrun(demos, tmp_path):
    run = tmp_path / "ddp"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--master_port", "29531",
                          "-m", "miccheck_models.act.train", "--dataset", str(demos), "--out", str(run),
                          "--preset", "small", "--steps", "6", "--batch-size", "2", "--workers", "0"],
                         capture_output=True, text=True, timeout=300, env=env)
    assert out.returncode == 0, out.stderr[-3000:]
    result = json.loads((run / "train_result.json").read_text())
    assert result["world_size"] == 2 and result["steps"] == 6
    ACTPolicy.load(run)


def test_rollout_through_the_recorder_stand_ins(demos, tmp_path):
    run = tmp_path / "run"
    train_act(demos, run, ACTTrainConfig(preset="small", steps=2, batch_size=2, num_workers=0, log_every=1), progress=False)
    out = subprocess.run([sys.executable, "-m", "miccheck_data.cli", "rollout", str(run), str(tmp_path / "ro"), "--sim",
                          "--sim-audio", "generator", "--seconds", "1.5", "--quiet"],
                         capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stderr[-2000:]
    from miccheck_data import Dataset
    from miccheck_data.validate import validate_path

    ds = Dataset.open(tmp_path / "ro")
    assert len(ds) == 1 and ds.entries[0]["labels"]["interaction"] == "rollout"
    ep = ds.reader(0)
    assert len(ep.robot) >= 5 and ep.audio().n_samples > 48_000  # control rate depends on the machine's load
    assert validate_path(tmp_path / "ro") == []


def test_lr_schedule_warms_up_then_decays_to_five_percent():
    from miccheck_models.act.config import ACTConfig
    from miccheck_models.act.train import lr_factor

    cfg = ACTConfig.small()
    f = [lr_factor(s, cfg, 1000) for s in range(1000)]
    assert f[0] == pytest.approx(1 / 200) and f[199] == pytest.approx(1.0)
    assert all(a >= b for a, b in zip(f[200:], f[201:]))  # monotone decay after the warmup
    assert f[-1] == pytest.approx(0.05, abs=1e-3)
    assert lr_factor(500, ACTConfig.paper(), 1000) == 1.0  # the paper's constant rate


def test_state_velocity_matches_between_view_and_runtime(demos, tmp_path, sound_sorting_rig):
    from miccheck_data.views import PolicyFrames

    run = tmp_path / "run"
    train_act(demos, run, ACTTrainConfig(preset="small", steps=2, batch_size=2, num_workers=0, state_velocity=True, use_audio=False),
              progress=False)
    policy = ACTPolicy.load(run)
    assert policy.config.state_dim == 12
    view = PolicyFrames(demos, audio=None, state_velocity=True)
    enc = ObservationEncoder(policy)
    states = view.episodes[0].robot.state()
    image = np.zeros((96, 128, 3), np.uint8)
    got = [enc.encode({"front": image}, s)["observation.state"] for s in states[:30]]
    for f in range(30):  # the runtime's velocities are the view's, frame by frame
        i = int(np.flatnonzero((view.episode_index == 0) & (view.frame_index == f))[0]) if f in view.frame_index[view.episode_index == 0] else None
        if i is not None:
            np.testing.assert_allclose(got[f], view[i]["observation.state"].numpy(), rtol=1e-6, atol=1e-4)
    np.testing.assert_allclose(got[0][6:], 0.0)
    enc.reset()
    assert np.allclose(enc.encode({"front": image}, states[5])["observation.state"][6:], 0.0)
    s = evaluate_act_sim(run, episodes_per_condition=1, save_frames=False, max_seconds=2.0)
    assert set(s["success_rate"]) == {"has_screw", "no_screw"}


def test_motion_weights_favour_fast_chunks(demos, tmp_path):
    import torch

    from miccheck_models.act.train import motion_weights

    t = torch.arange(20, dtype=torch.float32)[:, None]
    ramp = t.expand(20, 2) * 0.1
    shake = ramp + torch.sin(t * 2.0).expand(20, 2)
    pad = torch.zeros(2, 20, dtype=torch.bool)
    stats = {"action": {"mean": torch.zeros(2), "std": torch.ones(2)}}
    w = motion_weights(torch.stack([ramp, shake]), pad, stats, 2.0)
    assert w[0] == pytest.approx(1.0, abs=1e-4) and w[1] == pytest.approx(5.0, rel=1e-4)  # 1 + 2 * a/mean(a)
    r = train_act(demos, tmp_path / "run", ACTTrainConfig(preset="small", steps=3, batch_size=4, num_workers=0, log_every=1,
                                                          cache_in_memory=True, oversample_motion=2.0), progress=False)
    assert r["steps"] == 3
    with pytest.raises(ValueError, match="oversample_motion"):
        train_act(demos, tmp_path / "run2", ACTTrainConfig(preset="small", steps=1, batch_size=4, num_workers=0,
                                                           cache_in_memory=False, oversample_motion=2.0), progress=False)


def test_random_shift_moves_each_image_by_whole_pixels_with_edges_repeated(demos, tmp_path):
    import torch

    from miccheck_models.act.train import random_shift

    x = torch.randint(0, 256, (32, 3, 12, 16), dtype=torch.uint8, generator=torch.Generator().manual_seed(0))
    y = random_shift(x, 3, generator=torch.Generator().manual_seed(1))
    assert y.shape == x.shape and y.dtype == torch.uint8
    found = []
    for b in range(len(x)):
        hits = [(dy, dx) for dy in range(-3, 4) for dx in range(-3, 4)
                if torch.equal(y[b], x[b][:, (torch.arange(12) + dy).clamp(0, 11)][:, :, (torch.arange(16) + dx).clamp(0, 15)])]
        assert hits, f"image {b} is not a shifted copy"
        found.append(hits[0])
    assert len(set(found)) > 5  # each image draws its own shift
    r = train_act(demos, tmp_path / "run", ACTTrainConfig(preset="small", steps=2, batch_size=4, num_workers=0, log_every=1,
                                                          image_shift_px=4), progress=False)
    assert r["steps"] == 2 and json.loads((tmp_path / "run" / "train_config.json").read_text())["train"]["image_shift_px"] == 4
