"""Resolve what a view reads: a dataset folder, a Dataset, a Hub copy, or a list of episode files or episodes."""
from __future__ import annotations

import os
from pathlib import Path

from ..dataset import Dataset
from ..errors import DatasetError
from ..reader import EpisodeReader
from ..schema import labels_match
from .episode import EpisodeSource


def resolve_episodes(source, where: dict | None = None, split: str | None = None) -> list[EpisodeSource]:
    """The episodes of ``source``, filtered by label values (``where``) and a manifest split."""
    where = where or {}
    from ..hub.episodes import hub_episodes, is_hub_source  # Hugging Face `datasets` copies (miccheck export hf)

    if is_hub_source(source):
        return hub_episodes(source, where, split)
    if isinstance(source, (str, Path)):
        if Path(source).is_dir():
            source = Dataset.open(source)
        elif Path(source).exists():
            source = [source]  # one episode file
        else:
            raise DatasetError(source, None, "no such dataset folder or episode file")
    if isinstance(source, Dataset):
        readers = source.filter(split=split, **where)
    else:
        if split:
            raise DatasetError(None, "split", "a manifest split needs a dataset folder, not a list of files")
        # Paths are opened; anything else is an episode already (an EpisodeReader, a HubEpisode, or any
        # other object with the views' interface, episode.EpisodeSource).
        readers = [EpisodeReader(s) if isinstance(s, (str, os.PathLike)) else s for s in source]
        readers = [r for r in readers if labels_match(r.labels, where)]
    if not readers:
        raise DatasetError(getattr(source, "root", None), "episodes", f"no episodes match {where or 'the source'}")
    return readers
