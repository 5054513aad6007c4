"""Reproduce an ACT preset's closed-loop figure on fresh seeds, through the commands a user runs.

    python benchmarks/reproduce_act_preset.py [--preset sound-sorting] [--demo-seed 7] [--scene-seeds 71 72]

Runs, each as its own process (the user's path, no flag beyond the preset and the seeds):

    miccheck synth sound-sorting DATA --episodes 20 --seed DEMO_SEED
    miccheck train act --dataset DATA --out RUN --preset PRESET
    miccheck eval act RUN --sim sound-sorting --episodes N --seed S      (for each scene seed S: the rollouts
                                                                          recorded into RUN/eval_seedS/rollouts)

and writes ``benchmarks/results/act_<preset>_demos<seed>[_vision_only]_scenes<seeds>.json``: the commands, seeds, commit, date,
machine, load average before and after, training time, and per condition the successes pooled over
the scene sets with a 95% Wilson interval, grasp misses and wrong bins counted apart, chance (0.5: a
policy that grasps every cap and picks a bin at random) beside them. Pass ``--run`` to evaluate a run
trained before (the training is then not repeated); ``--no-audio`` runs the vision-only arm, the control
that removes the signal. Run it alone: a second busy process on 2 cores
slows OpenMP training several times over.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

from miccheck_data.rollouts import wilson

ROOT = Path(__file__).resolve().parents[1]
MICCHECK = [sys.executable, "-m", "miccheck_data.cli"]


def run(cmd: list[str], log: list[dict]) -> None:
    t0 = time.perf_counter()
    print("$", " ".join(cmd[2:] if cmd[:2] == MICCHECK[:2] else cmd), flush=True)
    subprocess.run(cmd, check=True)
    log.append({"command": " ".join(["miccheck", *cmd[3:]]), "seconds": round(time.perf_counter() - t0, 1)})


def machine() -> dict:
    cpu = ""
    try:
        cpu = next(line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return {"cpus": os.cpu_count(), "cpu": cpu, "platform": platform.platform(), "python": platform.python_version()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default="sound-sorting")
    ap.add_argument("--demo-seed", type=int, default=7)
    ap.add_argument("--demos", type=int, default=20)
    ap.add_argument("--scene-seeds", type=int, nargs="+", default=[71, 72])
    ap.add_argument("--episodes", type=int, default=10, help="evaluation episodes per condition and scene set")
    ap.add_argument("--work", type=Path, default=ROOT / "runs" / "reproduce")
    ap.add_argument("--no-audio", action="store_true", help="the vision-only arm (train act --no-audio): the control")
    ap.add_argument("--run", type=Path, help="a run trained before with this preset, demo seed and arm")
    ap.add_argument("--eval-out", type=Path, help="folder for the evaluations (default: the run folder): "
                    "<folder>/eval_seed<S>/ holds each scene set's recorded rollouts and eval_sound_sorting.json")
    ap.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results")
    args = ap.parse_args(argv)

    load_before = os.getloadavg()
    print(f"load average before: {load_before}", flush=True)
    log: list[dict] = []
    data = args.work / f"demos{args.demo_seed}"
    arm = "vision" if args.no_audio else "vision+audio"
    tag = f"{args.preset}_demos{args.demo_seed}" + ("_vision_only" if args.no_audio else "")
    run_dir = args.run or args.work / tag
    if args.run is None:
        if not (data / "manifest.json").exists():
            run([*MICCHECK, "synth", "sound-sorting", str(data), "--episodes", str(args.demos),
                 "--seed", str(args.demo_seed)], log)
        run([*MICCHECK, "train", "act", "--dataset", str(data), "--out", str(run_dir), "--preset", args.preset,
             *(["--no-audio"] if args.no_audio else [])], log)
    evals = []
    for s in args.scene_seeds:
        out = (args.eval_out or run_dir) / f"eval_seed{s}"
        run([*MICCHECK, "eval", "act", str(run_dir), "--sim", "sound-sorting", "--episodes", str(args.episodes),
             "--seed", str(s), "--out", str(out), "--no-video"], log)
        evals.append(json.loads((out / "eval_sound_sorting.json").read_text()))

    conditions = {}
    for cond in evals[0]["success_rate"]:
        k = sum(e["successes"][cond] for e in evals)
        n = sum(e["episodes_per_condition"] for e in evals)
        details = [d for e in evals for d in e["details"] if d.get("condition") == cond]
        missed = sum(1 for d in details if not d.get("grasped", True))
        wrong = sum(1 for d in details if d.get("failure") == "wrong_bin")
        conditions[cond] = {"success_rate": round(k / n, 3), "successes": k, "episodes": n, "ci95": list(wilson(k, n)),
                            "per_scene_set": {str(e["seed"]): e["success_rate"][cond] for e in evals},
                            "grasp_missed": missed, "wrong_or_failed_after_grasp": n - k - missed,
                            "wrong_bin": wrong, "dropped": n - k - missed - wrong}
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    train_cfg = json.loads((run_dir / "train_config.json").read_text()) if (run_dir / "train_config.json").exists() else {}
    result = {
        "name": f"act_{tag}_scenes{'-'.join(map(str, args.scene_seeds))}", "arm": arm,
        "command": " ".join(["python", "benchmarks/reproduce_act_preset.py", *(argv if argv is not None else sys.argv[1:])]),
        "steps": log, "preset": args.preset, "demo_seed": args.demo_seed, "demos": args.demos,
        "scene_seeds": args.scene_seeds, "episodes_per_condition_per_scene_set": args.episodes,
        "n_action_steps": evals[0]["n_action_steps"], "commit": commit,
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"), "machine": machine(),
        "load_average_before": load_before, "load_average_after": os.getloadavg(),
        "chance": 0.5, "conditions": conditions, "train_config": train_cfg,
        "evaluation": "recorded rollouts: miccheck eval act -> miccheck rollout --sim sound-sorting (RecordingSession)",
        "rollouts": [e["dataset"] for e in evals],  # the recorded rollouts behind the numbers
    }
    args.results.mkdir(parents=True, exist_ok=True)
    path = args.results / f"{result['name']}.json"
    path.write_text(json.dumps(result, indent=1, default=str) + "\n")
    for cond, c in conditions.items():
        print(f"{cond:<10s} {c['success_rate']:.2f} [{c['ci95'][0]:.2f}, {c['ci95'][1]:.2f}] "
              f"({c['successes']}/{c['episodes']}; grasp missed {c['grasp_missed']}); chance 0.50")
    print(f"results: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
