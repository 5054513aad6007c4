"""The paper's ablation in simulation: ACT vision+audio vs vision-only on the same 20 sound-sorting
demonstrations (10 per condition), both evaluated closed-loop. Prints the table and the time taken.

    python benchmarks/bench_act_ablation.py [--preset sound-sorting] [--episodes 10] [--out runs/ablation]

The recipe is the preset's (``miccheck_models/act/presets.py``; default ``sound-sorting``, the
configuration of the reported table): every training flag left out is the preset's value, resolved by
``ACTTrainConfig.from_preset`` exactly as ``miccheck train act --preset NAME`` resolves it. Each run is
evaluated executing the preset's actions per chunk and whole chunks, each on three sets of unseen
scenes (seeds 1000, 2000, 3000; one set of 10 + 10 episodes swings by +-0.15, so rows pool the three).
Every evaluation is `miccheck eval act`'s: the rollouts are recorded through the recording session into
``<run>/eval_k<K>_seed<S>/rollouts`` (open them like any recording) and the table is computed from them.
`--eval-only` evaluates the runs already in --out; an evaluation already recorded there is read back, not
repeated (remove its folder to record it again).
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from miccheck_data.openmp import set_openmp_wait_policy


def parse_args(argv=None) -> argparse.Namespace:
    from miccheck_models.act.presets import PRESETS

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("runs/ablation"))
    ap.add_argument("--preset", choices=tuple(PRESETS), default="sound-sorting")
    ap.add_argument("--demos", type=int, default=20)
    ap.add_argument("--episodes", type=int, default=10, help="evaluation episodes per condition")
    ap.add_argument("--seed", type=int, default=0)
    g = ap.add_argument_group("preset overrides (default: the preset's value)")
    g.add_argument("--steps", type=int)
    g.add_argument("--batch-size", type=int)
    g.add_argument("--audio-window", type=float, help="seconds of audio per observation")
    g.add_argument("--audio-tokens", type=int, help="tokens the audio window is split into")
    g.add_argument("--oversample-motion", type=float, help="see ACTTrainConfig.oversample_motion")
    x = ap.add_argument_group("experiments no preset uses")
    x.add_argument("--state-velocity", action="store_true", help="joint velocities in the state")
    x.add_argument("--paired-scenes", action="store_true",
                   help="demonstrate each scene once per condition (write_demonstrations(paired=True))")
    x.add_argument("--image-shift", type=int, default=0, help="see ACTTrainConfig.image_shift_px")
    ap.add_argument("--temporal-ensemble", type=float, default=None, help="evaluate with ACT temporal ensembling")
    ap.add_argument("--n-action-steps", type=int, nargs="+", default=None,
                    help="evaluate each trained policy executing this many actions per chunk (several: one row "
                         "each; default: the preset's and whole chunks)")
    ap.add_argument("--only", choices=("audio", "vision"), help="train and evaluate one arm of the ablation")
    ap.add_argument("--eval-seeds", type=int, nargs="+", default=[1000, 2000, 3000],
                    help="scene sets for the closed-loop evaluation (each: --episodes per condition); rows pool them")
    ap.add_argument("--eval-only", action="store_true", help="evaluate the runs already in --out, do not train")
    return ap.parse_args(argv)


def train_config(args: argparse.Namespace, use_audio: bool):
    """The ``ACTTrainConfig`` of one arm: the preset plus the flags given."""
    from miccheck_models.act.train import ACTTrainConfig

    return ACTTrainConfig.from_preset(args.preset, steps=args.steps, batch_size=args.batch_size,
                                      audio_window_s=args.audio_window, audio_tokens=args.audio_tokens,
                                      oversample_motion=args.oversample_motion, use_audio=use_audio,
                                      seed=args.seed, state_velocity=args.state_velocity,
                                      image_shift_px=args.image_shift)


def evaluate(run: Path, args: argparse.Namespace, k: int, seed: int) -> dict:
    """``eval_sound_sorting.json`` of one scene set, recorded now or read back from an earlier recording."""
    from miccheck_models.act.evaluate import evaluate_act_sim

    out = run / f"eval_k{k}_seed{seed}"
    done = out / "eval_sound_sorting.json"
    if done.exists() and "table" in (saved := json.loads(done.read_text())):
        return saved
    return evaluate_act_sim(run, episodes_per_condition=args.episodes, seed=seed, temporal_ensemble=args.temporal_ensemble,
                            n_action_steps=k, out=out, save_frames=seed == args.eval_seeds[0])


def main() -> None:
    set_openmp_wait_policy(None)  # before torch loads: training has the cores (2x faster than passive)
    args = parse_args()
    from miccheck_data import Dataset
    from miccheck_models.act.train import train_act
    from recorders.sim.sound_sorting import write_demonstrations

    data = args.out / "demos"
    if not Dataset.is_dataset(data):
        write_demonstrations(data, episodes=args.demos, seed=args.seed, paired=args.paired_scenes)
    rows = []
    arms = {"audio": [True], "vision": [False], None: [True, False]}[args.only]
    for use_audio in arms:
        name = "vision+audio" if use_audio else "vision only"
        run = args.out / ("act_audio" if use_audio else "act_vision")
        tc = train_config(args, use_audio).resolved()
        if args.eval_only:
            tr = json.loads((run / "train_result.json").read_text())
        else:
            tr = train_act(data, run, tc)
        chunk = json.loads((run / "config.json").read_text())["act"]["chunk_size"]
        for k in args.n_action_steps or sorted({tc.n_action_steps or chunk, chunk}):
            t1 = time.perf_counter()
            evs = [evaluate(run, args, k, seed) for seed in args.eval_seeds]
            t2 = time.perf_counter()
            pooled = {c: sum(e["success_rate"][c] for e in evs) / len(evs) for c in ("has_screw", "no_screw")}
            rows.append({"input": name, "n_action_steps": evs[0]["n_action_steps"], **pooled,
                         "overall": sum(pooled.values()) / 2,
                         "per_seed": {s: e["success_rate"] for s, e in zip(args.eval_seeds, evs)},
                         "grasp_misses": sum(not d["grasped"] for e in evs for d in e["details"]),
                         "train_s": round(tr["seconds"]), "eval_s": round(t2 - t1), "final_loss": tr["final_loss"]})
            print(json.dumps(rows[-1]), flush=True)
    print(f"\nsound sorting, ACT preset {tc.preset}, {args.demos} demos, {tc.steps} steps, audio window "
          f"{tc.audio_window_s} s in {tc.audio_tokens} token(s), oversampling {tc.oversample_motion}, "
          f"state velocity {tc.state_velocity}, temporal ensembling {args.temporal_ensemble}, "
          f"{args.episodes} closed-loop episodes per condition in each of {len(args.eval_seeds)} scene sets "
          f"({args.eval_seeds}), pooled; missed = episodes that never held the cap")
    print(f"{'input':<14s} {'steps/chunk':>11s} {'has_screw':>9s} {'no_screw':>9s} {'overall':>8s} {'missed':>6s} "
          f"{'train s':>8s} {'eval s':>7s}")
    for r in rows:
        print(f"{r['input']:<14s} {r['n_action_steps']:11d} {r['has_screw']:9.2f} {r['no_screw']:9.2f} "
              f"{r['overall']:8.2f} {r['grasp_misses']:6d} {r['train_s']:8d} {r['eval_s']:7d}")
    (args.out / "ablation.json").write_text(json.dumps({"args": {k: str(v) for k, v in vars(args).items()},
                                                        "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
