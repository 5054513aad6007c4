"""What validation finds: ``Problem`` rows, and the ``Checker`` that collects them while it reads a file.

The checker reads defensively: every read that can fail on a damaged file records a problem and returns
None instead of raising, so one pass lists every problem (``validate.py``, ``validate_streams.py``).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from . import checksums, schema
from .heapcheck import HeapMap, bad_heap_id

__all__ = ["Checker", "Problem", "errors", "short_error"]


@dataclass(frozen=True)
class Problem:
    file: str
    field: str
    problem: str
    level: str = "error"  # "error": damaged or breaks the schema; "warning": a degraded stream; "note": information

    def __str__(self) -> str:
        text = f"{self.file}: {self.field}: " + ("note: " if self.level == "note" else "") + self.problem
        return f"warning: {text}" if self.level == "warning" else text

    def to_json(self) -> dict:
        return {"file": self.file, "field": self.field, "problem": self.problem, "level": self.level}


def errors(problems: list[Problem]) -> list[Problem]:
    """The problems that are damage (level "error"), without the notes."""
    return [p for p in problems if p.level == "error"]


class Checker:
    def __init__(self, path: Path):
        self.path = path
        self.problems: list[Problem] = []
        self.version = (schema.SCHEMA_MAJOR, 0)  # the file's schema version, once _check_root read it
        self.checksummed = False  # schema >= 1.2: per-item checksums and attrs_crc32 are required
        self.heap = HeapMap()  # global heap collections found in the file (heapcheck.py)
        # What the rate check needs, as the stream checks find it: stream -> (items, nominal Hz), and the
        # (first, last) time of each non-empty stream.
        self.counts: dict[str, tuple[int, float]] = {}
        self.spans: list[tuple[int, int]] = []

    def add(self, field: str, problem: str, level: str = "error") -> None:
        self.problems.append(Problem(str(self.path), field, problem, level))

    def attrs(self, obj, where: str) -> dict | None:
        """Every attribute of ``obj`` (a group or the file) as Python values, each string checked as
        UTF-8 and the set checked against ``attrs_crc32`` (1.2); None when they cannot be read."""
        prefix = f"{where}/attrs/" if where else ""
        try:
            values, problems = checksums.read_attrs(obj, verify=self.checksummed)
        except Exception as exc:
            self.add(f"{prefix}*" if prefix else "attrs", f"unreadable attributes ({short_error(exc)})")
            return None
        for key, problem in problems:
            self.add(f"{prefix}{key}", problem)
        return values

    def heap_ids_ok(self, f: h5py.File, name: str) -> bool:
        """False (and a problem) when a variable-length dataset has a heap id HDF5 must not follow."""
        i = bad_heap_id(f[name], self.heap)
        if i is not None:
            self.add(f"{name}[{i}]", "damaged heap id (points outside the file's heap)")
        return i is None

    def crcs(self, f: h5py.File, name: str, n: int):
        """The ``crc32`` dataset ``name`` (n rows) of a 1.2 file; None for older files or when unreadable."""
        if not self.checksummed:
            return None
        crc = self.read(f, name)
        if crc is None:
            return None
        if crc.dtype.kind != "u" or crc.ndim != 1 or len(crc) != n:
            self.add(name, f"expected uint32 ({n},) checksums, found {crc.dtype} {crc.shape}")
            return None
        return crc

    def read(self, f: h5py.File, name: str):
        """Read a whole dataset, or record why it cannot be read (None)."""
        if name not in f:
            self.add(name, "missing")
            return None
        obj = f[name]
        if not isinstance(obj, h5py.Dataset):
            self.add(name, "expected a dataset")
            return None
        try:
            return obj[()]
        except Exception as exc:  # checksum mismatch, truncated chunk ...
            self.add(name, f"unreadable data ({short_error(exc)})")
            return None

    def times(self, name: str, t) -> None:
        if t is None:
            return
        if t.dtype != np.int64:
            self.add(name, f"expected int64 nanoseconds, found {t.dtype}")
        elif len(t) > 1 and np.any(np.diff(t) < 0):
            i = int(np.argmax(np.diff(t) < 0)) + 1
            self.add(name, f"time goes backwards at index {i}")


def short_error(exc: Exception) -> str:
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    return text[:160]
