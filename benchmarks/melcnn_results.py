"""One Mel-CNN result file (``benchmarks/results/melcnn_*.json``, kind ``melcnn``) from runs over seeds.

Each run is one ``train_melcnn`` on one seed's split; the figures are its test side, pooled over the
seeds (correct / n summed, 95% Wilson interval) with the per-seed spread beside them.
``benchmarks/results_table.py`` renders these files into ``docs/results.md``.
"""
from __future__ import annotations

import os
import subprocess
import sys
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks.provenance import machine  # noqa: E402
from miccheck_models.metrics import wilson_interval  # noqa: E402


def run_record(m: dict, seed: int, seconds: float) -> dict:
    """What a result file keeps of one ``train_melcnn`` metrics dict."""
    return {"seed": seed, "seconds": round(seconds, 1), "shipped": m["shipped"], "split": m["split"]["description"],
            "epochs_run": m["epochs_run"], "best_epoch": m["best_epoch"], "stopped_early": m["stopped_early"],
            "cnn_selected": m["cnn"]["selected"], "cnn_last_epoch": m["cnn"]["last_epoch"], "linear": m["linear"],
            "chance": m["chance"],
            "shipped_test": {k: m[k] for k in ("accuracy", "accuracy_ci95", "balanced_accuracy", "macro_f1", "correct", "n")},
            "per_class_recall_shipped": m["per_class_recall"]}


def pooled(runs: list[dict], key) -> dict:
    """Correct / n summed over seeds, with the Wilson interval and the per-seed spread."""
    parts = [key(r) for r in runs]
    k, n = sum(p["correct"] for p in parts), sum(p["n"] for p in parts)
    accs = [p["accuracy"] for p in parts]
    return {"accuracy": round(k / n, 4), "correct": k, "n": n, "ci95": wilson_interval(k, n),
            "balanced_accuracy_mean": round(float(np.mean([p["balanced_accuracy"] for p in parts])), 4),
            "macro_f1_mean": round(float(np.mean([p["macro_f1"] for p in parts])), 4),
            "per_seed": [round(a, 4) for a in accs], "min": round(min(accs), 4), "max": round(max(accs), 4)}


def result(name: str, command: str, runs: list[dict], n_classes: int, load_before, seconds: float, **fields) -> dict:
    """The result file's contents: ``fields`` (dataset, split, recipe ...) and the pooled figures."""
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    maj = [r["chance"]["majority"] for r in runs]
    return {
        "name": name, "kind": "melcnn", "command": command, **fields,
        "selection": runs[0]["cnn_selected"]["rule"], "seeds": list(dict.fromkeys(r["seed"] for r in runs)), "commit": commit,
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"), "machine": machine(),
        "load_average_before": load_before, "load_average_after": os.getloadavg(), "seconds": round(seconds, 1),
        "figures": {  # test side, pooled over seeds
            "cnn_selected": pooled(runs, lambda r: r["cnn_selected"]["test"]),
            "cnn_last_epoch": pooled(runs, lambda r: r["cnn_last_epoch"]["test"]),
            "linear": pooled(runs, lambda r: r["linear"]["test"]),
            "shipped": pooled(runs, lambda r: r["shipped_test"]),
            "chance_majority": {"accuracy": round(sum(c["accuracy"] * c["n"] for c in maj) / sum(c["n"] for c in maj), 4),
                                "balanced_accuracy": round(1 / n_classes, 4)},
            "chance_uniform": {"accuracy": round(1 / n_classes, 4)},
        },
        "shipped_models": {k: sum(r["shipped"] == k for r in runs) for k in ("cnn", "linear")},
        "runs": runs,
    }


def show(res: dict) -> None:
    f = res["figures"]
    for key in ("cnn_selected", "cnn_last_epoch", "linear", "shipped"):
        r = f[key]
        print(f"{key:<15s} test accuracy {r['accuracy']:.3f} [{r['ci95'][0]:.3f}, {r['ci95'][1]:.3f}] "
              f"({r['correct']}/{r['n']} over seeds {res['seeds']}); balanced {r['balanced_accuracy_mean']:.3f}")
    print(f"chance: majority {f['chance_majority']['accuracy']:.3f}, uniform {f['chance_uniform']['accuracy']:.3f}")
