"""MicCheck against LeRobot 0.4.4 on this machine, side by side: loader, ACT chunk latency, ACT training.

    python benchmarks/bench_vs_lerobot.py [--lerobot-python VENV/bin/python] [--repeats 3] [--threads 2]
        [--episodes 8] [--seconds 6] [--batches 20] [--latency-runs 5] [--latency-threads 1 2] [--train-batch 4]
        [--train-image 240 320] [--train-steps 3] [--skip loader,latency,train] [--out FILE]

Every figure comes from a fresh process; the processes of the two libraries alternate (the order flips
each repeat), and each records the load average when it starts. Ratios are taken per repeat (pairs of
neighbouring runs) and reported as median with min-max. Issue 18's targets are printed beside them.

* Loader: the same episodes (a generated MicCheck dataset, one 640x480 JPEG camera at 30 fps, 6-joint
  robot at 50 Hz) read by MicCheck's ``PolicyFrames`` and, after ``miccheck export lerobot`` (AV1 video at
  the 50 Hz control rate), by ``LeRobotDataset`` (torchcodec, and pyav); batch 32, 2 workers, shuffled,
  100-step action chunks, images as float32 in [0, 1] on both sides (PolicyFrames' uint8 converted per
  batch in the main process), no audio. Beside them the JPEG-decode limit: the same JPEG frames decoded
  and batched the same way, nothing else (as ``bench_views.py``). Beside them, what ``miccheck train act``
  reads from: ``InMemoryFrames`` over the same PolicyFrames view (every sample decoded once, its time
  recorded, then shuffled batches gathered from memory). Targets: PolicyFrames >= 6x LeRobot, >= 80% of the
  decode limit.
* ACT chunk latency: paper preset (ResNet-18, dim 512, 4+1 layers, chunk 100), one 480x640 camera,
  6-D state, batch 1, random weights, eval mode under ``torch.no_grad``, at each of ``--latency-threads``
  intra-op thread counts, one warm-up then ``--latency-runs`` timed chunks (median per process, wall
  clock and process CPU time; on a busy machine the CPU time is the steadier measure of the work). LeRobot: ``ACTPolicy
  .predict_action_chunk`` on float images already normalised (its preprocessor's work is not timed; it
  is ~1 ms). MicCheck: ``ACT(...)(batch)`` on the uint8 image (its ImageNet normalisation is inside),
  audio off and on (0.2 s, 20 log-Mel frames). MicCheck runs under LeRobot's torch (``PYTHONPATH``, the
  ratio's figure) and under the project's own torch. Beside these separate processes, a paired run:
  LeRobot's model and MicCheck's (eval path, audio off and on, and the plain path) in one process,
  called in turn for ``--paired-runs`` rounds, so that load changes hit all alike (per-round ratios; on
  a shared machine this is the precise comparison). Where the CPU has fast bfloat16 (AMX / AVX512-BF16)
  the paired run also times MicCheck with ``set_inference_precision("bfloat16")`` (its backbone in
  bfloat16) and LeRobot under ``torch.autocast("cpu", bfloat16)``, the nearest LeRobot has. Targets:
  <= 0.67x LeRobot with audio off, audio on adding <= 5%.
* ACT training: optimiser steps/s of the same paper-preset model, from one batch in memory (no loader),
  ``--train-batch`` frames of ``--train-image`` (default 240x320 to keep the run short; 480x640 is the
  paper's), forward + loss + backward + grad clip + AdamW step, audio off, under LeRobot's torch.
  Target: step time <= 1.0x LeRobot's.

Writes ``benchmarks/results/vs_lerobot.json`` (figures, spread, load averages, torch versions, commit,
date, machine); ``python benchmarks/results_table.py`` puts it in docs/results.md.

LeRobot lives in its own scratch environment, never the project's (without it this prints these steps
and exits 0)::

    python3.11 -m venv /work/lerobot-venv
    /work/lerobot-venv/bin/pip install "lerobot[feetech]==0.4.4"    # brings torch 2.10, torchcodec 0.10
    /work/lerobot-venv/bin/pip install h5py "torchaudio==2.10.0"     # so MicCheck also runs on that torch
    export LEROBOT_PYTHON=/work/lerobot-venv/bin/python              # or pass --lerobot-python

torchcodec needs FFmpeg 4-8 shared libraries under their plain sonames; PyAV's wheel (a LeRobot
dependency) ships FFmpeg 7 under hashed names in ``site-packages/av.libs``. This script links them as
``VENV/ffmpeg7/libavcodec.so.61`` etc. and puts that folder and ``av.libs`` on ``LD_LIBRARY_PATH`` of
the LeRobot processes (``ffmpeg_library_path``); if torchcodec still fails, only the pyav figures appear.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from datetime import datetime, timezone
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULT = ROOT / "benchmarks" / "results" / "vs_lerobot.json"
TARGETS = {"loader_vs_lerobot": 6.0, "loader_vs_decode": 0.80, "latency_vs_lerobot": 0.67,
           "audio_overhead": 0.05, "train_step_time_vs_lerobot": 1.0}


def ffmpeg_library_path(python: str) -> str:
    """``LD_LIBRARY_PATH`` for torchcodec in the venv of ``python``: FFmpeg 7 from PyAV's wheel, linked
    under its sonames in VENV/ffmpeg7 (made on first use)."""
    venv = Path(python).parent.parent
    libs = next(iter(sorted(venv.glob("lib/python3*/site-packages/av.libs"))), None)
    if libs is None:
        return os.environ.get("LD_LIBRARY_PATH", "")
    linked = venv / "ffmpeg7"
    linked.mkdir(exist_ok=True)
    for f in [*libs.glob("libav*.so.*"), *libs.glob("libsw*.so.*")]:
        base, rest = f.name.split("-", 1)[0], f.name.split(".so.", 1)[1]
        link = linked / f"{base}.so.{rest.split('.')[0]}"  # libavcodec-<hash>.so.61.19.101 -> libavcodec.so.61
        if not link.exists():
            link.symlink_to(f)
    return ":".join(p for p in (str(linked), str(libs), os.environ.get("LD_LIBRARY_PATH", "")) if p)


def find_lerobot(explicit: str | None) -> str | None:
    """The interpreter that imports lerobot: --lerobot-python, $LEROBOT_PYTHON, or this one."""
    for python in (explicit, os.environ.get("LEROBOT_PYTHON"), sys.executable):
        if python and Path(python).exists() and subprocess.run(
                [python, "-c", "import lerobot.policies.act.modeling_act"], capture_output=True, cwd="/").returncode == 0:
            return python
    return None


def run_worker(python: str, args: list[str], threads: int, env_extra: dict | None = None) -> dict:
    """One fresh process running ``worker.py`` ``args``; its last stdout line is a JSON record."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads),
           **(env_extra or {})}
    p = subprocess.run([python, str(ROOT / "benchmarks" / "vs_lerobot_worker.py"), *args], capture_output=True,
                       text=True, env=env, cwd=str(ROOT))
    if p.returncode != 0:
        return {"error": (p.stderr or p.stdout).strip().splitlines()[-1] if (p.stderr or p.stdout).strip() else "failed"}
    return json.loads(p.stdout.strip().splitlines()[-1])


def spread(values: list[float]) -> dict:
    v = [x for x in values if x is not None]
    if not v:
        return {"median": None, "min": None, "max": None, "n": 0, "values": []}
    return {"median": statistics.median(v), "min": min(v), "max": max(v), "n": len(v), "values": v}


def fmt(s: dict, unit: str = "", digits: int = 2) -> str:
    if not s["n"]:
        return "-"
    return f"{s['median']:.{digits}f}{unit} ({s['min']:.{digits}f}-{s['max']:.{digits}f}, n={s['n']})"


def alternate(runs: dict[str, callable], repeats: int) -> dict[str, list[dict]]:
    """Each named run once per repeat, the order reversed every other repeat."""
    out = {name: [] for name in runs}
    names = list(runs)
    for r in range(repeats):
        for name in (names if r % 2 == 0 else names[::-1]):
            rec = runs[name]()
            print(f"  repeat {r + 1} {name}: {json.dumps({k: v for k, v in rec.items() if k != 'times_ms'})}",
                  flush=True)
            out[name].append(rec)
    return out


def ratios(a: list[dict], b: list[dict], key: str) -> list[float]:
    return [x[key] / y[key] for x, y in zip(a, b) if key in x and key in y and y[key]]


def bench_loader(args, lerobot_py: str, ld_path: str, data: Path) -> dict:
    from benchmarks.bench_views import make_dataset
    from miccheck_data import Dataset
    from miccheck_data.hub.lerobot import export_lerobot

    src, exported = data / "miccheck", data / "lerobot"
    if not Dataset.is_dataset(src):
        make_dataset(src, args.episodes, args.seconds)
    if not (exported / "meta" / "info.json").exists():
        export_lerobot(src, exported, progress=False)
    common = ["--batches", str(args.batches)]
    le_env = {"LD_LIBRARY_PATH": ld_path, "HF_HUB_OFFLINE": "1", "HF_LEROBOT_HOME": str(data / "hf")}
    runs = {
        "miccheck": lambda: run_worker(sys.executable, ["loader-miccheck", str(src), *common], args.threads),
        "decode_limit": lambda: run_worker(sys.executable, ["loader-decode", str(src), *common], args.threads),
        "miccheck_in_memory": lambda: run_worker(sys.executable, ["loader-miccheck-in-memory", str(src), *common],
                                                 args.threads),
        "lerobot_torchcodec": lambda: run_worker(lerobot_py, ["loader-lerobot", str(exported), "--backend",
                                                              "torchcodec", *common], args.threads, le_env),
        "lerobot_pyav": lambda: run_worker(lerobot_py, ["loader-lerobot", str(exported), "--backend", "pyav",
                                                        *common], args.threads, le_env),
    }
    recs = alternate(runs, args.repeats)
    fig = {name: spread([r.get("samples_per_s") for r in rs]) for name, rs in recs.items()}
    le = [{"samples_per_s": max(t.get("samples_per_s", 0), p.get("samples_per_s", 0))}
          for t, p in zip(recs["lerobot_torchcodec"], recs["lerobot_pyav"])]  # LeRobot's faster backend
    return {"samples_per_s": fig, "runs": recs,
            "ratio_vs_lerobot_best_backend": spread(ratios(recs["miccheck"], le, "samples_per_s")),
            "ratio_vs_lerobot_torchcodec": spread(ratios(recs["miccheck"], recs["lerobot_torchcodec"], "samples_per_s")),
            "ratio_vs_decode_limit": spread(ratios(recs["miccheck"], recs["decode_limit"], "samples_per_s")),
            "ratio_in_memory_vs_lerobot_best_backend": spread(ratios(recs["miccheck_in_memory"], le, "samples_per_s")),
            "in_memory_build_s": spread([r.get("build_s") for r in recs["miccheck_in_memory"]]),
            "episodes": args.episodes, "seconds": args.seconds, "batches": args.batches,
            "frames": {"miccheck_source": "JPEG q90 640x480 at 30 fps", "lerobot": "AV1 (export) at 50 fps"}}


def bench_latency(args, lerobot_py: str, threads: int) -> dict:
    common = ["--runs", str(args.latency_runs), "--threads", str(threads)]
    runs = {"lerobot": lambda: run_worker(lerobot_py, ["latency-lerobot", *common], threads),
            "miccheck": lambda: run_worker(lerobot_py, ["latency-miccheck", *common], threads),
            "miccheck_audio": lambda: run_worker(lerobot_py, ["latency-miccheck", "--audio", *common], threads)}
    if sys.executable != lerobot_py:
        runs["miccheck_project_torch"] = lambda: run_worker(sys.executable, ["latency-miccheck", *common], threads)
    runs["paired"] = lambda: run_worker(lerobot_py, ["latency-paired", "--runs", str(args.paired_runs), "--threads",
                                                    str(threads)], threads)
    recs = alternate(runs, args.repeats)
    out = {"threads": threads, "runs_per_process": args.latency_runs, "image": [480, 640], "batch": 1, "runs": recs}
    paired = [r for r in recs.pop("paired") if "error" not in r]
    out["paired"] = {"runs": paired, "rounds_per_process": args.paired_runs}
    for key in ("ratio_miccheck", "ratio_miccheck_audio", "ratio_miccheck_plain", "audio_overhead",
                "ratio_miccheck_bf16", "ratio_lerobot_autocast_bf16", "ratio_miccheck_bf16_vs_autocast"):
        for suffix in ("", "_cpu"):
            if all(key + suffix in r for r in paired) and paired:  # the bfloat16 keys: only where the CPU has it
                out["paired"][key + suffix] = spread([r[key + suffix] for r in paired])
    for key, suffix in (("median_ms", ""), ("cpu_median_ms", "_cpu")):
        out["ms" + suffix] = {name: spread([r.get(key) for r in rs]) for name, rs in recs.items()}
        out["ratio_vs_lerobot" + suffix] = spread(ratios(recs["miccheck"], recs["lerobot"], key))
        out["ratio_audio_vs_lerobot" + suffix] = spread(ratios(recs["miccheck_audio"], recs["lerobot"], key))
        out["audio_overhead" + suffix] = spread([x - 1 for x in ratios(recs["miccheck_audio"], recs["miccheck"], key)])
    return out


def bench_train(args, lerobot_py: str) -> dict:
    common = ["--batch", str(args.train_batch), "--image", *map(str, args.train_image), "--steps",
              str(args.train_steps), "--threads", str(args.threads)]
    runs = {"lerobot": lambda: run_worker(lerobot_py, ["train-lerobot", *common], args.threads),
            "miccheck": lambda: run_worker(lerobot_py, ["train-miccheck", *common], args.threads)}
    recs = alternate(runs, args.repeats)
    return {"steps_per_s": {name: spread([r.get("steps_per_s") for r in rs]) for name, rs in recs.items()},
            "runs": recs, "step_time_ratio_vs_lerobot": spread(ratios(recs["lerobot"], recs["miccheck"], "steps_per_s")),
            "batch": args.train_batch, "image": list(args.train_image), "steps": args.train_steps}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--lerobot-python", help="interpreter of the LeRobot venv (default: $LEROBOT_PYTHON)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--episodes", type=int, default=8)
    ap.add_argument("--seconds", type=float, default=6.0)
    ap.add_argument("--batches", type=int, default=20)
    ap.add_argument("--latency-runs", type=int, default=5)
    ap.add_argument("--paired-runs", type=int, default=8, help="rounds of the in-process paired latency run")
    ap.add_argument("--latency-threads", type=int, nargs="+", default=(1, 2), help="intra-op threads to time")
    ap.add_argument("--train-batch", type=int, default=4)
    ap.add_argument("--train-image", type=int, nargs=2, default=(240, 320), metavar=("H", "W"))
    ap.add_argument("--train-steps", type=int, default=3)
    ap.add_argument("--skip", default="", help="comma-separated parts to skip: loader, latency, train")
    ap.add_argument("--data", type=Path, help="keep (or reuse) the generated and exported episodes here")
    ap.add_argument("--out", type=Path, default=RESULT)
    args = ap.parse_args(argv)
    lerobot_py = find_lerobot(args.lerobot_python)
    if lerobot_py is None:
        print("LeRobot is not installed: skipped. To run this benchmark, set up its own environment:")
        print(__doc__.split("exits 0)::", 1)[1].split("torchcodec needs", 1)[0].rstrip())
        return 0
    sys.path.insert(0, str(ROOT))
    from benchmarks.provenance import machine

    load_before = os.getloadavg()
    print(f"LeRobot interpreter {lerobot_py}; load average {load_before}; {args.threads} threads", flush=True)
    versions = {"project": run_worker(sys.executable, ["versions"], args.threads),
                "lerobot_venv": run_worker(lerobot_py, ["versions"], args.threads)}
    print(f"versions: {versions}")
    skip = set(filter(None, args.skip.split(",")))
    out = {"name": "vs_lerobot", "kind": "vs_lerobot", "command": "python benchmarks/bench_vs_lerobot.py "
           + " ".join(argv if argv is not None else sys.argv[1:]), "versions": versions, "targets": TARGETS}
    with tempfile.TemporaryDirectory() as tmp:
        data = args.data or Path(tmp)
        if "loader" not in skip:
            print("loader (samples/s):", flush=True)
            out["loader"] = bench_loader(args, lerobot_py, ffmpeg_library_path(lerobot_py), data)
        if "latency" not in skip:
            print("ACT chunk latency (ms):", flush=True)
            out["latency"] = {f"threads_{t}": bench_latency(args, lerobot_py, t) for t in args.latency_threads}
        if "train" not in skip:
            print("ACT training (steps/s):", flush=True)
            out["train"] = bench_train(args, lerobot_py)
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    dirty = bool(subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                                capture_output=True, text=True).stdout.strip())
    out.update(commit=commit, commit_dirty=dirty, date=datetime.now(timezone.utc).isoformat(timespec="seconds"),
               machine=machine(), load_average_before=list(load_before), load_average_after=list(os.getloadavg()))
    summary(out)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


def summary(out: dict) -> None:
    print("\nsummary (median, min-max over repeats)")
    if "loader" in out:
        lo = out["loader"]
        for name, s in lo["samples_per_s"].items():
            print(f"  loader {name}: {fmt(s, ' samples/s', 0)}")
        print(f"  PolicyFrames / LeRobotDataset (best backend): {fmt(lo['ratio_vs_lerobot_best_backend'], 'x')} "
              f"target >= {TARGETS['loader_vs_lerobot']}x")
        print(f"  PolicyFrames / JPEG-decode limit: {fmt(lo['ratio_vs_decode_limit'])} "
              f"target >= {TARGETS['loader_vs_decode']}")
        if "ratio_in_memory_vs_lerobot_best_backend" in lo:
            print(f"  as miccheck train act reads (InMemoryFrames, after its one decode pass of "
                  f"{fmt(lo['in_memory_build_s'], ' s', 1)}) / LeRobotDataset: "
                  f"{fmt(lo['ratio_in_memory_vs_lerobot_best_backend'], 'x')}")
    for la in out.get("latency", {}).values():
        t = la["threads"]
        for name, s in la["ms"].items():
            print(f"  latency {t} thread(s) {name}: wall {fmt(s, ' ms', 0)}; CPU {fmt(la['ms_cpu'][name], ' ms', 0)}")
        pa = la["paired"]
        for suffix, what in (("", "wall"), ("_cpu", "CPU")):
            print(f"  ACT chunk latency MicCheck / LeRobot ({t} thread(s), same torch, audio off, {what} time): "
                  f"separate processes {fmt(la['ratio_vs_lerobot' + suffix], 'x')}; paired in one process "
                  f"{fmt(pa['ratio_miccheck' + suffix], 'x')} (MicCheck's plain path "
                  f"{fmt(pa['ratio_miccheck_plain' + suffix], 'x')}); target <= {TARGETS['latency_vs_lerobot']}x; "
                  f"audio on adds {fmt(pa['audio_overhead' + suffix])} paired, "
                  f"{fmt(la['audio_overhead' + suffix])} separate (target <= {TARGETS['audio_overhead']})")
            if "ratio_miccheck_bf16" + suffix in pa:
                print(f"    bfloat16 ({what}): MicCheck's bfloat16 backbone / LeRobot float32 "
                      f"{fmt(pa['ratio_miccheck_bf16' + suffix], 'x')}; / LeRobot under bfloat16 autocast "
                      f"{fmt(pa['ratio_miccheck_bf16_vs_autocast' + suffix], 'x')}")
    if "train" in out:
        tr = out["train"]
        for name, s in tr["steps_per_s"].items():
            print(f"  train {name}: {fmt(s, ' steps/s')}")
        print(f"  ACT training step time MicCheck / LeRobot: {fmt(tr['step_time_ratio_vs_lerobot'], 'x')} "
              f"target <= {TARGETS['train_step_time_vs_lerobot']}x")


if __name__ == "__main__":
    sys.exit(main())
