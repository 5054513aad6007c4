"""EpisodeReader handles are per process: DataLoader workers read the same bytes as the parent."""
from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset as TorchDataset

from miccheck_data import EpisodeReader


class _AudioChunks(TorchDataset):
    def __init__(self, paths):
        self.readers = [EpisodeReader(p) for p in paths]  # opened (and used) in the parent first
        self.index = [(r, s) for r in range(len(self.readers)) for s in range(0, 48_000 - 4800, 4800)]

    def __len__(self):
        return len(self.index)

    def __getitem__(self, i):
        r, s = self.index[i]
        ep = self.readers[r]
        return torch.from_numpy(ep.audio().read(s, s + 4800)[:, 0].astype(np.int32)), \
            torch.from_numpy(ep.camera().frame(s // 1600))


def test_two_workers_match_zero_workers(small_dataset):
    paths = [small_dataset.episode_path(e) for e in small_dataset.entries]
    ds = _AudioChunks(paths)
    ds[0]  # the parent has open handles when the workers fork
    ref = list(DataLoader(ds, batch_size=4, num_workers=0))
    got = list(DataLoader(ds, batch_size=4, num_workers=2, multiprocessing_context="fork"))
    assert len(ref) == len(got)
    for (a1, f1), (a2, f2) in zip(ref, got):
        assert torch.equal(a1, a2) and torch.equal(f1, f2)


def test_reader_pickles_without_handle(episode_path):
    import pickle

    ep = EpisodeReader(episode_path)
    ep.audio().read(0, 10)
    clone = pickle.loads(pickle.dumps(ep))
    np.testing.assert_array_equal(clone.audio().read(0, 10), ep.audio().read(0, 10))
