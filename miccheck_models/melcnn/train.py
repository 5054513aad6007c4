"""Train and evaluate the Mel-CNN from an AudioWindows view.

Log-Mel features are deterministic, so they are computed once per window and
cached (batched, in DataLoader workers); training then runs on the cached
features. The run folder holds everything a user looks at or needs to reuse:

    config.json, model.safetensors   best checkpoint by validation accuracy (from_pretrained)
    checkpoint.pt                    last epoch: model, optimiser, history, for --resume
    train_config.json                the training settings
    history.json, curves.png         loss and accuracy per epoch
    metrics.json, confusion.png      validation metrics of the best checkpoint, and which split
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.utils.data import DataLoader

from miccheck_data import Dataset
from miccheck_data.features import LogMelConfig
from miccheck_data.progress import progress_bar
from miccheck_data.views import AudioWindows
from miccheck_data.windowing import WindowSpec

from ..metrics import classification_metrics, plot_confusion, plot_curves
from .config import MelCNNConfig
from .model import MelCNN


@dataclass
class TrainConfig:
    epochs: int = 40  # the paper ran 2000; 40 converges on the simulated benchmark
    batch_size: int = 32
    lr: float = 3e-4
    weight_decay: float = 0.0
    seed: int = 0
    split: str = "episode"  # "episode" (grouped, default), "window" (paper), "manifest"
    val_fraction: float = 0.2
    train_split: str = "train"  # manifest split names
    val_split: str = "test"
    num_workers: int = 2
    label_key: str = "object"
    clip: bool = False
    augment: bool = False  # random time shift + one time and one Mel-band mask per training example
    device: str = "cpu"


def default_features(sample_rate: int) -> LogMelConfig:
    """Paper-like log-Mel settings scaled to a recording's rate (~43 ms FFT, 4x overlap)."""
    n_fft = 2 ** int(round(math.log2(sample_rate * 2048 / 48_000)))
    return LogMelConfig(sample_rate=sample_rate, n_fft=n_fft, hop_length=n_fft // 2,
                        n_mels=64 if sample_rate >= 16_000 else 40)


def model_config_for(dataset, **overrides) -> MelCNNConfig:
    """Default model settings for a dataset: features scaled to its highest audio sample rate."""
    ds = Dataset.open(dataset) if not isinstance(dataset, Dataset) else dataset
    rates = [a["sample_rate"] for e in ds.entries for a in e["audio"].values()]
    if not rates:
        from miccheck_data.errors import DatasetError

        raise DatasetError(ds.root, "episodes", f"no episodes with audio to train on ({len(ds.entries)} episodes)")
    rate = max(rates)
    return MelCNNConfig(features=default_features(rate), **overrides)


def make_view(dataset, model_cfg: MelCNNConfig, *, clip: bool = False, classes=None) -> AudioWindows:
    feats = model_cfg.features
    rate = feats.input_sample_rate or feats.sample_rate
    return AudioWindows(dataset, window=WindowSpec(model_cfg.window_s), label_key=model_cfg.label_key,
                        sample_rate=rate, classes=classes, clip=clip, blank_label=model_cfg.blank_label)


@torch.no_grad()
def compute_features(model: MelCNN, view, indices, *, batch_size: int = 64, num_workers: int = 2,
                     desc: str = "features") -> tuple[torch.Tensor, torch.Tensor]:
    """Un-normalised log-Mel (n, 1, n_mels, frames) and labels for the given window indices."""
    loader = DataLoader(view.subset(indices) if hasattr(view, "subset") else view, batch_size=batch_size,
                        num_workers=num_workers, shuffle=False)
    feats, labels = [], []
    threads = torch.get_num_threads()
    if num_workers:
        # The workers need the cores; oversubscribed OpenMP threads spin and crawl.
        torch.set_num_threads(max(1, threads - num_workers))
    try:
        for x, y in progress_bar(loader, desc=desc, leave=False, unit="batch"):
            feats.append(model.frontend.logmel_of(x))
            labels.append(y)
    finally:
        torch.set_num_threads(threads)
    if not feats:
        return torch.zeros(0), torch.zeros(0, dtype=torch.long)
    return torch.cat(feats), torch.cat(labels)


@torch.no_grad()
def predict(model: MelCNN, feats: torch.Tensor, batch_size: int = 256) -> torch.Tensor:
    """Class probabilities for un-normalised log-Mel features."""
    model.eval()
    out = [torch.softmax(model.classify_features(model.frontend.norm(feats[i:i + batch_size])), -1)
           for i in range(0, len(feats), batch_size)]
    return torch.cat(out) if out else torch.zeros(0, model.config.n_classes)


def augment_features(x: torch.Tensor, gen: torch.Generator, *, max_shift: float = 0.1,
                     time_mask: float = 0.1, freq_mask: float = 0.15) -> torch.Tensor:
    """SpecAugment-style augmentation of un-normalised log-Mel (B, 1, n_mels, frames), on a copy.

    A random circular time shift (up to ``max_shift`` of the window) moves events within the
    window; one time band and one Mel band per example are set to the example's floor.
    """
    b, _, n_mels, n_frames = x.shape
    out = x.clone()
    shifts = torch.randint(-int(max_shift * n_frames), int(max_shift * n_frames) + 1, (b,), generator=gen)
    floor = x.amin(dim=(1, 2, 3))
    for i in range(b):
        out[i] = torch.roll(out[i], int(shifts[i]), dims=-1)
        t = int(torch.randint(0, max(1, int(time_mask * n_frames)) + 1, (1,), generator=gen))
        t0 = int(torch.randint(0, n_frames - t + 1, (1,), generator=gen))
        f = int(torch.randint(0, max(1, int(freq_mask * n_mels)) + 1, (1,), generator=gen))
        f0 = int(torch.randint(0, n_mels - f + 1, (1,), generator=gen))
        out[i, :, :, t0:t0 + t] = floor[i]
        out[i, :, f0:f0 + f, :] = floor[i]
    return out


def train_melcnn(dataset, out: str | Path, *, train_cfg: TrainConfig | None = None,
                 model_cfg: MelCNNConfig | None = None, resume: bool = False, progress: bool = True) -> dict:
    """Train on ``dataset`` (folder or Dataset) into run folder ``out``; returns the validation metrics."""
    tc = train_cfg or TrainConfig()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(tc.seed)
    np.random.seed(tc.seed)
    ds = Dataset.open(dataset) if not isinstance(dataset, Dataset) else dataset
    if model_cfg is None:
        model_cfg = model_config_for(ds, label_key=tc.label_key)
    view = make_view(ds, model_cfg, clip=tc.clip)
    if len(view.classes) < 2:
        # One class is learnt perfectly by a constant: "accuracy 1.0" would say nothing about the sensor.
        from miccheck_data.errors import DatasetError

        raise DatasetError(ds.root, f"labels/{model_cfg.label_key}",
                           f"only one class ({', '.join(map(repr, view.classes)) or 'none'}) in {len(view)} windows: "
                           "a classifier needs at least two (record or import another object, or blank takes)")
    model_cfg.class_names = list(view.classes)
    split = view.split(tc.split, val_fraction=tc.val_fraction, seed=tc.seed,
                       train_split=tc.train_split, val_split=tc.val_split, dataset=ds)
    if not split.train or not split.val:
        from miccheck_data.errors import DatasetError

        raise DatasetError(ds.root, "split", f"empty side in split: {split.describe()}")
    model = MelCNN(model_cfg).to(tc.device)

    t0 = time.perf_counter()
    x_tr, y_tr = compute_features(model, view, split.train, num_workers=tc.num_workers, desc="features (train)")
    x_va, y_va = compute_features(model, view, split.val, num_workers=tc.num_workers, desc="features (val)")
    feature_s = time.perf_counter() - t0
    model.frontend.norm.fit([x_tr])  # statistics from the training split only
    x_tr, x_va = x_tr.to(tc.device), x_va.to(tc.device)
    y_tr, y_va = y_tr.to(tc.device), y_va.to(tc.device)

    opt = torch.optim.Adam(model.parameters(), lr=tc.lr, weight_decay=tc.weight_decay)
    history = {"epoch": [], "train_loss": [], "val_loss": [], "train_accuracy": [], "val_accuracy": []}
    best_acc, start_epoch = -1.0, 0
    ckpt_path = out / "checkpoint.pt"
    if resume and ckpt_path.exists():
        ckpt = torch.load(ckpt_path, map_location=tc.device, weights_only=False)
        model.load_state_dict(ckpt["model"])
        opt.load_state_dict(ckpt["optimizer"])
        history, best_acc, start_epoch = ckpt["history"], ckpt["best_acc"], ckpt["epoch"]
        torch.set_rng_state(ckpt["rng"])
    (out / "train_config.json").write_text(json.dumps({"train": asdict(tc), "split": split.to_dict(),
                                                       "dataset": str(ds.root)}, indent=1))
    loss_fn = nn.CrossEntropyLoss()
    gen = torch.Generator().manual_seed(tc.seed + start_epoch)
    n = len(x_tr)
    train_windows = 0
    t_train = time.perf_counter()
    bar = progress_bar(range(start_epoch, tc.epochs), desc="train melcnn", unit="epoch", disable=not progress)
    for epoch in bar:
        model.train()
        perm = torch.randperm(n, generator=gen)
        total, correct, loss_sum = 0, 0, 0.0
        for i in range(0, n, tc.batch_size):
            idx = perm[i:i + tc.batch_size]
            if len(idx) < 2:  # BatchNorm needs more than one example
                continue
            batch = augment_features(x_tr[idx], gen) if tc.augment else x_tr[idx]
            feats = model.frontend.norm(batch)
            logits = model.classify_features(feats)
            loss = loss_fn(logits, y_tr[idx])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            loss_sum += float(loss.detach()) * len(idx)
            correct += int((logits.argmax(-1) == y_tr[idx]).sum())
            total += len(idx)
        train_windows += total
        model.eval()
        with torch.no_grad():
            probs = predict(model, x_va)
            val_loss = float(nn.functional.nll_loss(torch.log(probs + 1e-12), y_va))
            val_acc = float((probs.argmax(-1) == y_va).float().mean())
        history["epoch"].append(epoch + 1)
        history["train_loss"].append(loss_sum / max(total, 1))
        history["val_loss"].append(val_loss)
        history["train_accuracy"].append(correct / max(total, 1))
        history["val_accuracy"].append(val_acc)
        if val_acc > best_acc:
            best_acc = val_acc
            model.save_pretrained(out)
        torch.save({"model": model.state_dict(), "optimizer": opt.state_dict(), "history": history,
                    "best_acc": best_acc, "epoch": epoch + 1, "rng": torch.get_rng_state()}, ckpt_path)
        bar.set_postfix(loss=f"{history['train_loss'][-1]:.3f}", val_acc=f"{val_acc:.3f}", best=f"{best_acc:.3f}")
    train_s = time.perf_counter() - t_train

    best = MelCNN.from_pretrained(out).to(tc.device)
    probs = predict(best, x_va)
    metrics = classification_metrics(y_va.cpu().numpy(), probs.argmax(-1).cpu().numpy(), model_cfg.class_names)
    metrics.update({"split": split.to_dict(), "best_epoch": int(np.argmax(history["val_accuracy"]) + 1) if history["val_accuracy"] else None,
                    "epochs": tc.epochs, "dataset": str(ds.root), "label_key": model_cfg.label_key,
                    "feature_seconds": round(feature_s, 2), "train_seconds": round(train_s, 2),
                    "train_windows_per_s": round(train_windows / train_s, 1) if train_s > 0 else None})
    (out / "history.json").write_text(json.dumps(history, indent=1))
    (out / "metrics.json").write_text(json.dumps(metrics, indent=1))
    plot_confusion(metrics, out / "confusion.png",
                   title=f"Mel-CNN on {ds.name}: acc {metrics['accuracy']:.3f}, macro-F1 {metrics['macro_f1']:.3f}\n"
                         f"{split.describe()}")
    plot_curves(history, out / "curves.png", title=f"Mel-CNN training ({split.describe()})")
    return metrics


def evaluate_melcnn(run: str | Path, dataset, *, split: str | None = None, seed: int | None = None,
                    all_windows: bool = False, out: str | Path | None = None, num_workers: int = 2) -> dict:
    """Evaluate a run's best model on ``dataset``: the run's validation split by default, or every window."""
    run = Path(run)
    model = MelCNN.from_pretrained(run)
    ds = Dataset.open(dataset) if not isinstance(dataset, Dataset) else dataset
    from ..run_folder import read_json

    saved = read_json(run / "train_config.json") if (run / "train_config.json").exists() else {}
    tc = saved.get("train", {})
    view = make_view(ds, model.config, clip=tc.get("clip", False), classes=model.config.class_names)
    if all_windows:
        indices, desc = list(range(len(view))), {"method": "all", "description": f"all {len(view)} windows"}
    else:
        sp = view.split(split or tc.get("split", "episode"), val_fraction=tc.get("val_fraction", 0.2),
                        seed=tc.get("seed", 0) if seed is None else seed, train_split=tc.get("train_split", "train"),
                        val_split=tc.get("val_split", "test"), dataset=ds)
        indices, desc = sp.val, sp.to_dict()
    feats, labels = compute_features(model, view, indices, num_workers=num_workers, desc="features (eval)")
    probs = predict(model, feats)
    metrics = classification_metrics(labels.numpy(), probs.argmax(-1).numpy(), model.config.class_names)
    metrics.update({"split": desc, "dataset": str(ds.root), "run": str(run)})
    out = Path(out) if out else run / "eval"
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=1))
    plot_confusion(metrics, out / "confusion.png", title=f"Mel-CNN eval on {ds.name}: acc {metrics['accuracy']:.3f}\n{desc['description']}")
    return metrics


def classify_file(run: str | Path, wav: str | Path, *, hop_s: float | None = None) -> list[dict]:
    """One prediction per window of a WAV file: start/end seconds, label, probability."""
    import soundfile as sf
    import torchaudio.functional as AF

    model = MelCNN.from_pretrained(run)
    feats_cfg = model.config.features
    rate = feats_cfg.input_sample_rate or feats_cfg.sample_rate
    try:
        data, sr = sf.read(str(wav), dtype="int16", always_2d=True)
    except Exception as exc:
        from miccheck_data.errors import MicCheckError

        raise MicCheckError(wav, None, f"cannot read audio file ({exc})") from None
    if len(data) == 0:
        from miccheck_data.errors import MicCheckError

        raise MicCheckError(wav, None, "the file holds no audio (0 frames): nothing to classify")
    x = torch.from_numpy(data.T.copy())
    if sr != rate:
        x = torch.clamp(torch.round(AF.resample(x.float(), sr, rate)), -32768, 32767).to(torch.int16)
    spec = WindowSpec(model.config.window_s, hop_s=hop_s)
    windows = spec.tile(x.shape[1], rate)
    n = spec.length(rate)
    batch = torch.zeros(len(windows), x.shape[0], n, dtype=torch.int16)
    for i, (s, e) in enumerate(windows):
        seg = x[:, s:e]
        batch[i, :, : seg.shape[1]] = seg
    with torch.no_grad():
        probs = torch.softmax(model(batch), -1) if len(batch) else torch.zeros(0, model.config.n_classes)
    out = []
    for (s, e), p in zip(windows, probs):
        k = int(p.argmax())
        out.append({"start_s": s / rate, "end_s": min(e, x.shape[1]) / rate, "label": model.config.class_names[k],
                    "probability": float(p[k]), "contact": model.config.class_names[k] != model.config.blank_label})
    return out
