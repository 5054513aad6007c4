"""The simulated sound-sorting task measured with its scripted experts (no training): how well the screw can
be heard in the harder world (simulator 2), and that the controls work.

    python benchmarks/bench_sound_sorting_sim.py [--scenes 20] [--seed 1000] [--margin-scenes 40]

Every arm is recorded closed loop through the recording session (what ``miccheck rollout --sim
sound-sorting`` records), scene i of both conditions from seed ``(seed, i)``, and scored by
``miccheck_data.rollouts.success_table`` (Wilson 95% intervals):

* ``listening``: the expert that decides from the rattle it heard during the shake
  (``ExpertSource(decision="audio")``, threshold ``ScriptedExpert.audio_threshold`` chosen on scenes
  (500, 0..39), never on these);
* ``listening_swapped``: the same with the other condition's audio fed (``--swap-audio``): its decisions
  should follow the fed audio (follow rate);
* ``informed``: the expert that knows the condition (the demonstrator): the task's ceiling, grasp and
  carry included;
* ``not_listening``: always the right bin (a policy that does not listen): at most one success per
  scene pair (the vision ceiling).

The audio margin, on scenes (seed, 0..margin_scenes-1) run straight on the simulator up to the decision
(nothing rendered): per condition the listening expert's score (mean rattle-band power during the shake),
the accuracy of its threshold, the ROC AUC has-screw vs no-screw, and per scene the has-screw score over
the no-screw score. Writes ``benchmarks/results/sound_sorting_sim_experts.json`` (command, seeds,
commit, date, machine, load average, time taken). Run it alone: other busy processes on 2 cores slow it
(the figures do not change).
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
    from recorders.sim.sound_sorting.rig import ExpertSource, SoundSortingRig, rollout_plans

    rig = SoundSortingRig(seed=seed, swap_audio=swap)
    ds = Dataset.create(root)
    with rig.session(ds, ExpertSource(rig, decision=decision), status=False) as s:
        s.record(rollout_plans(episodes_per_condition=scenes, seed=seed), reset_seconds=0)
    return Dataset.open(root)


def _scores(seed: int, scenes: int) -> tuple[np.ndarray, np.ndarray, float]:
    """The listening expert's score on scenes (seed, 0..scenes-1) of both conditions, run up to its
    decision: (scores with the screw, without, the threshold)."""
    from recorders.sim.sound_sorting import ScriptedExpert, SoundSortingSim

    out: dict[bool, list[float]] = {True: [], False: []}
    threshold = None
    for i in range(scenes):
        for has_screw in (True, False):
            sim = SoundSortingSim((seed, i), has_screw)
            obs = sim.reset()
            expert = ScriptedExpert(sim, np.random.default_rng([seed, i, 1]), decision="audio")
            threshold = expert.audio_threshold
            while expert.chosen is None:
                obs = sim.step(expert(obs), render=False)
            out[has_screw].append(expert.audio_score)
    return np.array(out[True]), np.array(out[False]), float(threshold)


def _margin(screw: np.ndarray, none: np.ndarray, threshold: float, seed: int) -> dict:
    q = lambda x: [float(f"{v:.4g}") for v in np.percentile(x, [10, 50, 90])]  # noqa: E731
    ratio = screw / np.maximum(none, 1e-30)
    right = int(np.sum(screw > threshold) + np.sum(none <= threshold))
    return {"scene_seeds": [seed, list(range(len(screw)))], "threshold": threshold,
            "units": "mean rattle-band power during the shake (ScriptedExpert.audio_score)",
            "has_screw_p10_p50_p90": q(screw), "no_screw_p10_p50_p90": q(none),
            "has_screw_min": float(f"{screw.min():.4g}"), "no_screw_max": float(f"{none.max():.4g}"),
            "accuracy": round(right / (2 * len(screw)), 4), "right": right, "decisions": 2 * len(screw),
            "roc_auc": round(float(np.mean(screw[:, None] > none[None, :]) + 0.5 * np.mean(screw[:, None] == none[None, :])), 4),
            "per_scene_ratio_p10_p50_p90": q(ratio), "scenes_screw_louder": int(np.sum(ratio > 1))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", type=int, default=20, help="scenes per condition, recorded arms")
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--margin-scenes", type=int, default=40, help="scenes per condition for the audio margin")
    ap.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results")
    args = ap.parse_args(argv)

    from miccheck_data.rollouts import wilson
    from recorders.sim.sound_sorting import SIMULATOR_VERSION

    load_before = os.getloadavg()
    print(f"load average before: {load_before}", flush=True)
    t_all = time.perf_counter()
    screw, none, threshold = _scores(args.seed, args.margin_scenes)
    margin = _margin(screw, none, threshold, args.seed)
    margin["ci95"] = list(wilson(margin["right"], margin["decisions"]))
    print(f"audio margin ({time.perf_counter() - t_all:.0f} s): {json.dumps(margin)}", flush=True)
    arms = measure_arms(lambda root, decision, swap: _record(root, seed=args.seed, scenes=args.scenes,
                                                             decision=decision, swap=swap))
    write_result(args.results, name="sound_sorting_sim_experts", task="sound-sorting",
                 script="benchmarks/bench_sound_sorting_sim.py", argv=argv,
                 seeds={"scenes": [args.seed, list(range(args.scenes))], "threshold_chosen_on": [500, list(range(40))],
                        "expert_variation": "rng([seed, scene, 1])"},
                 simulator_version=SIMULATOR_VERSION, load_before=load_before, started=t_all, arms=arms, margin=margin)
    return 0


if __name__ == "__main__":
    sys.exit(main())
