"""InMemoryFrames: every sample of a view, read once into stacked tensors.

Imitation learning trains for many epochs over a few demonstrations (the paper:
20 per task). Re-reading and re-decoding the same frames every epoch then costs
more than the model itself on a CPU; reading them once costs one pass. Samples
keep their compact dtypes (uint8 images, int16 raw audio), so a 20-demonstration
sound-sorting set at 96x128 takes about 0.4 GB.

Example::

    view = PolicyFrames("data/sorting", chunk_size=50)
    frames = InMemoryFrames(view, num_workers=2)        # one pass, with a progress bar
    for batch in frames.batches(16, generator=torch.Generator().manual_seed(0)):
        ...                                             # dict of (16, ...) tensors
"""
from __future__ import annotations

from collections import defaultdict
from typing import Iterator

import torch
from torch.utils.data import DataLoader, Dataset as TorchDataset


def sample_nbytes(sample: dict) -> int:
    """Bytes one sample's tensors take (what caching ``n`` samples costs, times ``n``)."""
    return sum(v.numel() * v.element_size() for v in sample.values() if isinstance(v, torch.Tensor))


class InMemoryFrames(TorchDataset):
    """All samples of ``view`` (a map-style dataset of dicts) as one tensor per key.

    Non-tensor values (ints such as ``episode_index``) become int64 tensors, as the
    default collate makes them. ``self.tensors[key]`` is (len(view), ...).
    """

    def __init__(self, view, *, batch_size: int = 64, num_workers: int = 0, progress: bool = True):
        from ..progress import progress_bar

        loader = DataLoader(view, batch_size=batch_size, shuffle=False, num_workers=num_workers)
        parts: dict[str, list[torch.Tensor]] = defaultdict(list)
        for batch in progress_bar(loader, desc="read frames into memory", unit="batch", disable=not progress):
            for key, value in batch.items():
                parts[key].append(value if isinstance(value, torch.Tensor) else torch.as_tensor(value))
        self.tensors = {key: torch.cat(chunks) for key, chunks in parts.items()}
        self._n = len(view)

    def to(self, device) -> "InMemoryFrames":
        """Move every tensor to ``device`` (a GPU: batches are then gathered there, with no host copy per
        step); returns self. Index tensors given to ``batch`` may stay on the CPU."""
        self.tensors = {key: value.to(device) for key, value in self.tensors.items()}
        return self

    def __len__(self) -> int:
        return self._n

    def __getitem__(self, i: int) -> dict:
        return {key: value[i] for key, value in self.tensors.items()}

    def batch(self, indices: torch.Tensor) -> dict:
        return {key: value[indices] for key, value in self.tensors.items()}

    def batches(self, batch_size: int, *, shuffle: bool = True, generator: torch.Generator | None = None,
                drop_last: bool = True, rank: int = 0, world_size: int = 1,
                weights: torch.Tensor | None = None) -> Iterator[dict]:
        """One epoch of batches. With ``world_size`` > 1 each rank takes every ``world_size``-th index of
        the same permutation (the generators must agree across ranks), as DistributedSampler does.

        ``weights`` (len(self),): draw the epoch's len(self) indices with replacement, with these
        relative probabilities (as WeightedRandomSampler does), instead of a permutation."""
        if weights is not None:
            if weights.shape != (self._n,) or not bool(torch.isfinite(weights).all()) or bool((weights < 0).any()):
                raise ValueError(f"weights must be {self._n} finite non-negative numbers, got shape {tuple(weights.shape)}")
            order = torch.multinomial(weights.double(), self._n, replacement=True, generator=generator)
        else:
            order = torch.randperm(self._n, generator=generator) if shuffle else torch.arange(self._n)
        order = order[rank::world_size]
        stop = len(order) - (len(order) % batch_size if drop_last else 0)
        for start in range(0, stop, batch_size):
            yield self.batch(order[start:start + batch_size])
