"""The Mel-CNN's default recipe on a small, imbalanced, real set: spoken digits grouped by speaker.

    python benchmarks/bench_melcnn_small.py [--seeds 0 1 2 3 4] [--digits 0 1 2] [--per-speaker 12 8 4]

A user's first data set is a hundred or two clips, one class three times another, a few sessions. This
builds one from FSDD (real recordings, ../shared/data/fsdd, CC BY-SA 4.0, not part of this repository):
for each of the 6 speakers, ``--per-speaker`` clips of each of ``--digits`` (default 12 / 8 / 4: 144
clips, 3x imbalance), drawn with a fixed seed from the official training takes (5-49). It is imported
with ``import_audio_files`` (labels ``object`` = digit, ``speaker``, ``take``) and trained once per seed
with the default recipe (class-balanced loss, waveform augmentation, early stopping) and
``--group-by speaker``: each seed puts different speakers in validation and test, and no speaker is
on two sides. Reported per seed and pooled over seeds, each on the test side with a 95% Wilson
interval: the CNN checkpoint chosen on validation, the CNN's last epoch, the linear baseline, the
shipped model, and chance. Writes ``benchmarks/results/melcnn_fsdd-small_digits<...>.json``.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
FSDD = ROOT.parent.parent / "shared" / "data" / "fsdd" / "recordings"  # /work/wt/NAME -> /work/shared
if not FSDD.is_dir():
    FSDD = ROOT.parent / "shared" / "data" / "fsdd" / "recordings"

from benchmarks.melcnn_results import result, run_record, show  # noqa: E402

LABELS = r"^(?P<object>\d)_(?P<speaker>[a-z]+)_(?P<take>\d+)\.wav$"


def build_subset(fsdd: Path, folder: Path, digits: list[str], per_speaker: list[int], seed: int = 0) -> list[str]:
    """Symlink the chosen clips into ``folder``: ``per_speaker[i]`` takes (5-49) of ``digits[i]`` per speaker."""
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    speakers = sorted({p.name.split("_")[1] for p in fsdd.glob("*.wav")})
    chosen = []
    for spk in speakers:
        for d, k in zip(digits, per_speaker):
            takes = rng.choice(np.arange(5, 50), size=k, replace=False)
            chosen += [f"{d}_{spk}_{t}.wav" for t in sorted(takes)]
    for name in chosen:
        link = folder / name
        if not link.exists():
            link.symlink_to(fsdd / name)
    return chosen


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--digits", nargs="+", default=["0", "1", "2"])
    ap.add_argument("--per-speaker", type=int, nargs="+", default=[12, 8, 4])
    ap.add_argument("--work", type=Path, default=ROOT / "runs" / "bench_melcnn_small")
    ap.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results")
    ap.add_argument("--workers", type=int, default=0)
    args = ap.parse_args(argv)
    if len(args.digits) != len(args.per_speaker):
        ap.error("--digits and --per-speaker need the same length")
    if not FSDD.is_dir():
        print(f"FSDD not found at {FSDD}: nothing to run")
        return 1
    from miccheck_data import Dataset
    from miccheck_data.importers import import_audio_files
    from miccheck_models.melcnn.report import train_lines
    from miccheck_models.melcnn.train import TrainConfig, train_melcnn

    load_before = os.getloadavg()
    print(f"load average before: {load_before}", flush=True)
    tag = "digits" + "-".join(args.digits) + "_per-speaker" + "-".join(map(str, args.per_speaker))
    files, data = args.work / tag / "files", args.work / tag / "dataset"
    chosen = build_subset(FSDD, files, args.digits, args.per_speaker)
    if not Dataset.is_dataset(data):
        import_audio_files(files, data, label_regex=LABELS, name=f"fsdd-small-{tag}", progress=False)
    runs, t0 = [], time.perf_counter()
    for seed in args.seeds:
        t = time.perf_counter()
        tc = TrainConfig(seed=seed, clip=True, group_by="speaker", num_workers=args.workers)
        m = train_melcnn(data, args.work / tag / f"run_seed{seed}", train_cfg=tc, progress=False)
        print(f"\n== seed {seed} ({time.perf_counter() - t:.0f} s)\n" + "\n".join(train_lines(m)), flush=True)
        runs.append(run_record(m, seed, time.perf_counter() - t))
    res = result(f"melcnn_fsdd-small_{tag}",
                 " ".join(["python", "benchmarks/bench_melcnn_small.py", *(argv if argv is not None else sys.argv[1:])]),
                 runs, len(args.digits), load_before, time.perf_counter() - t0,
                 dataset=f"FSDD subset: {len(chosen)} clips, digits {args.digits} x {args.per_speaker} per speaker, "
                         "6 speakers, takes 5-49 (seed 0)",
                 split="grouped by speaker, train:val:test 60:20:20 of the speakers (4 / 1 / 1), a new draw per seed",
                 recipe="train melcnn defaults (class-balanced loss, waveform augmentation, early stopping) with "
                        "--clip --group-by speaker")
    args.results.mkdir(parents=True, exist_ok=True)
    path = args.results / f"{res['name']}.json"
    path.write_text(json.dumps(res, indent=1) + "\n")
    print()
    show(res)
    print(f"results: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
