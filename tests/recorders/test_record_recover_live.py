"""`miccheck recover` run beside a live `record --sim` skips the live `.partial` (it is locked by its
writer); the recorder finishes and saves the whole episode."""
from __future__ import annotations

import subprocess
import sys
import time

from miccheck_data import Dataset
from recorders.standins import pulse_environment

MICCHECK = [sys.executable, "-m", "miccheck_data.cli"]


def test_recover_beside_a_live_recording_leaves_it_alone(tmp_path):
    out = tmp_path / "live"
    pulse_environment()
    rec = subprocess.Popen([*MICCHECK, "record", str(out), "--sim", "--episodes", "1", "--seconds", "4", "--quiet",
                            "--sim-audio", "generator"], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                           stderr=subprocess.PIPE, text=True)
    try:
        partial = out / "episodes" / "ep_000000.h5.partial"
        deadline = time.monotonic() + 60
        while not partial.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(1.5)  # mid-episode, after a flush or two
        r = subprocess.run([*MICCHECK, "recover", str(out)], capture_output=True, text=True, timeout=60)
        assert r.returncode == 0, r.stderr
        assert f"skipped {partial}: a live recording" in r.stdout
        assert partial.exists()
        _, err = rec.communicate(timeout=60)
    finally:
        rec.kill()
    assert rec.returncode == 0, err
    ds = Dataset.open(out)
    assert len(ds) == 1 and not ds.entries[0]["recovered"]
    assert ds.entries[0]["duration_s"] > 3.5
