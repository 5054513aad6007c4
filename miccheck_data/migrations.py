"""Schema migrations: each step upgrades a file by one minor version, in place and atomically.

Readers already accept every older minor version of their major (missing
optional streams read as empty); migrating rewrites a file to the current
layout so that tools that expect it (and ``validate``) see a current file.
A file that does not open, or that ``validate`` finds damaged, is refused
(``EpisodeFormatError``): a migration must not seal damage under fresh checksums.
"""
from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Callable

import h5py

from . import checksums, schema
from .errors import EpisodeFormatError, MicCheckError, SchemaVersionError
from .heapcheck import heap_hazards
from .reader import check_version


def _add_events_group(f: h5py.File) -> None:
    """1.0 -> 1.1: the events stream did not exist in 1.0; add it, empty."""
    if "events" in f:
        return
    ev = f.create_group("events")
    str_dt = h5py.string_dtype("utf-8")
    ev.create_dataset("time_ns", shape=(0,), maxshape=(None,), dtype="<i8", chunks=(256,))
    ev.create_dataset("kind", shape=(0,), maxshape=(None,), dtype=str_dt, chunks=(256,))
    ev.create_dataset("data", shape=(0,), maxshape=(None,), dtype=str_dt, chunks=(256,))


# from-version -> (to-version, step)
MIGRATIONS: dict[str, tuple[str, Callable[[h5py.File], None]]] = {
    "1.0": ("1.1", _add_events_group),
    # 1.1 -> 1.2: per-frame and per-event CRC-32 datasets and attrs_crc32, computed from the content.
    # (attrs_crc32 is sealed again after schema_version changes: see migrate_file.)
    "1.1": ("1.2", checksums.add_checksums),
}


def _version_of(path: Path) -> str:
    if heap_hazards(path):
        raise EpisodeFormatError(path, None, "damaged global heap collection (HDF5 would hang reading it)")
    try:
        with h5py.File(path, "r", locking=False) as f:
            if f.attrs.get("schema") != schema.SCHEMA_NAME:
                raise EpisodeFormatError(path, "schema", "not a MicCheck episode")
            version = f.attrs.get("schema_version")
    except EpisodeFormatError:
        raise
    except Exception as exc:  # OSError (truncated, not HDF5), RuntimeError (damaged attributes) ...
        raise EpisodeFormatError(path, None, f"not a readable HDF5 file, truncated or corrupt ({exc})") from None
    return version.decode("utf-8", "replace") if isinstance(version, bytes) else str(version)


def migrate_file(path: str | Path) -> list[str]:
    """Upgrade an episode file to the current schema version; returns the steps applied
    (empty for a valid, current file). Raises ``EpisodeFormatError`` for a missing, unreadable or
    damaged file (as ``validate`` reports it) and ``SchemaVersionError`` for an unknown version."""
    from .validate import errors, validate_episode

    path = Path(path)
    if not path.is_file():
        raise EpisodeFormatError(path, None, "no such file")
    version = _version_of(path)
    check_version(path, version)
    damage = errors(validate_episode(path, decode_frames=False))
    if damage:
        first = damage[0]
        raise EpisodeFormatError(path, first.field, f"{first.problem}; not migrating a damaged file "
                                 f"({len(damage)} problem(s): run `miccheck validate`)")
    steps = []
    if version == schema.SCHEMA_VERSION:
        return steps
    tmp = path.with_name(path.name + ".migrating")
    shutil.copy2(path, tmp)
    try:
        with h5py.File(tmp, "r+", locking=False) as f:
            while version != schema.SCHEMA_VERSION:
                if version not in MIGRATIONS:
                    raise SchemaVersionError(path, "schema_version", f"no migration from {version}")
                target, step = MIGRATIONS[version]
                step(f)
                f.attrs["schema_version"] = target
                steps.append(f"{version} -> {target}")
                version = target
            if checksums.ATTRS_CRC_NAME in f.attrs:
                checksums.seal_attrs(f)  # the root attributes changed (schema_version)
        os.replace(tmp, path)
    finally:
        Path(tmp).unlink(missing_ok=True)
    return steps


def migrate_path(path: str | Path) -> list[tuple[Path, list[str]]]:
    """Upgrade an episode file, or every listed episode of a dataset folder; returns (file, steps).

    A migration rewrites a file in place, so an episode that belongs to a dataset gets its manifest
    entry (size, SHA-256) recorded afresh, or ``validate`` would call the file swapped.
    """
    from .dataset import Dataset

    path = Path(path)
    if path.is_dir():
        ds = Dataset.open(path)
        files = [(e["episode_id"], ds.episode_path(e)) for e in ds.entries]
    else:
        ds, files = _dataset_of(path), [(None, path)]
    done, changed = [], []
    for episode_id, p in files:
        steps = migrate_file(p)
        done.append((p, steps))
        if steps and ds is not None:
            changed.append(episode_id or p.stem)
    if changed:
        ds.refresh_entries(changed)
    return done


def _dataset_of(path: Path):
    """The Dataset whose manifest lists episode file ``path``, else None."""
    from .dataset import Dataset

    root = path.parent.parent
    if path.parent.name != schema.EPISODES_DIR or not Dataset.is_dataset(root):
        return None
    try:
        ds = Dataset.open(root)
    except MicCheckError:
        return None  # a damaged manifest: migrating the file is still right; validate reports the rest
    listed = {ds.root / e["file"] for e in ds.entries if isinstance(e.get("file"), str)}
    return ds if (ds.root / schema.EPISODES_DIR / path.name) in listed else None
