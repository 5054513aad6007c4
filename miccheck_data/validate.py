"""Validation: every problem in an episode file or dataset, one line each.

``validate_episode`` never raises for bad input: it returns ``Problem`` rows
naming file, field and problem, so ``miccheck validate`` can list them all.
A row whose ``level`` is ``"note"`` is not damage (e.g. a schema 1.0/1.1 file has no
checksums, so its frames, events and attributes cannot be verified); nor is a ``"warning"``: with
``degraded=True``, an intact episode whose streams delivered well below their nominal rate
(``rates.py``), judged from the file already open.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from . import checksums, schema
from .errors import MicCheckError
from .heapcheck import HeapMap, bad_heap_id, heap_map
from .reader import decode_jpeg

__all__ = ["Problem", "validate_episode", "validate_dataset", "validate_path"]

RATE_TOLERANCE = 0.02  # block-table rate may differ from the nominal rate by 2% (clock drift is far smaller)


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


class _Checker:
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
            self.add(f"{prefix}*" if prefix else "attrs", f"unreadable attributes ({_short(exc)})")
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
            self.add(name, f"unreadable data ({_short(exc)})")
            return None

    def times(self, name: str, t) -> None:
        if t is None:
            return
        if t.dtype != np.int64:
            self.add(name, f"expected int64 nanoseconds, found {t.dtype}")
        elif len(t) > 1 and np.any(np.diff(t) < 0):
            i = int(np.argmax(np.diff(t) < 0)) + 1
            self.add(name, f"time goes backwards at index {i}")


def _short(exc: Exception) -> str:
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    return text[:160]


def validate_episode(path: str | Path, *, decode_frames: bool = True, degraded: bool = False) -> list[Problem]:
    """Every problem of one episode file. ``degraded=True`` adds a ``"warning"`` row for each stream of an
    undamaged episode that delivered below ``rates.DEGRADED_BELOW`` of its nominal rate."""
    path = Path(path)
    c = _Checker(path)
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
        c.add("file", f"not a readable HDF5 file, truncated or corrupt ({_short(exc)})")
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
                _check_audio(c, f, f"audio/{name}")
            for name in _keys(c, f, "cameras"):
                _check_camera(c, f, f"cameras/{name}", decode_frames)
            if "robot" in f:
                _check_robot(c, f)
            if "events" in f:
                _check_events(c, f)
            if degraded and not errors(c.problems):  # a damaged file gets its problems, not rate warnings
                _warn_degraded(c, f)
    except Exception as exc:  # anything h5py throws on a damaged file
        c.add("file", f"damaged HDF5 structure ({_short(exc)})")
    return c.problems


def _keys(c: _Checker, f: h5py.File, group: str) -> list[str]:
    if group not in f:
        return []  # reported by schema.top_group_problems
    try:
        names = sorted(f[group].keys(), key=repr)  # h5py gives a name that is not UTF-8 as bytes
    except Exception as exc:
        c.add(group, f"unreadable group ({_short(exc)})")
        return []
    for name in names:
        if not schema.is_stream_name(name):
            c.add(f"{group}/{name!r}", "not a valid stream name (damaged group name?)")
    return sorted(n for n in names if schema.is_stream_name(n))


def _check_root(c: _Checker, f: h5py.File) -> None:
    try:
        name = f.attrs.get("schema")
        version = f.attrs.get("schema_version")
    except Exception as exc:
        c.add("schema", f"unreadable root attributes ({_short(exc)})")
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


def _check_audio(c: _Checker, f: h5py.File, g: str) -> None:
    grp = f[g]
    try:
        sr = int(grp.attrs[schema.SAMPLE_RATE])
        channels = int(grp.attrs[schema.CHANNELS])
    except Exception:
        c.add(f"{g}/attrs", "sample_rate and channels attributes required")
        return
    if sr <= 0:
        c.add(f"{g}/attrs/{schema.SAMPLE_RATE}", f"must be positive, found {sr}")
        return
    if "pcm" in grp and isinstance(grp["pcm"], h5py.Dataset):
        ds = grp["pcm"]
        if ds.dtype != np.int16:
            c.add(f"{g}/pcm", f"expected int16 samples, found {ds.dtype}")
        if ds.ndim != 2 or ds.shape[1] != channels:
            c.add(f"{g}/pcm", f"expected shape (samples, {channels}), found {ds.shape}")
    pcm = c.read(f, f"{g}/pcm")
    blocks = c.read(f, f"{g}/blocks")
    if pcm is None or blocks is None:
        return
    if blocks.dtype.names is None or set(schema.BLOCK_DTYPE.names) - set(blocks.dtype.names):
        c.add(f"{g}/blocks", f"expected fields {schema.BLOCK_DTYPE.names}, found {blocks.dtype}")
        return
    c.counts[g] = (len(pcm), float(sr))
    if len(pcm) and len(blocks):
        c.spans.append(tuple(int(x) for x in schema.sample_times_ns(blocks, sr, np.array([0, len(pcm) - 1]))))
    first = blocks["first_sample"].astype(np.int64)
    n = blocks["n_samples"].astype(np.int64)
    t = blocks["host_time_ns"].astype(np.int64)
    if len(blocks) == 0:
        if len(pcm):
            c.add(f"{g}/blocks", f"{len(pcm)} samples but an empty capture-block table")
        return
    if first[0] != 0 or np.any(first[1:] != first[:-1] + n[:-1]) or np.any(n < 0):
        c.add(f"{g}/blocks", "first_sample column is not contiguous (blocks overlap or skip samples)")
    if first[-1] + n[-1] != len(pcm):
        c.add(f"{g}/blocks", f"blocks cover {first[-1] + n[-1]} samples but pcm holds {len(pcm)}")
    if np.any(np.diff(t) < 0):
        c.add(f"{g}/blocks/host_time_ns", f"time goes backwards at block {int(np.argmax(np.diff(t) < 0)) + 1}")
        return
    # Rate implied by the table, over transitions into blocks without a gap flag.
    clean = (blocks["flags"][1:] & (schema.BLOCK_OVERFLOW | schema.BLOCK_GAP)) == 0
    dt = np.diff(t)[clean].sum()
    samples = n[:-1][clean].sum()
    if samples >= sr // 2 and dt > 0:  # need ~0.5 s of clean blocks for a meaningful estimate
        implied = samples * 1e9 / dt
        if abs(implied / sr - 1.0) > RATE_TOLERANCE:
            c.add(f"{g}/attrs/{schema.SAMPLE_RATE}",
                  f"sample rate {sr} Hz disagrees with the capture-block table ({implied:.0f} Hz implied)")


def _check_camera(c: _Checker, f: h5py.File, g: str, decode: bool) -> None:
    grp = f[g]
    enc = grp.attrs.get(schema.ENCODING)
    try:
        w, h = int(grp.attrs[schema.WIDTH]), int(grp.attrs[schema.HEIGHT])
    except Exception:
        c.add(f"{g}/attrs", "width and height attributes required")
        return
    if enc not in schema.CAMERA_ENCODINGS:
        c.add(f"{g}/attrs/{schema.ENCODING}", f"unknown encoding {enc!r}")
        return
    t = c.read(f, f"{g}/time_ns")
    c.times(f"{g}/time_ns", t)
    if t is not None:
        _count(c, g, t, grp.attrs.get(schema.FPS))
    if "frames" not in grp:
        c.add(f"{g}/frames", "missing")
        return
    ds = grp["frames"]
    if t is not None and ds.shape[0] != len(t):
        c.add(f"{g}/time_ns", f"{len(t)} times for {ds.shape[0]} frames")
    if enc == "raw":
        if ds.dtype != np.uint8 or ds.shape[1:] != (h, w, 3):
            c.add(f"{g}/frames", f"expected uint8 (frames, {h}, {w}, 3), found {ds.dtype} {ds.shape}")
            return
    elif ds.dtype.kind != "O":
        c.add(f"{g}/frames", f"expected variable-length JPEG bytes, found {ds.dtype}")
        return
    elif not c.heap_ids_ok(f, f"{g}/frames"):
        return
    crc = c.crcs(f, f"{g}/{checksums.CRC_NAME}", ds.shape[0])
    if crc is None and (enc == "raw" or not decode):
        return  # nothing per frame to check (raw frames without checksums: only their chunks' own checks)
    for i in range(ds.shape[0]):
        try:
            item = ds[i]
        except Exception as exc:
            c.add(f"{g}/frames[{i}]", f"unreadable data ({_short(exc)})")
            continue
        if crc is not None and checksums.crc32(item) != int(crc[i]):
            c.add(f"{g}/frames[{i}]", "checksum mismatch: the frame's stored bytes are damaged")
            continue
        if enc == "raw" or not decode:
            continue
        try:
            img = decode_jpeg(item)
        except Exception:
            c.add(f"{g}/frames[{i}]", "JPEG data does not decode")
            continue
        if img.shape != (h, w, 3):
            c.add(f"{g}/frames[{i}]", f"decodes to {img.shape}, attributes say ({h}, {w}, 3)")


def _check_robot(c: _Checker, f: h5py.File) -> None:
    grp = f["robot"]
    try:
        names = json.loads(grp.attrs[schema.JOINT_NAMES])
        action_names = json.loads(grp.attrs.get(schema.ACTION_NAMES, grp.attrs[schema.JOINT_NAMES]))
    except Exception:
        c.add(f"robot/attrs/{schema.JOINT_NAMES}", "missing or not a JSON list")
        return
    t = c.read(f, "robot/time_ns")
    c.times("robot/time_ns", t)
    if t is not None:
        _count(c, "robot", t, f.attrs.get("control_rate_hz"))
    for key, dims in (("state", len(names)), ("action", len(action_names))):
        x = c.read(f, f"robot/{key}")
        if x is None:
            continue
        if x.dtype != np.float32:
            c.add(f"robot/{key}", f"expected float32, found {x.dtype}")
        if x.ndim != 2 or x.shape[1] != dims:
            c.add(f"robot/{key}", f"expected shape (frames, {dims}), found {x.shape}")
            continue
        if t is not None and len(x) != len(t):
            c.add(f"robot/{key}", f"{len(x)} rows for {len(t)} times")
        if x.dtype.kind == "f" and not np.all(np.isfinite(x)):
            bad = np.argwhere(~np.isfinite(x))[0]
            c.add(f"robot/{key}", f"NaN or inf at frame {int(bad[0])}, joint {names[int(bad[1])] if key == 'state' else int(bad[1])}")


def _check_events(c: _Checker, f: h5py.File) -> None:
    for name in ("events/kind", "events/data"):
        if name in f and isinstance(f[name], h5py.Dataset) and not c.heap_ids_ok(f, name):
            return
    t = c.read(f, "events/time_ns")
    kinds = c.read(f, "events/kind")
    data = c.read(f, "events/data")
    if t is None or kinds is None or data is None:
        return
    if not len(t) == len(kinds) == len(data):
        c.add("events", f"time_ns, kind and data lengths differ ({len(t)}, {len(kinds)}, {len(data)})")
        return
    crc = c.crcs(f, f"events/{checksums.CRC_NAME}", len(t))
    for i, (ti, k, d) in enumerate(zip(t, kinds, data)):
        if crc is not None and checksums.event_crc32(ti, k, d) != int(crc[i]):
            c.add(f"events[{i}]", "checksum mismatch: the event row is damaged")
            continue
        if checksums.text_problem(k) or checksums.text_problem(d):
            c.add(f"events[{i}]", "kind or data is not valid UTF-8")
            continue
        try:
            json.loads(d)
        except Exception:
            c.add(f"events/data[{i}]", "not JSON")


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
            problems.append(Problem(str(p), "file", f"cannot compare with its manifest entry ({_short(exc)})"))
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


def _count(c: _Checker, stream: str, t: np.ndarray, nominal_hz) -> None:
    """Note a camera's or the robot's item count, nominal rate and time span for ``_warn_degraded``."""
    try:
        rate = float(nominal_hz or 0.0)
    except (TypeError, ValueError):
        rate = 0.0  # not a number: nothing to judge against (the reader refuses such a file anyway)
    c.counts[stream] = (len(t), rate)
    if len(t):
        c.spans.append((int(t[0]), int(t[-1])))


def _warn_degraded(c: _Checker, f: h5py.File) -> None:
    """A warning per degraded stream, in the reader's order (robot, cameras, audio), over the episode's
    time range (the earliest to the latest time of any stream, as ``EpisodeReader.duration_s``)."""
    from .rates import check_rates

    order = [k for k in c.counts if k == "robot"] + sorted(k for k in c.counts if k.startswith("cameras/")) \
        + sorted(k for k in c.counts if k.startswith("audio/"))
    duration_s = (max(hi for _, hi in c.spans) - min(lo for lo, _ in c.spans)) / 1e9 if c.spans else 0.0
    for d in check_rates({k: c.counts[k] for k in order}, duration_s):
        c.add(d.stream, f"degraded recording: {d.describe()}", level="warning")
