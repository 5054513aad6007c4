"""The paper's audio ablation on a simulated task: ACT vision+audio vs vision-only, trained on the same
demonstrations, evaluated closed loop as recorded rollouts on unseen scenes, with the swapped-audio control.

    python benchmarks/bench_sim_act.py --task material-sorting|unplugging|sound-sorting|pick-and-pour
        [--work runs/TASK] [--demo-seed 0] [--demos 20] [--scene-seed 6000] [--episodes 15]
        [--only audio|vision] [--no-swap-control] [--steps N] [--image-shift PX] [--paired-scenes] [--successes-only]
        [--spread-scenes] [--audio-window S] [--audio-tokens N] [--temporal-ensemble COEFF]

Every step is the command a user runs (each printed with its time):

    miccheck synth TASK DATA --episodes 20 --seed DEMO_SEED [--paired-scenes] [--successes-only] [--spread-scenes]
                                                         (the paper's protocol: 10 per condition)
    miccheck train act --dataset DATA --out RUN --preset TASK [--no-audio] [--image-shift PX]
    miccheck eval act RUN --sim TASK --episodes N --seed S [--swap-audio]

The default, 15 scenes x 2 conditions = 30 rollouts per arm on scene seed 6000 (the test scenes: never used
to choose a preset or a setting; scene seed 4000 is the validation set they are chosen on), matches the
issue's 30 episodes per arm. Per arm: success per condition and overall with Wilson
95% intervals, failure classes counted apart, scene pairs (for a task with bins, the vision ceiling: one
success per pair; for material sorting, how many rollouts slid the pad pressed as the demonstrations do,
``recorders.sim.material_sorting.slides``), and for the audio arm the swapped-audio rollouts (each scene heard under the other
condition: for a task with bins, how many decisions follow the fed audio). A run or an evaluation already in
--work is reused, not repeated. Writes ``benchmarks/results/act_<task>_demos<D>_scene<S>[_<arm>].json``
(command, seeds, commit, date, machine, threads, load average, every command's time). pick-and-pour has its
own benchmark with the grasp table (``bench_pick_and_pour_act.py``). ACT training takes 25+ min per arm on
a 2-core CPU.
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
from benchmarks.sim_demos import (add_variant_arguments, audio_window, demo_suffix, eval_flags, eval_suffix,  # noqa: E402
                                  one_evaluation, placement_mm, run_evaluation, synth_flags, train_flags,
                                  variant_fields, variant_suffix)



def main(argv=None) -> int:
    from recorders.sim.tasks import TASKS
    from recorders.sim.tasks import task as sim_task

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", required=True, choices=sorted(TASKS))
    ap.add_argument("--work", type=Path, help="default: runs/TASK")
    ap.add_argument("--demo-seed", type=int, default=0)
    ap.add_argument("--demos", type=int, default=20)
    ap.add_argument("--scene-seed", type=int, default=6000)
    ap.add_argument("--episodes", type=int, default=15, help="evaluation scenes per condition")
    ap.add_argument("--only", choices=("audio", "vision"), help="train and evaluate one arm")
    ap.add_argument("--no-swap-control", action="store_true", help="skip the swapped-audio rollouts")
    add_variant_arguments(ap)
    ap.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results")
    args = ap.parse_args(argv)
    if args.spread_scenes and not sim_task(args.task).spread:
        ap.error(f"--spread-scenes: {args.task} has no spread scenes")

    from miccheck_data import Dataset
    from miccheck_data.rollouts import format_table, success_table

    task = args.task
    work = args.work or ROOT / "runs" / task
    load_before = os.getloadavg()
    print(f"load average before: {load_before}", flush=True)
    t0 = time.perf_counter()
    log: list[dict] = []
    data = work / f"demos{args.demo_seed}_n{args.demos}{demo_suffix(args)}"
    if not (data / "manifest.json").exists():
        run([*MICCHECK, "synth", task, str(data), "--episodes", str(args.demos), "--seed", str(args.demo_seed),
             *synth_flags(args)], log)
    demos = Dataset.open(data).entries
    variant = variant_suffix(args)
    arms = {"vision+audio": ("audio", []), "vision": ("vision", ["--no-audio"])}
    tables, evaluations = {}, {}
    for arm, (key, flag) in arms.items():
        if args.only and args.only != key:
            continue
        run_dir = work / f"act_{key}_demos{args.demo_seed}{variant}"
        if not (run_dir / "train_result.json").exists():
            resume = ["--resume"] if (run_dir / "checkpoint.pt").exists() else []
            run([*MICCHECK, "train", "act", "--dataset", str(data), "--out", str(run_dir), "--preset", task,
                 *flag, *train_flags(args), *resume], log)
        train = json.loads((run_dir / "train_result.json").read_text())
        evaluation = evaluations[arm] = run_evaluation(args, run_dir)
        for swap in ([False, True] if key == "audio" and not args.no_swap_control else [False]):
            out = run_dir / (f"eval_{task}_seed{args.scene_seed}{eval_suffix(evaluation)}" + ("_swapped_audio" if swap else ""))
            if not (out / f"eval_{task.replace('-', '_')}.json").exists():
                run([*MICCHECK, "eval", "act", str(run_dir), "--sim", task, "--episodes", str(args.episodes),
                     "--seed", str(args.scene_seed), "--out", str(out), "--no-video",
                     *(["--swap-audio"] if swap else []),
                     *eval_flags(args)], log)
            table = success_table(out / "rollouts")
            table.pop("details")
            if task == "material-sorting":  # did the policy make the sound it sorts by?
                from recorders.sim.material_sorting.slides import slide_summary

                table["slides"] = slide_summary(out / "rollouts")
            table["train_seconds"] = train.get("seconds")
            table["audio_window"] = audio_window(run_dir)
            tables[arm + (" (swapped audio)" if swap else "")] = table
    for name, table in tables.items():
        print(f"{name}: ACT preset {task}, {len(demos)} demos (seed {args.demo_seed}), scene seed {args.scene_seed}")
        print(format_table(table))
    elapsed = time.perf_counter() - t0
    print(f"took {elapsed:.0f} s")
    evaluation = one_evaluation(evaluations)
    result = {
        "name": f"act_{task}_demos{args.demo_seed}{variant}_scene{args.scene_seed}" + eval_suffix(evaluation),
        "kind": "sim_act", "task": task, "preset": task, **stamp("benchmarks/bench_sim_act.py", argv, load_before),
        "demo_seed": args.demo_seed, "demos": len(demos), "demo_successes": sum(bool(e.get("success")) for e in demos),
        **variant_fields(args), **evaluation, "placement_mm": placement_mm(task),
        "scene_seeds": [args.scene_seed], "episodes_per_condition": args.episodes,
        "evaluation": f"recorded rollouts: miccheck eval act -> miccheck rollout --sim {task} (RecordingSession)",
        "threads": os.environ.get("OMP_NUM_THREADS", "torch default"),
        "seconds": round(elapsed, 1), "commands": log, "arms": tables,
    }
    write_result(args.results, f"{result['name']}{'_' + args.only if args.only else ''}.json", result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
