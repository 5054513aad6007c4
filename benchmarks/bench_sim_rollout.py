"""How much faster than real time a simulated sound-sorting episode runs through the recording session.

    python benchmarks/bench_sim_rollout.py [--episodes 4] [--seed 0]

The rig's clock advances with the simulation (``recorders/sim/sound_sorting/rig.py``), so an episode takes
as long as the computer needs to step, render, encode and write it. Two paths are timed, each in this
process, with wall-clock and CPU time:

* demonstrations: ``record_demonstrations`` (the scripted expert through ``RecordingSession``; what
  ``miccheck record OUT --sim sound-sorting`` runs);
* rollouts: ``run_sound_sorting`` with the listening expert as the action source (what ``miccheck rollout
  --sim sound-sorting`` runs, less the policy: a trained policy's inference comes on top, see
  ``benchmarks/bench_act_latency.py``).

The real-time factor is simulated seconds / wall seconds; the issue's target is >= 5x. Writes
``benchmarks/results/sim_rollout_speed.json`` (command, seeds, commit, date, machine, load average).
Run it alone: other busy processes on 2 cores slow it.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks.provenance import stamp, write_result  # noqa: E402


def _timed(fn) -> tuple[list, float, float]:
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w, time.process_time() - c


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=4, help="episodes per path (rollouts: half per condition)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results")
    args = ap.parse_args(argv)

    from miccheck_data import Dataset
    from recorders.sim.sound_sorting import SIMULATOR_VERSION
    from recorders.sim.sound_sorting.rig import ExpertSource, SoundSortingRig, record_demonstrations, rollout_plans

    load_before = os.getloadavg()
    print(f"load average before: {load_before}", flush=True)
    paths = {}
    with tempfile.TemporaryDirectory() as tmp:
        demos, wall, cpu = _timed(lambda: record_demonstrations(Dataset.create(Path(tmp) / "demos"),
                                                                 episodes=args.episodes, seed=args.seed, status=False))
        paths["demonstrations"] = (sum(r.duration_s for r in demos), wall, cpu, len(demos))

        def rollouts():
            rig = SoundSortingRig(seed=args.seed + 1)
            ds = Dataset.create(Path(tmp) / "rollouts")
            with rig.session(ds, ExpertSource(rig, decision="audio"), status=False) as s:
                return s.record(rollout_plans(episodes_per_condition=max(1, args.episodes // 2), seed=args.seed + 1),
                                reset_seconds=0)
        ros, wall, cpu = _timed(rollouts)
        paths["rollouts"] = (sum(r.duration_s for r in ros), wall, cpu, len(ros))
    figures = {}
    for name, (sim_s, wall, cpu, n) in paths.items():
        figures[name] = {"episodes": n, "simulated_s": round(sim_s, 2), "wall_s": round(wall, 2),
                         "cpu_s": round(cpu, 2), "realtime_factor_wall": round(sim_s / wall, 2),
                         "realtime_factor_cpu": round(sim_s / cpu, 2)}
        print(f"{name:<15s} {n} episodes, {sim_s:.1f} s simulated in {wall:.1f} s wall ({sim_s / wall:.1f}x real "
              f"time), {cpu:.1f} s CPU ({sim_s / cpu:.1f}x)")
    result = {
        "name": "sim_rollout_speed", "kind": "sim_speed",
        **stamp("benchmarks/bench_sim_rollout.py", argv, load_before),
        "seeds": [args.seed, args.seed + 1], "simulator_version": SIMULATOR_VERSION,
        "target_realtime_factor": 5.0, "figures": figures,
    }
    write_result(args.results, "sim_rollout_speed.json", result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
