"""Mel-CNN figures: the simulated material benchmark (episode-grouped split and the paper's
window-level split side by side), the real FSDD spoken-digit benchmark (official split: take
indices 0-4 are the test side, untouched; validation, which chooses the checkpoint, is 20% of the
training takes 5-49), and training throughput in windows/s. Every figure is measured on the test
side, beside the last epoch's, the linear baseline's and chance.

    python benchmarks/bench_melcnn.py [--out runs/bench_melcnn] [--skip-sim] [--skip-fsdd]

FSDD is read from ../shared/data/fsdd (CC BY-SA 4.0, not part of this repository); that part is
skipped with a message where it is absent.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from miccheck_data import Dataset
from miccheck_models.melcnn.train import TrainConfig, model_config_for, train_melcnn

FSDD = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "fsdd" / "recordings"


def show(title: str, m: dict) -> None:
    from miccheck_models.melcnn.report import train_lines

    print(f"\n== {title}")
    print("\n".join(train_lines(m)))
    print(f"training: {m['train_windows_per_s']} windows/s over {m['epochs_run']} epochs "
          f"({m['train_seconds']} s; features {m['feature_seconds']} s)")
    names = m["class_names"]
    width = max(len(n) for n in names)
    print("normalised confusion matrix, test (rows: true, columns: predicted in the same order):")
    for n, row in zip(names, m["confusion_normalized"]):
        cells = " ".join(f"{v:4.2f}" if v else "   ." for v in row)
        print(f"  {n:>{width}s} {cells}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("runs/bench_melcnn"))
    ap.add_argument("--takes-per-class", type=int, default=40)
    ap.add_argument("--epochs", type=int, default=40)
    ap.add_argument("--fsdd-epochs", type=int, default=40)
    ap.add_argument("--fsdd-channels", default="32,64,128")
    ap.add_argument("--skip-sim", action="store_true")
    ap.add_argument("--skip-fsdd", action="store_true")
    args = ap.parse_args()
    results = {}
    if not args.skip_sim:
        from recorders.sim.materials import write_materials_dataset

        data = args.out / "materials"
        if not Dataset.is_dataset(data):
            t0 = time.perf_counter()
            write_materials_dataset(data, seed=0, takes_per_class=args.takes_per_class)
            print(f"synthesised {args.takes_per_class * 10} takes in {time.perf_counter() - t0:.0f} s")
        for split in ("episode", "window"):
            m = train_melcnn(data, args.out / f"sim_{split}",
                             train_cfg=TrainConfig(epochs=args.epochs, split=split, augment=False))
            show(f"simulated materials, {split} split", m)
            results[f"sim_{split}"] = {k: m[k] for k in ("accuracy", "balanced_accuracy", "macro_f1", "cnn", "linear",
                                                         "chance", "shipped", "train_windows_per_s", "split",
                                                         "per_class_recall")}
    if not args.skip_fsdd:
        if not FSDD.is_dir():
            print(f"\nFSDD not found at {FSDD}: skipped")
        else:
            from miccheck_data.importers import import_audio_files

            data = args.out / "fsdd"
            if not Dataset.is_dataset(data):
                import_audio_files(FSDD, data, label_regex=r"^(?P<object>\d)_(?P<speaker>[a-z]+)_(?P<take>\d+)\.wav$",
                                   test_regex=r"_[0-4]\.wav$", name="fsdd")
            channels = tuple(int(c) for c in args.fsdd_channels.split(","))
            cfg = model_config_for(data, channels=channels)
            m = train_melcnn(data, args.out / "fsdd_run", model_cfg=cfg,
                             train_cfg=TrainConfig(epochs=args.fsdd_epochs, split="manifest", clip=True))
            show("FSDD spoken digits, official split (test = take indices 0-4, untouched)", m)
            results["fsdd"] = {k: m[k] for k in ("accuracy", "balanced_accuracy", "macro_f1", "cnn", "linear", "chance",
                                                 "shipped", "train_windows_per_s", "split")}
    (args.out).mkdir(parents=True, exist_ok=True)
    (args.out / "bench_melcnn.json").write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
