"""`record --sim --fault-rate 0.2` keeps about a tenth of the control rows: the episode is saved
(exit 0, valid) but its notes mark it degraded, `info` shows it and `validate` warns."""
from __future__ import annotations

import json
import subprocess
import sys

from miccheck_data import EpisodeReader
from recorders.standins import pulse_environment

MICCHECK = [sys.executable, "-m", "miccheck_data.cli"]


def run(*args, timeout=120):
    pulse_environment()
    return subprocess.run([*MICCHECK, *args], stdin=subprocess.DEVNULL, capture_output=True, text=True,
                          timeout=timeout)


def test_servo_faults_at_rate_0_2_mark_the_episode_degraded(tmp_path):
    out = tmp_path / "f02"
    r = run("record", str(out), "--sim", "--episodes", "1", "--seconds", "3", "--fault-rate", "0.2",
            "--sim-audio", "generator", "--seed", "1")
    assert r.returncode == 0, r.stderr
    assert "warning: episode ep_000000 is degraded: robot:" in r.stderr
    assert "recorded 1 episode(s)" in r.stderr and "degraded (streams below their nominal rate): ep_000000" in r.stderr
    ep_path = out / "episodes" / "ep_000000.h5"
    with EpisodeReader(ep_path) as ep:
        notes = json.loads(ep.attrs["notes"])
        rows = len(ep.robot)
    (d,) = notes["degraded"]
    assert d["stream"] == "robot" and d["count"] == rows and d["ratio"] < 0.5
    info = run("info", str(ep_path))
    assert info.returncode == 0 and "DEGRADED: robot" in info.stdout
    v = run("validate", str(out))
    assert v.returncode == 0, v.stdout + v.stderr
    assert "warning: " in v.stdout and "robot: degraded recording" in v.stdout
    assert v.stdout.strip().endswith(f"{out}: valid")


def test_healthy_sim_recording_is_not_degraded(tmp_path):
    out = tmp_path / "ok"
    r = run("record", str(out), "--sim", "--episodes", "1", "--seconds", "2", "--sim-audio", "generator")
    assert r.returncode == 0, r.stderr
    assert "degraded" not in r.stderr
    with EpisodeReader(out / "episodes" / "ep_000000.h5") as ep:
        assert json.loads(ep.attrs["notes"])["degraded"] == []
    v = run("validate", str(out))
    assert v.returncode == 0 and "warning" not in v.stdout
