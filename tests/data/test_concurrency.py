"""Concurrent writers in one dataset: ids are reserved with an exclusive create, nothing is lost,
and a live writer's ``.partial`` is locked so ``recover`` leaves it alone."""
from __future__ import annotations

import multiprocessing as mp
import threading

import numpy as np
import pytest

from miccheck_data import AudioSpec, Dataset, EpisodeWriter
from miccheck_data.errors import EpisodeExistsError
from miccheck_data.recover import recover_path
from miccheck_data.validate import validate_path


def _one_episode(ds: Dataset, tag: str) -> str:
    with ds.new_episode(labels={"object": tag}, audio={"mic": AudioSpec(8_000, 1)}) as w:
        w.append_audio("mic", np.zeros((800, 1), np.int16), 1_000_000_000)
    return w.episode_id


def _proc_worker(root: str, tag: str, n: int, barrier) -> None:
    ds = Dataset.open(root)
    barrier.wait()
    for _ in range(n):
        _one_episode(ds, tag)


def test_processes_released_at_once_lose_no_episode(tmp_path):
    root = tmp_path / "ds"
    Dataset.create(root)
    ctx = mp.get_context("fork")
    barrier = ctx.Barrier(4)
    procs = [ctx.Process(target=_proc_worker, args=(str(root), f"p{i}", 5, barrier)) for i in range(4)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(60)
    assert [p.exitcode for p in procs] == [0, 0, 0, 0]
    ds = Dataset.open(root)
    assert len(ds) == 20
    assert len({e["episode_id"] for e in ds.entries}) == 20
    assert sorted(e["labels"]["object"] for e in ds.entries) == sorted(f"p{i}" for i in range(4) for _ in range(5))
    assert len(list((root / "episodes").glob("*.h5"))) == 20
    assert validate_path(root, decode_frames=False) == []


def test_threads_sharing_one_dataset_lose_no_episode(tmp_path):
    ds = Dataset.create(tmp_path / "ds")
    barrier = threading.Barrier(6)
    errors = []

    def work(i):
        try:
            barrier.wait()
            for _ in range(3):
                _one_episode(ds, f"t{i}")
        except Exception as exc:  # pragma: no cover - reported below
            errors.append(exc)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert errors == []
    fresh = Dataset.open(tmp_path / "ds")
    assert len(fresh) == 18 and len({e["episode_id"] for e in fresh.entries}) == 18


def test_second_writer_on_same_path_is_refused(tmp_path):
    p = tmp_path / "ep.h5"
    w = EpisodeWriter(p, audio={"mic": AudioSpec(8_000, 1)})
    with pytest.raises(EpisodeExistsError, match="another writer"):
        EpisodeWriter(p, audio={"mic": AudioSpec(8_000, 1)})
    w.close()
    with pytest.raises(EpisodeExistsError, match="already exists"):
        EpisodeWriter(p, audio={"mic": AudioSpec(8_000, 1)})


def test_recover_beside_a_live_writer_leaves_it_alone(tmp_path):
    ds = Dataset.create(tmp_path / "ds")
    w = ds.new_episode(audio={"mic": AudioSpec(8_000, 1)}, flush_interval_s=0.0)
    w.append_audio("mic", np.ones((800, 1), np.int16), 1_000_000_000)
    w.flush()
    reports = recover_path(tmp_path / "ds")
    assert [r.action for r in reports] == ["skipped"]
    assert "live" in str(reports[0])
    assert w.partial_path.exists() and len(Dataset.open(tmp_path / "ds")) == 0
    w.append_audio("mic", np.ones((800, 1), np.int16), 1_100_000_000)
    path = w.close()
    assert path.exists() and not w.partial_path.exists()
    fresh = Dataset.open(tmp_path / "ds")
    assert len(fresh) == 1 and fresh.entries[0]["audio"]["mic"]["samples"] == 1600
    assert not fresh.entries[0]["recovered"]
