"""The paper's Mel-CNN protocol at full length on the simulated material benchmark: global vs 4-band pooling.

    python benchmarks/bench_melcnn_paper.py --pooling global [--epochs 2000] [--threads 1]
    python benchmarks/bench_melcnn_paper.py --pooling bands4 [--epochs 2000] [--threads 1]
    python benchmarks/bench_melcnn_paper.py --measure 20        # seconds per epoch only; writes no result
    python benchmarks/bench_melcnn_paper.py --pooling global --precision bfloat16 --threads 2
                                                                # the convolutions under bfloat16 autocast

Both arms train with ``--recipe paper`` (2000 epochs, no early stopping, Adam 3e-4, batch 32, plain
cross-entropy, no augmentation, so each window's log-Mel is computed once and every epoch trains
from the cached tensors) on the same data (``miccheck synth materials``, seed 0, default size), the
same episode-grouped split and the same seed; they differ only in the final pooling: ``global``
(``freq_bands=1``, the paper) or ``bands4`` (``freq_bands=4``, the shipped model). The checkpoint is
chosen on validation and reported on test, beside the last epoch, the linear baseline and chance.

Writes ``benchmarks/results/melcnn_materials_paper2000_<pooling>.json`` (or ``..._paper_epochs<N>_...``
for a shorter run), with the learning curve (train loss, validation accuracy per epoch), wall time,
epochs/s and the projected time for 2000 epochs, and redraws ``..._curves.png`` with every arm of that
length. The arms can run at once, one process each (``--threads 1``), and in chunks: ``--resume --epochs N``
continues each arm's run folder (``runs/bench_melcnn_paper/paper_<pooling>``) to epoch N, and the timing
sums the chunks (each chunk recomputes the cached features once and refits the baseline). ``--precision
bfloat16`` trains under bfloat16 autocast (``miccheck train melcnn --precision bfloat16``; CPUs with
AVX512-BF16 or AMX): its own run folders and result files (``..._bf16``).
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

POOLINGS = {"global": 1, "bands4": 4}  # freq_bands of the final adaptive average pool
PAPER_EPOCHS = 2000


def tag(epochs: int) -> str:
    return "paper2000" if epochs == PAPER_EPOCHS else f"paper_epochs{epochs}"


def dataset(args) -> Path:
    from miccheck_data import Dataset

    data = args.work / f"materials_seed{args.data_seed}_takes{args.takes_per_class}"
    if not Dataset.is_dataset(data):
        from recorders.sim.materials import write_materials_dataset  # the benchmark, not the models, uses the simulator

        write_materials_dataset(data, seed=args.data_seed, takes_per_class=args.takes_per_class,
                                duration_s=args.duration, workers=args.threads, progress=False)
    return data


def train_arm(args, data: Path, pooling: str, epochs: int, out: Path) -> tuple[dict, dict, dict]:
    """One ``train_melcnn`` with the paper recipe (continued from ``out``'s checkpoint with ``--resume``);
    returns its metrics, history and timing over every chunk of the run (``out/bench_timing.json``)."""
    import torch

    from miccheck_models.melcnn.recipes import recipe
    from miccheck_models.melcnn.train import model_config_for, train_melcnn

    timing_path = out / "bench_timing.json"
    chunks = json.loads(timing_path.read_text())["chunks"] if args.resume and timing_path.exists() else []
    ckpt = out / "checkpoint.pt"
    start = int(torch.load(ckpt, map_location="cpu", weights_only=False)["epoch"]) if args.resume and ckpt.exists() else 0
    tc, model_kw = recipe("paper", train={"epochs": epochs, "seed": args.seed, "num_workers": 0,
                                          "precision": args.precision}, model={"freq_bands": POOLINGS[pooling]})
    load_before, t, cpu = os.getloadavg(), time.perf_counter(), time.process_time()
    m = train_melcnn(data, out, train_cfg=tc, model_cfg=model_config_for(data, **model_kw),
                     resume=args.resume, progress=False)
    chunks.append({"from_epoch": start, "to_epoch": m["epochs_run"], "wall_seconds": round(time.perf_counter() - t, 1),
                   "cpu_seconds": round(time.process_time() - cpu, 1), "train_seconds": m["train_seconds"],
                   "feature_seconds": m["feature_seconds"], "load_average_before": load_before,
                   "load_average_after": os.getloadavg()})
    timing_path.write_text(json.dumps({"chunks": chunks}, indent=1))
    trained = sum(c["to_epoch"] - c["from_epoch"] for c in chunks)
    train_s = sum(c["train_seconds"] for c in chunks)
    per_epoch = train_s / max(trained, 1)
    # CPU time includes each chunk's feature pass, baseline fit and evaluation: an upper bound per epoch.
    cpus = [c.get("cpu_seconds") for c in chunks]  # None: a chunk run before CPU time was kept
    cpu_per_epoch = sum(cpus) / max(trained, 1) if None not in cpus else None
    timing = {"threads": args.threads, "nice": os.nice(0), "chunks": chunks,
              "untimed_epochs": m["epochs_run"] - trained,  # run before timing was kept (not in the figures below)
              "wall_seconds": round(sum(c["wall_seconds"] for c in chunks), 1), "train_seconds": round(train_s, 1),
              "seconds_per_epoch": round(per_epoch, 3), "epochs_per_s": round(1 / per_epoch, 4) if per_epoch else None,
              "cpu_seconds_per_epoch": None if cpu_per_epoch is None else round(cpu_per_epoch, 3),
              "projected_seconds_2000_epochs": round(per_epoch * PAPER_EPOCHS),
              "projected_cpu_seconds_2000_epochs": None if cpu_per_epoch is None else round(cpu_per_epoch * PAPER_EPOCHS)}
    return m, json.loads((out / "history.json").read_text()), timing


def plot(results_dir: Path, name_tag: str) -> Path | None:
    """Train loss and validation accuracy per epoch of every arm written for this length."""
    from matplotlib.figure import Figure

    arms = [(p + b.replace("_", ", "), json.loads(f.read_text())) for p in POOLINGS for b in ("", "_bf16")
            if (f := results_dir / f"melcnn_materials_{name_tag}_{p}{b}.json").exists()]
    if not arms:
        return None
    fig = Figure(figsize=(11, 4))
    ax_loss, ax_acc = fig.subplots(1, 2)
    for pooling, r in arms:
        c = r["learning_curve"]
        ax_loss.plot(c["epoch"], c["train_loss"], label=f"{pooling} pooling", lw=0.8)
        ax_acc.plot(c["epoch"], c["val_accuracy"], label=f"{pooling} (test, chosen: "
                    f"{r['figures']['cnn_selected']['accuracy']:.3f} @ epoch {r['runs'][0]['best_epoch']})", lw=0.8)
    ax_loss.set(xlabel="epoch", ylabel="train loss (cross-entropy)", yscale="log")
    ax_acc.set(xlabel="epoch", ylabel="validation accuracy")
    for ax in (ax_loss, ax_acc):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"Mel-CNN, paper protocol ({name_tag}), simulated materials seed 0, episode-grouped split", fontsize=10)
    fig.tight_layout()
    path = results_dir / f"melcnn_materials_{name_tag}_curves.png"
    fig.savefig(path, dpi=110)
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--pooling", choices=tuple(POOLINGS), nargs="+", default=list(POOLINGS))
    ap.add_argument("--epochs", type=int, default=PAPER_EPOCHS)
    ap.add_argument("--measure", type=int, metavar="N", help="train N epochs per arm, print seconds per epoch, write no result")
    ap.add_argument("--seed", type=int, default=0, help="split and training seed (the same for both arms)")
    ap.add_argument("--data-seed", type=int, default=0)
    ap.add_argument("--takes-per-class", type=int, default=40)
    ap.add_argument("--duration", type=float, default=4.0, help="seconds per take")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (other jobs share the CPU)")
    ap.add_argument("--precision", choices=("float32", "bfloat16"), default="float32",
                    help="the training forward's precision (miccheck train melcnn --precision)")
    ap.add_argument("--resume", action="store_true", help="continue an arm's run folder from its checkpoint")
    ap.add_argument("--note", help="how the run went, kept in the result file")
    ap.add_argument("--work", type=Path, default=ROOT / "runs" / "bench_melcnn_paper")
    ap.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results")
    args = ap.parse_args(argv)
    import torch

    torch.set_num_threads(args.threads)
    from miccheck_data import Dataset
    from miccheck_models.melcnn.report import train_lines

    data = dataset(args)
    n_classes = len(Dataset.open(data).summary()["labels"]["object"])
    epochs = args.measure or args.epochs
    command = " ".join(["python", "benchmarks/bench_melcnn_paper.py", *(argv if argv is not None else sys.argv[1:])])
    for pooling in args.pooling:
        load_before = os.getloadavg()
        bf16 = "_bf16" if args.precision == "bfloat16" else ""
        out = args.work / (f"measure{epochs}_{pooling}{bf16}" if args.measure else f"paper_{pooling}{bf16}")
        m, history, timing = train_arm(args, data, pooling, epochs, out)
        seconds, per_epoch = timing["wall_seconds"], timing["seconds_per_epoch"]
        print(f"\n== {pooling} pooling, {m['epochs_run']} epochs in {seconds:.0f} s (load average {load_before}): "
              f"{per_epoch:.2f} s/epoch (CPU s: {timing['cpu_seconds_per_epoch']}), projected "
              f"{per_epoch * PAPER_EPOCHS / 60:.0f} min for {PAPER_EPOCHS} epochs\n" + "\n".join(train_lines(m)), flush=True)
        if args.measure:
            continue
        res = result(f"melcnn_materials_{tag(m['epochs_run'])}_{pooling}{bf16}", command, [run_record(m, args.seed, seconds)],
                     n_classes, load_before, seconds,
                     dataset=f"simulated materials (synth seed {args.data_seed}, {args.takes_per_class} takes x "
                             f"{n_classes} classes, {args.duration:g} s)",
                     split=m["split"]["description"],
                     recipe=f"--recipe paper: {epochs} epochs{'' if epochs == PAPER_EPOCHS else f' (paper: {PAPER_EPOCHS})'}, "
                            "no early stopping, Adam 3e-4, batch 32, plain cross-entropy, no augmentation "
                            "(log-Mel cached once), max-pool 2 after blocks 1-2, dropout 0.2",
                     **({"note": args.note} if args.note else {}),
                     pooling=f"{pooling}: AdaptiveAvgPool2d(({POOLINGS[pooling]}, 1))", timing=timing,
                     precision=args.precision,
                     learning_curve={k: history[k] for k in ("epoch", "train_loss", "train_accuracy", "val_loss",
                                                             "val_accuracy", "val_balanced_accuracy")})
        args.results.mkdir(parents=True, exist_ok=True)
        path = args.results / f"{res['name']}.json"
        path.write_text(json.dumps(res, indent=1) + "\n")
        show(res)
        print(f"results: {path}; curves: {plot(args.results, tag(m['epochs_run']))}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
