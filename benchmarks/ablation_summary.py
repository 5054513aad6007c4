"""Pool the closed-loop result files of one preset and arm over demonstration seeds into one summary.

    python benchmarks/ablation_summary.py [--preset sound-sorting] [--arm vision+audio|vision]
        [--audio-window W --audio-tokens T] [--scene-seeds 71 72] [--results benchmarks/results]

Reads the files ``reproduce_act_preset.py`` wrote (one per demonstration seed; only those evaluated as
recorded rollouts, so ``old_harness/`` is left out) whose preset, arm, audio window and tokens (and scene
seeds, when given) match, and writes ``summary_act_<preset>[_audio<W>s<T>tok]_<arm>_scenes<seeds>.json``
(kind ``act_summary``) beside them:

* ``conditions`` / ``overall``: the mean success rate over demonstration seeds (``mean``), their spread
  (``sd``, ``min``, ``max``, ``per_demo_seed``), and beside it the pooled rate with its 95% Wilson
  interval (``success_rate``, ``successes``, ``episodes``, ``ci95``); grasp misses, wrong bins (wrong
  decisions) and drops summed apart;
* ``scene_pairs``: pairs that ended in the same bin under both conditions, and the vision ceiling (a
  policy that does not listen succeeds at most once per pair), summed and per demonstration seed;
* ``swapped_audio`` (audio arm): whether decisions follow the audio fed, pooled and per seed.

``demo_seeds_enough`` says whether at least 3 demonstration seeds went in (the issue's bar for a
closed-loop figure). ``benchmarks/results_table.py`` renders these files.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks.act_figures import add_ceiling  # noqa: E402
from benchmarks.provenance import stamp, write_result  # noqa: E402
from benchmarks.reproduce_act_preset import sim_version_tag, variant_tag  # noqa: E402
from recorders.sim.sound_sorting import SIMULATOR_VERSION  # noqa: E402
from miccheck_data.rollouts import wilson  # noqa: E402

KIND = "act_summary"
MIN_DEMO_SEEDS = 3
FAILURES = ("grasp_missed", "wrong_bin", "dropped")


def audio_setting(r: dict) -> tuple:
    """(audio window s, audio tokens) a result was trained with (its own fields, else its train_config)."""
    trained = (r.get("train_config") or {}).get("train", {})
    return (r.get("audio_window_s", trained.get("audio_window_s")), r.get("audio_tokens", trained.get("audio_tokens")))


def select(results: list[dict], *, preset: str, arm: str, audio_window=None, audio_tokens=None,
           scene_seeds=None, simulator_version: int = SIMULATOR_VERSION) -> list[dict]:
    """The recorded-rollout result files of this preset, arm and audio setting (none given: the preset's
    own, i.e. no audio window study arm), one per demonstration seed (``ValueError`` when a seed has
    several: give ``scene_seeds``)."""
    want_w, want_t = audio_window, audio_tokens
    picked = []
    for r in results:
        if r.get("kind") or "conditions" not in r or "demo_seed" not in r:
            continue
        if not str(r.get("evaluation", "")).startswith("recorded rollouts"):
            continue
        w, t = audio_setting(r)
        if (r["preset"], r.get("arm")) != (preset, arm):
            continue
        if (want_w is not None and w != want_w) or (want_t is not None and t != want_t):
            continue
        if want_w is None and want_t is None and r["name"].startswith(f"act_{preset}_audio"):
            continue  # an audio window study arm: asked for by its window and tokens
        if r.get("simulator_version", 1) != simulator_version:
            continue  # measured on another simulator: never pooled with this one
        if scene_seeds is not None and list(r["scene_seeds"]) != list(scene_seeds):
            continue
        picked.append(r)
    seeds = [r["demo_seed"] for r in picked]
    twice = sorted({s for s in seeds if seeds.count(s) > 1})
    if twice:
        raise ValueError(f"demonstration seed(s) {twice} have several result files "
                         f"({', '.join(r['name'] for r in picked if r['demo_seed'] in twice)}): give --scene-seeds")
    return sorted(picked, key=lambda r: r["demo_seed"])


def spread(per_seed: dict) -> dict:
    """Mean, sample sd (0 for one seed), min and max of per-seed rates."""
    v = list(per_seed.values())
    return {"mean": round(statistics.fmean(v), 4), "sd": round(statistics.stdev(v), 4) if len(v) > 1 else 0.0,
            "min": min(v), "max": max(v), "per_demo_seed": per_seed}


def pooled(parts: list[dict]) -> dict:
    """Counts summed over seeds, with the pooled rate and its Wilson interval, failures apart."""
    k, n = sum(p["successes"] for p in parts), sum(p["episodes"] for p in parts)
    return {"success_rate": round(k / n, 4) if n else None, "successes": k, "episodes": n, "ci95": list(wilson(k, n)),
            **{f: sum(p.get(f, 0) for p in parts) for f in FAILURES}}


def summarize(picked: list[dict]) -> dict:
    """The figures of the summary (module docstring) from the selected result files."""
    conds = list(dict.fromkeys(c for r in picked for c in r["conditions"]))
    conditions = {}
    for c in conds:
        parts = {r["demo_seed"]: r["conditions"][c] for r in picked if c in r["conditions"]}
        conditions[c] = {**pooled(list(parts.values())),
                         **spread({str(s): round(p["successes"] / p["episodes"], 4) for s, p in parts.items()})}
    overall_per = {str(r["demo_seed"]): pooled(list(r["conditions"].values())) for r in picked}
    overall = {**pooled([p for r in picked for p in r["conditions"].values()]),
               **spread({s: p["success_rate"] for s, p in overall_per.items()})}
    out = {"conditions": conditions, "overall": overall}
    with_pairs = [r for r in picked if "scene_pairs" in r]
    if with_pairs:
        keys = ("pairs", "same_bin", "different_bin", "right_under_both", "neither", "successes_in_pairs")
        total = {k: sum(r["scene_pairs"][k] for r in with_pairs) for k in keys}
        out["scene_pairs"] = {**add_ceiling(total, len(conds) or 2),
                              "per_demo_seed": {str(r["demo_seed"]): {k: r["scene_pairs"][k] for k in keys}
                                                for r in with_pairs},
                              "demo_seeds_without": [r["demo_seed"] for r in picked if "scene_pairs" not in r]}
    with_swap = [r for r in picked if "swapped_audio" in r]
    if with_swap:
        k = sum(r["swapped_audio"]["follows_audio"] for r in with_swap)
        g = sum(r["swapped_audio"]["grasped"] for r in with_swap)
        per = {str(r["demo_seed"]): r["swapped_audio"]["follow_rate"] for r in with_swap}
        known = {s: v for s, v in per.items() if v is not None}
        out["swapped_audio"] = {"follows_audio": k, "grasped": g, "follow_rate": round(k / g, 4) if g else None,
                                "ci95": list(wilson(k, g)),
                                "against_audio": sum(r["swapped_audio"]["against_audio"] for r in with_swap),
                                **(spread(known) if known else {"per_demo_seed": per}),
                                "demo_seeds_without": [r["demo_seed"] for r in picked if "swapped_audio" not in r]}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default="sound-sorting")
    ap.add_argument("--arm", default="vision+audio", choices=("vision+audio", "vision"))
    ap.add_argument("--audio-window", type=float, help="only results trained with this audio window (s)")
    ap.add_argument("--audio-tokens", type=int, help="only results trained with this many audio tokens")
    ap.add_argument("--scene-seeds", type=int, nargs="+", help="only results evaluated on these scene seeds")
    ap.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results")
    args = ap.parse_args(argv)
    load_before = os.getloadavg()
    files = sorted(args.results.rglob("*.json"))
    results = [dict(json.loads(p.read_text()), _file=str(p.relative_to(args.results))) for p in files]
    try:
        picked = select(results, preset=args.preset, arm=args.arm, audio_window=args.audio_window,
                        audio_tokens=args.audio_tokens, scene_seeds=args.scene_seeds)
    except ValueError as exc:
        print(f"ablation_summary: error: {exc}", file=sys.stderr)
        return 2
    if not picked:
        print(f"ablation_summary: error: no recorded-rollout result for preset {args.preset}, arm {args.arm} "
              f"in {args.results}", file=sys.stderr)
        return 2
    seeds = sorted({s for r in picked for s in r["scene_seeds"]})
    arm_tag = "vision_only" if args.arm == "vision" else "audio"
    name = (f"summary_act_{args.preset}{variant_tag(args.audio_window, args.audio_tokens)}"
            f"{sim_version_tag(SIMULATOR_VERSION)}_{arm_tag}"
            f"_scenes{'-'.join(map(str, seeds))}")
    summary = {
        "kind": KIND, "name": name, "preset": args.preset, "arm": args.arm, "simulator_version": SIMULATOR_VERSION,
        "audio_window_s": audio_setting(picked[0])[0], "audio_tokens": audio_setting(picked[0])[1],
        "demo_seeds": [r["demo_seed"] for r in picked], "demo_seeds_enough": len(picked) >= MIN_DEMO_SEEDS,
        "scene_seeds": seeds, "sources": [r["_file"] for r in picked], "chance": 0.5,
        **stamp("benchmarks/ablation_summary.py", argv, load_before), **summarize(picked),
    }
    path = write_result(args.results, f"{name}.json", summary)
    for c, v in summary["conditions"].items():
        print(f"{c:<10s} mean {v['mean']:.2f} (sd {v['sd']:.2f}, {v['min']:.2f}-{v['max']:.2f} over "
              f"{len(picked)} demo seeds); pooled {v['success_rate']:.2f} [{v['ci95'][0]:.2f}, {v['ci95'][1]:.2f}]")
    if not summary["demo_seeds_enough"]:
        print(f"note: {len(picked)} demonstration seed(s); a closed-loop figure needs at least {MIN_DEMO_SEEDS}")
    print(f"summary: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
