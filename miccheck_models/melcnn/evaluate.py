"""Evaluate a Mel-CNN run on a dataset, and classify the windows of an audio file with it.

``evaluate_melcnn`` measures the run's shipped classifier on the run's own **test** side by default
(the split is rebuilt from ``train_config.json``, deterministic from its seed), and beside it every
other model of the run (the CNN checkpoint chosen on validation, the linear baseline) and chance,
all on the same windows.
"""
from __future__ import annotations

import json
from pathlib import Path

import torch

from miccheck_data import Dataset
from miccheck_data.windowing import WindowSpec

from ..metrics import chance_metrics, plot_confusion
from .model import MelCNN


def evaluate_melcnn(run: str | Path, dataset, *, split: str | None = None, seed: int | None = None,
                    all_windows: bool = False, out: str | Path | None = None, num_workers: int = 2,
                    hold_out: str | None = None, group_by: str | None = None, device: str | None = None) -> dict:
    """Metrics of the run's models on ``dataset``: the test side of the run's split (or of ``split``,
    ``hold_out``, ``group_by``, ``seed`` where given), or every window with ``all_windows``. ``device``:
    where the models run (None: cuda when present, else cpu)."""
    from ..device import resolve_device
    from ..run_folder import read_json
    from .train import brief, compute_features, make_view, scored

    run = Path(run)
    device = resolve_device(device)
    model = MelCNN.from_pretrained(run).to(device)
    ds = Dataset.open(dataset) if not isinstance(dataset, Dataset) else dataset
    saved = read_json(run / "train_config.json") if (run / "train_config.json").exists() else {}
    tc = saved.get("train", {})
    if saved and "test_fraction" not in tc and not all_windows and split is None:
        from miccheck_data.errors import MicCheckError

        # Trained on train/validation only (before test splits): its "test side" would hold training windows.
        raise MicCheckError(run / "train_config.json", "train", "the run was trained without a test side, so none of "
                            "the dataset is untouched by it: evaluate another dataset with --all, or retrain")
    view = make_view(ds, model.config, clip=tc.get("clip", False), classes=model.config.class_names)
    sp = view.split(split or tc.get("split", "episode"), val_fraction=tc.get("val_fraction", 0.2),
                    test_fraction=tc.get("test_fraction", 0.2), seed=tc.get("seed", 0) if seed is None else seed,
                    group_by=group_by if group_by is not None else tc.get("group_by"),
                    hold_out=hold_out if hold_out is not None else tc.get("hold_out"),
                    train_split=tc.get("train_split", "train"),
                    test_split=tc.get("test_split", tc.get("val_split", "test")), dataset=ds)
    if all_windows:
        indices, desc = list(range(len(view))), {"method": "all", "description": f"all {len(view)} windows"}
    else:
        indices, desc = sp.test, {**sp.to_dict(), "description": f"test side of: {sp.describe()}"}
    feats, labels = compute_features(model, view, indices, num_workers=num_workers, desc="features (eval)")
    names = model.config.class_names
    metrics = scored(model, feats, labels, names)
    models = {}
    for sub in ("cnn", "linear"):
        if (run / sub / "config.json").exists():
            models[sub] = brief(scored(MelCNN.from_pretrained(run / sub).to(device), feats, labels, names))
    metrics.update({"evaluated_on": "all" if all_windows else "test", "shipped": model.config.classifier,
                    "models": models, "chance": chance_metrics(view.labels[sp.train], labels.numpy(), names),
                    "split": desc, "dataset": str(ds.root), "run": str(run), "device": str(device)})
    out = Path(out) if out else run / "eval"
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=1))
    plot_confusion(metrics, out / "confusion.png",
                   title=f"{model.config.classifier} eval on {ds.name}: acc {metrics['accuracy']:.3f}\n{desc['description']}")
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
