"""Mel-CNN and ACT runs to the Hub and back (push_model / pull_model) against the local Hub stand-in."""
from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
import torch
import yaml

from miccheck_data.errors import MicCheckError
from miccheck_models.act.config import ACTConfig
from miccheck_models.act.policy import ACTPolicy
from miccheck_models.hub import load_model, pull_model, push_model, run_kind
from miccheck_models.melcnn.config import MelCNNConfig
from miccheck_models.melcnn.model import MelCNN
from miccheck_models.melcnn.train import default_features
from miccheck_models.metrics import classification_metrics, plot_confusion

from _hub_standin import HubStandin, isolate_hf

@pytest.fixture(autouse=True)
def _isolated(monkeypatch, tmp_path):
    isolate_hf(monkeypatch, tmp_path / "hf")


TOKEN = "hf_test_token"


@pytest.fixture(scope="module")
def hub(tmp_path_factory):
    with HubStandin(tmp_path_factory.mktemp("hub")) as h:
        yield h


@pytest.fixture
def mel_run(tmp_path):
    torch.manual_seed(0)
    run = tmp_path / "mel"
    model = MelCNN(MelCNNConfig(class_names=["glass_cup", "plush_toy", "blank"], features=default_features(16_000)))
    model.eval().save_pretrained(run)
    m = classification_metrics([0, 1, 2, 2], [0, 1, 2, 1], model.config.class_names)
    m["split"] = {"description": "grouped by episode, 80%:20%, seed 0"}
    (run / "metrics.json").write_text(__import__("json").dumps(m))
    plot_confusion(m, run / "confusion.png", title="test")
    (run / "checkpoint.pt").write_bytes(b"optimizer state that stays local")
    return run, model


def _card(files):
    text = files["README.md"].decode()
    return yaml.safe_load(text.split("---")[1]), text


def test_melcnn_push_pull(hub, mel_run, tmp_path):
    run, model = mel_run
    r = push_model(run, "lab/mel", endpoint=hub.url, token=TOKEN)
    assert r["kind"] == "melcnn"
    files = hub.files("lab/mel", repo_type="model")
    assert {"config.json", "model.safetensors", "metrics.json", "confusion.png", "README.md"} <= set(files)
    assert "checkpoint.pt" not in files
    header, text = _card(files)
    assert header["library_name"] == "miccheck" and header["pipeline_tag"] == "audio-classification"
    assert "glass_cup" in text and "0.7500" in text and "![Confusion matrix](confusion.png)" in text
    n = len(hub.commits("lab/mel", repo_type="model"))
    push_model(run, "lab/mel", endpoint=hub.url, token=TOKEN)  # unchanged: no new commit
    assert len(hub.commits("lab/mel", repo_type="model")) == n
    folder = pull_model("lab/mel", endpoint=hub.url, token=TOKEN, local_dir=tmp_path / "pulled")
    back = MelCNN.from_pretrained(folder)
    x = torch.randint(-3000, 3000, (2, 1, 16_000), dtype=torch.int16)
    with torch.no_grad():
        assert torch.equal(model(x), back(x))
    assert isinstance(load_model(folder), MelCNN)


def test_act_push_pull(hub, tmp_path):
    torch.manual_seed(0)
    cfg = ACTConfig.small(camera_names=("front",), use_audio=False)
    stats = {"observation.state": {"mean": np.zeros(6), "std": np.ones(6)},
             "action": {"mean": np.arange(6.0), "std": np.full(6, 2.0)}}
    policy = ACTPolicy.from_config(cfg, stats)
    run = policy.save(tmp_path / "act")
    (run / "train_result.json").write_text('{"steps": 12, "final_loss": 1.25}')
    assert run_kind(run) == "act"
    r = push_model(run, "lab/act", endpoint=hub.url, token=TOKEN, private=True)
    files = hub.files("lab/act", repo_type="model")
    assert {"config.json", "model.safetensors", "stats.safetensors", "train_result.json", "README.md"} <= set(files)
    assert hub.repo("lab/act", repo_type="model")["private"] and r["commit"] == hub.head("lab/act", repo_type="model")
    header, text = _card(files)
    assert header["pipeline_tag"] == "robotics" and "Trained 12 steps" in text
    back = ACTPolicy.load(pull_model("lab/act", endpoint=hub.url, token=TOKEN))
    obs = {"observation.images.front": np.full((3, 96, 128), 100, np.uint8),
           "observation.state": np.linspace(0, 1, 6).astype(np.float32)}
    assert np.array_equal(policy.predict_chunk(obs), back.predict_chunk(obs))


def test_cli_register_push_and_pull(hub, mel_run, tmp_path):
    run, _ = mel_run
    env = {k: v for k, v in os.environ.items() if not k.startswith("HF_")}
    env.update({"HF_ENDPOINT": hub.url, "HF_TOKEN": TOKEN, "HF_HOME": str(tmp_path / "home"),
                "HF_HUB_DISABLE_TELEMETRY": "1"})
    script = ("import argparse, sys\nfrom miccheck_models.hub import register\n"
              "p = argparse.ArgumentParser(prog='miccheck'); s = p.add_subparsers(dest='command')\nregister(s)\n"
              "a = p.parse_args(sys.argv[1:]); sys.exit(a.func(a))\n")
    r = subprocess.run([sys.executable, "-c", script, "push-model", str(run), "lab/cli", "--message", "first"],
                       env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "pushed the melcnn run" in r.stdout
    assert hub.commits("lab/cli", repo_type="model")[-1]["message"] == "first"
    r = subprocess.run([sys.executable, "-c", script, "pull-model", "lab/cli", "--out", str(tmp_path / "o")],
                       env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and (tmp_path / "o" / "model.safetensors").exists(), r.stderr[-2000:]


def test_bad_runs_and_repos(hub, tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(MicCheckError, match="no config.json"):
        push_model(tmp_path / "empty", "lab/x", endpoint=hub.url, token=TOKEN)
    (tmp_path / "half").mkdir()
    (tmp_path / "half" / "config.json").write_text('{"model": "miccheck-melcnn"}')
    with pytest.raises(MicCheckError, match="model.safetensors"):
        push_model(tmp_path / "half", "lab/x", endpoint=hub.url, token=TOKEN)
    with pytest.raises(MicCheckError, match="no such model repo"):
        pull_model("lab/missing", endpoint=hub.url, token=TOKEN, local_dir=tmp_path / "m")
