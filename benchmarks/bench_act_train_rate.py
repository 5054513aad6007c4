"""ACT training rate of `miccheck train act` next to the ablation benchmark's training path, each in a
fresh process (the OpenMP wait policy is chosen per process, before torch loads), on the same demos.

    python benchmarks/bench_act_train_rate.py [--steps 300] [--preset small] [--out runs/train_rate]

Also runs the CLI under OMP_WAIT_POLICY=PASSIVE, the policy every other subcommand uses, to show what
choosing it per subcommand is worth. Prints steps/s per row (from each run's train_result.json).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

BENCH_PATH = """
import sys
from miccheck_data.openmp import set_openmp_wait_policy
set_openmp_wait_policy(None)  # as benchmarks/bench_act_ablation.py does
from miccheck_models.act.train import ACTTrainConfig, train_act
train_act(sys.argv[1], sys.argv[2], ACTTrainConfig.from_preset(sys.argv[3], steps=int(sys.argv[4])), progress=False)
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--preset", default="small")
    ap.add_argument("--out", type=Path, default=Path("runs/train_rate"))
    args = ap.parse_args()
    from miccheck_data import Dataset
    from recorders.sim.sound_sorting import write_demonstrations

    demos = args.out / "demos"
    if not Dataset.is_dataset(demos):
        write_demonstrations(demos, episodes=4, seed=0)
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    cli = [sys.executable, "-m", "miccheck_data.cli", "train", "act", "--dataset", str(demos), "--preset", args.preset,
           "--steps", str(args.steps), "--out"]
    rows = [("miccheck train act", cli + [str(args.out / "cli")], env),
            ("benchmark path", [sys.executable, "-c", BENCH_PATH, str(demos), str(args.out / "bench"), args.preset,
                                str(args.steps)], env),
            ("miccheck train act, PASSIVE", cli + [str(args.out / "passive")], {**env, "OMP_WAIT_POLICY": "PASSIVE"})]
    print(f"{'entry':<30s} {'steps/s':>8s}")
    for name, cmd, run_env in rows:
        subprocess.run(cmd, env=run_env, check=True, stdout=subprocess.DEVNULL)
        run = Path(cmd[-1] if name != "benchmark path" else cmd[-3])
        rate = json.loads((run / "train_result.json").read_text())["steps_per_s"]
        print(f"{name:<30s} {rate:8.2f}", flush=True)


if __name__ == "__main__":
    main()
