"""The demonstrations and training variants the simulated-task ACT benchmarks share (``bench_sim_act.py``,
``bench_pick_and_pour_act.py``): which demonstrations (``miccheck synth TASK``'s ``--paired-scenes`` and
``--successes-only``) and which training variant (``--steps``, ``--image-shift``, ``--audio-window``,
``--audio-tokens``) and evaluation variant (``--temporal-ensemble``), each named in the folders and
the results file so that no two variants share a run."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

__all__ = ["add_variant_arguments", "audio_window", "demo_suffix", "eval_flags", "eval_suffix", "placement_mm",
           "one_evaluation", "run_evaluation", "synth_flags", "train_flags", "variant_suffix", "variant_fields"]


def add_variant_arguments(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--paired-scenes", action="store_true",
                    help="demonstrations of 10 scenes, each under both conditions (miccheck synth --paired-scenes)")
    ap.add_argument("--successes-only", action="store_true",
                    help="only demonstrations that succeeded (miccheck synth --successes-only)")
    ap.add_argument("--spread-scenes", action="store_true",
                    help="demonstrations whose hidden quantity is spread over its range (miccheck synth "
                         "--spread-scenes; unplugging: the holding force)")
    ap.add_argument("--steps", type=int, help="training steps (default: the preset's)")
    ap.add_argument("--image-shift", type=int, help="random image shift in pixels (default: the preset's)")
    ap.add_argument("--audio-window", type=float, help="seconds of audio per frame (default: the preset's)")
    ap.add_argument("--audio-tokens", type=int, help="tokens the audio window is split into (default: the preset's)")
    ap.add_argument("--temporal-ensemble", type=float, metavar="COEFF",
                    help="evaluate with ACT temporal ensembling (a chunk every step, averaged) with this coefficient "
                         "instead of as the run's preset says (named in the evaluation folders and the results file)")


def demo_suffix(args) -> str:
    """``_paired``, ``_ok`` (successes only), ``_spread`` (spread scenes) or several: the demonstrations folder's
    variant."""
    return ("_paired" if args.paired_scenes else "") + ("_ok" if args.successes_only else "") + \
        ("_spread" if getattr(args, "spread_scenes", False) else "")


def synth_flags(args) -> list[str]:
    return ["--paired-scenes"] * bool(args.paired_scenes) + ["--successes-only"] * bool(args.successes_only) + \
        ["--spread-scenes"] * bool(getattr(args, "spread_scenes", False))


def train_flags(args) -> list[str]:
    return ([] if args.steps is None else ["--steps", str(args.steps)]) + \
        ([] if args.image_shift is None else ["--image-shift", str(args.image_shift)]) + \
        ([] if args.audio_window is None else ["--audio-window", str(args.audio_window)]) + \
        ([] if args.audio_tokens is None else ["--audio-tokens", str(args.audio_tokens)])


def variant_suffix(args) -> str:
    """The run folder's and the results file's variant: demonstrations, steps, image shift, audio window."""
    return demo_suffix(args) + (f"_steps{args.steps}" if args.steps else "") + \
        ("" if args.image_shift is None else f"_shift{args.image_shift}") + \
        ("" if args.audio_window is None else f"_audio{args.audio_window:g}s") + \
        ("" if args.audio_tokens is None else f"{args.audio_tokens}tok")


def run_evaluation(args, run_dir) -> dict:
    """How a trained run is evaluated closed loop: ``--temporal-ensemble`` when given, else as the run's preset
    says (its ``config.json``, written at training). ``{"temporal_ensemble_coeff", "n_action_steps"}``."""
    if args.temporal_ensemble is not None:
        return {"temporal_ensemble_coeff": float(args.temporal_ensemble), "n_action_steps": 1}
    act = json.loads((Path(run_dir) / "config.json").read_text())["act"]
    return {"temporal_ensemble_coeff": act.get("temporal_ensemble_coeff"), "n_action_steps": act["n_action_steps"]}


def eval_suffix(evaluation: dict) -> str:
    """The evaluation folders' and the results file's name for ``evaluation`` (``run_evaluation``):
    ``_te<COEFF>`` under temporal ensembling, else nothing (actions executed per chunk as the preset says)."""
    coeff = evaluation.get("temporal_ensemble_coeff")
    return "" if coeff is None else f"_te{coeff:g}"


def one_evaluation(evaluations: dict) -> dict:
    """The one evaluation every arm of a results file ran (``{arm: run_evaluation(...)}``); ``SystemExit``
    naming them when the arms were trained under presets that evaluate differently."""
    distinct = {json.dumps(e, sort_keys=True) for e in evaluations.values()}
    if len(distinct) > 1:
        raise SystemExit(f"miccheck: error: arms: evaluated differently ({evaluations}); retrain one or pass --only")
    return next(iter(evaluations.values()))


def eval_flags(args) -> list[str]:
    """``miccheck eval act`` flags of the evaluation variant (none: as the run's preset says)."""
    return [] if args.temporal_ensemble is None else ["--temporal-ensemble", str(args.temporal_ensemble)]


def variant_fields(args) -> dict:
    """What the results file records of the variant."""
    return {"paired_scenes": bool(args.paired_scenes), "successes_only": bool(args.successes_only),
            "spread_scenes": bool(getattr(args, "spread_scenes", False)),
            "steps": args.steps, "image_shift_px": args.image_shift if args.image_shift is not None else "preset"}


def audio_window(run_dir) -> dict | None:
    """The audio window a trained run read (its ``config.json``): ``{"seconds", "tokens"}``; None without audio."""
    act = json.loads((Path(run_dir) / "config.json").read_text()).get("act", {})
    if not act.get("use_audio", True):
        return None
    return {"seconds": act.get("audio_window_s"), "tokens": act.get("n_audio_tokens")}


def placement_mm(task: str) -> dict:
    """Where the task's world places its object (the ranges reset() draws from, mm), for the results file:
    the pick-and-pour, unplugging and material-sorting ranges changed on 2026-12-18 and a result says which it
    ran on; for material sorting also how far the demonstrator presses the pad (``expert_press``, changed the
    same day)."""
    import importlib

    world = importlib.import_module(f"recorders.sim.{task.replace('-', '_')}.world")
    names = [n for n in ("CAP_START_X", "CAP_START_Y", "PAD_START_X", "PAD_START_Y", "SOCKET_X", "SOCKET_Y",
                         "EXPERT_PRESS")
             if hasattr(world, n)]
    return {n.lower(): [round(1e3 * v, 1) for v in getattr(world, n)] for n in names}
