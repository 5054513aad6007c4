"""Pool ``miccheck eval act`` evaluations (``eval_sound_sorting.json``, one per scene set) into the
figures of a closed-loop result file, and result files (one per demonstration seed) into a summary.

Used by ``reproduce_act_preset.py`` (one demonstration seed, several scene sets) and
``ablation_summary.py`` (several demonstration seeds). Counts, never rates, are pooled; every pooled
rate carries its 95% Wilson interval.
"""
from __future__ import annotations

from miccheck_data.rollouts import BINS, follows_audio, wilson


def pool_conditions(evals: list[dict]) -> dict:
    """Per condition over the scene sets: ``success_rate``, ``successes``, ``episodes``, ``ci95``,
    ``per_scene_set`` ({seed: rate}), ``grasp_missed``, ``wrong_bin`` (a wrong decision),
    ``dropped`` and ``wrong_or_failed_after_grasp`` (wrong_bin + dropped)."""
    conditions = {}
    for cond in evals[0]["success_rate"]:
        k = sum(e["successes"][cond] for e in evals)
        n = sum(e["episodes_per_condition"] for e in evals)
        details = [d for e in evals for d in e["details"] if d.get("condition") == cond]
        missed = sum(1 for d in details if not d.get("grasped", True))
        wrong = sum(1 for d in details if d.get("failure") == "wrong_bin")
        conditions[cond] = {"success_rate": round(k / n, 3), "successes": k, "episodes": n, "ci95": list(wilson(k, n)),
                            "per_scene_set": {str(e["seed"]): e["success_rate"][cond] for e in evals},
                            "grasp_missed": missed, "wrong_or_failed_after_grasp": n - k - missed,
                            "wrong_bin": wrong, "dropped": n - k - missed - wrong}
    return conditions


def scene_pairs_of(table: dict, bins=BINS) -> dict:
    """One success table's scene pairs (from its per-scene list, so tables of any version do):
    ``pairs``, ``same_bin``, ``different_bin``, ``right_under_both``, ``neither``, ``successes_in_pairs``."""
    sp = table["scene_pairs"]
    conds = sp["conditions"]
    out = {"pairs": 0, "same_bin": 0, "different_bin": 0, "right_under_both": 0, "neither": 0, "successes_in_pairs": 0}
    if len(conds) < 2:
        return out
    for s in sp["scenes"]:
        outcomes = [s.get(c) for c in conds]
        if any(o is None for o in outcomes) or s.get("swapped_audio"):
            continue
        out["pairs"] += 1
        in_bins = all(o in bins for o in outcomes)
        out["same_bin"] += in_bins and len(set(outcomes)) == 1
        out["different_bin"] += in_bins and len(set(outcomes)) > 1
        out["right_under_both"] += s["successes"] == len(conds)
        out["neither"] += s["successes"] == 0
        out["successes_in_pairs"] += s["successes"]
    return out


def add_ceiling(pairs: dict, n_conditions: int = 2) -> dict:
    """``pairs`` with ``vision_ceiling``: a policy that does not listen succeeds at most once per pair."""
    return {**pairs, "vision_ceiling": {"max_successes": pairs["pairs"],
                                        "rate": round(1 / n_conditions, 4) if pairs["pairs"] else None}}


def pool_scene_pairs(evals: list[dict]) -> dict:
    """Scene pairs summed over the scene sets, the vision ceiling, and ``per_scene_set``."""
    per = {str(e["seed"]): scene_pairs_of(e["table"]) for e in evals}
    total = {k: sum(p[k] for p in per.values()) for k in next(iter(per.values()))}
    return {**add_ceiling(total), "per_scene_set": per}


def pool_swapped(evals: list[dict]) -> dict:
    """The swapped-audio evaluations: whether decisions follow the fed audio (``follows_audio`` over the
    grasped rollouts, Wilson interval), per condition and per scene set, and the successes (judged by the
    episode's real condition: a listening policy should fail them)."""
    rows = [r for e in evals for r in e["table"]["details"] if r.get("swapped")]
    conds = list(dict.fromkeys(r["condition"] for r in rows))
    k = sum(bool(r["success"]) for r in rows)
    return {**follows_audio(rows), "successes": k, "success_rate": round(k / len(rows), 3) if rows else None,
            "by_condition": {c: follows_audio([r for r in rows if r["condition"] == c]) for c in conds},
            "per_scene_set": {str(e["seed"]): follows_audio([r for r in e["table"]["details"] if r.get("swapped")])
                              ["follow_rate"] for e in evals}}
