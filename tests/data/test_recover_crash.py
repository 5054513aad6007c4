"""``recover`` killed at each of its steps, then run again: the episode ends up registered exactly once.

A kill is simulated with an exception that is not an ``Exception`` (so no cleanup handler in the
code under test runs, as with SIGKILL) raised at one step: mid-copy, after the rename of the
rebuilt file, after the removal of the partial, and at the manifest write.
"""
from __future__ import annotations

import os

import numpy as np
import pytest

import miccheck_data.recover as recover_mod
from miccheck_data import AudioSpec, Dataset, EpisodeReader, EpisodeWriter
from miccheck_data.errors import EpisodeFormatError
from miccheck_data.recover import recover_path
from miccheck_data.validate import validate_path


class Killed(BaseException):
    pass


def _left_partial(root) -> Dataset:
    """A dataset with one ``.partial`` whose writer is gone (3 flushed blocks of 0.1 s)."""
    ds = Dataset.create(root)
    w = ds.new_episode(labels={"object": "cup"}, audio={"mic": AudioSpec(8_000, 1)}, flush_interval_s=0.0)
    for i in range(3):
        w.append_audio("mic", np.full((800, 1), i, np.int16), 1_000_000_000 + i * 100_000_000)
    w.flush()
    w.abort()  # like a killed recorder: the file stays as of its last flush, the lock is gone
    assert w.partial_path.exists()
    return ds


def _inject(monkeypatch, point: str) -> None:
    real_replace, real_unlink = os.replace, os.unlink

    if point == "copy":
        def copy(*a, **k):
            raise Killed("mid-copy")
        monkeypatch.setattr(recover_mod, "_copy_truncated", copy)
    elif point == "after_rename":
        def replace(src, dst, *a, **k):
            real_replace(src, dst, *a, **k)
            if str(dst).endswith(".h5"):
                raise Killed("after rename")
        monkeypatch.setattr(os, "replace", replace)
    elif point == "after_unlink":
        def unlink(p, *a, **k):
            real_unlink(p, *a, **k)
            if str(p).endswith(".partial"):
                raise Killed("after unlink")
        monkeypatch.setattr(os, "unlink", unlink)
    elif point == "manifest":
        def replace(src, dst, *a, **k):
            if str(dst).endswith("manifest.json"):
                raise Killed("manifest write")
            real_replace(src, dst, *a, **k)
        monkeypatch.setattr(os, "replace", replace)


@pytest.mark.parametrize("point", ["copy", "after_rename", "after_unlink", "manifest"])
def test_recover_killed_at_each_step_then_rerun(tmp_path, monkeypatch, point):
    root = tmp_path / "ds"
    _left_partial(root)
    _inject(monkeypatch, point)
    with pytest.raises(Killed):
        recover_path(root)
    monkeypatch.undo()
    (root / "manifest.json12345.tmp").write_text("{")  # what a kill inside the manifest write leaves
    recover_path(root)
    again = recover_path(root)  # idempotent: nothing left to do
    assert [r.action for r in again] == []
    ds = Dataset.open(root)
    assert [e["episode_id"] for e in ds.entries] == ["ep_000000"]
    assert ds.entries[0]["recovered"] and ds.entries[0]["audio"]["mic"]["samples"] == 2400
    ep_dir = root / "episodes"
    assert sorted(p.name for p in ep_dir.iterdir()) == ["ep_000000.h5"]
    assert not list(root.glob("manifest.json*.tmp"))
    assert validate_path(root, decode_frames=False) == []


def test_unlisted_complete_episodes_get_registered(tmp_path):
    """What a ``synth`` killed before its manifest update leaves: finished files, no entries."""
    root = tmp_path / "ds"
    Dataset.create(root)
    for i in range(3):  # written straight into episodes/, never registered
        with EpisodeWriter(root / "episodes" / f"ep_00000{i}.h5", episode_id=f"ep_00000{i}",
                           audio={"mic": AudioSpec(8_000, 1)}) as w:
            w.append_audio("mic", np.zeros((800, 1), np.int16), 1_000_000_000)
    assert len(Dataset.open(root)) == 0
    reports = recover_path(root)
    assert [r.action for r in reports] == ["registered"] * 3
    ds = Dataset.open(root)
    assert sorted(e["episode_id"] for e in ds.entries) == ["ep_000000", "ep_000001", "ep_000002"]
    assert all(not e["recovered"] for e in ds.entries)
    assert validate_path(root, decode_frames=False) == []
    assert recover_path(root) == []


def test_orphan_registered_by_recover_then_by_its_writer(tmp_path):
    """recover registering a just-finished file before its writer does is harmless."""
    ds = Dataset.create(tmp_path / "ds")
    w = ds.new_episode(audio={"mic": AudioSpec(8_000, 1)})
    w.append_audio("mic", np.zeros((800, 1), np.int16), 1_000_000_000)
    real = ds.add_episode
    ds.add_episode = lambda p: (recover_path(tmp_path / "ds"), real(p))[1]  # recover runs in between
    w.close()
    fresh = Dataset.open(tmp_path / "ds")
    assert [e["episode_id"] for e in fresh.entries] == ["ep_000000"]


def test_final_and_partial_with_a_broken_final_is_refused(tmp_path):
    root = tmp_path / "ds"
    _left_partial(root)
    (root / "episodes" / "ep_000000.h5").write_bytes(b"not hdf5")
    with pytest.raises(EpisodeFormatError, match="does not check out"):
        recover_path(root)
    assert (root / "episodes" / "ep_000000.h5.partial").exists()


def test_recovered_episode_reads_back(tmp_path):
    root = tmp_path / "ds"
    _left_partial(root)
    (r,) = [r for r in recover_path(root) if r.action == "recovered"]
    with EpisodeReader(r.episode) as ep:
        assert ep.audio("mic").read()[:, 0].tolist() == [0] * 800 + [1] * 800 + [2] * 800
