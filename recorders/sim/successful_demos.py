"""Demonstrations that all succeeded (``miccheck synth TASK --successes-only``): the paper's protocol is 20
*successful* demonstrations, 10 per condition; a scripted expert, like a person, fails some scenes (a crushed or
slipped cap), and an operator discards those and records another scene.

:func:`write_successful_demonstrations` records ``attempts`` times as many scenes as asked into a staging dataset
inside the output folder, keeps, in scene order, the first ``episodes / conditions`` scenes of each condition whose
demonstration succeeded (with paired scenes: the first scenes that succeeded under *every* condition, so the pairs
stay whole), moves their files into the output dataset under their own episode ids, and deletes the rest. Nothing
outside the output folder is touched; a folder that already holds a dataset is refused (its episodes were not
chosen this way).
"""
from __future__ import annotations

import shutil
from pathlib import Path

__all__ = ["STAGING", "write_successful_demonstrations"]

STAGING = ".staging-demos"  # the staging dataset's folder inside the output folder, gone when done


def _row(entry: dict) -> dict:
    """A manifest entry as the summary lists it: id, scene, condition, outcome, success."""
    labels = entry.get("labels") or {}
    return {"episode_id": entry["episode_id"], "scene": labels.get("scene"), "condition": labels.get("condition"),
            "outcome": labels.get("outcome"), "success": bool(entry.get("success"))}


def _stratified(groups: list[list[dict]], per_condition: int, key: str) -> list[list[dict]]:
    """Of ``groups`` (each a scene's successful episodes, in scene order), the first whose label ``key`` (a
    draw in [0, 1)) lies in each ``1 / per_condition`` of the range, then, for strata none fell in, the first
    ones left."""
    chosen: dict[int, list[dict]] = {}
    for g in groups:
        k = min(int(float(g[0]["labels"][key]) * per_condition), per_condition - 1)
        chosen.setdefault(k, g)
    rest = [g for g in groups if all(g is not c for c in chosen.values())]
    picked = list(chosen.values()) + rest[:max(0, per_condition - len(chosen))]
    order = {id(g): i for i, g in enumerate(groups)}
    return sorted(picked, key=lambda g: order[id(g)])


def _kept_scenes(episodes: list[dict], per_condition: int, paired: bool, stratify: str | None = None) -> list[dict]:
    """The staged entries kept: by scene (in order), the successful ones, ``per_condition`` of each condition.
    An episode without a ``scene`` label (sound sorting's direct writer) has the scene of its place in the
    recording order: i, or i // conditions when paired. ``stratify`` (paired scenes only): the label holding
    each scene's draw in [0, 1) (spread scenes): one scene per ``1 / per_condition`` of that range, the first
    that succeeded there (``_stratified``), rather than the first ones."""
    conditions = sorted({str((e.get("labels") or {}).get("condition")) for e in episodes})
    scenes: dict[str, list[dict]] = {}
    for i, e in enumerate(sorted(episodes, key=lambda e: e["episode_id"])):
        scene = (e.get("labels") or {}).get("scene")
        scenes.setdefault(str(scene if scene is not None else (i // len(conditions) if paired else i)), []).append(e)
    if stratify and paired:
        whole = [[e for e in g if e.get("success")] for g in scenes.values()]
        whole = [g for g in whole if len(g) == len(conditions)]
        return [e for g in _stratified(whole, per_condition, stratify) for e in g]
    kept, count = [], {c: 0 for c in conditions}
    for group in scenes.values():
        ok = [e for e in group if e.get("success")]
        if paired:
            if len(ok) == len(conditions) and min(count.values()) < per_condition:
                kept += ok
                for e in ok:
                    count[str(e["labels"]["condition"])] += 1
            continue
        for e in ok:
            c = str(e["labels"]["condition"])
            if count[c] < per_condition:
                kept.append(e)
                count[c] += 1
    return kept


def write_successful_demonstrations(write_demonstrations, dataset_root: str | Path, *, episodes: int = 20,
                                    seed: int = 0, paired: bool = False, attempts: int = 3, conditions: int = 2,
                                    stratify: str | None = None, **kwargs) -> dict:
    """``episodes`` successful demonstrations of a task (its rig's ``write_demonstrations``, which alternates
    ``conditions`` conditions) in a new dataset.

    ``stratify``: the label of each scene's spread draw (``_kept_scenes``). Returns the summary
    ``write_demonstrations`` gives for the kept episodes, plus ``recorded`` (how many were
    recorded to find them) and ``discarded`` (episode_id, scene, condition, outcome of each one left out).
    ``DatasetError`` when ``attempts * episodes`` recorded scenes do not hold enough successes, or when the folder
    already holds a dataset.
    """
    from miccheck_data import Dataset
    from miccheck_data.errors import DatasetError

    root = Path(dataset_root)
    if Dataset.is_dataset(root):
        raise DatasetError(root, "manifest.json", "a dataset already exists here; successful demonstrations "
                                                  "go into a new folder")
    n_cond = int(conditions)
    if episodes % n_cond:
        raise DatasetError(root, "episodes", f"{episodes} is not a whole number per condition ({n_cond} conditions)")
    staging = root / STAGING
    if staging.exists():
        shutil.rmtree(staging)  # a staging folder left by an interrupted run: only ever what this function wrote
    try:
        extra = {"paired": True} if paired else {}
        write_demonstrations(staging, episodes=episodes * attempts, seed=seed, **extra, **kwargs)
        staged = Dataset.open(staging)
        kept = _kept_scenes(staged.entries, episodes // n_cond, paired, stratify)
        if len(kept) < episodes:
            ok = sum(bool(e.get("success")) for e in staged.entries)
            raise DatasetError(root, "episodes", f"{ok} of {len(staged.entries)} recorded demonstrations succeeded"
                             f"{' (whole pairs counted)' if paired else ''}, {len(kept)} usable, {episodes} asked "
                             f"for: more attempts needed")
        ds = Dataset.create(root, name=staged.name)
        moved = []
        for e in sorted(kept, key=lambda e: e["episode_id"]):
            src = staged.episode_path(e)
            dst = root / src.parent.name / src.name
            shutil.move(str(src), str(dst))
            moved.append(dst)
        ds.add_episodes(moved)
        ids = {e["episode_id"] for e in kept}
        discarded = [_row(e) for e in staged.entries if e["episode_id"] not in ids]
        recorded = len(staged.entries)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    ds = Dataset.open(root)
    eps = [{**_row(e), "duration_s": round(float(e.get("duration_s", 0)), 3)} for e in ds.entries]
    return {"root": str(root), "episodes": eps, "success_rate": 1.0, "recorded": recorded, "discarded": discarded}
