"""Where two arms differ in pick-and-pour, beyond the success rate: how far they closed, how hard they held,
where they slipped (issue 16 item 5).

    python -m recorders.sim.pick_and_pour.grasp_table ROLLOUTS [ROLLOUTS ...] [--json]

``ROLLOUTS``: a dataset folder of recorded pick-and-pour rollouts (``miccheck rollout RUN OUT --sim
pick-and-pour``, ``miccheck eval act RUN --sim pick-and-pour``: ``RUN/eval_.../rollouts``). Every rollout
carries the labels the rig writes (``rig.PickAndPourRig.end_episode``); the direct simulator's
``PickAndPourSim.summary()`` gives the same fields (``rows_from_summaries``), so scripted arms and recorded
policies go through one table.
"""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from miccheck_data.rollouts import wilson

from .env import PHASES

__all__ = ["rows_from_dataset", "rows_from_summaries", "grasp_summary", "format_grasp_table"]


def _num(text: str):
    return None if text in ("", None) else float(text)


def rows_from_dataset(root) -> list[dict]:
    """One row per recorded rollout: condition, success, outcome, closing_mm, max_closing_mm, grip_force_n,
    slips (per phase), dropped_in, crush."""
    from miccheck_data import Dataset

    rows = []
    for entry in Dataset.open(root).entries:
        lab = entry["labels"]
        rows.append({"condition": lab.get("condition", ""), "success": bool(entry.get("success")),
                     "outcome": lab.get("outcome", "none"), "closing_mm": _num(lab.get("closing_mm", "")),
                     "max_closing_mm": _num(lab.get("max_closing_mm", "")),
                     "grip_force_n": _num(lab.get("grip_force_n", "")),
                     "slips": {p: int(lab.get(f"slips_{p}", "0") or 0) for p in PHASES},
                     "dropped_in": lab.get("dropped_in") or None, "crush": lab.get("crush") or None})
    return rows


def rows_from_summaries(summaries: list[dict], conditions: list[str]) -> list[dict]:
    """The same rows from ``PickAndPourSim.summary()`` dicts (and their conditions)."""
    return [{"condition": c, "success": bool(s["success"]), "outcome": s["outcome"],
             "closing_mm": (s["grasp"] or {}).get("closing_mm"), "max_closing_mm": s["max_closing_mm"],
             "grip_force_n": (s["grasp"] or {}).get("force_n"), "slips": dict(s["slips"]),
             "dropped_in": s["dropped_in"], "crush": s["crush"]} for s, c in zip(summaries, conditions)]


def _stats(values: list) -> dict:
    v = np.asarray([x for x in values if x is not None], dtype=np.float64)
    if not len(v):
        return {"n": 0}
    p10, p50, p90 = np.percentile(v, [10, 50, 90])
    return {"n": int(len(v)), "mean": round(float(v.mean()), 3), "p10": round(float(p10), 3),
            "median": round(float(p50), 3), "p90": round(float(p90), 3)}


def grasp_summary(rows: list[dict]) -> dict:
    """Per condition and overall: ``episodes``, ``successes``, ``success_rate``, ``ci95`` (Wilson), ``outcomes``
    (counts), ``max_closing_mm`` / ``closing_mm`` (setpoint past the cap's diameter, mm: deepest while
    touching / at lift-off) and ``grip_force_n`` (at lift-off) statistics, ``slips`` (per phase: slips,
    drops among them), ``crushes`` (per mode)."""
    def one(rs: list[dict]) -> dict:
        n, k = len(rs), sum(r["success"] for r in rs)
        outcomes: dict[str, int] = {}
        for r in rs:
            outcomes[r["outcome"]] = outcomes.get(r["outcome"], 0) + 1
        crushes: dict[str, int] = {}
        for r in rs:
            if r["crush"]:
                crushes[r["crush"]] = crushes.get(r["crush"], 0) + 1
        return {"episodes": n, "successes": k, "success_rate": round(k / n, 4) if n else None,
                "ci95": list(wilson(k, n)), "outcomes": outcomes,
                "max_closing_mm": _stats([r["max_closing_mm"] for r in rs]),
                "closing_mm": _stats([r["closing_mm"] for r in rs]),
                "grip_force_n": _stats([r["grip_force_n"] for r in rs]),
                "slips": {p: {"slips": sum(r["slips"][p] for r in rs), "drops": sum(r["dropped_in"] == p for r in rs)}
                          for p in PHASES},
                "crushes": crushes}
    conditions = list(dict.fromkeys(r["condition"] for r in rows))
    return {"conditions": {c: one([r for r in rows if r["condition"] == c]) for c in conditions}, "overall": one(rows)}


def format_grasp_table(name: str, summary: dict) -> str:
    """Text: one line per condition and overall."""
    out = [f"{name}", f"  {'condition':<9s} {'rate':>4s} {'95% Wilson':<12s} {'k/n':>6s}  {'closing mm':>10s} "
                      f"{'force N':>7s}  slips lift/carry/tilt (drops)  crushes  outcomes"]
    for cond, c in [*summary["conditions"].items(), ("overall", summary["overall"])]:
        rate = "  - " if c["success_rate"] is None else f"{c['success_rate']:.2f}"
        cl = c["max_closing_mm"]
        f = c["grip_force_n"]
        slips = "/".join(f"{c['slips'][p]['slips']}({c['slips'][p]['drops']})" for p in PHASES)
        out.append(f"  {cond:<9s} {rate} [{c['ci95'][0]:.2f}, {c['ci95'][1]:.2f}] "
                   f"{c['successes']:>2d}/{c['episodes']:<3d} {cl.get('median', float('nan')):>10.2f} {f.get('median', float('nan')):>7.2f}  {slips:<29s} "
                   f"{sum(c['crushes'].values()):>7d}  {json.dumps(c['outcomes'])}")
    out.append("  closing: median setpoint past the cap's diameter (deepest while touching); force: median at lift-off")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("rollouts", nargs="+", help="dataset folders of recorded pick-and-pour rollouts")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    tables = {str(r): grasp_summary(rows_from_dataset(r)) for r in args.rollouts}
    if args.json:
        print(json.dumps(tables, indent=1))
    else:
        print("\n".join(format_grasp_table(name, t) for name, t in tables.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
