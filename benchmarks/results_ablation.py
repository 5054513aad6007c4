"""The issue-16 ablation tables for ``docs/results.md``: each simulated task's arms as its preset runs them,
on the test scenes, one column per demonstration seed and the seeds pooled.

A result counts when it is what the preset reports today: the test scene seeds (``TEST_SCENES``), the
evaluation the preset names (``temporal_ensemble_coeff``), the preset's audio window, steps and image
shift, paired successful demonstrations, and the world's current placement (``sim_demos.placement_mm``).
Anything else (validation scenes, variants, older worlds) stays in the per-result sections only.
"""
from __future__ import annotations

import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks.sim_demos import placement_mm  # noqa: E402
from miccheck_data.rollouts import wilson  # noqa: E402
from miccheck_models.act.presets import get_preset  # noqa: E402

#: The test scene seeds of each task (never used to choose a preset's setting; 4000 is the validation set).
TEST_SCENES = {"material-sorting": [6000], "unplugging": [6000], "pick-and-pour": [6000, 6001]}
ARMS = ("vision+audio", "vision+audio (swapped audio)", "vision")
#: Where the vision arm's own validation chose another evaluation than the preset's (chosen on the audio arm):
#: (task, coefficient). Unplugging, scene seed 4000, demo seed 0, vision only: 0.01 8/30, -0.05 13/30, -0.1 10/30
#: (benchmarks/results/act_unplugging_demos0_paired_ok_scene4000_te*_vision.json). Shown as a row of its own.
VISION_OWN = {"unplugging": -0.05}
#: Tasks whose reported protocol spreads the demonstrations' scenes (``miccheck synth --spread-scenes``); a
#: result counts only when its demonstrations were drawn as its task's protocol says.
SPREAD: set[str] = set()


def reported(r: dict, coeff: float | None = None) -> bool:
    """Whether result file ``r`` is its task's preset on the test scenes (module docstring); ``coeff``: with
    this evaluation instead of the preset's."""
    task = r.get("task")
    if r.get("kind") not in ("sim_act", "pick_and_pour_act") or task not in TEST_SCENES:
        return False
    preset = get_preset(task)
    want = preset.temporal_ensemble_coeff if coeff is None else coeff
    if r.get("scene_seeds") != TEST_SCENES[task] or r.get("temporal_ensemble_coeff") != want:
        return False
    if r.get("steps") is not None or r.get("image_shift_px") != "preset":
        return False
    if not (r.get("paired_scenes") and r.get("successes_only")) or r.get("placement_mm") != placement_mm(task):
        return False
    if bool(r.get("spread_scenes")) != (task in SPREAD):
        return False
    window = {"seconds": preset.audio_window_s, "tokens": preset.audio_tokens}
    return all(t.get("audio_window") in (None, window) for t in r["arms"].values())


def _cell(k: int, n: int) -> str:
    lo, hi = wilson(k, n, digits=2)
    return f"{k}/{n} [{lo:.2f}, {hi:.2f}]" if n else "-"


def _tally(tables: list[dict]) -> dict:
    """Pooled successes per condition and overall, and (swapped arms of tasks with bins) follows-audio."""
    out = {"overall": [0, 0], "conditions": {}, "follows": [0, 0], "failures": {}}
    for t in tables:
        o = t["overall"]
        out["overall"][0] += o["successes"]
        out["overall"][1] += o["episodes"]
        # failure classes: the rollout table's counts, or pick-and-pour's outcomes other than poured
        counts = o.get("outcomes") or {k: v for k, v in o.items() if isinstance(v, int)
                                        and k not in ("episodes", "successes", "unjudged")}
        for k, v in counts.items():
            if v and k != "poured":
                out["failures"][k] = out["failures"].get(k, 0) + v
        for c, v in t["conditions"].items():
            kn = out["conditions"].setdefault(c, [0, 0])
            kn[0], kn[1] = kn[0] + v["successes"], kn[1] + v["episodes"]
        s = t.get("swapped_audio")
        if s and s.get("grasped"):
            out["follows"][0] += s["follows_audio"]
            out["follows"][1] += s["grasped"]
    return out


def ablation_section(results: list[dict]) -> str:
    """Markdown: one table per task with reported results (``reported``), arms x demonstration seeds."""
    chosen = [r for r in results if reported(r)]
    own = [r for r in results if r.get("task") in VISION_OWN and reported(r, VISION_OWN[r["task"]])
           and "vision" in r["arms"]]
    if not chosen:
        return ""
    rows = ["## The ablation: each simulated task as its preset runs it, on the test scenes", "",
            "Every result file that is the task's preset today (its evaluation, audio window, steps and world) "
            "on the test scenes (6000; pick-and-pour 6000-6001), one column per demonstration seed (20 paired "
            "demonstrations each, both arms trained on the same ones), then all seeds pooled (k/n, 95% Wilson; "
            "pooling counts rollouts as independent, so the seeds' spread is the columns). Swapped audio: the "
            "audio arm hearing each scene under the other condition; for material sorting \"follows\" counts "
            "grasped rollouts whose bin follows the fed audio. Chance 0.50; for material sorting a policy that "
            "does not listen succeeds at most once per scene pair (0.50).", ""]
    for task in TEST_SCENES:
        mine = [r for r in chosen if r["task"] == task]
        if not mine:
            continue
        arms = [(arm, arm, mine) for arm in ARMS]
        if task in VISION_OWN:
            arms.append((f"vision, temporal ensembling {VISION_OWN[task]:g} (its own validation's choice)", "vision",
                         [r for r in own if r["task"] == task]))
        seeds = sorted({r["demo_seed"] for r in mine})
        preset = get_preset(task)
        rows += [f"### {task} (preset `{task}`: temporal ensembling {preset.temporal_ensemble_coeff:g}, audio "
                 f"{preset.audio_window_s:g} s in {preset.audio_tokens} tokens)", "",
                 "| arm | " + " | ".join(f"demo seed {s}" for s in seeds) + " | pooled | pooled per condition | "
                 "failures (pooled) | follows audio | train s (median) |",
                 "|---|" + "---|" * len(seeds) + "---|---|---|---|---|"]
        for shown, arm, files in arms:
            latest = {s: [r["arms"][arm] for r in files if r["demo_seed"] == s and arm in r["arms"]][-1:] for s in seeds}
            tables = [t for ts in latest.values() for t in ts]   # one result per seed: the last file by name
            if not tables:
                continue
            cols = [_cell(*_tally(latest[s])["overall"]) if latest[s] else "-" for s in seeds]
            pooled = _tally(tables)
            conds = "; ".join(f"{c} {_cell(*kn)}" for c, kn in pooled["conditions"].items())
            follows = _cell(*pooled["follows"]) if pooled["follows"][1] else "-"
            failures = ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in sorted(pooled["failures"].items())) or "-"
            train = [t["train_seconds"] for t in tables if t.get("train_seconds")]
            rows.append(f"| {shown} | " + " | ".join(cols) + f" | {_cell(*pooled['overall'])} | {conds} | {failures} | {follows} | "
                        + (f"{statistics.median(train):.0f} |" if train else "- |"))
        rows.append("")
        names = dict.fromkeys(sorted(r["name"] for r in mine + [r for r in own if r["task"] == task]))
        rows.append("Result files: " + ", ".join(f"`{n}`" for n in names))
        rows.append("")
    return "\n" + "\n".join(rows)
