"""The Mel-CNN as a live window classifier (``miccheck.classifiers: melcnn``): the same answers as
``miccheck classify`` on the same windows, resampling from the stream's rate, and run-kind checks."""
from __future__ import annotations

import json

import numpy as np
import pytest
import soundfile as sf
import torch

from miccheck_data.errors import MicCheckError
from miccheck_data.features import LogMelConfig
from miccheck_models.melcnn.config import MelCNNConfig
from miccheck_models.melcnn.live import LiveMelCNN, load_classifier
from miccheck_models.melcnn.model import MelCNN
from miccheck_models.melcnn.train import classify_file


def _run(tmp_path, rate: int):
    torch.manual_seed(0)
    feats = LogMelConfig(sample_rate=rate, n_fft=512, hop_length=256, n_mels=32)
    model = MelCNN(MelCNNConfig(class_names=["a", "b", "c"], window_s=0.5, features=feats)).eval()
    model.frontend.norm.mean.fill_(-5.0)
    return model.save_pretrained(tmp_path / f"run{rate}")


def _noise(rate: int, seconds: float, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.arange(int(rate * seconds)) / rate
    x = 0.2 * np.sin(2 * np.pi * 700 * t) * (t % 0.5 < 0.2) + 0.01 * rng.normal(size=len(t))
    return (x * 32767).astype(np.int16)


def test_live_windows_match_classify_on_the_same_windows(tmp_path):
    run = _run(tmp_path, 48_000)
    pcm = _noise(48_000, 2.0)
    sf.write(str(tmp_path / "x.wav"), pcm, 48_000, subtype="PCM_16")
    rows = classify_file(run, tmp_path / "x.wav", hop_s=0.25)
    live = load_classifier(run, sample_rate=48_000)
    assert isinstance(live, LiveMelCNN) and live.window_s == 0.5 and live.class_names == ["a", "b", "c"]
    full = [r for r in rows if r["end_s"] - r["start_s"] == pytest.approx(0.5)]
    assert len(full) >= 5
    for r in full:
        s, e = int(round(r["start_s"] * 48_000)), int(round(r["end_s"] * 48_000))
        p = live.predict(pcm[s:e, None])
        assert p.shape == (3,) and p.sum() == pytest.approx(1.0)
        assert live.class_names[int(p.argmax())] == r["label"] and p.max() == pytest.approx(r["probability"], abs=1e-5)


def test_a_16k_model_listens_to_a_48k_stream(tmp_path):
    run = _run(tmp_path, 16_000)
    live = load_classifier(run, sample_rate=48_000)
    assert live.model_rate == 16_000 and live.sample_rate == 48_000
    x48 = _noise(48_000, 0.5)
    x16 = _noise(16_000, 0.5)  # the same signal, sampled at the model's rate
    direct = torch.softmax(live.model(torch.from_numpy(x16)[None, None]), -1)[0].detach().numpy()
    assert np.allclose(live.predict(x48[:, None]), direct, atol=0.05)
    assert live.predict(x48[:1000, None]).shape == (3,)  # a short window is zero-padded at the start
    assert live.describe()["classes"] == ["a", "b", "c"]


def test_other_runs_are_not_melcnn_classifiers(tmp_path):
    act = tmp_path / "act"
    act.mkdir()
    (act / "config.json").write_text(json.dumps({"format": "miccheck-act-policy/3"}))
    assert load_classifier(act) is None
    assert load_classifier(tmp_path) is None  # a folder without config.json
    with pytest.raises(MicCheckError, match="no such Mel-CNN run folder"):
        load_classifier(tmp_path / "missing")
