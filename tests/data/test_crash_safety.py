"""A writer killed with SIGKILL at random moments leaves a file that recovery turns into an episode."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from miccheck_data import Dataset, EpisodeReader
from miccheck_data.recover import recover_path
from miccheck_data.validate import validate_episode

CHILD = Path(__file__).resolve().parents[1] / "_crash_child.py"


def _run_and_kill(path: Path, flush_interval: float, after_s: float) -> int:
    """Start the child, kill -9 it ``after_s`` after it is ready; return the recorded span it reported (ns)."""
    proc = subprocess.Popen([sys.executable, str(CHILD), str(path), str(flush_interval)],
                            stdout=subprocess.PIPE, text=True, bufsize=1)
    assert proc.stdout.readline().strip() == "ready"
    deadline = time.monotonic() + after_s
    last = 0
    os.set_blocking(proc.stdout.fileno(), False)
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if line.strip().isdigit():
            last = int(line)
        else:
            time.sleep(0.002)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)
    rest = proc.stdout.read() or ""
    for line in rest.splitlines():  # lines printed before the kill landed
        if line.strip().isdigit():
            last = max(last, int(line))
    return last


@pytest.mark.parametrize("trial", range(6))
def test_sigkill_at_random_moment_loses_at_most_about_a_second(tmp_path, trial):
    rng = np.random.default_rng(trial)
    # Half the trials flush every 20 ms so the kill often lands in the middle of a flush.
    flush_interval = 1.0 if trial % 2 == 0 else 0.02
    after = float(rng.uniform(0.3, 2.5))
    final = tmp_path / "ep.h5"
    recorded_ns = _run_and_kill(final, flush_interval, after)
    partial = tmp_path / "ep.h5.partial"
    assert partial.exists() and not final.exists()
    reports = recover_path(partial)
    assert len(reports) == 1 and final.exists() and not partial.exists()
    assert validate_episode(final) == [], validate_episode(final)
    ep = EpisodeReader(final)
    assert ep.attrs["recovered"] and ep.attrs["complete"]
    mic = ep.audio()
    kept_ns = mic.n_samples * 1_000_000_000 // 48_000
    lost_s = (recorded_ns - kept_ns) / 1e9
    assert lost_s <= flush_interval + 0.25, f"lost {lost_s:.3f} s of audio (flush interval {flush_interval})"
    # Whatever was kept is exactly what was written.
    pcm = mic.read()[:, 0]
    blocks = np.arange(len(pcm)) // 480
    np.testing.assert_array_equal(pcm, (blocks % 30000).astype(np.int16))
    assert len(ep.robot) >= (kept_ns / 20e6) - 60
    np.testing.assert_array_equal(ep.robot.state()[:, 0], np.arange(len(ep.robot)) * 2)
    assert len(ep.camera()) > 0 or kept_ns < 1e8


def test_recover_in_dataset_registers_episode(tmp_path):
    ds = Dataset.create(tmp_path / "ds")
    final = tmp_path / "ds" / "episodes" / "ep_000000.h5"
    _run_and_kill(final, 0.2, 0.6)
    reports = recover_path(tmp_path / "ds")
    assert [r.episode.name for r in reports] == ["ep_000000.h5"]
    ds = Dataset.open(tmp_path / "ds")
    assert len(ds) == 1 and ds.entries[0]["recovered"]
    assert ds.reader(0).audio().n_samples > 0


def test_recover_cli_reports_kept_span(tmp_path):
    final = tmp_path / "ep.h5"
    _run_and_kill(final, 0.2, 0.7)
    out = subprocess.run([sys.executable, "-m", "miccheck_data.cli", "recover", str(tmp_path / "ep.h5.partial")],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "recovered" in out.stdout and " s kept" in out.stdout
