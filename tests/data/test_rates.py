"""Degraded recordings: a stream below 80 % of its nominal rate is flagged by info and warned by
validate (exit 0: a warning is not a problem); healthy episodes give no warning."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np

from miccheck_data import AudioSpec, CameraSpec, EpisodeReader, EpisodeWriter, RobotSpec
from miccheck_data.rates import DEGRADED_BELOW, check_rates, degraded_streams

MICCHECK = [sys.executable, "-m", "miccheck_data.cli"]
T0 = 1_000_000_000


def _episode(path, *, robot_every=1, frame_every=1, seconds=5.0):
    """50 Hz control, 10 fps camera, 8 kHz audio over ``seconds``; keep every n-th row / frame."""
    with EpisodeWriter(path, control_rate_hz=50.0, audio={"mic": AudioSpec(8_000, 1)},
                       cameras={"cam": CameraSpec(16, 8, 10.0, encoding="raw")},
                       robot=RobotSpec(joint_names=("a",))) as w:
        for i in range(int(seconds * 10)):
            w.append_audio("mic", np.zeros((800, 1), np.int16), T0 + i * 100_000_000)
            if i % frame_every == 0:
                w.append_frame("cam", np.zeros((8, 16, 3), np.uint8), T0 + i * 100_000_000)
        for k in range(int(seconds * 50)):
            if k % robot_every == 0:
                w.append_robot(T0 + k * 20_000_000, [k], [k])
    return path


def test_check_rates_threshold_and_short_streams():
    assert DEGRADED_BELOW == 0.8
    assert check_rates({"robot": (200, 50.0)}, 5.0) == []  # exactly 80 %: fine
    (d,) = check_rates({"robot": (199, 50.0)}, 5.0)
    assert d.stream == "robot" and round(d.ratio, 3) == 0.796
    assert check_rates({"robot": (0, 50.0)}, 0.1) == []  # 5 rows expected: too short to judge


def test_healthy_episode_is_not_degraded(tmp_path):
    p = _episode(tmp_path / "ok.h5")
    with EpisodeReader(p) as ep:
        assert degraded_streams(ep) == []
    r = subprocess.run([*MICCHECK, "validate", str(p)], capture_output=True, text=True)
    assert r.returncode == 0 and "warning" not in r.stdout


def test_thin_robot_and_camera_streams_are_flagged_by_info_and_validate(tmp_path):
    p = _episode(tmp_path / "thin.h5", robot_every=10, frame_every=2)
    with EpisodeReader(p) as ep:
        assert [d.stream for d in degraded_streams(ep)] == ["robot", "cameras/cam"]
    info = subprocess.run([*MICCHECK, "info", str(p)], capture_output=True, text=True)
    assert info.returncode == 0, info.stderr
    assert "DEGRADED: robot 25 of ~250 (10%); cameras/cam 25 of ~50 (50%)" in info.stdout
    js = json.loads(subprocess.run([*MICCHECK, "info", str(p), "--json"], capture_output=True, text=True).stdout)
    assert [d["stream"] for d in js["degraded"]] == ["robot", "cameras/cam"]
    v = subprocess.run([*MICCHECK, "validate", str(p)], capture_output=True, text=True)
    assert v.returncode == 0, v.stdout + v.stderr
    warnings = [line for line in v.stdout.splitlines() if line.startswith("warning: ")]
    assert len(warnings) == 2 and "robot: degraded recording: 25 control rows" in warnings[0]
    assert v.stdout.strip().endswith("valid")


def test_validate_warns_degraded_streams_from_the_open_file(tmp_path):
    """``validate_episode(degraded=True)`` finds the same degraded streams as the reader's ``degraded_streams``
    (robot, camera and a microphone that lost half its blocks, each flagged as a gap), as warnings that are
    not damage; by default, and for a damaged file, there are none."""
    from miccheck_data import BLOCK_GAP
    from miccheck_data.validate import errors, validate_episode

    p = tmp_path / "thin.h5"
    with EpisodeWriter(p, control_rate_hz=50.0, audio={"mic": AudioSpec(8_000, 1)},
                       cameras={"cam": CameraSpec(16, 8, 10.0, encoding="raw")},
                       robot=RobotSpec(joint_names=("a",))) as w:
        for i in range(50):
            if i % 2 == 0:
                w.append_audio("mic", np.zeros((800, 1), np.int16), T0 + i * 100_000_000, BLOCK_GAP if i else 0)
            if i % 3 == 0:
                w.append_frame("cam", np.zeros((8, 16, 3), np.uint8), T0 + i * 100_000_000)
        for k in range(250):
            if k % 10 == 0:
                w.append_robot(T0 + k * 20_000_000, [k], [k])
    with EpisodeReader(p) as ep:
        expected = [(d.stream, f"degraded recording: {d.describe()}") for d in degraded_streams(ep)]
    assert [s for s, _ in expected] == ["robot", "cameras/cam", "audio/mic"]
    found = validate_episode(p, degraded=True)
    assert [(q.field, q.problem) for q in found] == expected
    assert {q.level for q in found} == {"warning"} and not errors(found)
    assert str(found[0]).startswith(f"warning: {p}: robot: degraded recording: ")
    assert validate_episode(p) == []
    import h5py

    with h5py.File(p, "r+") as f:
        f["robot"].attrs["joint_names"] = "not json"
    found = validate_episode(p, degraded=True)
    assert found and all(q.level == "error" for q in found), found
