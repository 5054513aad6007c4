"""Checks on what an export hands ``import hf``: nothing in it is trusted before it is checked.

Episode ids, file names and stream names against the patterns in ``schema.py`` (before any path is
built from them), data file paths from the marker (under ``data/``, no ``..``, no symlink), label text,
capture-block tables and stream sizes. Each raises ``DatasetError`` naming the row and field.
"""
from __future__ import annotations

import json
import math
from pathlib import Path, PurePosixPath

from .. import manifest as manifest_check
from .. import schema
from ..errors import DatasetError, MicCheckError
from ._common import DATA_DIR, EPISODES_CONFIG, MARKER_NAME

__all__ = ["data_file", "positive", "episode_file", "inside", "labels", "blocks", "check_rows"]


def data_file(folder: Path, rel, where: str) -> Path:
    """A data file the marker names: a relative path under ``data/``, no ``..``, no symlink, inside ``folder``."""
    p = PurePosixPath(rel) if isinstance(rel, str) else None
    if p is None or p.is_absolute() or ".." in p.parts or not p.parts or p.parts[0] != DATA_DIR:
        raise DatasetError(folder / MARKER_NAME, where, f"data file path {rel!r} is not a relative path under {DATA_DIR}/")
    path = folder / p
    if path.is_symlink() or (path.exists() and not path.resolve().is_relative_to(folder.resolve())):
        raise DatasetError(path, None, "data file is a symlink or lies outside the export; refusing it")
    if not path.is_file():
        raise DatasetError(folder, where, f"data file {rel} is missing")
    return path


def positive(value, where: str, *, allow_zero: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = float("nan")
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise DatasetError(None, where, f"must be a {'non-negative' if allow_zero else 'positive'} number, found {value!r}")
    return v


def episode_file(row: dict, where: str) -> tuple[str, str]:
    """(episode id, ``episodes/<name>.h5``) of an export row, both checked against the schema's pattern
    before any path is built from them."""
    ep_id = schema.check_episode_id(row.get("episode_id"), field=f"{where}/episode_id")
    file = row.get("file") or f"{schema.EPISODES_DIR}/{ep_id}{schema.EPISODE_SUFFIX}"
    problem = manifest_check.file_problem(file)
    if problem is not None:
        raise DatasetError(None, f"{where}/file", problem)
    return ep_id, file


def inside(root: Path, file: str, where: str) -> Path:
    """``root/file`` after checking that it resolves into ``root/episodes`` and that nothing is there yet."""
    ep_dir = (root / schema.EPISODES_DIR).resolve()
    path = root / file
    if path.resolve().parent != ep_dir or path.is_symlink():
        raise DatasetError(None, f"{where}/file", f"{file!r} resolves outside the output folder; refusing it")
    if path.exists() or path.with_name(path.name + schema.PARTIAL_SUFFIX).exists():
        raise DatasetError(None, f"{where}/file", f"{file!r} is already written (two rows name the same file)")
    return path


def labels(text, where: str) -> dict:
    try:
        labels = json.loads(text) if isinstance(text, str) else None
    except json.JSONDecodeError as exc:
        raise DatasetError(None, where, f"not valid JSON ({exc})") from None
    if not isinstance(labels, dict) or not all(isinstance(v, str) for v in labels.values()):
        raise DatasetError(None, where, "expected a JSON object of text labels (str -> str)")
    return labels


def blocks(b, n_samples: int, where: str) -> list[tuple[int, int, int, int]]:
    """The capture-block table of an export row, refused unless contiguous and covering every sample."""
    try:
        rows = [(int(f), int(t), int(n), int(fl)) for f, t, n, fl in
                zip(b["first_sample"], b["host_time_ns"], b["n_samples"], b["flags"], strict=True)]
    except (TypeError, ValueError, KeyError):
        raise DatasetError(None, where, "capture-block table columns are missing or of unequal length") from None
    expect = 0
    for k, (first, _, n, _) in enumerate(rows):
        if first != expect or n < 0:
            raise DatasetError(None, where, f"block {k} starts at sample {first}, expected {expect} "
                                            "(blocks overlap or skip samples)")
        expect = first + n
    if expect != n_samples:
        raise DatasetError(None, where, f"blocks cover {expect} samples, the stream has {n_samples}")
    return rows


def check_rows(episodes, folder: Path) -> None:
    """Every row's episode id and file name checked (pattern, one component, no duplicates) up front."""
    tbl = episodes.with_format("arrow")[:]
    ids = tbl.column("episode_id").to_pylist() if "episode_id" in tbl.column_names else []
    files = tbl.column("file").to_pylist() if "file" in tbl.column_names else [None] * len(ids)
    seen_ids, seen_files = {}, {}
    for i, (ep_id, file) in enumerate(zip(ids, files)):
        where = f"configs/{EPISODES_CONFIG}[{i}]"
        try:
            ep_id, file = episode_file({"episode_id": ep_id, "file": file}, where)
        except MicCheckError as exc:
            raise DatasetError(folder, exc.field, exc.problem) from None
        for key, seen, what in ((ep_id, seen_ids, "episode id"), (file, seen_files, "file")):
            if key in seen:
                raise DatasetError(folder, where, f"{what} {key!r} is also row {seen[key]}")
            seen[key] = i
