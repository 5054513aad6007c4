"""One error family for everything MicCheck reads or writes.

Every error names the file, the field (an HDF5 path, a manifest key, a CLI
argument) and the problem, so that a message alone tells a user what to fix.
"""
from __future__ import annotations

from pathlib import Path


class MicCheckError(Exception):
    """Base of all MicCheck errors: ``<file>: <field>: <problem>``."""

    def __init__(self, path: str | Path | None, field: str | None, problem: str):
        self.path = None if path is None else str(path)
        self.field = field
        self.problem = problem
        parts = [p for p in (self.path, field, problem) if p]
        super().__init__(": ".join(parts))


class EpisodeFormatError(MicCheckError):
    """An episode file is unreadable, truncated, or breaks the schema."""


class SchemaVersionError(MicCheckError):
    """An episode or dataset was written with a schema this library cannot read."""


class DatasetError(MicCheckError):
    """A dataset folder or its manifest is missing or inconsistent."""


class WriterError(MicCheckError):
    """An episode writer was used wrongly (unknown stream, bad shape or dtype, closed)."""


class EpisodeExistsError(WriterError):
    """The episode file (or its ``.partial``) already exists: another writer took this id."""


class DiskFullError(WriterError):
    """A write failed because the disk (or quota) is full."""


_DISK_FULL_ERRNOS = (28, 122)  # ENOSPC, EDQUOT


def is_disk_full(exc: BaseException) -> bool:
    """True for an OSError with ENOSPC/EDQUOT, or an h5py error whose HDF5 message carries one
    (HDF5 reports a failed ``write()`` as ``RuntimeError: ... errno = 28, error message = 'No space
    left on device'``)."""
    seen = 0
    while exc is not None and seen < 8:
        if isinstance(exc, OSError) and exc.errno in _DISK_FULL_ERRNOS:
            return True
        text = str(exc)
        if any(f"errno = {n}," in text for n in _DISK_FULL_ERRNOS) or "No space left on device" in text \
                or "Disk quota exceeded" in text:
            return True
        exc = exc.__cause__ or exc.__context__
        seen += 1
    return False
