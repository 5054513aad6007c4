"""The simulated pick-and-pour task's scripted arms: a listening grasp against the best deaf fixed grasp.

    python benchmarks/bench_pick_and_pour_sim.py [--scenes 20] [--seed 2000] [--select-seed 2100]

Both arms are ``recorders.sim.pick_and_pour.expert.PourExpert`` with the same gesture on the same scenes
(scene i from seed ``(seed, i)``, under both caps, soft and stiff; the expert's variation from
``rng([seed, i, 1])``); only how they close differs:

* **listening** (``closing="listen"``): closes slowly until the pad's press noise says the grip is firm,
  from the microphone's samples as a policy hears them;
* **fixed** (``closing="fixed"``): closes to one jaw setpoint for every cap, what vision can do (the camera
  does not resolve the cap's size or stiffness). The setpoint is the best of a sweep (``--widths``) on
  *other* scenes (``--select-seed``), then measured on the test scenes; the sweep on the test scenes is
  reported too (its best is an upper bound for any fixed grasp there).

It runs the simulator directly (no rendering; the fixed arm without the microphone, which it does not use:
physics never depends on the audio). Prints and writes ``benchmarks/results/pick_and_pour_sim_experts.json``
(command, seeds, commit, date, machine, load average, time taken): success per condition and overall with
Wilson 95% intervals, outcomes, and per arm how far it closed, how hard it held and where it slipped
(``recorders.sim.pick_and_pour.grasp_table``).
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks.provenance import stamp, write_result  # noqa: E402


def run_arm(seed: int, scenes: int, **expert) -> tuple[list[dict], list[str]]:
    """Summaries (``PickAndPourSim.summary()``) of every scene under both conditions, and their conditions."""
    from recorders.sim.pick_and_pour.env import PickAndPourSim
    from recorders.sim.pick_and_pour.expert import run_expert
    from recorders.sim.pick_and_pour.world import CONDITIONS

    listen = expert.get("closing", "listen") == "listen"
    out, conds = [], []
    for i in range(scenes):
        for cond in CONDITIONS:
            r = run_expert(PickAndPourSim((seed, i), cond, audio=listen), np.random.default_rng([seed, i, 1]), **expert)
            out.append({k: v for k, v in r.items() if k not in ("events", "images", "expert")})
            conds.append(cond)
    return out, conds


def sweep(seed: int, scenes: int, widths: list[float]) -> dict[float, int]:
    return {w: sum(s["success"] for s in run_arm(seed, scenes, closing="fixed", fixed_width_mm=w)[0]) for w in widths}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", type=int, default=20, help="test scenes (each under both caps)")
    ap.add_argument("--seed", type=int, default=2000, help="test scenes: (seed, i)")
    ap.add_argument("--select-seed", type=int, default=2100, help="scenes the fixed setpoint is chosen on")
    ap.add_argument("--widths", default="26:34:0.5", help="fixed jaw setpoints swept, mm: START:STOP:STEP")
    ap.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results")
    args = ap.parse_args(argv)

    from recorders.sim.pick_and_pour.grasp_table import format_grasp_table, grasp_summary, rows_from_summaries

    a, b, s = (float(x) for x in args.widths.split(":"))
    widths = [round(float(w), 3) for w in np.arange(a, b + 1e-9, s)]
    load_before = os.getloadavg()
    print(f"load average before: {load_before}", flush=True)
    t0 = time.perf_counter()
    timings = {}
    t = time.perf_counter()
    selection = sweep(args.select_seed, args.scenes, widths)
    best = max(widths, key=lambda w: (selection[w], -abs(w - np.median(widths))))
    timings["select_fixed_s"] = round(time.perf_counter() - t, 1)
    print(f"fixed setpoint chosen on scenes ({args.select_seed}, 0..{args.scenes - 1}): {best} mm "
          f"({selection[best]}/{2 * args.scenes})", flush=True)
    t = time.perf_counter()
    listening = run_arm(args.seed, args.scenes, closing="listen")
    timings["listening_s"] = round(time.perf_counter() - t, 1)
    t = time.perf_counter()
    fixed = run_arm(args.seed, args.scenes, closing="fixed", fixed_width_mm=best)
    test_sweep = sweep(args.seed, args.scenes, widths)
    timings["fixed_and_test_sweep_s"] = round(time.perf_counter() - t, 1)
    arms = {"listening": grasp_summary(rows_from_summaries(*listening)),
            f"fixed_{best:g}mm": grasp_summary(rows_from_summaries(*fixed))}
    for name, table in arms.items():
        print(format_grasp_table(f"{name} (scenes ({args.seed}, 0..{args.scenes - 1}))", table))
    n = 2 * args.scenes
    best_test = max(test_sweep.values())
    print("fixed setpoint sweep, successes of " + str(n) + " (selection scenes / test scenes): "
          + ", ".join(f"{w:g}: {selection[w]}/{test_sweep[w]}" for w in widths))
    elapsed = time.perf_counter() - t0
    print(f"took {elapsed:.0f} s")
    from miccheck_data.rollouts import wilson

    result = {
        "name": "pick_and_pour_sim_experts", "kind": "pick_and_pour_experts",
        **stamp("benchmarks/bench_pick_and_pour_sim.py", argv, load_before),
        "seeds": {"test_scenes": args.seed, "select_scenes": args.select_seed, "expert_variation": "rng([seed, i, 1])"},
        "scenes": args.scenes, "seconds": round(elapsed, 1),
        "timings": timings, "fixed_width_mm": best, "arms": arms,
        "fixed_sweep": {"widths_mm": widths, "selection_successes": [selection[w] for w in widths],
                        "test_successes": [test_sweep[w] for w in widths], "episodes": n,
                        "best_on_test": {"successes": best_test, "rate": round(best_test / n, 4),
                                         "ci95": list(wilson(best_test, n)),
                                         "widths_mm": [w for w in widths if test_sweep[w] == best_test]}},
        "details": {"listening": listening[0], "fixed": fixed[0], "conditions": listening[1]},
    }
    write_result(args.results, "pick_and_pour_sim_experts.json", result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
