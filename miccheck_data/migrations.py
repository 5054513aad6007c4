"""Schema migrations: each step upgrades a file by one minor version, in place and atomically.

Readers already accept every older minor version of their major (missing
optional streams read as empty); migrating rewrites a file to the current
layout so that tools that expect it (and ``validate``) see a current file.
"""
from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Callable

import h5py

from . import schema
from .errors import SchemaVersionError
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
}


def migrate_file(path: str | Path) -> list[str]:
    """Upgrade an episode file to the current schema version; returns the steps applied."""
    path = Path(path)
    with h5py.File(path, "r", locking=False) as f:
        version = str(f.attrs.get("schema_version"))
    check_version(path, version)
    steps = []
    if version == schema.SCHEMA_VERSION:
        return steps
    tmp = path.with_name(path.name + ".migrating")
    shutil.copy2(path, tmp)
    try:
        with h5py.File(tmp, "r+") as f:
            while version != schema.SCHEMA_VERSION:
                if version not in MIGRATIONS:
                    raise SchemaVersionError(path, "schema_version", f"no migration from {version}")
                target, step = MIGRATIONS[version]
                step(f)
                f.attrs["schema_version"] = target
                steps.append(f"{version} -> {target}")
                version = target
        os.replace(tmp, path)
    finally:
        Path(tmp).unlink(missing_ok=True)
    return steps
