"""A full disk (a real 3 MiB tmpfs): no crash, a clear "disk full" error, nothing flushed is lost.

Mounting needs root (CI runs as root); elsewhere these tests skip and say why. Each writer runs in
a subprocess so that a segfault (the old behaviour: h5py crashed at garbage collection after
ENOSPC) shows up as a negative return code instead of killing the test run.
"""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
import textwrap

import pytest
from _tmpfs import small_tmpfs

from miccheck_data import Dataset, EpisodeReader
from miccheck_data.recover import recover_path
from miccheck_data.validate import validate_path

MICCHECK = [sys.executable, "-m", "miccheck_data.cli"]


@pytest.fixture
def full_disk(tmp_path):
    """A 3 MiB tmpfs mounted on a fresh folder; unmounted afterwards."""
    with small_tmpfs(tmp_path, "3m") as mnt:
        yield mnt


FILL = textwrap.dedent("""
    import sys
    import numpy as np
    from miccheck_data import AudioSpec, CameraSpec, EpisodeWriter, RobotSpec
    from miccheck_data.errors import DiskFullError

    rng = np.random.default_rng(0)
    w = EpisodeWriter(sys.argv[1], audio={"mic": AudioSpec(48_000, 1)}, cameras={"cam": CameraSpec(64, 48, 10.0)},
                      robot=RobotSpec(joint_names=("a", "b")), flush_interval_s=1e9)
    t, samples = 1_000_000_000, 0
    try:
        with w:
            for i in range(100_000):
                w.append_audio("mic", rng.integers(-3000, 3000, (4800, 1)).astype(np.int16), t)
                w.append_frame("cam", rng.integers(0, 255, (48, 64, 3)).astype(np.uint8), t)
                for k in range(5):
                    w.append_robot(t + k * 20_000_000, [i, k], [i, k])
                t += 100_000_000
                samples += 4800
                if i % 3 == 2:
                    w.flush()
                    print("flushed", samples, flush=True)
    except DiskFullError as exc:
        print("error", exc, flush=True)
        sys.exit(3)
""")


def test_writer_filling_the_disk_fails_cleanly_and_keeps_what_was_flushed(full_disk, tmp_path):
    partial = full_disk / "ep.h5.partial"
    r = subprocess.run([sys.executable, "-c", FILL, str(full_disk / "ep.h5")], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 3, (r.returncode, r.stdout[-2000:], r.stderr[-2000:])  # not -11 (SIGSEGV)
    lines = r.stdout.splitlines()
    assert lines[-1].startswith(f"error {partial}: disk full (No space left on device)")
    assert "Exception ignored" not in r.stderr and "Traceback" not in r.stderr
    flushed = [int(x.split()[1]) for x in lines if x.startswith("flushed")]
    assert flushed and flushed[-1] > 48_000  # a second or more was flushed before the disk filled
    assert partial.exists() and not (full_disk / "ep.h5").exists()
    big = tmp_path / "big"  # recover on a disk with free space
    big.mkdir()
    shutil.copy(partial, big / partial.name)
    (report,) = recover_path(big / partial.name)
    with EpisodeReader(report.episode) as ep:
        assert ep.audio("mic").n_samples >= flushed[-1]
        assert len(ep.robot) >= flushed[-1] // 4800 * 5
    assert validate_path(report.episode) == []


def test_synth_on_a_full_disk_says_so_and_registers_finished_episodes(full_disk, tmp_path):
    out = full_disk / "mat"
    r = subprocess.run([*MICCHECK, "synth", "materials", str(out), "--takes-per-class", "2", "--seconds", "2"],
                       capture_output=True, text=True, timeout=180)
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    assert "Traceback" not in r.stderr and "Exception ignored" not in r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("miccheck: error: ") and "disk full (No space left on device)" in last
    finished = sorted(p.name for p in (out / "episodes").glob("*.h5"))
    assert len(finished) >= 5
    registered = json.loads((out / "manifest.json").read_text())["episodes"]
    assert len(registered) >= len(finished) // 2  # registered as they were written, not at the end
    copy = tmp_path / "mat"
    shutil.copytree(out, copy)
    recover_path(copy)  # on a disk with space: the rest gets registered
    ds = Dataset.open(copy)
    assert {e["file"].split("/")[-1] for e in ds.entries} >= set(finished)
    assert validate_path(copy, decode_frames=False) == []


def test_export_and_import_on_a_full_disk_say_so_and_leave_nothing(tmp_path):
    from conftest import write_episode

    from miccheck_data.hub.export import export_hf

    ds = Dataset.create(tmp_path / "src")
    for i in range(8):
        write_episode(ds.new_episode, seconds=1.0, seed=i)
    export_hf(tmp_path / "src", tmp_path / "exp", progress=False)
    with small_tmpfs(tmp_path, "1m") as mnt:
        for args in (["import", "hf", str(tmp_path / "exp"), str(mnt / "imp")],
                     ["export", "hf", str(tmp_path / "src"), str(mnt / "exp")]):
            r = subprocess.run([*MICCHECK, *args], capture_output=True, text=True, timeout=180)
            assert r.returncode == 2, (args, r.returncode, r.stderr[-2000:])
            assert r.stderr.strip().splitlines()[-1] == (
                f"miccheck: error: {mnt / args[-1].split('/')[-1]}: disk full (No space left on device): the "
                f"{'imported dataset' if args[0] == 'import' else 'Hub export'} was not written "
                "(its staging folder was removed)")
            assert list(mnt.iterdir()) == []


def test_manifest_update_on_a_full_disk_is_a_clear_error(tmp_path):
    from miccheck_data.errors import DatasetError

    with small_tmpfs(tmp_path, "1m") as mnt:
        ds = Dataset.create(mnt / "ds")
        before = (mnt / "ds" / "manifest.json").read_bytes()
        with open(mnt / "filler", "wb", buffering=0) as fh:  # take every free byte
            with pytest.raises(OSError):
                while True:
                    fh.write(b"\0" * 4096)
        with pytest.raises(DatasetError, match=r"disk full \(No space left on device\): the manifest was not updated"):
            ds.set_split("train", [])
        assert (mnt / "ds" / "manifest.json").read_bytes() == before
        assert not list((mnt / "ds").glob("manifest.json*.tmp"))
