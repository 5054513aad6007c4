"""Train the Mel-CNN from an AudioWindows view, on a split that never selects on what it reports.

The windows are split train / validation / test (``miccheck_data.splits``; grouped by episode by
default). The CNN trains on the training side, with class-balanced loss and waveform augmentation
(``augment.WaveAugment``, features recomputed per batch; without augmentation, log-Mel features
are computed once and cached); the checkpoint is the epoch with the best **validation** balanced
accuracy, and training stops early when that has not improved for ``patience`` epochs. A linear
baseline (``linear.LogMelLinear``) is fitted on the same training side. The figures are measured
once, on **test**: the chosen checkpoint, the last epoch, the baseline and chance. When the CNN does
not beat the baseline on validation, the baseline is the model the run ships.

    config.json, model.safetensors   the shipped classifier (config "classifier": "cnn" or "linear";
                                     MelCNN.from_pretrained and `miccheck classify` load either)
    cnn/, linear/                    the CNN checkpoint chosen on validation; the linear baseline
    checkpoint.pt                    model, optimiser, history, for --resume: written with cnn/ at most
                                     every ``save_every_s`` (30 s) and after the last epoch
    train_config.json                the training settings and the split
    history.json, curves.png         loss and accuracy per epoch (train and validation; never test)
    metrics.json, confusion.png      test metrics of the shipped model, and beside them the CNN's
                                     (chosen and last epoch), the baseline's and chance
"""
from __future__ import annotations

import copy
import dataclasses
import json
import math
import shutil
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

from ..device import bfloat16_supported, resolve_device
from ..device import describe as describe_device
from ..metrics import chance_metrics, classification_metrics, plot_confusion, plot_curves, wilson_interval
from .augment import WaveAugment
from .config import MelCNNConfig
from .linear import balanced_accuracy, class_weights, fit_linear
from .model import MelCNN


@dataclass
class TrainConfig:
    epochs: int = 200  # at most: early stopping (patience) ends it sooner; the paper ran 2000
    batch_size: int = 32
    lr: float = 3e-4
    weight_decay: float = 0.0
    seed: int = 0
    split: str = "episode"  # "episode" (grouped, default), "held-out", "manifest", "window" (paper)
    val_fraction: float = 0.2
    test_fraction: float = 0.2  # episode and window splits; held-out and manifest splits name their test side
    group_by: str | None = None  # label kept whole on one side (e.g. "speaker"); None: the episode
    hold_out: str | None = None  # "KEY=VALUE": the test side of the held-out split
    train_split: str = "train"  # manifest split names
    test_split: str = "test"
    num_workers: int = 2
    label_key: str = "object"
    clip: bool = False
    augment: bool = True  # waveform time shift, gain, noise and mixing (augment.WaveAugment)
    balance: bool = True  # class-balanced loss (weights n / (K n_k) from the training side)
    patience: int | None = 20  # stop after this many epochs without a better validation score
    baseline: bool = True  # fit the linear baseline; ship it when the CNN does not beat it on validation
    device: str | None = None  # None: cuda when present, else cpu (``miccheck_models.device``)
    # "bfloat16": the training forward (log-Mel to logits) under bfloat16 autocast, weights, loss and
    # optimiser in float32, for devices with fast bfloat16 (``device.bfloat16_supported``); validation and
    # test stay float32. "float32": float32 throughout (the default).
    precision: str = "float32"
    # Write checkpoint.pt and the best epoch's cnn/ at most this often (and after the last epoch): a file
    # per epoch costs more than a small set's epoch. An interrupted run resumes from the last write.
    save_every_s: float = 30.0

    def split_kwargs(self) -> dict:
        return {"val_fraction": self.val_fraction, "test_fraction": self.test_fraction, "seed": self.seed,
                "group_by": self.group_by, "hold_out": self.hold_out, "train_split": self.train_split,
                "test_split": self.test_split}


SELECTION = "the epoch with the best validation balanced accuracy"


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
    device = _device_of(model)
    loader = DataLoader(view.subset(indices) if hasattr(view, "subset") else view, batch_size=batch_size,
                        num_workers=num_workers, shuffle=False, pin_memory=device.type == "cuda")
    feats, labels = [], []
    threads = torch.get_num_threads()
    if num_workers:
        # The workers need the cores; oversubscribed OpenMP threads spin and crawl.
        torch.set_num_threads(max(1, threads - num_workers))
    try:
        for x, y in progress_bar(loader, desc=desc, leave=False, unit="batch"):
            feats.append(model.frontend.logmel_of(x.to(device, non_blocking=True)))
            labels.append(y)
    finally:
        torch.set_num_threads(threads)
    if not feats:
        return torch.zeros(0), torch.zeros(0, dtype=torch.long)
    return torch.cat(feats), torch.cat(labels)


def load_waveforms(view, indices, *, batch_size: int = 64, num_workers: int = 2,
                   pin_memory: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
    """The int16 windows (n, channels, samples) and labels for ``indices`` (kept for augmentation)."""
    loader = DataLoader(view.subset(indices), batch_size=batch_size, num_workers=num_workers, shuffle=False,
                        pin_memory=pin_memory)
    xs, ys = [], []
    for x, y in progress_bar(loader, desc="read (train)", leave=False, unit="batch"):
        xs.append(x)
        ys.append(y)
    if not xs:
        return torch.zeros(0, view.channels, view.n_samples, dtype=torch.int16), torch.zeros(0, dtype=torch.long)
    return torch.cat(xs), torch.cat(ys)


@torch.no_grad()
def logmel_batches(model, waves: torch.Tensor, batch_size: int = 128) -> torch.Tensor:
    """Un-normalised log-Mel of waveforms (n, channels, samples), in batches."""
    device = _device_of(model)
    out = [model.frontend.logmel_of(waves[i:i + batch_size].to(device)) for i in range(0, len(waves), batch_size)]
    return torch.cat(out) if out else torch.zeros(0)


@torch.no_grad()
def predict(model, feats: torch.Tensor, batch_size: int = 256) -> torch.Tensor:
    """Class probabilities for un-normalised log-Mel features (on the model's device)."""
    model.eval()
    device = _device_of(model)
    out = [torch.softmax(model.classify_features(model.frontend.norm(feats[i:i + batch_size].to(device))), -1)
           for i in range(0, len(feats), batch_size)]
    return torch.cat(out) if out else torch.zeros(0, model.config.n_classes, device=device)


def _device_of(model) -> torch.device:
    """Where ``model``'s weights (or, without any, its buffers) are."""
    for t in (*model.parameters(), *model.buffers()):
        return t.device
    return torch.device("cpu")


def scored(model, feats: torch.Tensor, labels: torch.Tensor, class_names: list[str]) -> dict:
    """``classification_metrics`` of ``model`` on un-normalised log-Mel ``feats``, with the accuracy's 95% Wilson interval."""
    y = labels.cpu().numpy()
    pred = predict(model, feats).argmax(-1).cpu().numpy() if len(feats) else np.zeros(0, np.int64)
    m = classification_metrics(y, pred, class_names)
    m["correct"] = int((pred == y).sum())
    m["accuracy_ci95"] = wilson_interval(m["correct"], m["n"])
    return m


def brief(m: dict) -> dict:
    """The headline numbers of a ``scored`` result."""
    return {k: m[k] for k in ("accuracy", "accuracy_ci95", "balanced_accuracy", "macro_f1", "correct", "n")}


def _soft_cross_entropy(logits: torch.Tensor, target: torch.Tensor, weight: torch.Tensor | None) -> torch.Tensor:
    """Cross-entropy against soft targets (B, K), class-weighted like ``nn.CrossEntropyLoss(weight=...)``."""
    logp = torch.log_softmax(logits, -1)
    if weight is None:
        return -(target * logp).sum(-1).mean()
    wt = target * weight
    return -(wt * logp).sum() / wt.sum().clamp(min=1e-12)


def _save_progress(out: Path, model, opt, best, **state) -> None:
    """Write the best epoch's model (``best``, a copy; None when unchanged since the last write) to
    ``out/cnn`` and the last epoch to ``out/checkpoint.pt`` (``state``: history, best_score, best_epoch,
    since_best, epoch, rng), together, so a resumed run finds them consistent. Returns None: nothing is
    left unwritten."""
    if best is not None:
        best.save_pretrained(out / "cnn")
    torch.save({"model": model.state_dict(), "optimizer": opt.state_dict(), **state}, out / "checkpoint.pt")
    return None


def training_dtype(precision: str, device: torch.device) -> torch.dtype | None:
    """The autocast dtype of ``TrainConfig.precision`` on ``device`` (None: float32); ``MicCheckError`` naming
    ``--precision`` for an unknown name or bfloat16 on a device without fast bfloat16."""
    from miccheck_data.errors import MicCheckError

    if precision == "float32":
        return None
    if precision != "bfloat16":
        raise MicCheckError(None, "--precision", f"unknown precision {precision!r} (float32 or bfloat16)")
    if not bfloat16_supported(device):
        raise MicCheckError(None, "--precision", f"bfloat16: {device} has no fast bfloat16 (CPUs need AVX512-BF16 or "
                                                 "AMX, GPUs Ampere or later); use float32")
    return torch.bfloat16


def _empty_side(ds, split, side: str):
    from miccheck_data.errors import DatasetError

    raise DatasetError(ds.root, "split", f"no {side} windows in the split: {split.describe()} "
                                         "(record more episodes, or lower the fractions)")


def train_melcnn(dataset, out: str | Path, *, train_cfg: TrainConfig | None = None,
                 model_cfg: MelCNNConfig | None = None, resume: bool = False, progress: bool = True) -> dict:
    """Train on ``dataset`` (folder or Dataset) into run folder ``out``; returns the metrics (also in
    ``metrics.json``): the shipped model's on the test side at the top level, the rest beside them."""
    tc = train_cfg or TrainConfig()
    device = resolve_device(tc.device)
    tc = dataclasses.replace(tc, device=str(device))  # train_config.json names the device it ran on
    amp = training_dtype(tc.precision, device)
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
    names, k = model_cfg.class_names, len(model_cfg.class_names)
    split = view.split(tc.split, dataset=ds, **tc.split_kwargs())
    for side in ("train", "val", "test"):
        if not getattr(split, side):
            _empty_side(ds, split, side)
    model = MelCNN(model_cfg).to(device)

    t0 = time.perf_counter()
    if tc.augment:
        waves, y_tr = load_waveforms(view, split.train, num_workers=tc.num_workers, pin_memory=device.type == "cuda")
        waves = waves.to(device)  # int16, augmented on the device each batch
        x_tr = logmel_batches(model, waves)
    else:
        waves = None
        x_tr, y_tr = compute_features(model, view, split.train, num_workers=tc.num_workers, desc="features (train)")
    x_va, y_va = compute_features(model, view, split.val, num_workers=tc.num_workers, desc="features (val)")
    x_te, y_te = compute_features(model, view, split.test, num_workers=tc.num_workers, desc="features (test)")
    feature_s = time.perf_counter() - t0
    model.frontend.norm.fit([x_tr])  # statistics from the training split only
    x_tr, x_va, y_tr, y_va = x_tr.to(device), x_va.to(device), y_tr.to(device), y_va.to(device)
    weight = class_weights(y_tr.cpu(), k).to(device) if tc.balance else None

    opt = torch.optim.Adam(model.parameters(), lr=tc.lr, weight_decay=tc.weight_decay)
    history = {"epoch": [], "train_loss": [], "val_loss": [], "train_accuracy": [], "val_accuracy": [],
               "val_balanced_accuracy": []}
    best_score, best_epoch, start_epoch, since_best = -1.0, 0, 0, 0
    ckpt_path = out / "checkpoint.pt"
    if resume and ckpt_path.exists():
        ckpt = torch.load(ckpt_path, map_location=device, weights_only=False)
        model.load_state_dict(ckpt["model"])
        opt.load_state_dict(ckpt["optimizer"])
        history, start_epoch = ckpt["history"], ckpt["epoch"]
        best_score, best_epoch, since_best = ckpt.get("best_score", -1.0), ckpt.get("best_epoch", 0), ckpt.get("since_best", 0)
        torch.set_rng_state(ckpt["rng"])
    augment = WaveAugment()
    (out / "train_config.json").write_text(json.dumps({"train": asdict(tc), "device": describe_device(device, amp),
                                                       "split": split.to_dict(),
                                                       "augment": augment.to_dict() if tc.augment else None,
                                                       "selection": SELECTION, "dataset": str(ds.root)}, indent=1))
    gen = torch.Generator().manual_seed(tc.seed + start_epoch)
    # The augmentation draws on the device its waveforms are on (on the CPU: the permutation's generator).
    aug_gen = gen if device.type == "cpu" else torch.Generator(device).manual_seed(tc.seed + start_epoch)
    n = len(x_tr)
    best, saved_at = None, time.perf_counter()  # the best epoch's model while not yet written
    train_windows, stopped_early, val_s, model_s, front_s = 0, False, 0.0, 0.0, 0.0
    t_train, c_train = time.perf_counter(), time.process_time()
    bar = progress_bar(range(start_epoch, tc.epochs), desc="train melcnn", unit="epoch", disable=not progress)
    for epoch in bar:
        if tc.patience is not None and since_best >= tc.patience:
            stopped_early = True
            break
        model.train()
        perm = torch.randperm(n, generator=gen).to(device)
        # Summed on the device and read once per epoch: no host sync per step.
        total, correct, loss_sum = 0, torch.zeros((), device=device), torch.zeros((), device=device)
        for i in range(0, n, tc.batch_size):
            idx = perm[i:i + tc.batch_size]
            if len(idx) < 2:  # BatchNorm needs more than one example
                continue
            if waves is not None:
                wave, target = augment(waves, y_tr[idx], k, aug_gen, rows=idx)  # gathered as it shifts
                t_front = time.perf_counter()
                with torch.no_grad():
                    batch = model.frontend.logmel_of(wave)
                front_s += time.perf_counter() - t_front
            else:
                batch, target = x_tr[idx], nn.functional.one_hot(y_tr[idx], k).float()
            t_step = time.perf_counter()
            with torch.autocast(device.type, dtype=amp or torch.bfloat16, enabled=amp is not None):
                logits = model.classify_features(model.frontend.norm(batch))
            logits = logits.float()
            loss = _soft_cross_entropy(logits, target, weight)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            model_s += time.perf_counter() - t_step
            loss_sum += loss.detach() * len(idx)
            correct += (logits.detach().argmax(-1) == y_tr[idx]).sum()
            total += len(idx)
        train_windows += total
        t_val = time.perf_counter()
        probs = predict(model, x_va)
        pred = probs.argmax(-1)
        val_score = balanced_accuracy(y_va, pred, k)
        history["epoch"].append(epoch + 1)
        history["train_loss"].append(float(loss_sum) / max(total, 1))
        history["val_loss"].append(float(nn.functional.nll_loss(torch.log(probs + 1e-12), y_va, weight=weight)))
        history["train_accuracy"].append(int(correct) / max(total, 1))
        history["val_accuracy"].append(float((pred == y_va).float().mean()))
        history["val_balanced_accuracy"].append(val_score)
        val_s += time.perf_counter() - t_val
        if val_score > best_score:
            best_score, best_epoch, since_best = val_score, epoch + 1, 0
            best = copy.deepcopy(model)
        else:
            since_best += 1
        last = epoch + 1 == tc.epochs or (tc.patience is not None and since_best >= tc.patience)
        if last or time.perf_counter() - saved_at >= tc.save_every_s:
            best = _save_progress(out, model, opt, best, history=history, best_score=best_score,
                                        best_epoch=best_epoch, since_best=since_best, epoch=epoch + 1,
                                        rng=torch.get_rng_state())
            saved_at = time.perf_counter()
        bar.set_postfix(loss=f"{history['train_loss'][-1]:.3f}", val_bal_acc=f"{val_score:.3f}", best=f"{best_score:.3f}")
    train_s, train_cpu_s = time.perf_counter() - t_train, time.process_time() - c_train

    chosen = MelCNN.from_pretrained(out / "cnn").to(device)
    last_epoch = history["epoch"][-1] if history["epoch"] else 0
    cnn = {"selected": {"epoch": best_epoch, "rule": SELECTION, "val": brief(scored(chosen, x_va, y_va, names))},
           "last_epoch": {"epoch": last_epoch, "val": brief(scored(model, x_va, y_va, names))}}
    test_chosen = scored(chosen, x_te, y_te, names)
    cnn["selected"]["test"] = brief(test_chosen)
    cnn["last_epoch"]["test"] = brief(scored(model, x_te, y_te, names))
    shipped, best_test = "cnn", test_chosen
    linear = None
    if tc.baseline:
        # The baseline fits on the CPU (L-BFGS on a few hundred statistics vectors).
        lin, info = fit_linear(model_cfg, copy.deepcopy(chosen.frontend).cpu(), x_tr.cpu(), y_tr.cpu(), x_va.cpu(), y_va.cpu(), balance=tc.balance)
        lin.save_pretrained(out / "linear")
        test_lin = scored(lin, x_te, y_te, names)
        linear = {"features": "per-band mean and std of the log-Mel over the window", "model": "logistic regression",
                  "l2": info["l2"], "rule": "L2 penalty with the best validation balanced accuracy",
                  "val": brief(scored(lin, x_va.cpu(), y_va.cpu(), names)), "test": brief(test_lin)}
        if cnn["selected"]["val"]["balanced_accuracy"] <= linear["val"]["balanced_accuracy"]:
            shipped, best_test = "linear", test_lin
    for name in ("config.json", "model.safetensors"):
        shutil.copyfile(out / shipped / name, out / name)
    metrics = dict(best_test)
    metrics.update({
        "evaluated_on": "test", "shipped": shipped, "split": split.to_dict(), "cnn": cnn, "linear": linear,
        "chance": chance_metrics(y_tr.cpu().numpy(), y_te.numpy(), names),
        "best_epoch": best_epoch, "epochs": tc.epochs, "epochs_run": last_epoch, "stopped_early": stopped_early,
        "patience": tc.patience, "augment": tc.augment, "balance": tc.balance,
        "dataset": str(ds.root), "label_key": model_cfg.label_key, "device": describe_device(device, amp),
        "feature_seconds": round(feature_s, 2), "train_seconds": round(train_s, 2), "train_cpu_seconds": round(train_cpu_s, 2),
        "validation_seconds": round(val_s, 2),  # of train_seconds: the per-epoch validation
        "model_seconds": round(model_s, 2),  # of train_seconds: forward from log-Mel, loss, backward, Adam step
        "frontend_seconds": round(front_s, 2),  # of train_seconds: the log-Mel of augmented batches
        "train_windows_per_s": round(train_windows / train_s, 1) if train_s > 0 and train_windows else None})
    (out / "history.json").write_text(json.dumps(history, indent=1))
    (out / "metrics.json").write_text(json.dumps(metrics, indent=1))
    what = "Mel-CNN" if shipped == "cnn" else "linear baseline (the CNN did not beat it on validation)"
    plot_confusion(metrics, out / "confusion.png",
                   title=f"{what} on {ds.name}, test: acc {metrics['accuracy']:.3f}, "
                         f"bal. acc {metrics['balanced_accuracy']:.3f}, macro-F1 {metrics['macro_f1']:.3f}\n"
                         f"{split.describe()}")
    plot_curves(history, out / "curves.png", title=f"Mel-CNN training (validation; {split.describe()})")
    return metrics


from .evaluate import classify_file, evaluate_melcnn  # noqa: E402,F401  (their old home; kept importable here)
