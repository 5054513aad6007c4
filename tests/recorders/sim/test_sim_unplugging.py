"""The simulated unplugging task: the connector's mechanics, determinism, what the conditions share, the
listening expert against a fixed-duration puller, the swapped-audio control and the CLI end to end."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from miccheck_data import Dataset
from miccheck_data.rollouts import format_table, success_table
from recorders.sim.unplugging import (
    PULL_SPEED,
    YANK_TRAVEL,
    Connector,
    UnplugExpert,
    UnpluggingSim,
    scripted_demo,
)
from recorders.sim.unplugging.rig import BINS, ExpertSource, UnpluggingRig, rollout_plans
from recorders.sim.unplugging.world import GRIP_LIMIT_N, PAD_STIFFNESS, PLUG_GRIP_OPENING, PULL_AXIS

SIZE = (24, 32)
CLI = [sys.executable, "-m", "miccheck_data.cli"]


def _grasped(hold_n=20.0):
    c = Connector(hold_n, (0.22, 0.0))
    tool = c.grip.copy()
    events, _ = c.step(tool, tool, PLUG_GRIP_OPENING + 1, PLUG_GRIP_OPENING - 5, 0.02)
    assert events == [("jaws_closed", {"miss_mm": 0.0, "radius_mm": 8.0}), ("grasp", {"seated": True})] and c.held
    return c, tool


def test_jaws_closing_beside_the_plug_miss_it_and_say_by_how_much():
    c = Connector(20.0, (0.22, 0.0))
    tool = c.grip + np.array([0.0, 0.012, 0.0])  # 12 mm to the side: beyond the 8 mm grasp radius
    events, _ = c.step(tool, tool, PLUG_GRIP_OPENING + 1, PLUG_GRIP_OPENING - 5, 0.02)
    assert events == [("jaws_closed", {"miss_mm": 12.0, "radius_mm": 8.0})] and not c.held


def test_connector_releases_at_its_holding_force_and_yanks_past_the_travel():
    c, tool = _grasped(20.0)
    pulls = []
    while c.state == "seated":
        tool = tool + PULL_AXIS * 0.0002
        events, _ = c.step(tool, tool - PULL_AXIS * 0.0002, 5.0, 5.0, 0.02)
        pulls.append(c.pull)
    assert events[0][0] == "release" and events[0][1]["force_n"] >= 20.0
    assert PAD_STIFFNESS * pulls[-1] == pytest.approx(20.0, abs=PAD_STIFFNESS * 0.0002)
    assert c.held and c.outcome() == "held" and c.failure() == "not_lifted"
    for _ in range(int(YANK_TRAVEL / 0.0002) + 2):
        tool = tool + PULL_AXIS * 0.0002
        events, _ = c.step(tool, tool - PULL_AXIS * 0.0002, 5.0, 5.0, 0.02)
        if events:
            break
    assert events[0][0] == "yank" and not c.held and c.failure() == "yanked"


def test_connector_lifted_free_is_unplugged_and_lifted_seated_gives_up():
    c, tool = _grasped(10.0)
    tool = tool + PULL_AXIS * (10.0 / PAD_STIFFNESS + 1e-4)
    c.step(tool, tool, 5.0, 5.0, 0.02)
    assert c.state == "free"
    up = tool + np.array([0.0, 0.0, 0.025])
    c.step(up, tool, 5.0, 5.0, 0.02)
    assert c.unplugged and c.outcome() == "unplugged" and c.failure() is None
    c, tool = _grasped(30.0)
    c.step(tool + PULL_AXIS * 0.002, tool, 5.0, 5.0, 0.02)   # 8 N on a 30 N socket
    events, _ = c.step(tool + PULL_AXIS * 0.002 + [0, 0, 0.008], tool, 5.0, 5.0, 0.02)
    assert events == [("gave_up", {"reason": "slipped", "force_n": 8.0})]
    assert c.state == "seated" and not c.held and c.failure() == "gave_up"
    c, tool = _grasped(80.0)   # tighter than the jaws can pull
    c.step(tool + PULL_AXIS * (GRIP_LIMIT_N / PAD_STIFFNESS + 1e-4), tool, 5.0, 5.0, 0.02)
    assert c.lost == "too_hard" and c.state == "seated"


def test_same_seed_same_episode_and_conditions_look_alike_until_the_pull():
    a, b, loose = (UnpluggingSim((4, 2), c, image_size=SIZE) for c in ("tight", "tight", "loose"))
    oa, ob, ol = a.reset(), b.reset(), loose.reset()
    assert a.hold_u == loose.hold_u and a.hold_n > loose.hold_n
    np.testing.assert_array_equal(oa["image"], ol["image"])
    expert = UnplugExpert(a, np.random.default_rng(0), mode="fixed", pull_seconds=0.5)
    audio = {"a": [], "b": [], "l": []}
    for _ in range(expert.pull_start + 30):
        act = expert(oa)
        oa, ob, ol = a.step(act), b.step(act), loose.step(act)
        for k, o in zip("abl", (oa, ob, ol)):
            audio[k].append(o["audio"])
        np.testing.assert_array_equal(oa["image"], ob["image"])
        np.testing.assert_array_equal(oa["image"], ol["image"])   # the plug has not moved under either
    np.testing.assert_array_equal(np.concatenate(audio["a"]), np.concatenate(audio["b"]))
    n = a.samples_before_step(expert.pull_start)   # up to the first pull step: the same sounds
    xa, xl = np.concatenate(audio["a"]), np.concatenate(audio["l"])
    np.testing.assert_array_equal(xa[:n], xl[:n])
    assert not np.array_equal(xa[n:], xl[n:])   # the scrape rises toward different holding forces


def test_listening_expert_unplugs_and_a_fixed_duration_puller_fails_both_ways():
    listened, fixed = [], []
    for cond in ("tight", "loose"):
        for i in range(3):
            r = scripted_demo(UnpluggingSim((11, i), cond, image_size=SIZE), np.random.default_rng([11, i, 1]))
            listened.append(r["success"])
            stops = [e["data"]["reason"] for e in r["events"] if e["kind"] == "pull_stop"]
            assert stops == ["heard"] and not any(e["kind"] == "yank" for e in r["events"])
            sim = UnpluggingSim((11, i), cond, image_size=SIZE)
            r = scripted_demo(sim, np.random.default_rng([11, i, 1]), mode="fixed", pull_seconds=2.0)
            t_release = sim.hold_n / (PAD_STIFFNESS * PULL_SPEED)   # s of pulling to the release
            want = "seated" if t_release > 2.0 + 0.02 else "yanked" if t_release < 2.0 - YANK_TRAVEL / PULL_SPEED - 0.02 \
                else r["outcome"]
            assert r["outcome"] == want, (cond, i, sim.hold_n)
            fixed.append(r["outcome"])
    assert sum(listened) >= 5
    assert "seated" in fixed and "yanked" in fixed   # too short for some sockets, too long for others


@pytest.fixture(scope="module")
def swapped(tmp_path_factory):
    root = tmp_path_factory.mktemp("unplug") / "swapped"
    rig = UnpluggingRig(seed=3, image_size=SIZE, swap_audio=True)
    ds = Dataset.create(root)
    with rig.session(ds, ExpertSource(rig)) as s:
        results = s.record(rollout_plans(episodes_per_condition=1, seed=3), reset_seconds=0)
    return Dataset.open(root), results


def test_swapped_audio_makes_the_listening_expert_stop_at_the_other_sockets_release(swapped):
    ds, results = swapped
    assert [r.labels["audio_condition"] for r in results] == ["loose", "tight"]
    table = success_table(ds, bins=BINS)
    assert table["overall"]["successes"] == 0 and table["chance"] is None
    assert table["conditions"]["tight"]["gave_up"] == 1     # heard the loose twin's click: stopped too early
    assert table["conditions"]["loose"]["yanked"] == 1      # waited for the tight twin's click: yanked
    text = format_table(table)
    assert "other failures: gave_up 1" in text and "other failures: yanked 1" in text
    out = [e.data for e in ds.reader(0).events() if e.kind == "sim_outcome"][0]
    assert out["swap_audio"] and out["fed_hold_n"] < out["hold_n"] and out["twin_diverged_step"] is not None


def test_train_and_rollout_from_the_command_line(tmp_path):
    """Demonstrations (``miccheck synth unplugging``'s function), two ACT steps (small preset) in this process,
    then ``miccheck rollout --sim unplugging`` in its own, as a user runs it."""
    pytest.importorskip("torch")
    from miccheck_models.act.train import ACTTrainConfig, train_act
    from recorders.sim.tasks import task

    demos, run, ro = tmp_path / "demos", tmp_path / "run", tmp_path / "ro"
    task("unplugging").rig().write_demonstrations(demos, episodes=2, seed=0, image_size=(24, 32))
    assert [e["labels"]["condition"] for e in Dataset.open(demos).select()] == ["tight", "loose"]
    train_act(demos, run, ACTTrainConfig(preset="small", steps=2, batch_size=2, num_workers=0, log_every=1,
                                         cache_in_memory=False), progress=False)
    r = subprocess.run([*CLI, "rollout", str(run), str(ro), "--policy", "act", "--sim", "unplugging", "--episodes", "1",
                        "--seconds", "0.5", "--threads", "1"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    ds = Dataset.open(ro)
    assert [e["labels"]["condition"] for e in ds.select()] == ["tight", "loose"]
    assert all(e["labels"]["failure"] == "grasp_missed" for e in ds.select())   # 0.5 s: no time to reach the plug
    assert "2 rollouts" in r.stdout and "chance" in r.stdout
