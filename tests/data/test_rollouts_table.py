"""The success table of recorded rollouts (miccheck_data.rollouts), on small hand-built datasets of real episodes."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from conftest import T0, write_episode
from miccheck_data import Dataset
from miccheck_data.rollouts import format_table, success_table, wilson


def add_rollout(ds, condition, scene, *, outcome=None, success, grasp=True, landed=None, impacts=0, seed=0,
                audio=None, closes=()):
    """One short real episode labelled like a recorded sound-sorting rollout (``audio``: (condition, bin)
    of the audio fed, as the rig labels a rollout)."""
    labels = {"task": "sound_sorting", "condition": condition, "scene": str(scene)}
    if audio is not None:
        labels["audio_condition"], labels["audio_bin"] = audio
    if outcome is not None:
        labels["outcome"] = outcome

    def make(**kw):
        wr = ds.new_episode(**kw)
        for j, miss in enumerate(closes):  # where the jaws closed, as the simulators record it
            wr.add_event(T0 + 5_000 + j, "jaws_closed", miss_mm=miss, radius_mm=14.0)
        if grasp:
            wr.add_event(T0 + 10_000, "grasp")
        for j in range(impacts):
            wr.add_event(T0 + 20_000 + j, "rattle_impact", speed_m_s=0.3)
        if landed is not None:
            wr.add_event(T0 + 90_000, "cap_landed", where=landed, speed_m_s=0.5)
        wr.success = success
        return wr

    write_episode(make, seconds=0.1, size=(8, 8), seed=seed, labels=labels)


@pytest.fixture
def rollouts(tmp_path):
    ds = Dataset.create(tmp_path / "ro")
    # scene 0: right under both; scene 1: has_screw right, no_screw wrong bin; scene 2: no_screw right,
    # has_screw never grasped; scene 3 only under has_screw (no pair): dropped on the table.
    add_rollout(ds, "has_screw", 0, outcome="left", success=True, impacts=3)
    add_rollout(ds, "has_screw", 1, outcome="left", success=True)
    add_rollout(ds, "has_screw", 2, outcome="none", success=False, grasp=False)
    add_rollout(ds, "has_screw", 3, success=False, landed="table")  # no outcome label: from cap_landed
    add_rollout(ds, "no_screw", 0, outcome="right", success=True)
    add_rollout(ds, "no_screw", 1, outcome="left", success=False)
    add_rollout(ds, "no_screw", 2, outcome="right", success=True)
    return Dataset.open(tmp_path / "ro")


def test_a_grasped_label_outranks_the_events(tmp_path):
    ds = Dataset.create(tmp_path / "ro")
    add_rollout(ds, "has_screw", 0, outcome="none", success=False, grasp=True)
    # the rig labels grasped=true/false; such a label wins over the grasp events
    labels = {"condition": "has_screw", "scene": "1", "outcome": "none", "grasped": "false"}

    def make(**kw):
        wr = ds.new_episode(**kw)
        wr.add_event(T0 + 10_000, "grasp")
        wr.success = False
        return wr

    write_episode(make, seconds=0.1, size=(8, 8), labels=labels)
    c = success_table(ds.root)["conditions"]["has_screw"]
    assert (c["dropped"], c["grasp_missed"]) == (1, 1)


def test_wilson_interval_matches_known_values():
    assert wilson(0, 0) == (0.0, 1.0)
    assert wilson(19, 20) == (0.764, 0.991)  # the benchmark's 0.95 [0.76, 0.99]
    assert wilson(10, 20) == (0.299, 0.701)
    lo, hi = wilson(0, 10)
    assert lo == 0.0 and 0.25 < hi < 0.35


def test_table_counts_successes_failures_and_pairs(rollouts):
    t = success_table(rollouts)
    assert t["episodes"] == 7 and t["chance"] == 0.5 and list(t["conditions"]) == ["has_screw", "no_screw"]
    hs, ns = t["conditions"]["has_screw"], t["conditions"]["no_screw"]
    assert (hs["episodes"], hs["successes"], hs["grasp_missed"], hs["wrong_bin"], hs["dropped"]) == (4, 2, 1, 0, 1)
    assert (ns["episodes"], ns["successes"], ns["grasp_missed"], ns["wrong_bin"], ns["dropped"]) == (3, 2, 0, 1, 0)
    assert hs["ci95"] == list(wilson(2, 4)) and hs["success_rate"] == 0.5
    assert t["overall"]["successes"] == 4 and t["overall"]["episodes"] == 7
    sp = t["scene_pairs"]
    assert (sp["pairs"], sp["all"], sp["none"]) == (3, 1, 0)
    assert sp["only"] == {"has_screw": 1, "no_screw": 1}
    assert (sp["same_bin"], sp["different_bin"]) == (1, 1)  # scene 1 (left, left); scene 0 (left, right)
    assert sp["vision_ceiling"] == {"max_successes": 3, "rate": 0.5, "successes_in_pairs": 4}
    assert "swapped_audio" not in t and not any(r["swapped"] for r in t["details"])
    assert [s["scene"] for s in sp["scenes"]] == ["0", "1", "2", "3"]
    assert sp["scenes"][3] == {"scene": "3", "has_screw": "table", "no_screw": None, "successes": 0}
    d = {(r["condition"], r["scene"]): r for r in t["details"]}
    assert d["has_screw", "0"]["impacts"] == 3 and d["has_screw", "2"]["grasped"] is False
    assert d["has_screw", "3"]["outcome"] == "table" and d["no_screw", "1"]["failure"] == "wrong_bin"
    json.dumps(t)  # the JSON form is JSON


def test_table_of_chosen_episodes_and_text_form(rollouts):
    ids = [e["episode_id"] for e in rollouts.select(condition="no_screw")]
    t = success_table(rollouts.root, episode_ids=ids)
    assert list(t["conditions"]) == ["no_screw"] and t["episodes"] == 3 and t["scene_pairs"]["pairs"] == 0
    text = format_table(success_table(rollouts))
    lines = text.splitlines()
    assert any(line.split()[:2] == ["has_screw", "0.50"] and "2/4" in line for line in lines), text
    assert any(line.split()[:2] == ["no_screw", "0.67"] for line in lines), text
    assert "right under both 1" in text and "chance" in text
    assert "same bin under both 1, different bins 1" in text and "at most once per pair (3 of 6)" in text


def test_swapped_audio_rollouts_count_whether_decisions_follow_the_audio(rollouts):
    # the fixture's plain rollouts, plus swapped ones: the policy heard the other condition
    add_rollout(rollouts, "has_screw", 0, outcome="right", success=False, audio=("no_screw", "right"))
    add_rollout(rollouts, "has_screw", 1, outcome="left", success=True, audio=("no_screw", "right"))
    add_rollout(rollouts, "no_screw", 0, outcome="left", success=False, audio=("has_screw", "left"))
    add_rollout(rollouts, "no_screw", 1, outcome="none", success=False, grasp=False, audio=("has_screw", "left"))
    t = success_table(Dataset.open(rollouts.root))
    f = t["swapped_audio"]
    assert (f["episodes"], f["grasped"], f["follows_audio"], f["against_audio"], f["no_bin"]) == (4, 3, 2, 1, 0)
    assert f["follow_rate"] == round(2 / 3, 4) and f["ci95"] == list(wilson(2, 3))
    assert f["by_condition"]["has_screw"]["follows_audio"] == 1 and f["by_condition"]["no_screw"]["grasped"] == 1
    sp = t["scene_pairs"]  # swapped episodes pair with swapped ones: scenes 0 and 1 once more
    assert sp["pairs"] == 5 and [s.get("swapped_audio", False) for s in sp["scenes"]][-2:] == [True, True]
    assert "of 3 grasped, 2 went to the audio's bin" in format_table(t)


def test_grasp_misses_say_how_far_the_jaws_closed_from_the_object(tmp_path, rollouts):
    assert "grasp_closes" not in success_table(rollouts)  # no jaws_closed events: nothing to say
    ds = Dataset.create(tmp_path / "closes")
    add_rollout(ds, "film", 0, outcome="none", success=False, grasp=False, closes=(31.0, 18.5))  # closest 18.5
    add_rollout(ds, "film", 1, outcome="none", success=False, grasp=False, closes=(22.5,))
    add_rollout(ds, "paper", 0, outcome="none", success=False, grasp=False)  # never closed the jaws
    add_rollout(ds, "paper", 1, outcome="right", success=True, closes=(3.0,))
    t = success_table(ds)
    g = t["grasp_closes"]
    assert g["radius_mm"] == 14.0 and g["missed"]["rollouts"] == 3 and g["missed"]["closed"] == 2
    assert g["missed"]["miss_mm"] == {"median": 20.5, "min": 18.5, "max": 22.5}
    assert g["grasped"] == {"rollouts": 1, "offset_mm": {"median": 3.0, "min": 3.0, "max": 3.0}}
    rows = {(r["condition"], r["scene"]): r for r in t["details"]}
    assert rows["film", "0"]["closest_close_mm"] == 18.5 and rows["paper", "0"]["closest_close_mm"] is None
    text = format_table(t)
    assert "grasp misses: 3, jaws closed in 2; closest close median 20.5 mm from the object [18.5, 22.5]" in text
    assert "grasp radius 14 mm; held grasps closed 3.0 mm off" in text, text
    json.dumps(t)


def test_recorded_rollouts_open_in_info(rollouts):
    out = subprocess.run([sys.executable, "-m", "miccheck_data.cli", "info", str(rollouts.root)],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "label condition: has_screw x4, no_screw x3" in out.stdout, out.stdout + out.stderr


def test_rollouts_nobody_judged_are_counted_apart(tmp_path):
    ds = Dataset.create(tmp_path / "arm")
    add_rollout(ds, "", 0, success=None, grasp=False)  # an arm rollout: no success attribute, no scene pairs
    add_rollout(ds, "", 1, success=True)
    t = success_table(ds.root)
    c = t["conditions"][""]
    assert (c["episodes"], c["successes"], c["unjudged"], c["grasp_missed"]) == (1, 1, 1, 0)
    assert t["details"][0]["success"] is None and t["details"][0]["failure"] is None
    assert "(1 not judged)" in format_table(t)
