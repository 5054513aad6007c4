"""`miccheck record --sim` as a new user runs it: no TTY, a valid dataset, and kill -9 safety."""
from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time

import pytest

from miccheck_data import Dataset, EpisodeReader
from recorders.standins import pulse_environment

MICCHECK = [sys.executable, "-m", "miccheck_data.cli"]


def run(*args, timeout=60, **kw):
    pulse_environment()  # children find the CI PulseAudio server too
    return subprocess.run([*MICCHECK, *args], stdin=subprocess.DEVNULL, capture_output=True, text=True,
                          timeout=timeout, **kw)


def test_record_sim_two_episodes_without_a_tty_is_valid(tmp_path):
    out = tmp_path / "sim_ds"
    r = run("record", str(out), "--sim", "--episodes", "2", "--seconds", "2", "--reset-seconds", "0.5",
            "--label", "object=glass_cup,plush_toy", "--label", "interaction=tap", "--task", "tapping",
            timeout=180)  # stdin is not a TTY: waiting for a key would hang into this timeout
    assert r.returncode == 0, r.stderr
    assert "recorded 2 episode(s)" in r.stderr
    v = run("validate", str(out))
    assert v.returncode == 0, v.stdout + v.stderr
    ds = Dataset.open(out)
    assert [e["labels"]["object"] for e in ds.entries] == ["glass_cup", "plush_toy"]
    assert all(e["labels"]["interaction"] == "tap" and e["task"] == "tapping" for e in ds.entries)
    for ep in ds:
        assert ep.duration_s == pytest.approx(2.0, abs=0.15)
        assert len(ep.robot) >= 90 and len(ep.camera()) >= 55
        assert ep.audio().n_samples == pytest.approx(2 * 48_000, rel=0.03)


def test_sigkill_during_record_then_recover_keeps_all_but_the_last_second(tmp_path):
    out = tmp_path / "killed"
    pulse_environment()
    proc = subprocess.Popen([*MICCHECK, "record", str(out), "--sim", "--episodes", "1", "--seconds", "60"],
                            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:  # plain status lines once a second (no TTY)
            line = proc.stderr.readline()
            if not line:
                break
            m = re.search(r"ep 1/1\s+(\d+\.\d)/60\.0 s", line)
            if m and float(m.group(1)) >= 3.0:
                break
        time.sleep(0.3)
        kill_ns = time.monotonic_ns()
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    partials = list((out / "episodes").glob("*.partial"))
    assert len(partials) == 1
    r = run("recover", str(out))
    assert r.returncode == 0, r.stderr
    v = run("validate", str(out))
    assert v.returncode == 0, v.stdout
    ep = EpisodeReader(out / "episodes" / "ep_000000.h5")
    assert ep.attrs["recovered"]
    assert ep.duration_s > 2.5
    lost = {
        "robot": kill_ns - int(ep.robot.time_ns[-1]),
        "camera": kill_ns - int(ep.camera().time_ns[-1]),
        "audio": kill_ns - int(ep.audio().time_of(ep.audio().n_samples - 1)),
    }
    # The writer flushes once a second; audio is held ~0.2 s longer for its timing fit.
    assert lost["robot"] < 1.3e9 and lost["camera"] < 1.3e9 and lost["audio"] < 1.5e9, lost


def test_record_usage_errors_are_clear(tmp_path):
    r = run("record", str(tmp_path / "x"))
    assert r.returncode == 2 and "nothing to record" in r.stderr
    r = run("record", str(tmp_path / "x"), "--sim", "--label", "novalue")
    assert r.returncode == 2 and "KEY=VALUE" in r.stderr
    r = run("record", str(tmp_path / "x"), "--camera", "/dev/video99", "--seconds", "1")
    assert r.returncode == 2 and "cannot open" in r.stderr


def test_devices_lists_without_hardware():
    r = run("devices", "--no-cameras", "--json")
    assert r.returncode == 0, r.stderr
    import json

    info = json.loads(r.stdout)
    assert set(info) >= {"audio_inputs", "cameras", "serial_ports"}
    r = run("devices")
    assert r.returncode == 0 and "serial ports" in r.stdout


def test_calibrate_is_registered(tmp_path):
    r = run("calibrate", "--sim", "--seconds", "1.5", "--out", str(tmp_path / "calib.json"))
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "calib.json").exists()
