"""Reproduce an ACT preset's closed-loop figure on fresh seeds, through the commands a user runs.

    python benchmarks/reproduce_act_preset.py [--preset sound-sorting] [--demo-seed 7] [--scene-seeds 71 72]
        [--no-audio] [--audio-window 0.2 --audio-tokens 1] [--run RUN [--reuse-evals]] [--no-swap-control]

Runs, each as its own process (the user's path, no flag beyond the preset, the seeds and the study's):

    miccheck synth sound-sorting DATA --episodes 20 --seed DEMO_SEED
    miccheck train act --dataset DATA --out RUN --preset PRESET [--audio-window W --audio-tokens T]
    miccheck eval act RUN --sim sound-sorting --episodes N --seed S      (for each scene seed S: the rollouts
                                                                          recorded into RUN/eval_seedS/rollouts)
    miccheck eval act RUN ... --seed S --swap-audio                      (the audio arm's control: the same
                                                                          scenes, each hearing the other
                                                                          condition; RUN/eval_seedS_swapped_audio)

and writes ``benchmarks/results/act_<preset>[_audio<W>s<T>tok]_demos<seed>[_vision_only]_scenes<seeds>.json``:
the commands, seeds, commit, date, machine, load average before and after, training time, the audio window
and tokens trained with, and per condition the successes pooled over the scene sets with a 95% Wilson
interval, grasp misses, wrong bins (wrong decisions) and drops counted apart, chance (0.5: a policy that
grasps every cap and picks a bin at random) beside them; ``scene_pairs``: pairs that ended in the same bin
under both conditions and the vision ceiling (a policy that does not listen succeeds at most once per
pair); ``swapped_audio`` (audio arm): the share of grasped swapped rollouts whose bin follows the audio fed.

``--audio-window`` / ``--audio-tokens``: the audio window study (the paper's 0.2 s in one token against
the preset's 1.0 s in five 0.2 s tokens); they go to ``train act`` as explicit flags over the preset and
name the result file. Pass ``--run`` to evaluate a run trained before (the training is then not
repeated; with ``--reuse-evals`` an evaluation folder that already holds ``eval_sound_sorting.json`` is
read back, so a finished run gains its swapped-audio control without re-recording the rest);
``--no-audio`` runs the vision-only arm, the control that removes the signal. One file is one
demonstration seed: ``benchmarks/ablation_summary.py`` pools the seeds. Run it alone: a second busy
process on 2 cores slows OpenMP training several times over.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks.act_figures import pool_conditions, pool_scene_pairs, pool_swapped  # noqa: E402
from benchmarks.provenance import machine  # noqa: E402
from recorders.sim.sound_sorting import SIMULATOR_VERSION  # noqa: E402

MICCHECK = [sys.executable, "-m", "miccheck_data.cli"]


def run(cmd: list[str], log: list[dict]) -> None:
    t0 = time.perf_counter()
    print("$", " ".join(cmd[2:] if cmd[:2] == MICCHECK[:2] else cmd), flush=True)
    subprocess.run(cmd, check=True)
    log.append({"command": " ".join(["miccheck", *cmd[3:]]), "seconds": round(time.perf_counter() - t0, 1)})


def variant_tag(audio_window: float | None, audio_tokens: int | None) -> str:
    """The audio window study's part of a result name: ``_audio<W>s<T>tok`` (``""`` for the preset's own)."""
    if audio_window is None and audio_tokens is None:
        return ""
    return f"_audio{'' if audio_window is None else f'{audio_window:g}s'}{'' if audio_tokens is None else f'{audio_tokens}tok'}"


def sim_version_tag(version: int) -> str:
    """``""`` for the first (clean) simulator, whose results carry no version, else ``"_sim<version>"``."""
    return "" if version == 1 else f"_sim{version}"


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
    ap.add_argument("--audio-window", type=float, help="train act --audio-window (the audio window study)")
    ap.add_argument("--audio-tokens", type=int, help="train act --audio-tokens (the audio window study)")
    ap.add_argument("--no-swap-control", action="store_true",
                    help="skip the audio arm's swapped-audio evaluation (eval act --swap-audio)")
    ap.add_argument("--reuse-evals", action="store_true",
                    help="read back an evaluation folder's eval_sound_sorting.json instead of recording it again")
    args = ap.parse_args(argv)

    load_before = os.getloadavg()
    print(f"load average before: {load_before}", flush=True)
    log: list[dict] = []
    sim_tag = sim_version_tag(SIMULATOR_VERSION)
    data = args.work / f"demos{args.demo_seed}{sim_tag}"
    arm = "vision" if args.no_audio else "vision+audio"
    tag = f"{args.preset}{variant_tag(args.audio_window, args.audio_tokens)}{sim_tag}_demos{args.demo_seed}" + (
        "_vision_only" if args.no_audio else "")
    run_dir = args.run or args.work / tag
    if args.run is None:
        if not (data / "manifest.json").exists():
            run([*MICCHECK, "synth", "sound-sorting", str(data), "--episodes", str(args.demos),
                 "--seed", str(args.demo_seed)], log)
        study = [*(["--audio-window", str(args.audio_window)] if args.audio_window is not None else []),
                 *(["--audio-tokens", str(args.audio_tokens)] if args.audio_tokens is not None else [])]
        run([*MICCHECK, "train", "act", "--dataset", str(data), "--out", str(run_dir), "--preset", args.preset,
             *(["--no-audio"] if args.no_audio else []), *study], log)

    def evaluate(s: int, swap: bool) -> dict:
        out = (args.eval_out or run_dir) / (f"eval_seed{s}" + ("_swapped_audio" if swap else ""))
        saved = out / "eval_sound_sorting.json"
        if not (args.reuse_evals and saved.exists()):
            run([*MICCHECK, "eval", "act", str(run_dir), "--sim", "sound-sorting", "--episodes", str(args.episodes),
                 "--seed", str(s), "--out", str(out), "--no-video", *(["--swap-audio"] if swap else [])], log)
        else:
            log.append({"command": f"(read back {saved})", "seconds": 0.0})
        return json.loads(saved.read_text())

    evals = [evaluate(s, False) for s in args.scene_seeds]
    swapped = [] if args.no_audio or args.no_swap_control else [evaluate(s, True) for s in args.scene_seeds]
    conditions = pool_conditions(evals)
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    train_cfg = json.loads((run_dir / "train_config.json").read_text()) if (run_dir / "train_config.json").exists() else {}
    policy_cfg = run_dir / "config.json"  # the policy as saved: what it was trained with
    trained = json.loads(policy_cfg.read_text()).get("act", {}) if policy_cfg.exists() else train_cfg.get("act", {})
    result = {
        "name": f"act_{tag}_scenes{'-'.join(map(str, args.scene_seeds))}", "arm": arm,
        "command": " ".join(["python", "benchmarks/reproduce_act_preset.py", *(argv if argv is not None else sys.argv[1:])]),
        "steps": log, "preset": args.preset, "demo_seed": args.demo_seed, "demos": args.demos,
        "scene_seeds": args.scene_seeds, "episodes_per_condition_per_scene_set": args.episodes,
        "n_action_steps": evals[0]["n_action_steps"], "commit": commit,
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"), "machine": machine(),
        "load_average_before": load_before, "load_average_after": os.getloadavg(),
        "simulator_version": SIMULATOR_VERSION,
        "chance": 0.5, "conditions": conditions, "train_config": train_cfg,
        "audio_window_s": trained.get("audio_window_s", args.audio_window),
        "audio_tokens": trained.get("n_audio_tokens", args.audio_tokens),
        "evaluation": "recorded rollouts: miccheck eval act -> miccheck rollout --sim sound-sorting (RecordingSession)",
        "rollouts": [e["dataset"] for e in evals],  # the recorded rollouts behind the numbers
        "scene_pairs": pool_scene_pairs(evals),
    }
    if swapped:
        result["swapped_audio"] = pool_swapped(swapped)
        result["swapped_rollouts"] = [e["dataset"] for e in swapped]
    args.results.mkdir(parents=True, exist_ok=True)
    path = args.results / f"{result['name']}.json"
    path.write_text(json.dumps(result, indent=1, default=str) + "\n")
    for cond, c in conditions.items():
        print(f"{cond:<10s} {c['success_rate']:.2f} [{c['ci95'][0]:.2f}, {c['ci95'][1]:.2f}] "
              f"({c['successes']}/{c['episodes']}; grasp missed {c['grasp_missed']}, wrong bin {c['wrong_bin']}); "
              "chance 0.50")
    sp = result["scene_pairs"]
    print(f"scene pairs {sp['pairs']}: same bin under both {sp['same_bin']}, right under both {sp['right_under_both']}; "
          f"a policy that does not listen succeeds at most {sp['vision_ceiling']['max_successes']} of {2 * sp['pairs']}")
    if swapped:
        f = result["swapped_audio"]
        print(f"swapped audio: {f['follows_audio']}/{f['grasped']} grasped rollouts followed the audio fed "
              f"[{f['ci95'][0]:.2f}, {f['ci95'][1]:.2f}]")
    print(f"results: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
