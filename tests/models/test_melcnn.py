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


def test_channels_last_layout_equals_the_nchw_network():
    """The convolutions run channels-last inside; logits and gradients equal the plain NCHW network's."""
    import copy

    torch.manual_seed(0)
    cfg = MelCNNConfig(class_names=["a", "b", "c"])
    model = MelCNN(cfg)
    assert model.blocks[0][0].weight.is_contiguous(memory_format=torch.channels_last)
    plain = copy.deepcopy(model)
    plain.blocks.to(memory_format=torch.contiguous_format)
    feats = torch.randn(5, 1, cfg.features.n_mels, 47)

    def plain_forward(x):  # the network without the layout change: NCHW weights and activations
        return plain.classifier(plain.dropout(plain.pool(plain.blocks(x)).flatten(1)))

    for train in (False, True):
        model.train(train), plain.train(train)
        torch.manual_seed(1)
        a = model.classify_features(feats)
        torch.manual_seed(1)
        b = plain_forward(feats)
        assert torch.allclose(a, b, atol=1e-5), (train, (a - b).abs().max())
    a.sum().backward(), b.sum().backward()
    for (name, p), q in zip(model.named_parameters(), plain.parameters()):
        assert torch.allclose(p.grad, q.grad, atol=1e-4, rtol=1e-4), name
    state = model.state_dict()
    import tempfile

    from safetensors.torch import load_file

    with tempfile.TemporaryDirectory() as d:  # saved weights are the same values, in a plain layout
        model.save_pretrained(d)
        for k, t in load_file(f"{d}/model.safetensors").items():
            assert torch.equal(t, state[k]), k


def test_train_eval_classify_end_to_end(tone_dataset, tmp_path):
    run = tmp_path / "run"
    m = train_melcnn(tone_dataset.root, run, train_cfg=TrainConfig(epochs=6, num_workers=0, seed=1), progress=False)
    for name in ("config.json", "model.safetensors", "metrics.json", "confusion.png", "curves.png", "checkpoint.pt"):
        assert (run / name).exists(), name
    saved = json.loads((run / "metrics.json").read_text())
    assert saved["split"]["method"] == "episode" and "grouped by episode" in saved["split"]["description"]
    assert saved["evaluated_on"] == "test" and saved["n"] == saved["split"]["n_test"] > 0
    sel, last = saved["cnn"]["selected"], saved["cnn"]["last_epoch"]
    assert 1 <= sel["epoch"] <= last["epoch"] <= 6 and "validation" in sel["rule"]
    history = json.loads((run / "history.json").read_text())
    assert sel["val"]["balanced_accuracy"] == pytest.approx(max(history["val_balanced_accuracy"]))
    for r in (sel["test"], last["test"], saved["linear"]["test"], saved["linear"]["val"]):
        lo, hi = r["accuracy_ci95"]
        assert lo <= r["accuracy"] <= hi and r["n"] > 0
    assert saved["chance"]["uniform"]["accuracy"] == pytest.approx(1 / 3)
    assert saved["shipped"] in ("cnn", "linear")
    shipped_test = sel["test"] if saved["shipped"] == "cnn" else saved["linear"]["test"]
    assert saved["accuracy"] == shipped_test["accuracy"]  # the top level is the shipped model on test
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
    tc = dict(num_workers=0, augment=False, baseline=False)
    train_melcnn(tone_dataset.root, run, train_cfg=TrainConfig(epochs=2, **tc), progress=False)
    train_melcnn(tone_dataset.root, run, train_cfg=TrainConfig(epochs=4, **tc), resume=True, progress=False)
    history = json.loads((run / "history.json").read_text())
    assert history["epoch"] == [1, 2, 3, 4]
    assert json.loads((run / "train_config.json").read_text())["train"]["device"] == "cpu"  # no GPU asked for
    assert json.loads((run / "metrics.json").read_text())["device"] == {"device": "cpu", "mixed_precision": None}


def test_window_split_reported(tone_dataset, tmp_path):
    m = train_melcnn(tone_dataset.root, tmp_path / "w", train_cfg=TrainConfig(epochs=1, num_workers=0, split="window"),
                     progress=False)
    assert m["split"]["method"] == "window" and "window-level" in m["split"]["description"]
    assert "paper" in m["split"]["description"]


def test_linear_baseline_is_shipped_when_the_cnn_does_not_beat_it(tone_dataset, tmp_path):
    """One epoch of CNN against a fitted baseline on classes a mean spectrum separates: the run ships the
    baseline, says so, and `miccheck classify` / from_pretrained / eval use it through the same path."""
    from miccheck_models.melcnn.linear import LogMelLinear

    run = tmp_path / "run"
    cli = subprocess.run([sys.executable, "-m", "miccheck_data.cli", "train", "melcnn", "--dataset", str(tone_dataset.root),
                          "--out", str(run), "--epochs", "1", "--workers", "0", "--seed", "2"],
                         capture_output=True, text=True, timeout=300)
    assert cli.returncode == 0, cli.stderr
    m = json.loads((run / "metrics.json").read_text())
    assert m["cnn"]["selected"]["val"]["balanced_accuracy"] <= m["linear"]["val"]["balanced_accuracy"] == 1.0
    assert m["shipped"] == "linear" and m["accuracy"] == m["linear"]["test"]["accuracy"]
    assert json.loads((run / "config.json").read_text())["classifier"] == "linear"
    assert "does not beat the linear baseline on validation" in cli.stdout
    for line in cli.stdout.splitlines():  # every accuracy printed names its split
        if "accuracy" in line and "validation" not in line:
            assert "test" in line, line
    assert "chance, test" in cli.stdout and "split: grouped by episode" in cli.stdout
    model = MelCNN.from_pretrained(run)
    assert isinstance(model, LogMelLinear) and isinstance(MelCNN.from_pretrained(run / "cnn"), MelCNN)
    rng = np.random.default_rng(9)
    sf.write(tmp_path / "x.wav", np.concatenate([_tone("blank", rng, SR), _tone("wooden_table", rng, SR)]), SR,
             subtype="PCM_16")
    assert [w["label"] for w in classify_file(run, tmp_path / "x.wav")] == ["blank", "wooden_table"]
    cli = subprocess.run([sys.executable, "-m", "miccheck_data.cli", "classify", str(run), str(tmp_path / "x.wav")],
                         capture_output=True, text=True, timeout=120)
    assert cli.returncode == 0 and "wooden_table" in cli.stdout, cli.stderr
    cli = subprocess.run([sys.executable, "-m", "miccheck_data.cli", "eval", "melcnn", str(run), "--dataset",
                          str(tone_dataset.root), "--out", str(tmp_path / "ev")], capture_output=True, text=True, timeout=120)
    assert cli.returncode == 0, cli.stderr
    accuracy_lines = [line for line in cli.stdout.splitlines() if "accuracy" in line]
    assert len(accuracy_lines) == 4 and all(", test:" in line for line in accuracy_lines), cli.stdout
    ev = json.loads((tmp_path / "ev" / "metrics.json").read_text())
    assert ev["shipped"] == "linear" and ev["accuracy"] == pytest.approx(m["accuracy"])
    assert set(ev["models"]) == {"cnn", "linear"} and ev["n"] == m["n"]
    saved = json.loads((run / "train_config.json").read_text())
    del saved["train"]["test_fraction"]  # as a run trained before test splits
    (run / "train_config.json").write_text(json.dumps(saved))
    from miccheck_data.errors import MicCheckError

    with pytest.raises(MicCheckError, match="without a test side"):
        evaluate_melcnn(run, tone_dataset.root, out=tmp_path / "ev2", num_workers=0)


def _speaker_clips(root, counts: dict, speakers: int, seconds: float = 0.5):
    """Short imbalanced clips (``counts[class]`` per speaker), each speaker with its own pitch offset."""
    ds = Dataset.create(root)
    rng = np.random.default_rng(1)
    n = int(seconds * SR)
    t = np.arange(n) / SR
    base = {"low": 300.0, "mid": 900.0, "high": 2500.0}
    with ds.deferred():
        for s in range(speakers):
            for c, k in counts.items():
                for take in range(k):
                    f = base[c] * (1 + 0.08 * s) * rng.uniform(0.95, 1.05)
                    x = 0.3 * np.sin(2 * np.pi * f * t) * np.hanning(n) + 0.01 * rng.normal(size=n)
                    with ds.new_episode(labels={"object": c, "speaker": f"spk{s}", "take": str(take)},
                                        audio={"mic": AudioSpec(SR, 1)}) as w:
                        w.append_audio("mic", (x * 32767).astype(np.int16)[:, None], T0)
    return Dataset.open(root)


def test_small_imbalanced_set_grouped_by_speaker_with_the_default_recipe(tmp_path):
    """The shape of a user's first data set (3x imbalance, a few speakers), trained with the defaults:
    no speaker on two sides, balanced accuracy and macro-F1 beside accuracy, chance beside them."""
    ds = _speaker_clips(tmp_path / "spk", {"low": 6, "mid": 4, "high": 2}, speakers=5)
    run = tmp_path / "run"
    m = train_melcnn(ds.root, run, train_cfg=TrainConfig(epochs=8, num_workers=0, clip=True, group_by="speaker",
                                                         patience=3), progress=False)
    from miccheck_models.melcnn.train import make_view

    view = make_view(ds, MelCNN.from_pretrained(run).config, clip=True)
    split = view.split("episode", group_by="speaker", seed=0)
    speakers = {side: {view.episodes[e].labels["speaker"] for e in view.episode_index[getattr(split, side)]}
                for side in ("train", "val", "test")}
    assert [len(speakers[s]) for s in ("train", "val", "test")] == [3, 1, 1]
    assert not speakers["train"] & speakers["test"] and not speakers["val"] & speakers["test"]
    assert m["split"]["group_by"] == "speaker" and m["n"] == 12  # one speaker's 6 + 4 + 2 clips
    assert m["chance"]["majority"]["class"] == "low" and m["chance"]["majority"]["accuracy"] == pytest.approx(0.5)
    assert m["chance"]["majority"]["balanced_accuracy"] == pytest.approx(1 / 3)
    assert m["linear"]["test"]["balanced_accuracy"] > 0.9  # three pitches far apart
    assert m["balanced_accuracy"] >= m["chance"]["majority"]["balanced_accuracy"] + 0.3
    assert m["augment"] and m["balance"] and m["epochs_run"] <= 8


def test_waveform_augmentation_is_seeded_and_mixes_targets():
    from miccheck_models.melcnn.augment import WaveAugment

    x = torch.zeros(6, 1, 1000)
    x[:, 0, 500] = 0.5
    y = torch.tensor([0, 1, 2, 0, 1, 2])
    aug = WaveAugment(mix_p=1.0)
    a, ta = aug(x, y, 3, torch.Generator().manual_seed(0))
    b, tb = aug(x, y, 3, torch.Generator().manual_seed(0))
    assert torch.equal(a, b) and torch.equal(ta, tb)
    assert a.shape == x.shape and ta.shape == (6, 3)
    assert torch.allclose(ta.sum(1), torch.ones(6)) and (ta.max(1).values >= 0.5).all()
    assert not torch.equal(a, x) and a.abs().max() <= 1.0
    plain, t = WaveAugment(max_shift=0.0, gain_db=0.0, noise_p=0.0, mix_p=0.0)(x, y, 3, torch.Generator())
    assert torch.equal(plain, x) and torch.equal(t.argmax(1), y)
    shifted, _ = WaveAugment(gain_db=0.0, noise_p=0.0, mix_p=0.0)(x, y, 3, torch.Generator().manual_seed(1))
    peaks = shifted[:, 0].abs().argmax(-1)
    assert ((peaks - 500).abs() <= 100).all() and (peaks != 500).any()  # within 10% of the window


def test_augmenting_stored_int16_rows_matches_the_batched_path_and_depends_on_the_generator_only():
    import miccheck_models.melcnn.augment as augment
    from miccheck_data.features import mono_float

    store = (torch.randn(12, 1, 4000) * 4000).to(torch.int16)
    rows, y = torch.tensor([3, 0, 7, 7, 11, 5, 2, 9]), torch.tensor([0, 1, 2, 0, 1, 2, 0, 1])
    aug = augment.WaveAugment(mix_p=0.5, noise_p=0.5)
    out, target = aug(store, y, 3, torch.Generator().manual_seed(4), rows=rows)
    draws = {}
    real = augment._rows_batched

    def batched(*args, **kw):
        draws.update(kw)
        return real(*args, **kw)

    augment._rows_cpu, cpu = batched, augment._rows_cpu
    try:
        same, same_target = augment.WaveAugment(mix_p=0.5, noise_p=0.5)(store, y, 3, torch.Generator().manual_seed(4),
                                                                       rows=rows)
    finally:
        augment._rows_cpu = cpu
    assert (draws["lam"] < 1).any() and draws["noisy"].any()  # the case mixes and adds noise
    assert torch.allclose(out, same, atol=1e-6) and torch.equal(target, same_target)
    # the store's rows gathered, or the same rows handed over as float: one result
    again, _ = aug(mono_float(store[rows]), y, 3, torch.Generator().manual_seed(4))
    assert torch.allclose(out, again, atol=1e-6)
    assert "_bank" not in aug.to_dict() and aug.to_dict()["noise_seed"] == 0
    # a stereo int16 store: the channels averaged and scaled like mono_float
    stereo = torch.cat([store, store], dim=1)
    two, _ = aug(stereo, y, 3, torch.Generator().manual_seed(4), rows=rows)
    assert torch.allclose(out, two, atol=1e-6)


def test_balanced_metrics_and_chance():
    from miccheck_models.metrics import chance_metrics, wilson_interval

    m = classification_metrics([0, 0, 0, 0, 1, 1], [0, 0, 0, 0, 0, 1], ["a", "b"])
    assert m["accuracy"] == pytest.approx(5 / 6) and m["balanced_accuracy"] == pytest.approx(0.75)
    c = chance_metrics([0, 0, 0, 1], [0, 1, 1, 1], ["a", "b"])
    assert c["majority"]["class"] == "a" and c["majority"]["accuracy"] == pytest.approx(0.25)
    assert c["majority"]["balanced_accuracy"] == pytest.approx(0.5) and c["uniform"]["accuracy"] == 0.5
    lo, hi = wilson_interval(19, 20)
    assert (lo, hi) == pytest.approx((0.7639, 0.9911), abs=1e-3)  # the closed-loop results' 19/20


@pytest.mark.skipif(not __import__("miccheck_models.device", fromlist=["x"]).bfloat16_supported("cpu"),
                    reason="this CPU has no fast bfloat16 (AVX512-BF16 / AMX)")
def test_bfloat16_training_trains_in_bfloat16_and_keeps_float32_weights(tone_dataset, tmp_path):
    m = train_melcnn(tone_dataset.root, tmp_path / "run", progress=False,
                     train_cfg=TrainConfig(epochs=3, num_workers=0, seed=1, precision="bfloat16", baseline=False))
    assert m["device"]["mixed_precision"] == "bfloat16" and m["epochs_run"] == 3
    assert json.loads((tmp_path / "run" / "train_config.json").read_text())["train"]["precision"] == "bfloat16"
    model = MelCNN.from_pretrained(tmp_path / "run")
    assert all(p.dtype == torch.float32 for p in model.parameters())


def test_precision_is_checked_before_any_work(monkeypatch, tmp_path):
    import miccheck_models.melcnn.train as train
    from miccheck_data.errors import MicCheckError

    monkeypatch.setattr(train, "bfloat16_supported", lambda device: False)
    with pytest.raises(MicCheckError, match=r"--precision.*bfloat16: cpu has no fast bfloat16"):
        train.training_dtype("bfloat16", torch.device("cpu"))
    with pytest.raises(MicCheckError, match=r"unknown precision 'half'"):
        train.training_dtype("half", torch.device("cpu"))
    assert train.training_dtype("float32", torch.device("cpu")) is None
