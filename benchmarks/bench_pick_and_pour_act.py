"""The paper's audio ablation on simulated pick-and-pour (task i): ACT vision+audio vs vision-only, trained on
the same demonstrations, evaluated closed loop as recorded rollouts on unseen scenes.

    python benchmarks/bench_pick_and_pour_act.py [--work runs/pick-and-pour] [--demo-seed 0] [--demos 20]
        [--scene-seeds 6000 6001] [--episodes 8] [--only audio|vision] [--no-swap-control] [--steps N]
        [--image-shift PX] [--paired-scenes] [--successes-only] [--temporal-ensemble COEFF]

Every step is the command a user runs (each printed with its time):

    miccheck synth pick-and-pour DATA --episodes 20 --seed DEMO_SEED        (10 soft, 10 stiff caps; the
                                                                            listening expert: some fail)
    miccheck train act --dataset DATA --out RUN --preset pick-and-pour [--no-audio] [--image-shift PX]
    miccheck eval act RUN --sim pick-and-pour --episodes N --seed S [--swap-audio]   (per scene set S)

The default, 2 scene sets x 8 scenes x 2 caps = 32 rollouts per arm on scene seeds 6000-6001 (the test
scenes: never used to choose a preset or a setting; 4000-4001 is the validation set they are chosen on),
meets the issue's "30 episodes per arm". Pooled over the scene sets, per arm: success per condition and
overall with Wilson 95% intervals, and where the arms differ (``recorders.sim.pick_and_pour.grasp_table``: how far they closed, the grip force
at lift-off, slips per phase, crushes). The swapped-audio control (the audio arm hearing the same scene with
the other cap) is the third row. A run or an evaluation already in --work is reused, not repeated.
Writes ``benchmarks/results/act_pick-and-pour_demos<D>_scenes<S...>.json`` (command, seeds, commit, date,
machine, load average, every command's time). ACT training takes 25+ min per arm on a 2-core CPU.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks.provenance import MICCHECK, run, stamp, write_result  # noqa: E402
from benchmarks.sim_demos import (add_variant_arguments, demo_suffix, eval_flags, eval_suffix, one_evaluation,  # noqa: E402
                                  placement_mm, run_evaluation, synth_flags, train_flags, variant_fields,
                                  variant_suffix)

TASK = "pick-and-pour"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", type=Path, default=ROOT / "runs" / "pick-and-pour")
    ap.add_argument("--demo-seed", type=int, default=0)
    ap.add_argument("--demos", type=int, default=20)
    ap.add_argument("--scene-seeds", type=int, nargs="+", default=[6000, 6001])
    ap.add_argument("--episodes", type=int, default=8, help="evaluation scenes per condition and scene set")
    ap.add_argument("--only", choices=("audio", "vision"), help="train and evaluate one arm")
    ap.add_argument("--no-swap-control", action="store_true", help="skip the swapped-audio rollouts")
    add_variant_arguments(ap)
    ap.add_argument("--max-seconds", type=float, help="rollout length limit (default: the rig's)")
    ap.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results")
    args = ap.parse_args(argv)
    if args.spread_scenes:
        ap.error(f"--spread-scenes: {TASK} has no spread scenes")

    from miccheck_data import Dataset
    from recorders.sim.pick_and_pour.grasp_table import format_grasp_table, grasp_summary, rows_from_dataset

    load_before = os.getloadavg()
    print(f"load average before: {load_before}", flush=True)
    t0 = time.perf_counter()
    log: list[dict] = []
    data = args.work / f"demos{args.demo_seed}_n{args.demos}{demo_suffix(args)}"
    if not (data / "manifest.json").exists():
        run([*MICCHECK, "synth", TASK, str(data), "--episodes", str(args.demos), "--seed", str(args.demo_seed),
             *synth_flags(args)], log)
    demos = Dataset.open(data).entries
    variant = variant_suffix(args)
    arms = {"vision+audio": ("audio", []), "vision": ("vision", ["--no-audio"])}
    tables, rollouts, evaluations = {}, {}, {}
    for arm, (key, flag) in arms.items():
        if args.only and args.only != key:
            continue
        run_dir = args.work / f"act_{key}_demos{args.demo_seed}{variant}"
        if not (run_dir / "train_result.json").exists():
            run([*MICCHECK, "train", "act", "--dataset", str(data), "--out", str(run_dir), "--preset", TASK,
                 *flag, *train_flags(args)], log)
        train_seconds = json.loads((run_dir / "train_result.json").read_text()).get("seconds")
        evaluation = evaluations[arm] = run_evaluation(args, run_dir)
        for swap in ([False, True] if key == "audio" and not args.no_swap_control else [False]):
            folders = []
            for s in args.scene_seeds:
                out = run_dir / (f"eval_{TASK}_seed{s}{eval_suffix(evaluation)}" + ("_swapped_audio" if swap else ""))
                if not (out / f"eval_{TASK.replace('-', '_')}.json").exists():
                    run([*MICCHECK, "eval", "act", str(run_dir), "--sim", TASK, "--episodes", str(args.episodes),
                         "--seed", str(s), "--out", str(out), "--no-video", *(["--swap-audio"] if swap else []),
                         *(["--max-seconds", str(args.max_seconds)] if args.max_seconds else []),
                         *eval_flags(args)], log)
                folders.append(out / "rollouts")
            name = arm + (" (swapped audio)" if swap else "")
            rows = [r for f in folders for r in rows_from_dataset(f)]
            tables[name] = grasp_summary(rows)
            tables[name]["train_seconds"] = train_seconds
            rollouts[name] = [str(f) for f in folders]
    for name, table in tables.items():
        print(format_grasp_table(f"{name}: ACT preset {TASK}, {args.demos} demos (seed {args.demo_seed}), scene sets "
                                 f"{args.scene_seeds} x {args.episodes} per condition", table))
    elapsed = time.perf_counter() - t0
    print(f"took {elapsed:.0f} s")
    evaluation = one_evaluation(evaluations)
    result = {
        "name": f"act_{TASK}_demos{args.demo_seed}{variant}_scenes{'-'.join(map(str, args.scene_seeds))}" + eval_suffix(evaluation),
        "kind": "pick_and_pour_act", "task": TASK, "preset": TASK,
        **stamp("benchmarks/bench_pick_and_pour_act.py", argv, load_before),
        "demo_seed": args.demo_seed, "demos": len(demos), "demo_successes": sum(bool(e.get("success")) for e in demos),
        **variant_fields(args), **evaluation, "placement_mm": placement_mm(TASK),
        "scene_seeds": args.scene_seeds, "episodes_per_condition": args.episodes,
        "evaluation": f"recorded rollouts: miccheck eval act -> miccheck rollout --sim {TASK} (RecordingSession)",
        "seconds": round(elapsed, 1), "commands": log, "arms": tables, "rollouts": rollouts,
    }
    write_result(args.results, f"{result['name']}{'_' + args.only if args.only else ''}.json", result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
