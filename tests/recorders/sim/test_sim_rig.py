"""The simulated sound-sorting rig driven by RecordingSession: demonstrations as `write_demonstrations`
writes them, closed-loop rollouts that are the simulator's own episodes, faster than real time."""
from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest

from miccheck_data import Dataset
from recorders.sim.sound_sorting import ScriptedExpert, SoundSortingSim, write_demonstrations
from miccheck_data.validate import validate_episode
from recorders.sim.sound_sorting.rig import SoundSortingRig, record_demonstrations, rollout_plans, run_sound_sorting
from recorders.sources import HoldPosition

SESSION_EVENTS = {"episode_start", "episode_end", "episode_summary", "sim_outcome"}


def test_demonstration_matches_write_demonstrations(tmp_path):
    ds = Dataset.create(tmp_path / "rig")
    [res] = record_demonstrations(ds, episodes=1, seed=3)
    write_demonstrations(tmp_path / "synth", episodes=1, seed=3)
    a, b = ds.reader(0), Dataset.open(tmp_path / "synth").reader(0)
    assert validate_episode(a.path) == []
    assert res.end_reason == "done" and res.success and a.attrs["success"]
    assert a.attrs["robot_type"] == b.attrs["robot_type"] == "so101_sim"
    assert a.labels.items() >= b.labels.items()  # task, object, interaction, condition ...
    assert (a.labels["condition"], a.labels["scene"], a.labels["outcome"]) == ("has_screw", "0", "left")
    # the same control rows, frames and samples, on the same clock
    np.testing.assert_array_equal(a.robot.time_ns, b.robot.time_ns)
    np.testing.assert_array_equal(a.robot.state(), b.robot.state())
    np.testing.assert_array_equal(a.robot.action(), b.robot.action())
    np.testing.assert_array_equal(a.camera().time_ns, b.camera().time_ns)
    xa, xb = a.audio().read(), b.audio().read()
    assert a.audio().sample_rate == 48000 and len(xa) >= len(xb)  # the rig ends on a whole block
    np.testing.assert_array_equal(xa[:len(xb)], xb)
    ev = sorted((e.time_ns, e.kind) for e in a.events() if e.kind not in SESSION_EVENTS)
    assert ev == sorted((e.time_ns, e.kind) for e in b.events())


def test_policy_frames_opens_rig_demonstrations(tmp_path):
    from miccheck_data.views import PolicyFrames

    ds = Dataset.create(tmp_path / "rig")
    record_demonstrations(ds, episodes=1, seed=1)
    view = PolicyFrames(Dataset.open(ds.root), audio="raw", chunk_size=10)
    item = view[len(view) // 2]
    assert len(view) == len(ds.reader(0).robot)
    assert item["observation.state"].shape[-1] == 6
    assert any(k.startswith("observation.images") for k in item)


class ListeningExpert:
    """A listening expert as an action source that asks for a 0.5 s window, as a policy would."""

    def __init__(self, rig, seed):
        self.rig, self.seed, self.audio_lengths = rig, seed, []

    def begin_episode(self, plan, index):
        self.expert = ScriptedExpert(self.rig.sim, np.random.default_rng([self.seed, self.rig.seed, self.rig.scene, 1]),
                                     decision="audio")

    def next_action(self, obs):
        hist = obs.audio("pin_mic", 0.5)
        self.audio_lengths.append(len(hist))
        return self.expert({"state": obs.state, "audio_block": obs.audio("pin_mic", 0.02)})


def test_rollout_reproduces_the_simulator_step_by_step(tmp_path):
    """A recorded rollout is the simulator's own episode: the same steps, impacts and outcome as the
    same listening expert driven on SoundSortingSim directly, one action per control step."""
    rig = SoundSortingRig(seed=7)
    source = ListeningExpert(rig, seed=4)
    ds = Dataset.create(tmp_path / "ro")
    with rig.session(ds, source, status=False) as s:
        results = s.record(rollout_plans(episodes_per_condition=1, seed=7), reset_seconds=0)
    assert [r.labels["condition"] for r in results] == ["has_screw", "no_screw"]
    for r in results:
        sim = SoundSortingSim((7, 0), r.labels["condition"] == "has_screw")
        obs = sim.reset()
        expert = ScriptedExpert(sim, np.random.default_rng([4, 7, 0, 1]), decision="audio")
        audio = []
        while not sim.done() and sim.k < 750:
            obs = sim.step(expert(obs), render=False)
            audio.append(obs["audio"])
        assert r.end_reason == "outcome" and r.saved
        assert r.success == sim.success() and r.labels["outcome"] == (sim.outcome() or "none")
        ep = Dataset.open(ds.root).reader(r.episode_id)
        [outcome] = ep.events("sim_outcome")
        assert outcome.data["steps"] == sim.k == len(ep.robot)  # one action per control step
        assert outcome.data["impacts"] == sim.n_impacts
        assert ep.attrs["success"] == sim.success()
        audio = np.concatenate(audio)
        np.testing.assert_array_equal(ep.audio().read()[:len(audio)], audio)
    assert set(source.audio_lengths) == {24000}  # zero-padded to the window from the first step


def test_rollout_that_never_finishes_stops_at_max_seconds(tmp_path):
    ds = Dataset.create(tmp_path / "ro")
    [r] = run_sound_sorting(ds, HoldPosition(), episodes_per_condition=1, seed=0, conditions=("no_screw",),
                            max_seconds=1.0)
    assert r.end_reason == "completed" and r.saved and r.success is False
    assert r.labels["outcome"] == "none" and r.labels["grasped"] == "false"
    ep = ds.reader(0)
    assert len(ep.robot) == 50 and ep.camera().time_ns.size == 30
    assert validate_episode(ep.path) == []


def test_simulated_episodes_never_wait_for_real_time(tmp_path, monkeypatch):
    """The rig's clock advances with the simulation: nothing sleeps, so an episode runs as fast as the
    computer allows (the speed itself is measured by benchmarks/bench_sim_rollout.py, not here)."""
    def no_sleep(seconds):
        raise AssertionError(f"a simulated episode slept {seconds} s of real time")

    monkeypatch.setattr(time, "sleep", no_sleep)
    ds = Dataset.create(tmp_path / "ro")
    [r] = run_sound_sorting(ds, HoldPosition(), episodes_per_condition=1, seed=0, conditions=("has_screw",),
                            max_seconds=5.0)
    assert r.duration_s == pytest.approx(5.0)
    assert len(ds.reader(0).robot) == 250


def test_record_cli_sim_sound_sorting(tmp_path):
    out = tmp_path / "demos"
    r = subprocess.run([sys.executable, "-m", "miccheck_data.cli", "record", str(out), "--sim", "sound-sorting",
                        "--episodes", "2", "--seed", "5", "--quiet"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    ds = Dataset.open(out)
    assert [e["labels"]["condition"] for e in ds.select()] == ["has_screw", "no_screw"]
    assert all(e["labels"]["outcome"] in ("left", "right") for e in ds.select())
    info = subprocess.run([sys.executable, "-m", "miccheck_data.cli", "info", str(out)], capture_output=True,
                          text=True, timeout=60)
    assert info.returncode == 0 and "outcome" in info.stdout
