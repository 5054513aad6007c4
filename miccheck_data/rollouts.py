"""The success table of recorded closed-loop rollouts, computed from the dataset they were recorded into.

A rollout is an episode like any other; what this module reads of each one:

* labels ``condition`` (e.g. ``has_screw`` / ``no_screw``), ``scene`` (the scene's index ``i``: the same
  index under two conditions is the same scene, seed ``(seed, i)``) and ``outcome`` (where it ended:
  ``left`` / ``right`` for a bin, anything else, e.g. ``table`` / ``floor`` / ``none``, for no bin; without
  the label, the ``outcome`` of an ``outcome`` event, else the ``where`` of the last ``cap_landed``);
* the episode's ``success`` attribute (the cap rests in the bin its condition asks for; an episode without
  one, e.g. an arm rollout nobody marked, is counted as ``unjudged`` and left out of the rates);
* label ``grasped`` (``true`` / ``false``), else whether there is a ``grasp`` event (the jaws closed on
  the cap; none: a grasp failure); events ``rattle_impact`` (screw impacts, counted) and ``decision``.

Each failure is one of: ``grasp_missed`` (never held the cap), ``wrong_bin`` (held it, then put it in a bin
that is not the right one: a wrong decision) or ``dropped`` (held it, ended in no bin). Chance is a
policy that grasps every cap and picks a bin at random: ``1 / len(bins)``.

``success_table(dataset)`` gives the JSON form (see its docstring), ``format_table`` the text form.
"""
from __future__ import annotations

import math
from pathlib import Path

from .dataset import Dataset
from .reader import EpisodeReader

__all__ = ["BINS", "wilson", "episode_outcome", "success_table", "format_table"]

#: Outcomes that are a decision (a bin); any other outcome is a cap that ended in no bin.
BINS = ("left", "right")
NO_SCENE = ""


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval (95% for z = 1.96) of a binomial proportion ``k / n``, rounded to 3 places;
    ``(0.0, 1.0)`` when ``n == 0``."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (round(max(0.0, c - h), 3), round(min(1.0, c + h), 3))


def episode_outcome(ep: EpisodeReader, *, bins=BINS) -> dict:
    """One rollout as a row of the table: ``episode_id``, ``condition``, ``scene``, ``outcome``, ``success``
    (bool), ``grasped`` (bool), ``failure`` (None, ``grasp_missed``, ``wrong_bin`` or ``dropped``),
    ``decision`` (the ``bin`` of a ``decision`` event, else None), ``impacts`` (int), ``steps`` (control rows)
    and ``duration_s``."""
    labels = ep.labels
    events = ep.events()
    kinds = [e.kind for e in events]
    outcome = labels.get("outcome", "")
    if not outcome:  # an ``outcome`` event, else where the cap last landed
        said = [e.data.get("outcome") for e in events if e.kind == "outcome"]
        said = said or [e.data.get("where") for e in events if e.kind == "cap_landed"]
        outcome = str(said[-1]) if said and said[-1] else "none"
    decisions = [e.data.get("bin") for e in events if e.kind == "decision"]
    success = None if ep.success is None else bool(ep.success)
    said = labels.get("grasped", "")
    grasped = said == "true" if said in ("true", "false") else "grasp" in kinds
    failure = None
    if success is False:
        failure = "grasp_missed" if not grasped else "wrong_bin" if outcome in bins else "dropped"
    return {"episode_id": ep.episode_id, "condition": labels.get("condition", ""),
            "scene": labels.get("scene", NO_SCENE), "outcome": outcome, "success": success, "grasped": grasped,
            "failure": failure, "decision": decisions[-1] if decisions else None,
            "impacts": kinds.count("rattle_impact"), "steps": len(ep.robot) if ep.has_robot else 0,
            "duration_s": round(ep.duration_s, 3)}


def _scene_key(scene: str):
    return (0, int(scene), "") if scene.lstrip("-").isdigit() else (1, 0, scene)


def _counts(rows: list[dict]) -> dict:
    judged = [r for r in rows if r["success"] is not None]
    n, k = len(judged), sum(r["success"] for r in judged)
    failures = {f: sum(r["failure"] == f for r in rows) for f in ("grasp_missed", "wrong_bin", "dropped")}
    return {"episodes": n, "successes": k, "success_rate": round(k / n, 4) if n else None,
            "ci95": list(wilson(k, n)), **failures, "unjudged": len(rows) - n}


def success_table(dataset, *, episode_ids=None, bins=BINS) -> dict:
    """The success table of the rollouts in ``dataset`` (a folder or a :class:`Dataset`), optionally only
    the episodes ``episode_ids``. JSON-able::

        {"dataset": str, "episodes": int, "chance": 0.5, "bins": ["left", "right"],
         "conditions": {cond: {"episodes" (judged), "successes", "success_rate" (None: none judged),
                               "ci95": [lo, hi], "grasp_missed", "wrong_bin", "dropped", "unjudged"}},
         "overall": {same keys},
         "scene_pairs": {"conditions": [c1, c2, ...], "pairs": int (scenes recorded under every condition),
                         "all": int (pairs right under every condition), "none": int,
                         "only": {cond: int (right under this condition alone)},
                         "scenes": [{"scene": str, cond: outcome or None, ..., "successes": int}, ...]},
         "details": [episode_outcome(...) rows, ordered by condition, then scene]}

    Conditions appear in the order first recorded. ``ci95`` is the Wilson interval.
    """
    ds = dataset if isinstance(dataset, Dataset) else Dataset.open(dataset)
    wanted = None if episode_ids is None else set(episode_ids)
    rows = []
    for entry in ds.entries:
        if wanted is not None and entry["episode_id"] not in wanted:
            continue
        with EpisodeReader(ds.episode_path(entry)) as ep:
            rows.append(episode_outcome(ep, bins=bins))
    conditions = list(dict.fromkeys(r["condition"] for r in rows))
    rows.sort(key=lambda r: (conditions.index(r["condition"]), _scene_key(r["scene"])))
    by_scene: dict[str, dict[str, dict]] = {}
    for r in rows:
        if r["scene"] != NO_SCENE:
            by_scene.setdefault(r["scene"], {})[r["condition"]] = r
    scenes, paired = [], []
    for scene in sorted(by_scene, key=_scene_key):
        per = by_scene[scene]
        scenes.append({"scene": scene, **{c: per[c]["outcome"] if c in per else None for c in conditions},
                       "successes": sum(bool(per[c]["success"]) for c in per)})
        if len(conditions) > 1 and all(c in per and per[c]["success"] is not None for c in conditions):
            paired.append(per)
    only = {c: sum(bool(p[c]["success"]) and not any(p[o]["success"] for o in conditions if o != c) for p in paired)
            for c in conditions}
    return {
        "dataset": str(ds.root), "episodes": len(rows), "chance": round(1 / len(bins), 4), "bins": list(bins),
        "conditions": {c: _counts([r for r in rows if r["condition"] == c]) for c in conditions},
        "overall": _counts(rows),
        "scene_pairs": {"conditions": conditions, "pairs": len(paired),
                        "all": sum(all(p[c]["success"] for c in conditions) for p in paired),
                        "none": sum(not any(p[c]["success"] for c in conditions) for p in paired),
                        "only": only, "scenes": scenes},
        "details": rows,
    }


def format_table(table: dict) -> str:
    """The text form of :func:`success_table`: one line per condition, the overall line, the scene pairs."""
    def line(name: str, c: dict) -> str:
        rate = "  - " if not c["episodes"] else f"{c['success_rate']:.2f}"
        return (f"  {name:<10s} {rate} [{c['ci95'][0]:.2f}, {c['ci95'][1]:.2f}] {c['successes']:>3d}/{c['episodes']:<3d}"
                f" {c['grasp_missed']:>7d} {c['wrong_bin']:>9d} {c['dropped']:>7d}   {table['chance']:.2f}"
                + (f"   ({c['unjudged']} not judged)" if c["unjudged"] else ""))

    out = [f"{table['episodes']} rollouts in {table['dataset']}",
           f"  {'condition':<10s} {'rate':<4s} {'95% Wilson':<12s} {'k/n':>7s} {'missed':>7s} {'wrong bin':>9s} "
           f"{'dropped':>7s}   chance"]
    out += [line(c or "-", v) for c, v in table["conditions"].items()]
    out.append(line("overall", table["overall"]))
    sp = table["scene_pairs"]
    if sp["pairs"]:
        only = ", ".join(f"{c} only {n}" for c, n in sp["only"].items())
        out.append(f"  scene pairs ({' / '.join(sp['conditions'])}): {sp['pairs']}; right under both {sp['all']}, "
                   f"{only}, neither {sp['none']}")
    out.append("  missed: never held the cap; wrong bin: held it, chose the other bin; dropped: held it, no bin")
    return "\n".join(out)
