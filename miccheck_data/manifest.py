"""The dataset manifest (``manifest.json``), read and checked like an episode file.

``load_manifest`` turns the bytes into a dict or one ``DatasetError`` (unreadable, not UTF-8, not JSON,
nested too deeply, not a JSON object). ``manifest_problems`` lists every type and shape problem of the
parsed manifest without touching any episode file: field types, entries that are objects with a valid
``episode_id`` and a ``file`` of the form ``episodes/<id>.h5``, no duplicate ids or files, splits that
name known ids, the ``stats`` shape. ``episode_file`` is the one way from an entry's ``file`` to a path:
it refuses anything that leaves ``<root>/episodes/`` or goes through a symlink. ``entry_problems``
compares an entry with the file it names (id, labels, duration, recorded size and SHA-256).

Problems are ``(field, problem)`` pairs; ``field`` is a manifest path such as ``episodes[3].file``.
"""
from __future__ import annotations

import hashlib
import json
import math
import re
from pathlib import Path

from . import schema
from .errors import DatasetError, SchemaVersionError

__all__ = ["MAX_DEPTH", "load_manifest", "manifest_problems", "check_manifest", "file_problem", "entry_field_problems",
           "episode_file",
           "is_sound_entry", "file_record", "entry_problems", "check_entry", "sha256_file"]

MAX_DEPTH = 16  # a manifest is at most 5 levels deep (root > episodes > entry > audio > stream)
STATS_FIELDS = ("mean", "std", "min", "max", "m2")


def sha256_file(path: str | Path, chunk: int = 1 << 20) -> str:
    """Hex SHA-256 of a file's bytes, read in ``chunk``-byte pieces."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while True:
            b = fh.read(chunk)
            if not b:
                break
            h.update(b)
    return h.hexdigest()


def file_record(path: str | Path) -> dict:
    """What an entry records about its file: ``size`` (bytes) and ``sha256`` (hex)."""
    return {"size": Path(path).stat().st_size, "sha256": sha256_file(path)}


# ------------------------------------------------------------------------------------------ parsing
def _depth(obj) -> int:
    """Nesting depth of parsed JSON (a scalar is 0), without recursion."""
    deepest, stack = 0, [(obj, 1)]
    while stack:
        o, d = stack.pop()
        if isinstance(o, dict):
            o = o.values()
        elif not isinstance(o, list):
            continue
        deepest = max(deepest, d)
        if d <= MAX_DEPTH:
            stack.extend((v, d + 1) for v in o)
    return deepest


def load_manifest(path: str | Path) -> dict:
    """The parsed manifest at ``path``; ``DatasetError`` naming the file when it cannot be one."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except IsADirectoryError:
        raise DatasetError(path, None, "is a directory, not a manifest file") from None
    except OSError as exc:
        raise DatasetError(path, None, f"cannot read the manifest ({exc.strerror or exc})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise DatasetError(path, None, f"manifest is not UTF-8 text (bad byte at offset {exc.start})") from None
    try:
        manifest = json.loads(text)
    except json.JSONDecodeError as exc:
        raise DatasetError(path, None, f"manifest is not valid JSON ({exc})") from None
    except RecursionError:
        raise DatasetError(path, None, f"manifest is nested too deeply (more than {MAX_DEPTH} levels)") from None
    if not isinstance(manifest, dict):
        raise DatasetError(path, None, f"manifest is not a JSON object (found {_kind(manifest)})")
    if _depth(manifest) > MAX_DEPTH:
        raise DatasetError(path, None, f"manifest is nested too deeply (more than {MAX_DEPTH} levels)")
    return manifest


def _kind(v) -> str:
    return {dict: "an object", list: "a list", str: "a string", bool: "a boolean", type(None): "null"}.get(
        type(v), "a number" if isinstance(v, (int, float)) else type(v).__name__)


# ------------------------------------------------------------------------------------- type checks
def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def file_problem(file) -> str | None:
    """Why ``file`` is not a safe entry file, or None. Safe is exactly ``episodes/<name>.h5`` with ``<name>``
    a valid episode id: relative, one component below ``episodes/``, no ``..``, no separator, no NUL."""
    if not isinstance(file, str):
        return f"expected a string, found {_kind(file)}"
    prefix, suffix = f"{schema.EPISODES_DIR}/", schema.EPISODE_SUFFIX
    if not (file.startswith(prefix) and file.endswith(suffix) and schema.is_episode_id(file[len(prefix):-len(suffix)])):
        return (f"{file!r}"[:200] + f" is not a relative path {prefix}<name>{suffix} inside the dataset "
                "(<name>: a valid episode id, A-Z a-z 0-9 _ . -)")
    return None


_SHA256 = re.compile(r"[0-9a-f]{64}")
# optional entry fields: (key, test, what the test wants)
_OPTIONAL_FIELDS = (
    ("task", lambda v: isinstance(v, str), "a string"),
    ("success", lambda v: v is None or isinstance(v, bool), "true, false or null"),
    ("recovered", lambda v: isinstance(v, bool), "true or false"),
    ("robot_frames", lambda v: _is_int(v) and v >= 0, "an integer >= 0"),
    ("size", lambda v: _is_int(v) and v >= 0, "an integer >= 0 (bytes)"),
    ("sha256", lambda v: isinstance(v, str) and _SHA256.fullmatch(v) is not None, "64 lowercase hex digits"),
)


def entry_field_problems(i: int, e) -> list[tuple[str, str]]:
    """Type problems of entry ``i`` on its own (duplicates across entries are ``manifest_problems``')."""
    f = f"episodes[{i}]"
    if not isinstance(e, dict):
        return [(f, f"expected an object, found {_kind(e)}")]
    out = []
    if "episode_id" not in e:
        out.append((f"{f}.episode_id", "missing"))
    elif not schema.is_episode_id(e["episode_id"]):
        out.append((f"{f}.episode_id", f"{e['episode_id']!r} is not a valid episode id"))
    if "file" not in e:
        out.append((f"{f}.file", "missing"))
    elif (p := file_problem(e["file"])) is not None:
        out.append((f"{f}.file", p))
    d = e.get("duration_s")
    if "duration_s" not in e:
        out.append((f"{f}.duration_s", "missing"))
    elif not _is_number(d) or not math.isfinite(d) or d < 0:
        out.append((f"{f}.duration_s", f"expected a finite number >= 0, found {d!r}"))
    labels = e.get("labels")
    if "labels" not in e:
        out.append((f"{f}.labels", "missing"))
    elif not isinstance(labels, dict) or not all(isinstance(v, str) for v in labels.values()):
        out.append((f"{f}.labels", "expected an object of text labels (str -> str)"))
    for key, ok, what in _OPTIONAL_FIELDS:
        if key in e and not ok(e[key]):
            out.append((f"{f}.{key}", f"expected {what}, found {e[key]!r}"[:200]))
    for key, fields in (("audio", {"samples": 0, "sample_rate": 1}), ("cameras", {"frames": 0})):
        if key not in e:
            continue
        streams = e[key]
        if not isinstance(streams, dict):
            out.append((f"{f}.{key}", f"expected an object of streams, found {_kind(streams)}"))
            continue
        for name, s in streams.items():
            if not isinstance(s, dict) or not all(_is_int(s.get(k)) and s[k] >= lo for k, lo in fields.items()):
                out.append((f"{f}.{key}.{name}", f"expected {{{', '.join(fields)}}} integers, found {s!r}"[:200]))
    return out


def _stats_problems(stats) -> list[tuple[str, str]]:
    if not isinstance(stats, dict):
        return [("stats", f"expected an object of per-stream statistics, found {_kind(stats)}")]
    out = []
    for key, s in stats.items():
        f = f"stats.{key}"
        if not isinstance(s, dict):
            out.append((f, f"expected an object, found {_kind(s)}"))
            continue
        if not _is_int(s.get("count")) or s["count"] < 0:
            out.append((f"{f}.count", f"expected an integer >= 0, found {s.get('count')!r}"))
        lengths = set()
        for k in STATS_FIELDS:
            v = s.get(k)
            if not isinstance(v, list) or not all(_is_number(x) for x in v):
                out.append((f"{f}.{k}", "missing" if v is None else "expected a list of numbers"))
            else:
                lengths.add(len(v))
        if len(lengths) > 1:
            out.append((f, f"mean/std/min/max/m2 have different lengths {sorted(lengths)}"))
    return out


def manifest_problems(manifest, path=None) -> list[tuple[str, str]]:
    """Every type/shape problem of a parsed manifest, as ``(field, problem)``; [] when it is sound.

    Checks nothing on disk. A bad ``format`` or ``schema_version`` is listed first.
    """
    if not isinstance(manifest, dict):
        return [("manifest", f"not a JSON object (found {_kind(manifest)})")]
    out = []
    if manifest.get("format") != schema.DATASET_FORMAT:
        out.append(("format", f"expected {schema.DATASET_FORMAT!r}, found {manifest.get('format')!r}"[:200]))
    version = manifest.get("schema_version")
    if not isinstance(version, str):
        out.append(("schema_version", f"expected a version string like {schema.SCHEMA_VERSION!r}, found {version!r}"[:200]))
    else:
        from .reader import check_version

        try:
            check_version(path, version)
        except SchemaVersionError as exc:
            out.append(("schema_version", exc.problem))
    if not isinstance(manifest.get("name"), str):
        out.append(("name", "missing" if "name" not in manifest else f"expected a string, found {_kind(manifest['name'])}"))
    if "created_utc" in manifest and not isinstance(manifest["created_utc"], (str, type(None))):
        out.append(("created_utc", f"expected an ISO 8601 string, found {_kind(manifest['created_utc'])}"))
    entries = manifest.get("episodes", [])
    ids: set[str] = set()
    if not isinstance(entries, list):
        out.append(("episodes", f"expected a list of entries, found {_kind(entries)}"))
    else:
        files: dict[str, int] = {}
        first_of: dict[str, int] = {}
        for i, e in enumerate(entries):
            out += entry_field_problems(i, e)
            if not isinstance(e, dict):
                continue
            eid, file = e.get("episode_id"), e.get("file")
            if isinstance(eid, str):
                if eid in first_of:
                    out.append((f"episodes[{i}].episode_id", f"duplicate: {eid!r} is also episodes[{first_of[eid]}]"))
                else:
                    first_of[eid] = i
                ids.add(eid)
            if isinstance(file, str):
                if file in files:
                    out.append((f"episodes[{i}].file", f"duplicate: {file!r} is also episodes[{files[file]}]"))
                else:
                    files[file] = i
    splits = manifest.get("splits", {})
    if not isinstance(splits, dict):
        out.append(("splits", f"expected an object of split name -> episode ids, found {_kind(splits)}"))
    else:
        for name, members in splits.items():
            if not isinstance(members, list) or not all(isinstance(m, str) for m in members):
                out.append((f"splits.{name}", "expected a list of episode ids"))
                continue
            unknown = sorted(set(members) - ids)
            if unknown:
                out.append((f"splits.{name}", f"names {len(unknown)} episode ids the manifest does not list "
                                              f"({', '.join(map(repr, unknown[:5]))})"))
            if len(set(members)) != len(members):
                out.append((f"splits.{name}", "lists an episode id more than once"))
    out += _stats_problems(manifest.get("stats", {}))
    return out


def check_manifest(path: str | Path, manifest) -> None:
    """Raise for the first problem ``manifest_problems`` finds (``SchemaVersionError`` for the version)."""
    problems = manifest_problems(manifest, path)
    if not problems:
        return
    field, problem = problems[0]
    if len(problems) > 1:
        problem += f" (and {len(problems) - 1} more problems; run `miccheck validate`)"
    cls = SchemaVersionError if field == "schema_version" else DatasetError
    raise cls(path, field, problem)


# --------------------------------------------------------------------------------------- the files
def episode_file(root: str | Path, file, *, field: str = "file") -> Path:
    """``<root>/<file>`` for an entry's ``file``, refused (``DatasetError``) unless it is a plain name in
    ``<root>/episodes/``: no absolute path, no ``..``, no symlinked file or ``episodes/`` folder, nothing
    that resolves outside the dataset. The file itself need not exist."""
    root = Path(root)
    problem = file_problem(file)
    if problem is not None:
        raise DatasetError(root / schema.MANIFEST_NAME, field, problem)
    ep_dir = root / schema.EPISODES_DIR
    if ep_dir.is_symlink():
        raise DatasetError(ep_dir, None, "is a symlink; MicCheck does not follow links out of a dataset")
    path = root / file
    if path.is_symlink():
        raise DatasetError(path, None, "is a symlink; MicCheck does not follow links out of a dataset")
    if path.exists() and path.resolve().parent != ep_dir.resolve():
        raise DatasetError(path, None, f"resolves outside {ep_dir}")
    return path


def entry_problems(entry: dict, path: Path, expected: dict | None = None, *,
                   content: bool = True) -> list[tuple[str, str]]:
    """How an entry disagrees with the file it names, as ``(field, problem)``.

    With ``content``: the recorded ``size`` and ``sha256`` (skipped for entries that predate them).
    With ``expected`` (the entry built afresh from the file, ``Dataset._entry_fields``): every field the
    entry has (episode id, labels, duration within 10 us, task, stream sizes, ...). [] when they agree.
    """
    out = []
    if content and _is_int(entry.get("size")) and entry["size"] != (size := path.stat().st_size):
        out.append(("size", f"file has {size} bytes, the manifest recorded {entry['size']} "
                            "(replaced, damaged or changed since it was registered)"))
    elif content and isinstance(entry.get("sha256"), str):
        digest = sha256_file(path)
        if digest != entry["sha256"]:
            out.append(("sha256", f"file's SHA-256 is {digest[:12]}..., the manifest recorded "
                                  f"{entry['sha256'][:12]}... (replaced, damaged or changed since it was registered)"))
    for key, want in (expected or {}).items():
        if key in ("file", "size", "sha256") or key not in entry:
            continue
        have = entry[key]
        if key == "duration_s":
            same = _is_number(have) and abs(have - want) <= 1e-5
        else:
            same = have == want and type(have) is type(want)
        if not same:
            out.append((key, f"the file says {want!r}, the manifest says {have!r}"[:300]))
    return out


def check_entry(entry: dict, path: Path, expected: dict | None = None, *, content: bool = True) -> None:
    """Raise ``DatasetError`` for the first way ``entry`` disagrees with its file (see ``entry_problems``)."""
    problems = entry_problems(entry, path, expected, content=content)
    if problems:
        field, problem = problems[0]
        raise DatasetError(path, f"manifest {field}", problem)


def is_sound_entry(entry) -> bool:
    """True for an entry whose id and file are usable (the rest may still be wrong)."""
    return isinstance(entry, dict) and schema.is_episode_id(entry.get("episode_id")) \
        and file_problem(entry.get("file")) is None

