"""`miccheck record --sim` onto a disk that fills up (a 1 MiB tmpfs): no segfault, exit 2 with a
"disk full" error naming the file, and the `.partial` keeps every flushed second for `recover`."""
from __future__ import annotations

import shutil
import subprocess
import sys

from _tmpfs import small_tmpfs

from miccheck_data import EpisodeReader
from miccheck_data.recover import recover_path
from miccheck_data.validate import validate_path
from recorders.standins import pulse_environment


def test_record_until_the_disk_is_full(tmp_path):
    with small_tmpfs(tmp_path, "1m") as mnt:
        out = mnt / "rec"
        pulse_environment()
        r = subprocess.run([sys.executable, "-m", "miccheck_data.cli", "record", str(out), "--sim", "--episodes", "1",
                            "--seconds", "20", "--quiet", "--sim-audio", "generator"],
                           stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=120)
        assert r.returncode == 2, (r.returncode, r.stderr[-3000:])  # not 139 (SIGSEGV)
        partial = out / "episodes" / "ep_000000.h5.partial"
        assert r.stderr.strip().splitlines()[-1].startswith(
            f"miccheck: error: {partial}: disk full (No space left on device)")
        assert "Traceback" not in r.stderr and "Exception ignored" not in r.stderr
        copy = tmp_path / "rec"
        shutil.copytree(out, copy)
    (rep, *_) = recover_path(copy)
    assert rep.action == "recovered" and rep.kept_s >= 1.0  # the 1 MiB held about 3 s
    with EpisodeReader(rep.episode) as ep:
        assert ep.audio().n_samples >= 48_000 and len(ep.robot) >= 50
    assert validate_path(copy, decode_frames=False) == []
