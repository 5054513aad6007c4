"""Validation: every problem in an episode file or dataset, one line each.

``validate_episode`` never raises for bad input: it returns ``Problem`` rows
naming file, field and problem, so ``miccheck validate`` can list them all.
A row whose ``level`` is ``"note"`` is not damage (e.g. a schema 1.0/1.1 file has no
checksums, so its frames, events and attributes cannot be verified); nor is a ``"warning"``: with
``degraded=True``, an intact episode whose streams delivered well below their nominal rate
(``rates.py``), judged from the file already open. The per-stream checks are in ``validate_streams.py``,
``Problem`` and the checker in ``problems.py``.
"""
from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

from . import checksums, schema
from .errors import MicCheckError
from .heapcheck import heap_map
from .problems import Checker, Problem, errors, short_error
from .validate_streams import check_audio, check_camera, check_events, check_robot, warn_degraded

__all__ = ["Problem", "errors", "validate_episode", "validate_dataset", "validate_path"]


def validate_episode(path: str | Path, *, decode_frames: bool = True, degraded: bool = False) -> list[Problem]:
    """Every problem of one episode file. ``degraded=True`` adds a ``"warning"`` row for each stream of an
    undamaged episode that delivered below ``rates.DEGRADED_BELOW`` of its nominal rate."""
    path = Path(path)
    c = Checker(path)
    if not path.exists():
        c.add("file", "no such file")
        return c.problems
    c.heap = heap_map(path)
    for offset in c.heap.hazards:  # before h5py touches the file: HDF5 would hang on these
        c.add("file", f"damaged global heap collection at byte {offset} (holds JPEG frames, event strings or "
                      "string attributes; HDF5 would hang reading it)")
    if c.problems:
        return c.problems
    try:
        f = h5py.File(path, "r", locking=False)
    except Exception as exc:
        c.add("file", f"not a readable HDF5 file, truncated or corrupt ({short_error(exc)})")
        return c.problems
    try:
        with f:
            _check_root(c, f)
            if c.problems and c.problems[0].field in ("schema", "schema_version"):
                return c.problems
            if not c.checksummed:
                c.add("schema_version", f"schema {f.attrs.get('schema_version')} has no checksums: damage to frames, "
                      "events and attributes cannot be detected (`miccheck migrate` adds them)", level="note")
            for name, problem in schema.top_group_problems(list(f.keys()), c.version):
                c.add(name, problem)
            for group in checksums.stream_groups(f)[1:]:  # the root's attributes: _check_root
                c.attrs(f[group], group)
            for name in _keys(c, f, "audio"):
                check_audio(c, f, f"audio/{name}")
            for name in _keys(c, f, "cameras"):
                check_camera(c, f, f"cameras/{name}", decode_frames)
            if "robot" in f:
                check_robot(c, f)
            if "events" in f:
                check_events(c, f)
            if degraded and not errors(c.problems):  # a damaged file gets its problems, not rate warnings
                warn_degraded(c, f)
    except Exception as exc:  # anything h5py throws on a damaged file
        c.add("file", f"damaged HDF5 structure ({short_error(exc)})")
    return c.problems


def _keys(c: Checker, f: h5py.File, group: str) -> list[str]:
    if group not in f:
        return []  # reported by schema.top_group_problems
    try:
        names = sorted(f[group].keys(), key=repr)  # h5py gives a name that is not UTF-8 as bytes
    except Exception as exc:
        c.add(group, f"unreadable group ({short_error(exc)})")
        return []
    for name in names:
        if not schema.is_stream_name(name):
            c.add(f"{group}/{name!r}", "not a valid stream name (damaged group name?)")
    return sorted(n for n in names if schema.is_stream_name(n))


def _check_root(c: Checker, f: h5py.File) -> None:
    try:
        name = f.attrs.get("schema")
        version = f.attrs.get("schema_version")
    except Exception as exc:
        c.add("schema", f"unreadable root attributes ({short_error(exc)})")
        return
    name = name.decode("utf-8", "replace") if isinstance(name, bytes) else name
    if name != schema.SCHEMA_NAME:
        c.add("schema", f"not a MicCheck episode (schema attribute {name!r})")
        return
    try:
        major, minor = schema.parse_version(version)
    except Exception:
        c.add("schema_version", f"unreadable schema version {version!r}")
        return
    if major != schema.SCHEMA_MAJOR or minor > schema.SCHEMA_MINOR:
        c.add("schema_version", f"file is schema {major}.{minor}; this library reads {schema.SCHEMA_MAJOR}.0 to {schema.SCHEMA_VERSION}")
        return
    c.version = (major, minor)
    c.checksummed = c.version >= checksums.FIRST_VERSION
    a = c.attrs(f, "")
    if a is None:
        return
    for key in sorted(set(a) - set(schema.ROOT_ATTRS)):
        c.add(repr(key) if not key.isprintable() else key, "unknown root attribute (not in the schema)")
    for key, (typ, required) in schema.ROOT_ATTRS.items():
        if key == checksums.ATTRS_CRC_NAME:
            continue  # checked by c.attrs
        if key not in a:
            if required:
                c.add(key, "required root attribute missing")
            continue
        if not schema.attr_has_type(a[key], typ):
            c.add(key, f"expected {typ.__name__}, found {type(a[key]).__name__}")
    if isinstance(a.get("labels"), str):
        try:
            labels = json.loads(a["labels"])
            if not isinstance(labels, dict):
                raise ValueError
            missing = [k for k in schema.REQUIRED_LABELS if k not in labels]
            if missing:
                c.add("labels", f"missing label keys {missing}")
        except Exception:
            c.add("labels", "not a JSON object")
    if schema.attr_has_type(a.get("control_rate_hz"), float):
        rate = float(a["control_rate_hz"])
        if not np.isfinite(rate) or rate <= 0:
            c.add("control_rate_hz", f"must be a positive number, found {rate}")
    if a.get("complete") is not None and not bool(a.get("complete")):
        c.add("complete", "episode was never closed (a .partial from a stopped recorder? run `miccheck recover`)")


def validate_path(path: str | Path, *, decode_frames: bool = True, degraded: bool = False) -> list[Problem]:
    """Validate an episode file or a whole dataset folder (manifest and every episode)."""
    path = Path(path)
    if path.is_dir():
        return validate_dataset(path, decode_frames=decode_frames, degraded=degraded)
    return validate_episode(path, decode_frames=decode_frames, degraded=degraded)


def validate_dataset(root: str | Path, *, decode_frames: bool = True, degraded: bool = False) -> list[Problem]:
    """Every problem of a dataset folder: the manifest's types and shape (``manifest.manifest_problems``),
    entries whose file is missing, outside ``episodes/`` or a symlink, each listed file's own problems,
    entries that disagree with their file (id, labels, duration, recorded size and SHA-256), and
    unlisted or unfinished files in ``episodes/``. Files are compared by resolved path. ``degraded``: as for
    ``validate_episode``, for every listed episode."""
    from . import manifest as mf
    from .dataset import Dataset
    from .reader import EpisodeReader

    root = Path(root)
    mpath = root / schema.MANIFEST_NAME
    if not mpath.exists():
        return [Problem(str(root), schema.MANIFEST_NAME, "not a MicCheck dataset (no manifest.json)")]
    try:
        m = mf.load_manifest(mpath)
    except MicCheckError as exc:
        return [Problem(exc.path or str(mpath), exc.field or "manifest", exc.problem)]
    problems = [Problem(str(mpath), field, problem) for field, problem in mf.manifest_problems(m, mpath)]
    if any(p.field in ("format", "schema_version") for p in problems):
        return problems  # not a manifest this library reads: its entries mean nothing yet
    entries = m.get("episodes") if isinstance(m.get("episodes"), list) else []
    ep_dir = root / schema.EPISODES_DIR
    listed: set[Path] = set()
    for i, e in enumerate(entries):
        if not mf.is_sound_entry(e):
            continue  # already reported by manifest_problems
        listed.add((root / e["file"]).absolute())
        try:
            p = mf.episode_file(root, e["file"], field=f"episodes[{i}].file")
        except MicCheckError as exc:
            problems.append(Problem(exc.path or str(mpath), exc.field or f"episodes[{i}].file", exc.problem))
            continue
        listed.add(p.resolve())
        if not p.exists():
            problems.append(Problem(str(p), "file", f"listed in the manifest as {e['episode_id']} but missing"))
            continue
        if not p.is_file():
            problems.append(Problem(str(p), "file", f"listed in the manifest as {e['episode_id']} but not a file"))
            continue
        own = validate_episode(p, decode_frames=decode_frames, degraded=degraded)
        problems += own
        typed = not mf.entry_field_problems(i, e)
        ep = None
        try:
            if typed and all(q.level == "warning" for q in own):  # a degraded episode is intact
                ep = EpisodeReader(p)
            expected = Dataset._entry_fields(ep, p) if ep is not None else None
            problems += [Problem(str(p), f"manifest {field}", problem)
                         for field, problem in mf.entry_problems(e, p, expected)]
        except Exception as exc:  # a file validate_episode passed but the reader refuses, or unreadable bytes
            problems.append(Problem(str(p), "file", f"cannot compare with its manifest entry ({short_error(exc)})"))
        finally:
            if ep is not None:
                ep.close()
    if ep_dir.is_dir() and not ep_dir.is_symlink():
        for p in sorted(ep_dir.glob("*")):
            if p.name.endswith(schema.PARTIAL_SUFFIX):
                problems.append(Problem(str(p), "file", "unfinished recording (run `miccheck recover`)"))
            elif p.suffix == schema.EPISODE_SUFFIX and p.absolute() not in listed and p.resolve() not in listed:
                problems.append(Problem(str(p), "file", "episode file not listed in the manifest"))
    return problems
