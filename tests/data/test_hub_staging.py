"""Staging folders of ``export``/``import`` left by a killed run are removed by the next run,
and only those: a live run's folder and folders without our owner file are left alone."""
from __future__ import annotations

import signal
import subprocess
import sys
import textwrap

from miccheck_data.hub._common import STAGING_OWNER, staged_folder

CHILD = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    from miccheck_data.hub._common import staged_folder
    with staged_folder(sys.argv[1], what="test") as root:
        (Path(root) / "data.bin").write_bytes(b"x" * 1000)
        print(root, flush=True)
        time.sleep(60)
""")


def _child(out):
    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(out)], stdout=subprocess.PIPE, text=True)
    return proc, proc.stdout.readline().strip()


def test_killed_runs_staging_is_cleaned_live_and_foreign_are_kept(tmp_path):
    out = tmp_path / "exp"
    dead, dead_dir = _child(out)
    dead.send_signal(signal.SIGKILL)
    dead.wait(10)
    dead_dir = tmp_path / dead_dir.split("/")[-1]
    assert (dead_dir / "data.bin").exists()  # a kill leaves it: no cleanup ran
    live, live_dir = _child(out)  # the next run for the same OUT removes it
    assert not dead_dir.exists()
    foreign = tmp_path / ".exp.handmade.partial"  # not provably ours: no owner file
    foreign.mkdir()
    other = tmp_path / ".other.abc.partial"  # another OUT's name
    other.mkdir()
    try:
        with staged_folder(out, what="test") as root:
            (root / "x").write_text("1")
        assert (tmp_path / live_dir.split("/")[-1] / "data.bin").exists()
        assert foreign.is_dir() and other.is_dir()
        assert sorted(p.name for p in out.iterdir()) == ["x"]  # the owner file is not in the result
        assert not (out / STAGING_OWNER).exists()
    finally:
        live.kill()
        live.wait(10)
