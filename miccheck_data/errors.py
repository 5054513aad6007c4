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
