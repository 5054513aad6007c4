"""The Mel-CNN on the simulated material benchmark under four splits, each beside its linear baseline and chance.

    python benchmarks/bench_melcnn_splits.py [--splits episode take interaction window] [--seeds 0 3]

``episode``: whole takes on one side (the default split); ``take``: whole take indices on one side
(``--group-by take``: take k of every material together); ``interaction``: each interaction type
held out in turn as the test side (``--split held-out --hold-out interaction=X``), pooled over the
four; ``window``: the paper's window-level split, which puts windows of one take on both sides.
The recipe is the demo's (``--epochs``, no augmentation). Writes one file per split,
``benchmarks/results/melcnn_materials_<split>_seeds<...>.json``. Run it alone: it trains
(splits x seeds, x4 for interaction) models of about 90 s each on 2 cores.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.melcnn_results import result, run_record, show  # noqa: E402

SPLITS = {
    "episode": ("grouped by episode (take), train:val:test 60:20:20", [{}]),
    "take": ("grouped by take index (take k of every material together), 60:20:20", [{"group_by": "take"}]),
    "interaction": ("held-out interaction: each of tap / knock / slow_press / drag in turn is the test side; "
                    "validation 20% of the other takes", None),
    "window": ("window-level stratified (paper): windows of one take on both sides, 60:20:20", [{"split": "window"}]),
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--splits", nargs="+", choices=tuple(SPLITS), default=list(SPLITS))
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--epochs", type=int, default=40)
    ap.add_argument("--data-seed", type=int, default=0)
    ap.add_argument("--takes-per-class", type=int, default=40)
    ap.add_argument("--duration", type=float, default=4.0, help="seconds per take")
    ap.add_argument("--work", type=Path, default=ROOT / "runs" / "bench_melcnn_splits")
    ap.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    from miccheck_data import Dataset
    from recorders.sim.materials import INTERACTIONS
    from recorders.sim.materials import write_materials_dataset
    from miccheck_models.melcnn.report import train_lines
    from miccheck_models.melcnn.train import TrainConfig, train_melcnn

    data = args.work / f"materials_seed{args.data_seed}_takes{args.takes_per_class}"
    if not Dataset.is_dataset(data):
        write_materials_dataset(data, seed=args.data_seed, takes_per_class=args.takes_per_class,
                                duration_s=args.duration, progress=False)
    n_classes = len(Dataset.open(data).summary()["labels"]["object"])
    command = " ".join(["python", "benchmarks/bench_melcnn_splits.py", *(argv if argv is not None else sys.argv[1:])])
    for name in args.splits:
        description, variants = SPLITS[name]
        if variants is None:
            variants = [{"split": "held-out", "hold_out": f"interaction={i}"} for i in INTERACTIONS]
        load_before, t0, runs = os.getloadavg(), time.perf_counter(), []
        print(f"\n### {name}: {description} (load average {load_before})", flush=True)
        for variant in variants:
            for seed in args.seeds:
                t = time.perf_counter()
                tc = TrainConfig(epochs=args.epochs, seed=seed, augment=False, num_workers=args.workers, **variant)
                tag = "_".join(f"{v}" for v in variant.values()).replace("=", "-") or "episode"
                m = train_melcnn(data, args.work / f"{name}_{tag}_seed{seed}", train_cfg=tc, progress=False)
                print(f"\n== {name} {variant} seed {seed} ({time.perf_counter() - t:.0f} s)\n" + "\n".join(train_lines(m)),
                      flush=True)
                runs.append({**run_record(m, seed, time.perf_counter() - t), "variant": variant})
        res = result(f"melcnn_materials_{name}_seeds{'-'.join(map(str, args.seeds))}", command, runs, n_classes,
                     load_before, time.perf_counter() - t0,
                     dataset=f"simulated materials (synth seed {args.data_seed}, {args.takes_per_class} takes x "
                             f"{n_classes} classes, {args.duration:g} s)",
                     split=description, recipe=f"{args.epochs} epochs, no augmentation (the demo's recipe)")
        args.results.mkdir(parents=True, exist_ok=True)
        path = args.results / f"{res['name']}.json"
        path.write_text(json.dumps(res, indent=1) + "\n")
        show(res)
        print(f"results: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
