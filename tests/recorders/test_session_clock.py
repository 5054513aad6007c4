"""RecordingSession's episode logic on a FakeClock: no thread, no sleep, milliseconds per test."""
from __future__ import annotations

import json
import time

import numpy as np
import pytest

from miccheck_data import Dataset
from miccheck_data.validate import validate_episode
from recorders.clock import FakeClock
from recorders.session import BusDeadError, EpisodePlan, RecordingSession
from recorders.sources import ScriptedActions

from session_fakes import NS, FakeCamera, FakeFollower, FakeKeys, FakeMic


@pytest.fixture
def dataset(tmp_path):
    return Dataset.create(tmp_path / "ds")


def make_session(dataset, clock, *, follower=None, keys=None, action=None, hooks=(), **kw):
    follower = follower or FakeFollower(clock)
    action = action or ScriptedActions(lambda t, obs: np.array([t, -t], np.float32))
    return RecordingSession(dataset, follower=follower, action_source=action,
                            cameras={"front": FakeCamera(clock)}, audio={"pin_mic": FakeMic(clock)},
                            clock=clock, status=False, key_reader=keys or FakeKeys(clock, []), hooks=hooks, **kw)


def notes(ep) -> dict:
    return json.loads(ep.attrs["notes"])


def test_rows_frames_and_audio_at_their_rates(dataset):
    clock = FakeClock()
    wall = time.monotonic()
    with make_session(dataset, clock) as s:
        [res] = s.record([EpisodePlan(2.0, {"object": "cup"})])
    assert time.monotonic() - wall < 5.0  # 2 s of episode, no real waiting
    assert res.saved and res.end_reason == "completed" and res.duration_s == pytest.approx(2.0, abs=0.02)
    ep = Dataset.open(dataset.root).reader(0)
    assert validate_episode(ep.path) == []
    t = ep.robot.time_ns
    assert len(t) == 100  # 50 Hz for 2 s, exactly
    assert np.all(np.diff(t) == pytest.approx(NS // 50, abs=NS // 1000))  # ticks on the grid (+ read time)
    # the action of tick k is t_k seconds into the episode; the state read at tick k+1 is that goal
    a = ep.robot.action()
    assert a[10, 0] == pytest.approx(10 / 50, abs=2e-3) and np.allclose(ep.robot.state()[11], a[10])
    assert ep.camera().time_ns.size == 60  # 30 fps for 2 s
    assert ep.audio().duration_s == pytest.approx(2.0, abs=0.011)
    n = notes(ep)
    assert n["control"]["overruns"] == 0 and n["control"]["rows"] == 100


def test_slow_ticks_are_counted_as_overruns(dataset):
    clock = FakeClock()
    # every read takes 50 ms: each tick misses 2 periods of 20 ms
    follower = FakeFollower(clock, read_s=0.05)
    with make_session(dataset, clock, follower=follower) as s:
        [res] = s.record([EpisodePlan(1.0)])
    c = res.summary["control"]
    assert c["rows"] == pytest.approx(20, abs=1)  # one tick per 50 ms
    assert c["overruns"] == pytest.approx(30, abs=2)  # the other 30 of 50 periods were skipped
    assert c["max_tick_ms"] == pytest.approx(50.0)
    assert c["achieved_hz"] == pytest.approx(20, abs=1)


@pytest.mark.parametrize("presses, reason, saved, success", [
    ([(0.5, "s")], "stopped", True, None),
    ([(0.3, "y"), (0.6, "enter")], "stopped", True, True),
    ([(0.3, "n")], "completed", True, False),
    ([(0.4, "d")], "discarded", False, None),
    ([(0.4, "q")], "quit", True, None),
])
def test_keys_end_and_mark_episodes(dataset, presses, reason, saved, success):
    clock = FakeClock()
    t0 = clock.now_ns()
    keys = FakeKeys(clock, [(t0 + int(t * NS), k) for t, k in presses])
    with make_session(dataset, clock, keys=keys) as s:
        res = s.record([EpisodePlan(1.0)])[0]
    assert (res.end_reason, res.saved, res.success) == (reason, saved, success)
    if reason == "stopped":
        assert res.duration_s == pytest.approx(presses[-1][0], abs=0.021)
    ds = Dataset.open(dataset.root)
    assert len(ds) == int(saved)
    if saved:
        ep = ds.reader(0)
        assert ep.attrs.get("success", None) == success if success is not None else "success" not in ep.attrs


def test_rerecord_discards_and_records_the_plan_again(dataset):
    clock = FakeClock()
    keys = FakeKeys(clock, [(clock.now_ns() + NS // 4, "r")])
    with make_session(dataset, clock, keys=keys) as s:
        results = s.record([EpisodePlan(0.5)] * 2, reset_seconds=0.2)
    assert [r.end_reason for r in results] == ["rerecord", "completed", "completed"]
    assert len(Dataset.open(dataset.root)) == 2


def test_bus_faults_become_events_and_totals(dataset):
    clock = FakeClock()
    t0 = clock.now_ns()
    every = lambda k: (lambda now: ((now - t0) // (NS // 50)) % k == 0)  # noqa: E731
    follower = FakeFollower(clock, fail=every(10), retried_fault=every(7))
    with make_session(dataset, clock, follower=follower) as s:
        [res] = s.record([EpisodePlan(1.0)])
    ep = Dataset.open(dataset.root).reader(0)
    faults = ep.events("fault")
    failed = [e for e in faults if e.data["fault"] == "operation_failed"]
    # ticks 0, 10, ..., 40: the read and the write fail
    assert len(failed) == 10 and {e.data["register"] for e in failed} == {"Present_Position", "Goal_Position"}
    n = notes(ep)
    assert n["faults_total"] == len(faults) == res.summary["faults_total"]
    assert n["buses"]["follower"]["faults"]["timeout"] == len(faults) - len(failed)
    assert n["bus_errors"] == 10
    assert n["control"]["missed_ticks"] == 5 and n["control"]["rows"] == 45


def test_dead_bus_raises_after_saving(dataset):
    clock = FakeClock()
    t0 = clock.now_ns()
    follower = FakeFollower(clock, fail=lambda now: now - t0 > NS // 2)
    with make_session(dataset, clock, follower=follower, bus_dead_s=0.3) as s:
        with pytest.raises(BusDeadError, match="stopped answering"):
            s.record([EpisodePlan(5.0)] * 2)
        [res] = s.results
    assert res.saved and res.end_reason == "error"
    assert res.duration_s == pytest.approx(0.8, abs=0.05)
    ep = Dataset.open(dataset.root).reader(0)
    assert notes(ep)["end_reason"] == "error" and "stopped answering" in notes(ep)["error"]


def test_a_pump_error_ends_the_episode_with_the_reason(dataset):
    clock = FakeClock()
    cam = FakeCamera(clock)
    drain = cam.drain
    t0 = clock.now_ns()

    def broken():
        if clock.now_ns() - t0 > NS // 2:
            raise OSError("camera vanished")
        return drain()
    cam.drain = broken
    s = RecordingSession(dataset, follower=FakeFollower(clock), cameras={"front": cam}, clock=clock, status=False,
                         key_reader=FakeKeys(clock, []))
    with s:
        [res] = s.record([EpisodePlan(2.0)])
    assert res.end_reason == "error" and "camera vanished" in res.error
    assert res.duration_s == pytest.approx(0.5, abs=0.05)


class Hooks:
    """A rig-like participant: resets per episode, adds events, ends early, reports an outcome."""

    def __init__(self, clock, end_after_s):
        self.clock, self.end_after_s, self.begun = clock, end_after_s, []

    def begin_episode(self, plan, index):
        self.begun.append((index, plan.labels["scene"]))
        self.t0 = self.clock.now_ns()

    def episode_done(self):
        return "outcome" if self.clock.now_ns() - self.t0 >= self.end_after_s * NS else None

    def pop_events(self):
        self.calls = getattr(self, "calls", 0) + 1
        return [(self.clock.now_ns(), "bump", {"n": self.calls})] if self.calls % 10 == 0 else []

    def end_episode(self, reason):
        return {"success": reason == "outcome", "labels": {"outcome": "left" if reason == "outcome" else "none"}}


def test_hooks_reset_end_add_events_and_labels(dataset):
    clock = FakeClock()
    hooks = Hooks(clock, end_after_s=0.5)
    with make_session(dataset, clock, hooks=[hooks]) as s:
        results = s.record([EpisodePlan(2.0, {"scene": "0"}), EpisodePlan(2.0, {"scene": "1"})], reset_seconds=0)
    assert hooks.begun == [(0, "0"), (1, "1")]
    for r in results:
        assert r.end_reason == "outcome" and r.saved and r.success is True
        assert r.duration_s == pytest.approx(0.5, abs=0.021) and r.labels["outcome"] == "left"
    ds = Dataset.open(dataset.root)
    assert [e["labels"]["outcome"] for e in ds.select()] == ["left", "left"]
    ep = ds.reader(1)
    assert ep.labels["scene"] == "1" and ep.attrs["success"]
    assert validate_episode(ep.path) == []
    # episode 0: 25 ticks + the last look after them, events at the 10th and 20th hook call
    assert [e.data["n"] for e in ds.reader(0).events("bump")] == [10, 20]
