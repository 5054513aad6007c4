"""Paired-scene and successes-only demonstrations (``miccheck synth TASK --paired-scenes --successes-only``)."""
from __future__ import annotations

import subprocess
import sys

import pytest

from miccheck_data import Dataset
from miccheck_data.errors import DatasetError
from miccheck_data.validate import validate_path
from recorders.sim.plans import alternating_plans
from recorders.sim.successful_demos import STAGING, _kept_scenes, write_successful_demonstrations


def plans(paired: bool):
    return alternating_plans(conditions=("a", "b"), episodes=6, seed=3, max_seconds=1.0, task="t",
                             labels_base={}, notes="", paired=paired)


def test_paired_plans_show_each_scene_under_both_conditions():
    got = [(p.labels["condition"], p.labels["scene"], p.labels["scene_seed"]) for p in plans(True)]
    assert got == [("a", "0", "3-0"), ("b", "0", "3-0"), ("a", "1", "3-1"), ("b", "1", "3-1"),
                   ("a", "2", "3-2"), ("b", "2", "3-2")]
    assert [p.labels["scene"] for p in plans(False)] == ["0", "1", "2", "3", "4", "5"]


def entry(i, scene, cond, ok):
    return {"episode_id": f"ep_{i:06d}", "labels": {"scene": str(scene), "condition": cond}, "success": ok}


def test_kept_scenes_keep_whole_pairs_and_balance_conditions():
    staged = [entry(0, 0, "a", True), entry(1, 0, "b", False),   # pair 0 broken: both out
              entry(2, 1, "a", True), entry(3, 1, "b", True),
              entry(4, 2, "a", True), entry(5, 2, "b", True),
              entry(6, 3, "a", True), entry(7, 3, "b", True)]    # one pair more than asked
    assert [e["episode_id"] for e in _kept_scenes(staged, 2, paired=True)] == [
        "ep_000002", "ep_000003", "ep_000004", "ep_000005"]
    single = [entry(0, 0, "a", False), entry(1, 1, "b", True), entry(2, 2, "a", True), entry(3, 3, "b", True),
              entry(4, 4, "a", True), entry(5, 5, "b", True)]
    assert [e["episode_id"] for e in _kept_scenes(single, 2, paired=False)] == [
        "ep_000001", "ep_000002", "ep_000003", "ep_000004"]


def test_episodes_without_a_scene_label_pair_by_recording_order():
    staged = [{"episode_id": f"ep_{i:06d}", "labels": {"condition": "ab"[i % 2]}, "success": i != 1} for i in range(6)]
    assert [e["episode_id"] for e in _kept_scenes(staged, 2, paired=True)] == [
        "ep_000002", "ep_000003", "ep_000004", "ep_000005"]


def test_pick_and_pour_successes_only_keeps_whole_successful_pairs(tmp_path):
    from recorders.sim.pick_and_pour.rig import write_demonstrations

    root = tmp_path / "demos"
    summary = write_successful_demonstrations(write_demonstrations, root, episodes=2, seed=0, paired=True, attempts=2)
    ds = Dataset.open(root)
    assert len(ds.entries) == 2 and all(e["success"] for e in ds.entries)
    assert {e["labels"]["condition"] for e in ds.entries} == {"soft", "stiff"}
    assert len({e["labels"]["scene"] for e in ds.entries}) == 1  # one scene, both caps
    assert summary["recorded"] == 4 and len(summary["discarded"]) == 2  # scene 1: the soft cap was crushed
    assert not (root / STAGING).exists()
    assert sorted(p.name for p in (root / "episodes").iterdir()) == sorted(e["file"].split("/")[-1] for e in ds.entries)
    assert validate_path(root) == []
    with pytest.raises(DatasetError, match="already exists"):
        write_successful_demonstrations(write_demonstrations, root, episodes=2)


def test_too_few_successes_is_one_clear_error_and_leaves_no_dataset(tmp_path):
    def never(root, *, episodes, seed, **kw):
        Dataset.create(root)  # an empty staging dataset: nothing succeeded
        return {}

    with pytest.raises(DatasetError, match=r"0 of 0 recorded demonstrations succeeded"):
        write_successful_demonstrations(never, tmp_path / "out", episodes=2)
    assert not Dataset.is_dataset(tmp_path / "out") and not (tmp_path / "out" / STAGING).exists()


def test_synth_refuses_an_existing_dataset_in_one_line(tmp_path):
    Dataset.create(tmp_path / "ds")
    p = subprocess.run([sys.executable, "-m", "miccheck_data.cli", "synth", "material-sorting", str(tmp_path / "ds"),
                        "--episodes", "2", "--successes-only"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("miccheck: error: ") and "manifest.json" in lines[0], lines


def spread_entry(i, scene, cond, ok, u):
    e = entry(i, scene, cond, ok)
    e["labels"]["hold_u"] = f"{u:.6f}"
    return e


def test_stratified_demonstrations_keep_one_scene_per_stratum_then_fill_the_gaps():
    # Four scenes' draws: 0.10 and 0.20 share the lower half, 0.40 too; 0.70 is the only upper one.
    us = [0.10, 0.20, 0.40, 0.70]
    staged = [spread_entry(2 * s + k, s, "ab"[k], True, u) for s, u in enumerate(us) for k in range(2)]
    kept = _kept_scenes(staged, 2, paired=True, stratify="hold_u")
    assert [e["labels"]["scene"] for e in kept] == ["0", "0", "3", "3"]  # the first of each half, scene order
    # Without the upper scene's success, the gap is filled with the first scene left: the second lower one.
    staged[7]["success"] = False
    kept = _kept_scenes(staged, 2, paired=True, stratify="hold_u")
    assert [e["labels"]["scene"] for e in kept] == ["0", "0", "1", "1"]
    assert [e["labels"]["scene"] for e in _kept_scenes(staged, 2, paired=True)] == ["0", "0", "1", "1"]


def test_spread_holding_forces_cover_the_range_and_leave_the_rest_of_the_scene(tmp_path):
    import numpy as np

    from recorders.sim.unplugging.rig import SPREAD_LABEL, UnpluggingRig, record_demonstrations
    from recorders.sim.unplugging.world import spread_hold_u

    for seed in range(5):
        for first in (0, 7, 20):
            u = np.sort([spread_hold_u(seed, first + i) for i in range(10)])
            assert 0 <= u[0] and u[-1] < 1
            # any ten consecutive scenes: no gap wider than 0.17 of the range, ends included
            assert np.diff(np.concatenate([[0.0], u, [1.0]])).max() < 0.17
    assert spread_hold_u(3, 4) == spread_hold_u(3, 4) != spread_hold_u(4, 4)
    rigs = {spread: UnpluggingRig(seed=2, spread_scenes=spread) for spread in (False, True)}
    for rig in rigs.values():
        from recorders.episode import EpisodePlan

        rig.begin_episode(EpisodePlan(seconds=1.0, labels={"condition": "tight", "scene": "5"}), 0)
    plain, spread = rigs[False].sim, rigs[True].sim
    assert spread.hold_u == spread_hold_u(2, 5) != plain.hold_u
    assert np.array_equal(spread.socket_xy, plain.socket_xy) and np.array_equal(spread.q, plain.q)
    ds = Dataset.create(tmp_path / "ds")
    results = record_demonstrations(ds, episodes=2, seed=2, paired=True, spread_scenes=True, max_seconds=1.0)
    assert [float(r.labels[SPREAD_LABEL]) for r in results] == [pytest.approx(spread_hold_u(2, 0), abs=1e-6)] * 2
