"""The swapped-audio control of the simulated sound-sorting rig: the microphone hears the same scene under
the other condition, in lockstep; a listening expert's decisions follow the audio it was fed."""
from __future__ import annotations

import numpy as np
import pytest

from miccheck_data import Dataset
from miccheck_data.rollouts import success_table
from recorders.sim.sound_sorting.rig import ExpertSource, SoundSortingRig, rollout_plans

SIZE = (24, 32)


def record(tmp_path, name, *, swap, decision="audio", episodes=1, seed=12):
    # seed 12: a scene pair the listening expert (0.8-0.9 right on the harder acoustics) hears right under both
    # conditions, so a swapped run must flip both decisions
    rig = SoundSortingRig(seed=seed, image_size=SIZE, swap_audio=swap)
    ds = Dataset.create(tmp_path / name)
    with rig.session(ds, ExpertSource(rig, decision=decision)) as s:
        results = s.record(rollout_plans(episodes_per_condition=episodes, seed=seed), reset_seconds=0)
    return Dataset.open(ds.root), results


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("swap")
    return record(tmp, "plain", swap=False), record(tmp, "swapped", swap=True)


def test_listening_expert_follows_the_audio_it_is_fed(runs):
    (plain, _), (swapped, results) = runs
    t = success_table(plain)
    assert t["overall"]["successes"] == 2 and "swapped_audio" not in t  # it listens, and hears right
    t = success_table(swapped)
    assert t["overall"]["successes"] == 0  # every decision follows the (wrong) audio
    for r in t["details"]:
        assert r["swapped"] and r["audio_condition"] != r["condition"]
        assert r["outcome"] == r["audio_bin"] == ("left" if r["audio_condition"] == "has_screw" else "right")
    f = t["swapped_audio"]
    assert (f["episodes"], f["grasped"], f["follows_audio"], f["against_audio"]) == (2, 2, 2, 0)
    assert f["follow_rate"] == 1.0 and f["by_condition"]["has_screw"]["follows_audio"] == 1
    assert [r.labels["audio_condition"] for r in results] == ["no_screw", "has_screw"]


def test_swapped_episode_sees_the_real_scene_and_hears_the_twin(runs):
    (plain, _), (swapped, _) = runs
    a, b = plain.reader(0), swapped.reader(0)  # has_screw scene 0: plain hears it, swapped hears no screw
    assert a.labels["condition"] == b.labels["condition"] == "has_screw"
    # the same joints until the decision (150 steps: after the shake), the same frames (the real scene's)
    np.testing.assert_array_equal(a.robot.state()[:150], b.robot.state()[:150])
    np.testing.assert_array_equal(a.camera().frame(3), b.camera().frame(3))
    [out] = [e.data for e in b.events() if e.kind == "sim_outcome"]
    assert out["swap_audio"] and out["twin_diverged_step"] is None and out["fed_impacts"] == 0
    assert out["impacts"] > 0  # the real cap rattled; the policy heard a cap without a screw
    xa, xb = a.audio().read(), b.audio().read()
    m = min(len(xa), len(xb))
    assert not np.array_equal(xa[:m], xb[:m])


def test_vision_ceiling_of_a_policy_that_does_not_listen(tmp_path):
    ds, _ = record(tmp_path, "right", swap=False, decision="right")
    sp = success_table(ds)["scene_pairs"]
    assert (sp["pairs"], sp["same_bin"], sp["different_bin"]) == (1, 1, 0)
    assert sp["vision_ceiling"] == {"max_successes": 1, "rate": 0.5, "successes_in_pairs": 1}
