"""The simulated material-sorting task measured with its scripted experts (no training): how well the drag
sound can be heard, and that the controls work.

    python benchmarks/bench_material_sorting_sim.py [--scenes 20] [--seed 1000]

Every arm is recorded closed loop through the recording session (what ``miccheck rollout --sim
material-sorting`` records), scene i of both conditions from seed ``(seed, i)``, and scored by
``miccheck_data.rollouts.success_table`` (Wilson 95% intervals):

* ``listening``: the expert that decides from the tonality of what the mic heard while the pad slid
  (``PadExpert(decision="audio")``, threshold chosen on scenes (500, 0..39), never on these);
* ``listening_swapped``: the same with the other condition's audio fed (``--swap-audio``): its decisions
  should follow the fed audio (follow rate);
* ``informed``: the expert that knows the face (the demonstrator): the task's ceiling, grasp and carry
  included;
* ``not_listening``: always the right bin (a policy that does not listen): at most one success per
  scene pair (the vision ceiling).

The audio margin: per condition the listening expert's tonality scores (from its ``decision`` events),
the ROC AUC film vs paper, and per scene the film score minus the paper score. Writes
``benchmarks/results/material_sorting_sim_experts.json`` (command, seeds, commit, date, machine, load
average, time taken). Run it alone: other busy processes on 2 cores slow it (the figures do not change).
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
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks.sim_experts import measure_arms, write_result  # noqa: E402


def _record(root: Path, *, seed: int, scenes: int, decision, swap: bool):
    from miccheck_data import Dataset
    from recorders.sim.material_sorting.rig import MaterialSortingRig, PadExpertSource, rollout_plans

    rig = MaterialSortingRig(seed=seed, swap_audio=swap)
    ds = Dataset.create(root)
    with rig.session(ds, PadExpertSource(rig, decision=decision), status=False) as s:
        s.record(rollout_plans(episodes_per_condition=scenes, seed=seed), reset_seconds=0)
    return Dataset.open(root)


def _scores(ds) -> dict[str, dict[str, float]]:
    """condition -> scene -> the listening expert's tonality score (its decision event)."""
    out: dict[str, dict[str, float]] = {}
    for i in range(len(ds)):
        ep = ds.reader(i)
        [d] = [e.data for e in ep.events("decision")]
        out.setdefault(ep.labels["condition"], {})[ep.labels["scene"]] = float(d["tonality"])
    return out


def _margin(scores: dict[str, dict[str, float]], threshold: float) -> dict:
    film, paper = scores["film"], scores["paper"]
    f, p = np.array(list(film.values())), np.array(list(paper.values()))
    diff = np.array([film[s] - paper[s] for s in film if s in paper])
    q = lambda x: [round(float(v), 3) for v in np.percentile(x, [10, 50, 90])]  # noqa: E731
    return {"threshold": threshold, "units": "ln power (listen.tonality)",
            "film_p10_p50_p90": q(f), "paper_p10_p50_p90": q(p),
            "film_min": round(float(f.min()), 3), "paper_max": round(float(p.max()), 3),
            "roc_auc": round(float(np.mean(f[:, None] > p[None, :]) + 0.5 * np.mean(f[:, None] == p[None, :])), 4),
            "per_scene_film_minus_paper_p10_p50_p90": q(diff),
            "scenes_film_above_paper": int(np.sum(diff > 0)), "scenes": int(len(diff))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", type=int, default=20, help="scenes per condition")
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results")
    args = ap.parse_args(argv)

    from recorders.sim.material_sorting import SIMULATOR_VERSION
    from recorders.sim.material_sorting.expert import TONALITY_THRESHOLD

    load_before = os.getloadavg()
    print(f"load average before: {load_before}", flush=True)
    t_all = time.perf_counter()
    margin = {}

    def keep(name, ds):
        if name == "listening":
            margin.update(_margin(_scores(ds), TONALITY_THRESHOLD))

    arms = measure_arms(lambda root, decision, swap: _record(root, seed=args.seed, scenes=args.scenes,
                                                             decision=decision, swap=swap), keep=keep)
    print(f"audio margin: {json.dumps(margin)}")
    write_result(args.results, name="material_sorting_sim_experts", task="material-sorting",
                 script="benchmarks/bench_material_sorting_sim.py", argv=argv,
                 seeds={"scenes": [args.seed, list(range(args.scenes))], "threshold_chosen_on": [500, list(range(40))],
                        "expert_variation": "rng([seed, scene, 1])"},
                 simulator_version=SIMULATOR_VERSION, load_before=load_before, started=t_all, arms=arms, margin=margin)
    return 0


if __name__ == "__main__":
    sys.exit(main())
