"""The simulated unplugging task's reference pullers: does listening matter, and can a fixed pull do without it?

    python benchmarks/bench_unplugging_sim.py [--scenes 20] [--seed 2000]

On scenes ``(seed, 0..scenes-1)`` of both conditions (tight, loose) it runs, straight on
``UnpluggingSim`` (no recording session, no rendering: the expert hears the same per-step samples the
rig's microphone would hand it):

* **listening**: the scripted expert that stops pulling at the first click it hears (``mode="listen"``,
  the demonstrator);
* **informed**: the same expert told the moment the plug came free (privileged; what a perfect ear
  would reach, so the gap to it is what the listening expert mishears);
* **fixed T**: the same gesture, but the pull stops after T seconds whatever it hears, for T on a grid
  (``--grid``). It does not listen, so these run with the microphone at 8 kHz (the mechanics do not
  depend on the audio; it saves time). The **best fixed** T is chosen on the very scenes it is scored
  on (optimistic for it); **best fixed per condition** picks one T for each condition (a puller that is
  told how tight the socket is, which the camera does not show).

Rates are successes / episodes with Wilson 95% intervals (``miccheck_data.rollouts.wilson``), overall
and per condition, with the failure classes (gave_up, yanked, ...). Writes
``benchmarks/results/unplugging_sim_experts.json`` (command, seeds, commit, date, machine, load average).
"""
from __future__ import annotations

import argparse
import collections
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks.provenance import stamp, write_result  # noqa: E402


def _arm(rows: list[dict]) -> dict:
    from miccheck_data.rollouts import wilson

    def counts(rs):
        k, n = sum(r["success"] for r in rs), len(rs)
        return {"episodes": n, "successes": k, "success_rate": round(k / n, 4) if n else None,
                "ci95": list(wilson(k, n)),
                "failures": dict(sorted(collections.Counter(r["failure"] for r in rs if r["failure"]).items()))}
    return {"overall": counts(rows), "conditions": {c: counts([r for r in rows if r["condition"] == c])
                                                   for c in dict.fromkeys(r["condition"] for r in rows)}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", type=int, default=20, help="scenes per condition")
    ap.add_argument("--seed", type=int, default=2000)
    ap.add_argument("--grid", type=float, nargs="+", default=[0.5 + 0.25 * i for i in range(15)],
                    help="pull durations (s) of the fixed pullers")
    ap.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results")
    args = ap.parse_args(argv)

    import numpy as np

    from recorders.sim.unplugging import CONDITIONS, PULL_SPEED, SIMULATOR_VERSION, UnpluggingSim, scripted_demo
    from recorders.sim.unplugging.world import PAD_STIFFNESS

    load_before = os.getloadavg()
    print(f"load average before: {load_before}", flush=True)
    t_start = time.perf_counter()

    def run(mode, pull_seconds=None, audio_rate=48_000):
        rows = []
        for cond in CONDITIONS:
            for i in range(args.scenes):
                sim = UnpluggingSim((args.seed, i), cond, audio_rate=audio_rate)
                r = scripted_demo(sim, np.random.default_rng([args.seed, i, 1]), mode=mode, pull_seconds=pull_seconds)
                stop = [e["data"] for e in r["events"] if e["kind"] == "pull_stop"]
                rows.append({"condition": cond, "scene": i, "hold_n": round(sim.hold_n, 2), "success": bool(r["success"]),
                             "outcome": r["outcome"], "failure": r["failure"],
                             "pull_s": stop[0]["pull_s"] if stop else None,
                             "release_s": round(sim.hold_n / (PAD_STIFFNESS * PULL_SPEED), 3)})
        return rows

    arms, timing = {}, {}
    for name, mode in (("listening", "listen"), ("informed", "informed")):
        t = time.perf_counter()
        rows = run(mode)
        arms[name] = {**_arm(rows), "details": rows}
        timing[name] = round(time.perf_counter() - t, 1)
        o = arms[name]["overall"]
        print(f"{name:<10s} {o['success_rate']:.2f} {o['ci95']}  {o['failures']}  ({timing[name]} s)", flush=True)
    t = time.perf_counter()
    grid = {}
    for T in args.grid:
        rows = run("fixed", T, audio_rate=8000)
        grid[f"{T:g}"] = {**_arm(rows), "outcomes": [r["outcome"] for r in rows]}
        o = grid[f"{T:g}"]["overall"]
        print(f"fixed {T:4.2f} s {o['success_rate']:.2f} {o['ci95']}  {o['failures']}", flush=True)
    timing["fixed_grid"] = round(time.perf_counter() - t, 1)
    best = max(grid, key=lambda k: (grid[k]["overall"]["successes"], -float(k)))
    per_cond = {c: max(grid, key=lambda k: (grid[k]["conditions"][c]["successes"], -float(k))) for c in CONDITIONS}
    from miccheck_data.rollouts import wilson
    k = sum(grid[per_cond[c]]["conditions"][c]["successes"] for c in CONDITIONS)
    n = sum(grid[per_cond[c]]["conditions"][c]["episodes"] for c in CONDITIONS)
    summary = {
        "listening": arms["listening"]["overall"], "informed": arms["informed"]["overall"],
        "best_fixed": {"pull_s": float(best), **grid[best]["overall"], "conditions": grid[best]["conditions"]},
        "best_fixed_per_condition": {"pull_s": {c: float(per_cond[c]) for c in CONDITIONS}, "successes": k,
                                     "episodes": n, "success_rate": round(k / n, 4), "ci95": list(wilson(k, n))},
    }
    b = summary["best_fixed"]
    print(f"best fixed: {b['pull_s']} s -> {b['success_rate']:.2f} {b['ci95']} {b['failures']}; "
          f"per condition {summary['best_fixed_per_condition']['pull_s']} -> "
          f"{summary['best_fixed_per_condition']['success_rate']:.2f} {summary['best_fixed_per_condition']['ci95']}")
    result = {
        "name": "unplugging_sim_experts", "kind": "sim_experts", "task": "unplugging",
        **stamp("benchmarks/bench_unplugging_sim.py", argv, load_before),
        "seed": args.seed, "scenes": [f"({args.seed}, {i})" for i in range(args.scenes)], "per_condition": args.scenes,
        "simulator_version": SIMULATOR_VERSION,
        "seconds": {**timing, "total": round(time.perf_counter() - t_start, 1)},
        "summary": summary, "arms": arms, "fixed_grid": grid,
    }
    write_result(args.results, "unplugging_sim_experts.json", result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
