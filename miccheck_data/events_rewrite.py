"""Rewrite the events of a finished episode file without touching anything else.

``replace_events(path, keep, add)`` keeps the event rows for which ``keep(event)`` is true, appends
``add`` and stores the result with valid schema-1.2 checksums (a CRC-32 per row, the events group's
``attrs_crc32``). Crash safety: the work is done on a copy beside the file (``<name>.events-tmp``),
flushed and fsynced, then ``os.replace``d over the original; a kill at any point leaves either the
old file or the new one, never a mix (a stale ``.events-tmp`` is overwritten by the next run). The
samples, frames, joints and attributes are the copied bytes: only the four event datasets change.
"""
from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Callable, Iterable

import h5py
import numpy as np

from . import checksums
from .errors import EpisodeFormatError
from .reader import EpisodeReader, Event

__all__ = ["TMP_SUFFIX", "replace_events"]

TMP_SUFFIX = ".events-tmp"


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def replace_events(path: str | Path, keep: Callable[[Event], bool],
                   add: Iterable[tuple[int, str, dict]] = ()) -> tuple[int, int]:
    """Keep the events for which ``keep`` is true, append ``add`` (``(time_ns, kind, data)`` rows,
    written in time order) and replace ``path`` atomically. Returns ``(removed, added)``.

    Raises ``EpisodeFormatError`` for a ``.partial`` (recover it first) or a file whose events do not
    read back (checksums are verified before anything is written)."""
    path = Path(path)
    if path.name.endswith(".partial"):
        raise EpisodeFormatError(path, None, "a .partial episode is still being recorded or needs `miccheck recover`")
    with EpisodeReader(path) as ep:
        old = ep.events()
    kept = [e for e in old if keep(e)]
    new = sorted((int(t), str(k).encode(), json.dumps(d, sort_keys=True, default=str).encode()) for t, k, d in add)
    n_rows = len(kept) + len(new)
    tmp = path.with_name(path.name + TMP_SUFFIX)
    try:
        shutil.copyfile(path, tmp)
        shutil.copymode(path, tmp)
        with h5py.File(tmp, "r+") as f:
            g = f["events"]
            raw = [g[k][()] for k in ("time_ns", "kind", "data")]
            # rows we keep are written back exactly as stored (their bytes, so their CRCs hold)
            keep_idx = [i for i, e in enumerate(old) if keep(e)]
            times = np.array([raw[0][i] for i in keep_idx] + [t for t, _, _ in new], dtype="<i8")
            kinds = [raw[1][i] for i in keep_idx] + [k for _, k, _ in new]
            datas = [raw[2][i] for i in keep_idx] + [d for _, _, d in new]
            for name, values in (("time_ns", times), ("kind", kinds), ("data", datas)):
                g[name].resize(n_rows, axis=0)
                if n_rows:
                    g[name][:] = values
            crc = np.array([checksums.event_crc32(t, k, d) for t, k, d in zip(times, kinds, datas)], dtype="<u4")
            g[checksums.CRC_NAME].resize(n_rows, axis=0)
            if n_rows:
                g[checksums.CRC_NAME][:] = crc
            checksums.seal_attrs(g)
            f.flush()
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        _fsync_dir(path.parent)
    finally:
        tmp.unlink(missing_ok=True)
    return len(old) - len(kept), len(new)
