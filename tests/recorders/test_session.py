"""RecordingSession end to end against the simulated rig: faults, a dead bus, a stalled camera, controls."""
from __future__ import annotations

import json
import threading
import time

import numpy as np
import pytest

from miccheck_data import Dataset, EpisodeReader
from miccheck_data.validate import validate_episode
from recorders.session import BusDeadError, BusMonitor, EpisodePlan, KeyReader, RecordingSession
from recorders.sources import ScriptedActions
from recorders.standins import SimulatedRig


def notes(ep: EpisodeReader) -> dict:
    return json.loads(ep.attrs["notes"])


def later(seconds, fn):
    t = threading.Timer(seconds, fn)
    t.daemon = True
    t.start()
    return t


@pytest.fixture
def dataset(tmp_path):
    return Dataset.create(tmp_path / "ds")


def test_servo_faults_become_events_and_totals(dataset):
    with SimulatedRig(audio="generator", fault_rate=0.01, seed=3) as rig:
        with rig.session(dataset, status=False) as s:
            [res] = s.record([EpisodePlan(3.0, {"object": "glass_cup"})])
    assert res.saved and res.end_reason == "completed"
    ep = Dataset.open(dataset.root).reader(0)
    assert validate_episode(ep.path) == []
    n = notes(ep)
    faults = ep.events("fault")
    assert len(faults) > 0
    assert n["faults_total"] == len(faults)
    kinds = {e.data["fault"] for e in faults}
    assert kinds & {"timeout", "corrupt", "stale", "error_bits", "operation_failed"}
    for bus in ("follower", "leader"):
        assert n["buses"][bus]["transactions"] > 100
        assert "faults" in n["buses"][bus]
    assert sum(sum(b["faults"].values()) for b in n["buses"].values()) > 0
    # Recording went on: most control frames made it, and every other stream is complete.
    assert len(ep.robot) >= 0.6 * 3.0 * 50
    assert ep.camera().time_ns.size >= 80
    assert ep.audio().duration_s == pytest.approx(3.0, abs=0.1)
    summary = ep.events("episode_summary")
    assert summary and summary[0].data["faults_total"] == len(faults)


def test_dead_bus_ends_the_episode_cleanly(dataset):
    with SimulatedRig(audio="generator") as rig:
        with rig.session(dataset, status=False, bus_dead_s=0.5) as s:
            later(1.0, rig.kill_bus)
            t0 = time.monotonic()
            with pytest.raises(BusDeadError, match=r"follower bus on .* stopped answering"):
                s.record([EpisodePlan(10.0, {"object": "cup"}), EpisodePlan(10.0)])
            assert time.monotonic() - t0 < 5.0
            assert len(s.results) == 1 and s.results[0].end_reason == "error" and s.results[0].saved
    ds = Dataset.open(dataset.root)
    assert len(ds) == 1  # the second episode was never started
    ep = ds.reader(0)
    assert validate_episode(ep.path) == []
    n = notes(ep)
    assert n["end_reason"] == "error" and "stopped answering" in n["error"]
    assert n["buses"]["follower"]["failures"] >= 2
    # Everything up to the failure is there.
    assert 30 <= len(ep.robot) <= 60  # ~1 s at 50 Hz before the bus died
    assert ep.audio().duration_s > 1.0 and len(ep.camera()) > 25
    failed = [e for e in ep.events("fault") if e.data["outcome"] == "failed"]
    assert failed and failed[-1].data["bus"] == "follower"


def test_stalled_camera_is_recorded_as_an_event(dataset):
    with SimulatedRig(audio="generator") as rig:
        with rig.session(dataset, status=False) as s:
            later(1.0, rig.stall_camera)
            [res] = s.record([EpisodePlan(2.5)])
    assert res.saved and res.end_reason == "completed"
    ep = Dataset.open(dataset.root).reader(0)
    assert validate_episode(ep.path) == []
    assert 22 <= len(ep.camera()) <= 36  # the frames of the first second are kept
    stalls = ep.events("camera_stall")
    assert len(stalls) == 1 and stalls[0].data["camera"] == "front"
    cam = notes(ep)["cameras"]["front"]
    assert cam["stalls"] == 1 and cam["stalled_at_end"] is True
    assert len(ep.robot) >= 110 and ep.audio().duration_s == pytest.approx(2.5, abs=0.1)


class FakeKeys:
    """A KeyReader stand-in: hands out scripted keys, one batch per poll after a delay."""

    enabled = True

    def __init__(self, script):
        self.script = list(script)  # (seconds after the first poll, key)
        self.t0 = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        pass

    def poll(self):
        now = time.monotonic()
        self.t0 = self.t0 or now
        out = []
        while self.script and now - self.t0 >= self.script[0][0]:
            out.append(self.script.pop(0)[1])
        return out


def test_keyboard_controls_rerecord_stop_and_success(dataset):
    # Episode 1: re-record after 0.3 s (discarded); reset pause skipped with Enter; again: marked
    # success, stopped and saved; reset skipped; episode 2: quit (saved, no third episode).
    keys = FakeKeys([(0.3, "r"), (0.5, "enter"), (0.8, "y"), (1.0, "s"), (1.2, "enter"), (1.5, "q")])
    with SimulatedRig(audio="generator") as rig:
        with rig.session(dataset, status=False, key_reader=keys) as s:
            results = s.record([EpisodePlan(5.0, {"object": "a"}), EpisodePlan(5.0, {"object": "b"}),
                                EpisodePlan(5.0, {"object": "c"})], reset_seconds=5.0)
    assert [r.end_reason for r in results] == ["rerecord", "stopped", "quit"]
    assert [r.saved for r in results] == [False, True, True]
    ds = Dataset.open(dataset.root)
    assert [e["labels"]["object"] for e in ds.entries] == ["a", "b"]
    assert ds.entries[0]["success"] is True and ds.entries[1]["success"] is None
    assert all(e["duration_s"] < 1.5 for e in ds.entries)


def test_key_parsing():
    assert KeyReader.parse("s\x1b[Cr\x1b[D\n q\x1b") == ["s", "right", "r", "left", "enter", "space", "q", "esc"]
    assert KeyReader(enabled=True).enabled is False or KeyReader().enabled  # no TTY under pytest: disabled


def test_any_action_source_drives_the_follower(dataset):
    """A policy plugs in as next_action(observation); it sees state, the latest frames and audio."""
    seen = []

    def policy(t, obs):
        seen.append((obs.state is not None, set(obs.frames), obs.audio(seconds=0.1).shape))
        goal = np.zeros(6, dtype=np.float32)
        goal[0] = 20.0 * np.sin(2 * np.pi * t)
        return goal

    with SimulatedRig(audio="generator") as rig:
        s = RecordingSession(dataset, follower=rig.follower, action_source=ScriptedActions(policy),
                             cameras=rig.cameras, audio=rig.audio, status=False, robot_type="so101_sim")
        with s:
            [res] = s.record([EpisodePlan(1.5)])
    ep = Dataset.open(dataset.root).reader(0)
    action = ep.robot.action()
    state = ep.robot.state()
    assert np.abs(action[:, 0]).max() > 15  # the commanded sweep was recorded
    lag = np.abs(state[10:, 0] - action[10:, 0]).mean()
    assert lag < 10  # and the follower followed it
    assert seen[-1][0] and seen[-1][1] == {"front"} and seen[-1][2][0] == 4800
    assert "leader" not in notes(ep)["buses"]


def test_bus_monitor_logic():
    class Stats:
        def __init__(self):
            from collections import Counter

            self.faults = Counter()

        def as_dict(self):
            return {"transactions": 0, "faults": dict(self.faults)}

    class Bus:
        port = "/dev/fake"

        def __init__(self):
            self.stats = Stats()

    bus = Bus()
    m = BusMonitor("follower", bus, dead_after_s=1.0)
    m.begin(0)
    bus.stats.faults["timeout"] += 2
    ev = m.record(10, None)
    assert [e[1]["fault"] for e in ev] == ["timeout", "timeout"] and ev[0][1]["outcome"] == "retried"
    err = RuntimeError("no status packet")
    bus.stats.faults["timeout"] += 3
    ev = m.record(int(0.6e9), err)
    assert ev[-1][1]["fault"] == "operation_failed" and len(ev) == 4
    assert not m.is_dead(int(0.9e9))
    m.record(int(1.2e9), err)
    assert m.is_dead(int(1.2e9))
    assert m.totals()["faults"] == {"timeout": 5}
