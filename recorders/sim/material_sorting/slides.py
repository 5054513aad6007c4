"""Did a policy make the sound it sorts by? How far each recorded rollout slid the pad pressed on the table.

    python -m recorders.sim.material_sorting.slides ROLLOUTS [ROLLOUTS ...] [--json]

The face of the pad is heard only while it slides pressed on the table (``env.MaterialSortingSim``), and the
demonstrations slide it about 60 mm (two 30 mm strokes). A policy that lifts the pad, or holds it a
millimetre above the table, hears nothing of the film or the paper, and its bin cannot follow the sound:
this table tells that failure from not listening. ``ROLLOUTS``: a dataset folder of material-sorting
rollouts (``miccheck eval act RUN --sim material-sorting``: ``RUN/eval_.../rollouts``) or demonstrations;
every episode's ``sim_outcome`` event (``rig.MaterialSortingRig.end_episode``) carries ``slid_m``.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys

__all__ = ["SLID_ENOUGH_MM", "slide_rows", "slide_summary"]

#: A slide at least this long (mm, pressed) counts as the informative contact: one of the demonstrated strokes.
SLID_ENOUGH_MM = 30.0


def slide_rows(root) -> list[dict]:
    """``root``: a dataset folder or ``Dataset``. One row per episode: ``episode_id``, ``condition``, ``slid_mm`` (None: no ``sim_outcome`` event),
    ``squeak_bursts``, ``fibre_ticks``."""
    from miccheck_data import Dataset

    ds = root if isinstance(root, Dataset) else Dataset.open(root)
    rows = []
    for entry, ep in zip(ds.entries, ds):
        with ep:
            said = [e.data for e in ep.events() if e.kind == "sim_outcome"]
        d = said[-1] if said else {}
        slid = d.get("slid_m")
        rows.append({"episode_id": entry["episode_id"], "condition": entry.get("labels", {}).get("condition", ""),
                     "slid_mm": None if slid is None else round(1e3 * float(slid), 1),
                     "squeak_bursts": d.get("squeak_bursts"), "fibre_ticks": d.get("fibre_ticks")})
    return rows


def _summary(rows: list[dict]) -> dict:
    slid = [r["slid_mm"] for r in rows if r["slid_mm"] is not None]
    return {"rollouts": len(rows), "recorded": len(slid),
            "slid_enough": sum(s >= SLID_ENOUGH_MM for s in slid),
            "median_mm": round(statistics.median(slid), 1) if slid else None}


def slide_summary(root) -> dict:
    """``{"slid_enough_mm": SLID_ENOUGH_MM, "overall": {...}, "conditions": {cond: {...}}}``, each ``{...}``:
    ``rollouts``, ``recorded`` (with a slide figure), ``slid_enough`` (slid >= ``SLID_ENOUGH_MM`` pressed),
    ``median_mm``."""
    rows = slide_rows(root)
    conditions = list(dict.fromkeys(r["condition"] for r in rows))
    return {"slid_enough_mm": SLID_ENOUGH_MM, "overall": _summary(rows),
            "conditions": {c: _summary([r for r in rows if r["condition"] == c]) for c in conditions}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("rollouts", nargs="+")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    out = {root: slide_summary(root) for root in args.rollouts}
    if args.json:
        print(json.dumps(out, indent=1))
        return 0
    for root, s in out.items():
        o = s["overall"]
        per = "; ".join(f"{c} {v['slid_enough']}/{v['rollouts']}" for c, v in s["conditions"].items())
        print(f"{root}: slid >= {SLID_ENOUGH_MM:g} mm pressed in {o['slid_enough']}/{o['rollouts']} ({per}); "
              f"median {o['median_mm']} mm")
    return 0


if __name__ == "__main__":
    sys.exit(main())
