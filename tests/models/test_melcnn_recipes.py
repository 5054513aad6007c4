"""Mel-CNN recipes: `--recipe paper` (2000 epochs, no early stopping, cached log-Mel, global pooling) at a tiny size."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from miccheck_data.errors import MicCheckError
from miccheck_data.features import FeatureFrontend
from miccheck_models.melcnn.recipes import RECIPES, recipe
from miccheck_models.melcnn.train import TrainConfig, model_config_for, train_melcnn

from test_melcnn import tone_dataset  # noqa: F401  (the module fixture: 3 classes x 6 takes of 3 s)


def test_paper_recipe_settings_and_explicit_overrides():
    tc, model = recipe("paper")
    assert (tc.epochs, tc.patience, tc.lr, tc.batch_size, tc.augment, tc.balance) == (2000, None, 3e-4, 32, False, False)
    assert model == {"freq_bands": 1}
    tc, model = recipe("paper", train={"epochs": 7, "patience": None, "seed": 3}, model={"freq_bands": 4, "pool": None})
    assert (tc.epochs, tc.seed, tc.patience) == (7, 3, None) and model == {"freq_bands": 4}
    tc, model = recipe("default")
    assert tc == TrainConfig() and model == {}
    with pytest.raises(MicCheckError, match="unknown Mel-CNN recipe 'nope'"):
        recipe("nope")
    with pytest.raises(MicCheckError, match="unknown model settings: pooling"):
        recipe("paper", model={"pooling": "global"})
    assert set(RECIPES) == {"default", "paper"}


def test_paper_recipe_trains_from_features_computed_once(tone_dataset, tmp_path, monkeypatch):  # noqa: F811
    """Without augmentation the log-Mel of each window is computed once: more epochs, no more feature calls."""
    calls = []
    real = FeatureFrontend.logmel_of
    monkeypatch.setattr(FeatureFrontend, "logmel_of", lambda self, x: calls.append(len(x)) or real(self, x))
    counts = []
    for epochs in (1, 3):
        calls.clear()
        tc, model_kw = recipe("paper", train={"epochs": epochs, "num_workers": 0, "baseline": False})
        train_melcnn(tone_dataset.root, tmp_path / f"e{epochs}", train_cfg=tc,
                     model_cfg=model_config_for(tone_dataset.root, **model_kw), progress=False)
        counts.append(sum(calls))
    assert counts[0] == counts[1] > 0  # every window once (train, val, test sides), whatever the epochs
    assert json.loads((tmp_path / "e3" / "cnn" / "config.json").read_text())["freq_bands"] == 1  # global pooling


def test_cli_paper_recipe_runs_two_epochs_without_early_stopping(tone_dataset, tmp_path):  # noqa: F811
    run = tmp_path / "paper"
    cli = subprocess.run([sys.executable, "-m", "miccheck_data.cli", "train", "melcnn", "--recipe", "paper",
                          "--dataset", str(tone_dataset.root), "--out", str(run), "--epochs", "2", "--workers", "0",
                          "--freq-bands", "4"],
                         capture_output=True, text=True, timeout=300)
    assert cli.returncode == 0, cli.stderr
    assert "Mel-CNN, test, checkpoint of epoch" in cli.stdout and "linear baseline" in cli.stdout and "chance" in cli.stdout
    m = json.loads((run / "metrics.json").read_text())
    assert (m["epochs"], m["epochs_run"], m["patience"], m["stopped_early"]) == (2, 2, None, False)
    assert m["augment"] is False and m["balance"] is False and m["evaluated_on"] == "test"
    assert json.loads((run / "cnn" / "config.json").read_text())["freq_bands"] == 4  # an explicit flag beats the recipe
    train = json.loads((run / "train_config.json").read_text())["train"]
    assert (train["lr"], train["batch_size"]) == (3e-4, 32)
