"""Mel-CNN end to end at a tiny size: train, pictures and metrics, resume, eval, classify, from_pretrained."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import soundfile as sf
import torch

from miccheck_data import AudioSpec, Dataset
from miccheck_models.melcnn.config import MelCNNConfig
from miccheck_models.melcnn.model import MelCNN
from miccheck_models.melcnn.train import TrainConfig, classify_file, evaluate_melcnn, train_melcnn
from miccheck_models.metrics import classification_metrics

from conftest import T0

SR = 16_000


def _tone(kind: str, rng, n: int) -> np.ndarray:
    t = np.arange(n) / SR
    if kind == "glass_cup":  # ringing high partial
        x = 0.3 * np.sin(2 * np.pi * rng.uniform(3000, 3400) * t) * np.exp(-3 * (t % 0.5))
    elif kind == "wooden_table":  # low thump
        x = 0.5 * np.sin(2 * np.pi * rng.uniform(150, 220) * t) * np.exp(-8 * (t % 0.5))
    else:  # blank: faint noise
        x = 0.002 * rng.normal(size=n)
    return (x * 32767 + rng.normal(0, 30, n)).astype(np.int16)


@pytest.fixture(scope="module")
def tone_dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("tones") / "ds"
    ds = Dataset.create(root)
    rng = np.random.default_rng(0)
    with ds.deferred():
        for kind in ("glass_cup", "wooden_table", "blank"):
            for take in range(6):
                with ds.new_episode(labels={"object": kind, "interaction": "tap"}, audio={"mic": AudioSpec(SR, 1)}) as w:
                    w.append_audio("mic", _tone(kind, rng, 3 * SR)[:, None], T0)
    return Dataset.open(root)


def test_metrics_are_correct():
    m = classification_metrics([0, 0, 1, 1, 2], [0, 1, 1, 1, 0], ["a", "b", "c"])
    assert m["accuracy"] == pytest.approx(0.6)
    assert m["per_class_recall"] == {"a": 0.5, "b": 1.0, "c": 0.0}
    assert m["confusion_normalized"][0] == [0.5, 0.5, 0.0]
    f1_a, f1_b, f1_c = 0.5, 0.8, 0.0
    assert m["macro_f1"] == pytest.approx((f1_a + f1_b + f1_c) / 3)


def test_model_shapes_and_pretrained_round_trip(tmp_path):
    cfg = MelCNNConfig(class_names=["a", "b"], features=MelCNNConfig().features.__class__(sample_rate=SR, n_fft=512, hop_length=256))
    model = MelCNN(cfg).eval()
    x = torch.randint(-1000, 1000, (3, 1, SR), dtype=torch.int16)
    assert model(x).shape == (3, 2)
    model.frontend.norm.mean.fill_(1.5)
    model.save_pretrained(tmp_path / "m")
    again = MelCNN.from_pretrained(tmp_path / "m")
    assert torch.allclose(again(x), model(x))
    assert float(again.frontend.norm.mean[0]) == 1.5  # normalisation statistics travel with the weights
    assert sum(isinstance(m, torch.nn.BatchNorm2d) for m in model.modules()) == 3


def test_train_eval_classify_end_to_end(tone_dataset, tmp_path):
    run = tmp_path / "run"
    m = train_melcnn(tone_dataset.root, run, train_cfg=TrainConfig(epochs=6, num_workers=0, seed=1), progress=False)
    for name in ("config.json", "model.safetensors", "metrics.json", "confusion.png", "curves.png", "checkpoint.pt"):
        assert (run / name).exists(), name
    saved = json.loads((run / "metrics.json").read_text())
    assert saved["split"]["method"] == "episode" and "grouped by episode" in saved["split"]["description"]
    assert set(saved["class_names"]) == {"glass_cup", "wooden_table", "blank"} and saved["class_names"][-1] == "blank"
    assert m["accuracy"] >= 0.9, m  # three acoustically distinct classes
    ev = evaluate_melcnn(run, tone_dataset.root, out=tmp_path / "ev", num_workers=0)
    assert ev["accuracy"] == pytest.approx(m["accuracy"])
    # classify a WAV at another sample rate: resampled to the model's rate
    rng = np.random.default_rng(5)
    wav = np.concatenate([_tone("blank", rng, 2 * SR), _tone("glass_cup", rng, 2 * SR)])
    import torchaudio.functional as AF
    wav48 = AF.resample(torch.from_numpy(wav.astype(np.float32)), SR, 48_000).numpy().astype(np.int16)
    sf.write(tmp_path / "x.wav", wav48, 48_000, subtype="PCM_16")
    out = classify_file(run, tmp_path / "x.wav")
    assert [w["label"] for w in out] == ["blank", "blank", "glass_cup", "glass_cup"]
    assert not out[0]["contact"] and out[2]["contact"]
    cli = subprocess.run([sys.executable, "-m", "miccheck_data.cli", "classify", str(run), str(tmp_path / "x.wav")],
                         capture_output=True, text=True, timeout=120)
    assert cli.returncode == 0 and "glass_cup" in cli.stdout and "(no contact)" in cli.stdout


def test_resume_continues_from_checkpoint(tone_dataset, tmp_path):
    run = tmp_path / "run"
    train_melcnn(tone_dataset.root, run, train_cfg=TrainConfig(epochs=2, num_workers=0), progress=False)
    train_melcnn(tone_dataset.root, run, train_cfg=TrainConfig(epochs=4, num_workers=0), resume=True, progress=False)
    history = json.loads((run / "history.json").read_text())
    assert history["epoch"] == [1, 2, 3, 4]


def test_window_split_reported(tone_dataset, tmp_path):
    m = train_melcnn(tone_dataset.root, tmp_path / "w", train_cfg=TrainConfig(epochs=1, num_workers=0, split="window"),
                     progress=False)
    assert m["split"]["method"] == "window" and "window-level" in m["split"]["description"]
