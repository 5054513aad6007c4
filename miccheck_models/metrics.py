"""Classification metrics and the pictures people look at (confusion matrix, training curves)."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def classification_metrics(y_true, y_pred, class_names: list[str]) -> dict:
    """Accuracy, balanced accuracy (mean recall over the classes present), macro-F1 (over the classes
    present), per-class recall/precision and the row-normalised confusion matrix."""
    y_true, y_pred = np.asarray(y_true), np.asarray(y_pred)
    k = len(class_names)
    cm = np.zeros((k, k), dtype=np.int64)
    np.add.at(cm, (y_true, y_pred), 1)
    support = cm.sum(1)
    predicted = cm.sum(0)
    tp = np.diag(cm).astype(float)
    recall = np.divide(tp, support, out=np.zeros(k), where=support > 0)
    precision = np.divide(tp, predicted, out=np.zeros(k), where=predicted > 0)
    f1 = np.divide(2 * precision * recall, precision + recall, out=np.zeros(k), where=(precision + recall) > 0)
    present = support > 0
    norm = np.divide(cm, support[:, None], out=np.zeros((k, k)), where=support[:, None] > 0)
    return {
        "accuracy": float(tp.sum() / max(1, len(y_true))),
        "balanced_accuracy": float(recall[present].mean()) if present.any() else 0.0,
        "macro_f1": float(f1[present].mean()) if present.any() else 0.0,
        "n": int(len(y_true)),
        "class_names": list(class_names),
        "per_class_recall": {c: float(r) for c, r in zip(class_names, recall)},
        "per_class_precision": {c: float(p) for c, p in zip(class_names, precision)},
        "support": {c: int(s) for c, s in zip(class_names, support)},
        "confusion_counts": cm.tolist(),
        "confusion_normalized": np.round(norm, 4).tolist(),
    }


def chance_metrics(train_labels, test_labels, class_names: list[str]) -> dict:
    """What guessing scores on ``test_labels``: always the training split's majority class, or a uniform draw.

    Uniform guessing has expected accuracy and balanced accuracy 1/K; the majority class has the
    test share of that class as accuracy and 1/K (of the classes present) as balanced accuracy.
    """
    train_labels, test_labels = np.asarray(train_labels), np.asarray(test_labels)
    k = len(class_names)
    counts = np.bincount(train_labels, minlength=k) if len(train_labels) else np.zeros(k, np.int64)
    majority = int(np.argmax(counts))
    m = classification_metrics(test_labels, np.full(len(test_labels), majority), class_names)
    return {"majority": {"class": class_names[majority], "accuracy": m["accuracy"],
                         "balanced_accuracy": m["balanced_accuracy"], "macro_f1": m["macro_f1"], "n": m["n"]},
            "uniform": {"accuracy": 1.0 / k, "balanced_accuracy": 1.0 / k, "n": int(len(test_labels))}}


def wilson_interval(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95% Wilson score interval of a binomial proportion k/n (e.g. an accuracy over n windows), 4 places."""
    from miccheck_data.rollouts import wilson

    return wilson(int(k), int(n), z, digits=4)


def plot_confusion(metrics: dict, path: str | Path, title: str = "") -> Path:
    """Row-normalised confusion matrix with class names and every cell labelled."""
    from matplotlib.figure import Figure  # no pyplot: leaves a notebook's backend alone

    names = metrics["class_names"]
    cm = np.asarray(metrics["confusion_normalized"])
    k = len(names)
    size = max(5.0, 0.6 * k + 2.5)
    fig = Figure(figsize=(size + 1, size))
    ax = fig.subplots()
    im = ax.imshow(cm, vmin=0, vmax=1, cmap="Blues")
    ax.set_xticks(range(k), [n.replace("_", " ") for n in names], rotation=45, ha="right")
    ax.set_yticks(range(k), [n.replace("_", " ") for n in names])
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    for i in range(k):
        for j in range(k):
            if cm[i, j] >= 0.005:
                ax.text(j, i, f"{cm[i, j]:.2f}", ha="center", va="center", fontsize=8,
                        color="white" if cm[i, j] > 0.5 else "black")
    ax.set_title(title or f"accuracy {metrics['accuracy']:.3f}, macro-F1 {metrics['macro_f1']:.3f}", fontsize=10)
    fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    return Path(path)


def plot_curves(history: dict[str, list[float]], path: str | Path, *, x_label: str = "epoch", title: str = "") -> Path:
    """One panel per kind of curve: losses together, accuracies together."""
    from matplotlib.figure import Figure

    loss_keys = [k for k in history if "loss" in k or k in ("l1", "kl")]
    other = [k for k in history if k not in loss_keys and k != x_label]
    panels = [p for p in (loss_keys, other) if p]
    fig = Figure(figsize=(5.5 * len(panels), 4))
    axes = fig.subplots(1, len(panels), squeeze=False)
    x = history.get(x_label)
    for ax, keys in zip(axes[0], panels):
        for key in keys:
            ys = history[key]
            ax.plot(x if x is not None and len(x) == len(ys) else range(1, len(ys) + 1), ys, label=key)
        ax.set_xlabel(x_label)
        ax.legend()
        ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return Path(path)
