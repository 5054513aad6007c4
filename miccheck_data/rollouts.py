"""The success table of recorded closed-loop rollouts, computed from the dataset they were recorded into.

A rollout is an episode like any other; what this module reads of each one:

* labels ``condition`` (e.g. ``has_screw`` / ``no_screw``), ``scene`` (the scene's index ``i``: the same
  index under two conditions is the same scene, seed ``(seed, i)``) and ``outcome`` (where it ended:
  ``left`` / ``right`` for a bin, anything else, e.g. ``table`` / ``floor`` / ``none``, for no bin; without
  the label, the ``outcome`` of an ``outcome`` event, else the ``where`` of the last ``cap_landed``);
* the episode's ``success`` attribute (the cap rests in the bin its condition asks for; an episode without
  one, e.g. an arm rollout nobody marked, is counted as ``unjudged`` and left out of the rates);
* label ``grasped`` (``true`` / ``false``), else whether there is a ``grasp`` event (the jaws closed on
  the cap; none: a grasp failure); events ``rattle_impact`` (screw impacts, counted) and ``decision``;
* events ``jaws_closed`` (optional; ``miss_mm``: how far the tool point was from the object's grasp point
  when the jaws closed on nothing or on it, ``radius_mm``: the most that grasps): the closest close of
  each rollout (``closest_close_mm``), so a table can say whether its grasp misses are near misses
  (localisation) or the jaws never closing at all (``grasp_closes``);
* label ``bins`` (optional): the outcomes that are a decision, comma-separated, or ``none`` (a task without
  a bin decision: no chance, no bin ceiling); without it ``BINS``;
* label ``failure`` (optional): a failed episode's kind as the task names it (pick-and-pour: ``crushed``,
  ``slipped``, ``spilled``, ...); counted beside the three below, and printed after them.

* labels ``audio_condition`` (the condition of the audio the policy was fed; default ``condition``) and
  ``audio_bin`` (the bin that audio asks for): an episode whose ``audio_condition`` differs from its
  ``condition`` is a swapped-audio control (``miccheck rollout --swap-audio``).

Each failure is one of: ``grasp_missed`` (never held the cap), ``wrong_bin`` (held it, then put it in a bin
that is not the right one: a wrong decision) or ``dropped`` (held it, ended in no bin). Chance is a
policy that grasps every cap and picks a bin at random: ``1 / len(bins)`` (None for a task without bins).
A task whose failures are not about bins labels each failed episode ``failure`` with its own class (e.g.
the unplugging task's ``gave_up`` / ``yanked``): the label is used as it is and counted beside the three.

Two controls. **Vision ceiling**: the conditions of a scene pair look and move alike up to the decision,
so a policy that does not listen (a deterministic function of camera and joints) puts both caps in the
same bin and succeeds at most once per pair: the table counts the pairs that ended in the same bin and
the bound (``pairs`` successes, rate ``1 / len(conditions)``). **Swapped audio**: among grasped swapped
episodes, the share whose bin is the one the fed audio asks for (``follows_audio``): 1.0 for a policy
whose decisions come from the audio, about 0 for one that decides from something else.

``success_table(dataset)`` gives the JSON form (see its docstring), ``format_table`` the text form.
"""
from __future__ import annotations

import math
import statistics

from .dataset import Dataset
from .reader import EpisodeReader

__all__ = ["BINS", "wilson", "episode_bins", "episode_outcome", "follows_audio", "grasp_closes", "success_table",
           "format_table"]

#: Outcomes that are a decision (a bin); any other outcome is a cap that ended in no bin.
BINS = ("left", "right")
#: The failure kinds every table counts; a ``failure`` label may add a task's own (counted after these).
FAILURES = ("grasp_missed", "wrong_bin", "dropped")
NO_SCENE = ""


def wilson(k: int, n: int, z: float = 1.96, *, digits: int = 3) -> tuple[float, float]:
    """Wilson score interval (95% for z = 1.96) of a binomial proportion ``k / n``, rounded to ``digits``
    places; ``(0.0, 1.0)`` when ``n == 0``."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (round(max(0.0, c - h), digits), round(min(1.0, c + h), digits))


def episode_outcome(ep: EpisodeReader, *, bins=BINS) -> dict:
    """One rollout as a row of the table: ``episode_id``, ``condition``, ``scene``, ``outcome``, ``success``
    (bool), ``grasped`` (bool), ``failure`` (None, ``grasp_missed``, ``wrong_bin`` or ``dropped``),
    ``decision`` (the ``bin`` of a ``decision`` event, else None), ``impacts`` (int), ``steps`` (control rows),
    ``duration_s``, ``closest_close_mm`` (the nearest the tool point was to the object when the jaws
    closed; None: no ``jaws_closed`` event), ``grasp_radius_mm``, ``audio_condition`` (the audio fed), ``audio_bin`` (its bin, None unknown) and
    ``swapped`` (``audio_condition != condition``)."""
    labels = ep.labels
    events = ep.events()
    kinds = [e.kind for e in events]
    outcome = labels.get("outcome", "")
    if not outcome:  # an ``outcome`` event, else where the cap last landed
        said = [e.data.get("outcome") for e in events if e.kind == "outcome"]
        said = said or [e.data.get("where") for e in events if e.kind == "cap_landed"]
        outcome = str(said[-1]) if said and said[-1] else "none"
    decisions = [e.data.get("bin") for e in events if e.kind == "decision"]
    closes = [e.data for e in events if e.kind == "jaws_closed" and "miss_mm" in e.data]
    success = None if ep.success is None else bool(ep.success)
    said = labels.get("grasped", "")
    grasped = said == "true" if said in ("true", "false") else "grasp" in kinds
    failure = None
    if success is False:  # a task that knows better says why in its ``failure`` label (e.g. crushed, slipped)
        failure = (labels.get("failure") or
                   ("grasp_missed" if not grasped else "wrong_bin" if outcome in bins else "dropped"))
    condition = labels.get("condition", "")
    audio_condition = labels.get("audio_condition", "") or condition
    return {"audio_condition": audio_condition, "audio_bin": labels.get("audio_bin") or None,
            "swapped": audio_condition != condition, **{"episode_id": ep.episode_id, "condition": labels.get("condition", ""),
            "scene": labels.get("scene", NO_SCENE), "outcome": outcome, "success": success, "grasped": grasped,
            "failure": failure, "decision": decisions[-1] if decisions else None,
            "impacts": kinds.count("rattle_impact"),
            "closest_close_mm": min((float(c["miss_mm"]) for c in closes), default=None),
            "grasp_radius_mm": float(closes[0]["radius_mm"]) if closes and "radius_mm" in closes[0] else None, "steps": len(ep.robot) if ep.has_robot else 0,
            "duration_s": round(ep.duration_s, 3)}}


def _scene_key(scene: str):
    return (0, int(scene), "") if scene.lstrip("-").isdigit() else (1, 0, scene)


def _counts(rows: list[dict]) -> dict:
    judged = [r for r in rows if r["success"] is not None]
    n, k = len(judged), sum(r["success"] for r in judged)
    failures = {f: sum(r["failure"] == f for r in rows) for f in FAILURES}
    for f in sorted({r["failure"] for r in rows} - {None, *FAILURES}):  # a task's own kinds (``failure`` label)
        failures[f] = sum(r["failure"] == f for r in rows)
    return {"episodes": n, "successes": k, "success_rate": round(k / n, 4) if n else None,
            "ci95": list(wilson(k, n)), **failures, "unjudged": len(rows) - n}


def follows_audio(rows: list[dict], bins=BINS) -> dict:
    """Swapped-audio rows (:func:`episode_outcome`): of those grasped, how many ended in the bin the fed audio
    asks for (``follows_audio``), in the other bin (``against_audio``) or in none; ``follow_rate`` of grasped."""
    grasped = [r for r in rows if r["grasped"] and r["audio_bin"] is not None]
    k = sum(r["outcome"] == r["audio_bin"] for r in grasped)
    against = sum(r["outcome"] in bins and r["outcome"] != r["audio_bin"] for r in grasped)
    return {"episodes": len(rows), "grasped": len(grasped), "follows_audio": k, "against_audio": against,
            "no_bin": len(grasped) - k - against, "follow_rate": round(k / len(grasped), 4) if grasped else None,
            "ci95": list(wilson(k, len(grasped)))}


def _pairs(paired: list[dict], conditions: list[str], bins) -> dict:
    """Scene pairs: how many ended in one bin under every condition, and the ceiling without audio."""
    def outcomes(p):
        return [p[c]["outcome"] for c in conditions]

    same = sum(len(set(outcomes(p))) == 1 and outcomes(p)[0] in bins for p in paired)
    different = sum(all(o in bins for o in outcomes(p)) and len(set(outcomes(p))) > 1 for p in paired)
    return {"same_bin": same, "different_bin": different,
            "vision_ceiling": {"max_successes": len(paired), "rate": round(1 / len(conditions), 4) if paired else None,
                               "successes_in_pairs": sum(bool(p[c]["success"]) for p in paired for c in conditions)}}


def episode_bins(ep: EpisodeReader, default=BINS) -> tuple[str, ...]:
    """The outcomes that are a decision for this episode: its ``bins`` label when it has one (comma-separated;
    ``none``: a task without a bin decision, e.g. pick-and-pour), else ``default``."""
    said = ep.labels.get("bins", "")
    if not said:
        return tuple(default)
    return () if said == "none" else tuple(b for b in said.split(",") if b)


def success_table(dataset, *, episode_ids=None, bins=None) -> dict:
    """The success table of the rollouts in ``dataset`` (a folder or a :class:`Dataset`), optionally only
    the episodes ``episode_ids``. JSON-able::

        {"dataset": str, "episodes": int, "chance": 0.5, "bins": ["left", "right"],
         "conditions": {cond: {"episodes" (judged), "successes", "success_rate" (None: none judged),
                               "ci95": [lo, hi], "grasp_missed", "wrong_bin", "dropped", "unjudged",
                               and one count per other class a ``failure`` label names}},
         "overall": {same keys},
         "scene_pairs": {"conditions": [c1, c2, ...], "pairs": int (scenes recorded under every condition),
                         "all": int (pairs right under every condition), "none": int,
                         "only": {cond: int (right under this condition alone)},
                         "same_bin": int (pairs that ended in one bin under every condition),
                         "different_bin": int (pairs that ended in different bins),
                         "vision_ceiling": {"max_successes": pairs (one per pair: the most a policy that does
                                            not listen can reach), "rate": 1 / len(conditions),
                                            "successes_in_pairs": int},
                         "scenes": [{"scene": str, cond: outcome or None, ..., "successes": int}, ...]},
         "swapped_audio" (only when some episodes were fed the other condition's audio):
             {"episodes", "grasped", "follows_audio" (grasped, in the bin the fed audio asks for),
              "against_audio" (grasped, in the other bin), "no_bin", "follow_rate" (of grasped),
              "ci95", "by_condition": {cond: same keys}} (without bins only {"episodes"}),
         "grasp_closes" (only when the rollouts recorded ``jaws_closed`` events): :func:`grasp_closes`,
         "details": [episode_outcome(...) rows, ordered by condition, then scene]}

    ``bins``: the outcomes that are a decision; None: the episodes' ``bins`` label (``episode_bins``), the
    default ``BINS`` without one. Empty (a task with no bin decision, e.g. pick-and-pour's ``bins=none``):
    ``chance`` is None and the scene pairs have no ``same_bin`` / ``different_bin`` / ``vision_ceiling``.
    Conditions appear in the order first recorded. ``ci95`` is the Wilson interval. Scene pairs pair
    episodes of one scene with the same audio treatment (swapped with swapped, plain with plain).
    """
    ds = dataset if isinstance(dataset, Dataset) else Dataset.open(dataset)
    wanted = None if episode_ids is None else set(episode_ids)
    rows, said = [], set()
    for entry in ds.entries:
        if wanted is not None and entry["episode_id"] not in wanted:
            continue
        with EpisodeReader(ds.episode_path(entry)) as ep:
            own = tuple(bins) if bins is not None else episode_bins(ep)
            said.add(own)
            rows.append(episode_outcome(ep, bins=own))
    if bins is None:  # the episodes' own (their ``bins`` label), when they agree
        bins = said.pop() if len(said) == 1 else BINS
    conditions = list(dict.fromkeys(r["condition"] for r in rows))
    rows.sort(key=lambda r: (conditions.index(r["condition"]), _scene_key(r["scene"])))
    by_scene: dict[tuple, dict[str, dict]] = {}
    for r in rows:
        if r["scene"] != NO_SCENE:
            by_scene.setdefault((r["scene"], r["swapped"]), {})[r["condition"]] = r
    scenes, paired = [], []
    for key in sorted(by_scene, key=lambda k: (k[1], _scene_key(k[0]))):
        scene = key[0]
        per = by_scene[key]
        scenes.append({"scene": scene, **({"swapped_audio": True} if key[1] else {}), **{c: per[c]["outcome"] if c in per else None for c in conditions},
                       "successes": sum(bool(per[c]["success"]) for c in per)})
        if len(conditions) > 1 and all(c in per and per[c]["success"] is not None for c in conditions):
            paired.append(per)
    only = {c: sum(bool(p[c]["success"]) and not any(p[o]["success"] for o in conditions if o != c) for p in paired)
            for c in conditions}
    table = {
        "dataset": str(ds.root), "episodes": len(rows), "chance": round(1 / len(bins), 4) if bins else None,
        "bins": list(bins),
        "conditions": {c: _counts([r for r in rows if r["condition"] == c]) for c in conditions},
        "overall": _counts(rows),
        "scene_pairs": {"conditions": conditions, "pairs": len(paired),
                        "all": sum(all(p[c]["success"] for c in conditions) for p in paired),
                        "none": sum(not any(p[c]["success"] for c in conditions) for p in paired),
                        "only": only, **(_pairs(paired, conditions, bins) if bins else {}), "scenes": scenes},
    }
    swapped = [r for r in rows if r["swapped"]]
    if swapped and bins:
        table["swapped_audio"] = {**follows_audio(swapped, bins), "by_condition": {
            c: follows_audio([r for r in swapped if r["condition"] == c], bins) for c in conditions}}
    elif swapped:  # no bin to follow: the control is the success rate itself (``conditions``)
        table["swapped_audio"] = {"episodes": len(swapped)}
    closes = grasp_closes(rows)
    if closes:
        table["grasp_closes"] = closes
    table["details"] = rows
    return table


def grasp_closes(rows: list[dict]) -> dict:
    """Where the jaws closed, from rows of :func:`episode_outcome` that recorded ``jaws_closed`` events
    ({} when none did): for the grasp misses, how many closed at all (``closed``) and their closest close
    (``miss_mm``: median, min, max); for the grasped rollouts the median offset of the close that held;
    ``radius_mm`` the grasp radius. Misses a few mm beyond the radius are localisation errors."""
    if not any(r.get("closest_close_mm") is not None for r in rows):
        return {}

    def spread(values: list[float]) -> dict:
        if not values:
            return {"median": None, "min": None, "max": None}
        return {"median": round(statistics.median(values), 2), "min": round(min(values), 2), "max": round(max(values), 2)}

    missed = [r for r in rows if r["failure"] == "grasp_missed"]
    near = [r["closest_close_mm"] for r in missed if r.get("closest_close_mm") is not None]
    held = [r["closest_close_mm"] for r in rows if r["grasped"] and r.get("closest_close_mm") is not None]
    radius = next((r["grasp_radius_mm"] for r in rows if r.get("grasp_radius_mm") is not None), None)
    return {"radius_mm": radius, "missed": {"rollouts": len(missed), "closed": len(near), "miss_mm": spread(near)},
            "grasped": {"rollouts": sum(bool(r["grasped"]) for r in rows), "offset_mm": spread(held)}}


_COUNT_KEYS = {"episodes", "successes", "success_rate", "ci95", "unjudged", *FAILURES}


def format_table(table: dict) -> str:
    """The text form of :func:`success_table`: one line per condition, the overall line, the scene pairs."""
    chance = "  - " if table["chance"] is None else f"{table['chance']:.2f}"

    def line(name: str, c: dict) -> str:
        rate = "  - " if not c["episodes"] else f"{c['success_rate']:.2f}"
        others = [f"{f} {c[f]}" for f in c if f not in _COUNT_KEYS and c[f]]
        return (f"  {name:<10s} {rate} [{c['ci95'][0]:.2f}, {c['ci95'][1]:.2f}] {c['successes']:>3d}/{c['episodes']:<3d}"
                f" {c['grasp_missed']:>7d} {c['wrong_bin']:>9d} {c['dropped']:>7d}   {chance}"
                + (f"   ({c['unjudged']} not judged)" if c["unjudged"] else "")
                + (f"   (other failures: {', '.join(others)})" if others else ""))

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
        if "vision_ceiling" in sp:
            out.append(f"  same bin under both {sp['same_bin']}, different bins {sp['different_bin']}; a policy that "
                       f"does not listen succeeds at most once per pair ({sp['vision_ceiling']['max_successes']} "
                       f"of {sp['pairs'] * len(sp['conditions'])})")
    f = table.get("swapped_audio")
    if f and "follow_rate" not in f:
        out.append(f"  swapped audio: {f['episodes']} rollouts fed the other condition's audio")
    elif f:
        rate = "-" if f["follow_rate"] is None else f"{f['follow_rate']:.2f}"
        out.append(f"  swapped audio: {f['episodes']} rollouts fed the other condition's audio; of {f['grasped']} "
                   f"grasped, {f['follows_audio']} went to the audio's bin ({rate} [{f['ci95'][0]:.2f}, "
                   f"{f['ci95'][1]:.2f}]), {f['against_audio']} to the other, {f['no_bin']} to no bin")
    g = table.get("grasp_closes")
    if g and g["missed"]["rollouts"]:
        m = g["missed"]
        where = (f"; closest close median {m['miss_mm']['median']:.1f} mm from the object "
                 f"[{m['miss_mm']['min']:.1f}, {m['miss_mm']['max']:.1f}]" if m["closed"] else "")
        held = g["grasped"]["offset_mm"]["median"]
        out.append(f"  grasp misses: {m['rollouts']}, jaws closed in {m['closed']}{where}; grasp radius "
                   f"{g['radius_mm']:.0f} mm" + (f"; held grasps closed {held:.1f} mm off (median)" if held is not None else ""))
    out.append("  missed: never held the cap; wrong bin: held it, chose the other bin; dropped: held it, no bin")
    return "\n".join(out)
