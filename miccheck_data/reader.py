"""EpisodeReader: lazy, random-access, fork-safe reading of one episode file.

The HDF5 handle is opened on first use and re-opened in every new process
(h5py handles must not cross a fork), so a reader can be handed to DataLoader
workers. Small per-stream tables (times, capture blocks) are read once and
cached as numpy arrays; bulk data (PCM, frames) is read on demand. This module opens and checks the
file and reads events; the audio, camera and robot streams are in ``streams.py``.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from . import checksums, schema
from .errors import EpisodeFormatError, SchemaVersionError
from .heapcheck import bad_heap_id, heap_map
from .streams import AudioStream, CameraStream, RobotStream, decode_jpeg  # noqa: F401 (public here too)

__all__ = ["EpisodeReader", "AudioStream", "CameraStream", "RobotStream", "Event", "check_version", "decode_jpeg",
           "episode_time_range_ns"]


def check_version(path, version_text) -> tuple[int, int]:
    """Accept this major version at any minor up to ours; refuse anything else with a clear message."""
    try:
        major, minor = schema.parse_version(version_text)
    except Exception:
        raise SchemaVersionError(path, "schema_version", f"unreadable schema version {version_text!r}") from None
    if major != schema.SCHEMA_MAJOR or minor > schema.SCHEMA_MINOR:
        raise SchemaVersionError(
            path, "schema_version",
            f"file is schema {major}.{minor}; this library reads {schema.SCHEMA_MAJOR}.0 to {schema.SCHEMA_VERSION}"
            + ("; upgrade miccheck to read it" if (major, minor) > (schema.SCHEMA_MAJOR, schema.SCHEMA_MINOR) else ""),
        )
    return major, minor


def episode_time_range_ns(ep) -> tuple[int, int] | None:
    """Earliest and latest time over all streams of anything with the reader's interface."""
    lo, hi = [], []
    for name in ep.audio_names:
        a = ep.audio(name)
        if a.n_samples:
            lo.append(int(a.time_of(0)))
            hi.append(int(a.time_of(a.n_samples - 1)))
    for name in ep.camera_names:
        t = ep.camera(name).time_ns
        if len(t):
            lo.append(int(t[0]))
            hi.append(int(t[-1]))
    if ep.has_robot and len(ep.robot):
        lo.append(int(ep.robot.time_ns[0]))
        hi.append(int(ep.robot.time_ns[-1]))
    return (min(lo), max(hi)) if lo else None


@dataclass(frozen=True)
class Event:
    time_ns: int
    kind: str
    data: dict


class EpisodeReader:
    """Read one episode file lazily.

    Example::

        ep = EpisodeReader("episodes/ep_000001.h5")
        ep.labels["object"]                        # 'glass_cup'
        mic = ep.audio()                           # first microphone
        pcm = mic.slice_time(t0, t1)               # int16 (n, channels), exact to the sample
        rgb = ep.camera("front").frame(10)         # uint8 (H, W, 3)
        ep.robot.state(0, 50)                      # float32 (50, joints)

    Errors are ``EpisodeFormatError`` / ``SchemaVersionError`` naming the file and field.

    ``verify=True`` (the default) checks the schema-1.2 checksums as items are read: attributes when
    a stream is opened, each frame's CRC-32 in ``frame``/``frame_bytes``, each event row in
    ``events``; a mismatch raises ``EpisodeFormatError`` naming the file, field and index. Files of
    schema 1.0/1.1 have no such checksums and read unverified (``checksummed`` is False).
    """

    def __init__(self, path: str | Path, *, allow_partial: bool = False, verify: bool = True):
        self.path = Path(path)
        self.verify = bool(verify)
        self._handle: h5py.File | None = None
        self._pid: int | None = None
        self._datasets: dict[str, h5py.Dataset] = {}
        self._cache: dict = {}
        if not self.path.exists():
            raise EpisodeFormatError(self.path, None, "no such file")
        self._heap = heap_map(self.path)  # once per reader, before HDF5 reads a variable-length item
        if self._heap.hazards:
            raise EpisodeFormatError(self.path, None, f"damaged global heap collection at byte {self._heap.hazards[0]} "
                                                      "(HDF5 would hang reading it)")
        try:
            self._open_checked(allow_partial)
        except BaseException:
            self.close()  # a refused file must not stay open: HDF5 would hand the stale handle to the next open
            raise

    def _open_checked(self, allow_partial: bool) -> None:
        """Open the file and read and check the root attributes and stream names (part of __init__)."""
        f = self._file
        try:
            name = f.attrs.get("schema")
        except Exception as exc:
            raise EpisodeFormatError(self.path, "schema", f"unreadable attribute ({exc})") from None
        if name != schema.SCHEMA_NAME:
            raise EpisodeFormatError(self.path, "schema", f"not a MicCheck episode (schema attribute {name!r})")
        try:
            version_text = f.attrs.get("schema_version")
        except Exception as exc:
            raise EpisodeFormatError(self.path, "schema_version", f"unreadable attribute ({exc})") from None
        self.version = check_version(self.path, version_text)
        self.checksummed = self.version >= checksums.FIRST_VERSION
        self.attrs = self._attrs("/")
        for key, value in self.attrs.items():
            spec = schema.ROOT_ATTRS.get(key)
            if spec is None:
                raise EpisodeFormatError(self.path, key, "unknown root attribute (not in the schema)")
            if not schema.attr_has_type(value, spec[0]):
                raise EpisodeFormatError(self.path, key, f"expected {spec[0].__name__}, found {type(value).__name__}")
        try:
            self.labels: dict = json.loads(self.attrs["labels"])
            self.episode_id = str(self.attrs["episode_id"])
            self.control_rate_hz = float(self.attrs["control_rate_hz"])
            self.task = str(self.attrs["task"])
        except KeyError as exc:
            raise EpisodeFormatError(self.path, str(exc.args[0]), "required root attribute missing") from None
        except json.JSONDecodeError:
            raise EpisodeFormatError(self.path, "labels", "labels attribute is not valid JSON") from None
        if not isinstance(self.labels, dict):
            raise EpisodeFormatError(self.path, "labels", "labels attribute is not a JSON object")
        if not allow_partial and not bool(self.attrs.get("complete", False)):
            raise EpisodeFormatError(self.path, "complete", "episode was not closed (run `miccheck recover`)")
        self.success = self.attrs.get("success")
        try:
            top = list(f.keys())
        except Exception as exc:
            raise EpisodeFormatError(self.path, "/", f"unreadable root group ({exc})") from None
        for name, problem in schema.top_group_problems(top, self.version):
            raise EpisodeFormatError(self.path, name, problem)
        self.audio_names = self._stream_names("audio")
        self.camera_names = self._stream_names("cameras")
        try:
            self.has_robot = "robot" in f
        except Exception as exc:
            raise EpisodeFormatError(self.path, "robot", f"unreadable group ({exc})") from None

    # ------------------------------------------------------------ handle
    @property
    def _file(self) -> h5py.File:
        if self._handle is None or self._pid != os.getpid():
            self._datasets = {}  # h5py objects belong to the handle they came from
            # A handle inherited through fork is never used: each process opens its own.
            try:
                self._handle = h5py.File(self.path, "r", locking=False)
            except OSError as exc:
                raise EpisodeFormatError(self.path, None, f"unreadable HDF5 file ({exc})") from None
            self._pid = os.getpid()
        return self._handle

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_handle"] = None
        state["_pid"] = None
        state["_datasets"] = {}
        return state

    def close(self) -> None:
        if self._handle is not None and self._pid == os.getpid():
            self._handle.close()
        self._handle = None
        self._datasets = {}

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _group(self, path: str) -> h5py.Group:
        try:
            return self._file[path]
        except KeyError:
            raise EpisodeFormatError(self.path, path, "missing group") from None
        except Exception as exc:
            raise EpisodeFormatError(self.path, path, f"unreadable ({exc})") from None

    def _dataset(self, path: str) -> h5py.Dataset:
        self._file  # (re)opens per process and resets the cache below
        ds = self._datasets.get(path)
        if ds is None:
            # Looking a dataset up by path costs ~0.2 ms in h5py: once per process is enough.
            ds = self._group(path)
            if not isinstance(ds, h5py.Dataset):
                raise EpisodeFormatError(self.path, path, "expected a dataset")
            self._datasets[path] = ds
        return ds

    def _read_small(self, path: str) -> np.ndarray:
        try:
            return self._dataset(path)[()]
        except EpisodeFormatError:
            raise
        except Exception as exc:
            raise EpisodeFormatError(self.path, path, f"unreadable data ({exc})") from None

    def _read_slice(self, path: str, start: int, stop: int) -> np.ndarray:
        try:
            return self._dataset(path)[start:stop]
        except EpisodeFormatError:
            raise
        except Exception as exc:
            raise EpisodeFormatError(self.path, path, f"unreadable data at [{start}:{stop}] ({exc})") from None

    def _read_item(self, path: str, i: int):
        try:
            return self._dataset(path)[i]
        except EpisodeFormatError:
            raise
        except Exception as exc:
            raise EpisodeFormatError(self.path, f"{path}[{i}]", f"unreadable data ({exc})") from None

    def _stream_names(self, top: str) -> list[str]:
        """Sorted stream names of ``audio``/``cameras``, each checked with ``schema.is_stream_name``."""
        try:
            names = list(self._file[top].keys()) if top in self._file else []
        except Exception as exc:
            raise EpisodeFormatError(self.path, top, f"unreadable group ({exc})") from None
        for name in names:  # h5py gives a name that is not UTF-8 as bytes
            if not schema.is_stream_name(name):
                raise EpisodeFormatError(self.path, f"{top}/{name!r}", "not a valid stream name (damaged group name?)")
        return sorted(names)

    def _attrs(self, path: str) -> dict:
        """Every attribute of the group at ``path`` as Python values (``attrs_crc32`` left out), each
        string checked as UTF-8 and, when verifying a 1.2 file, the set checked against ``attrs_crc32``."""
        where = "" if path == "/" else f"{path}/attrs/"
        obj = self._file if path == "/" else self._group(path)
        try:
            values, problems = checksums.read_attrs(obj, verify=self.verify and self.checksummed)
        except Exception as exc:  # h5py: RuntimeError/OSError/KeyError on a damaged object header or heap
            raise EpisodeFormatError(self.path, f"{where}*" if where else "attrs", f"unreadable attributes ({exc})") from None
        if problems:
            key, problem = problems[0]
            raise EpisodeFormatError(self.path, f"{where}{key}", problem)
        return values

    def _check_heap_ids(self, path: str) -> None:
        """Refuse a variable-length dataset with a damaged heap id before HDF5 reads it (heapcheck.py)."""
        i = bad_heap_id(self._dataset(path), self._heap)
        if i is not None:  # scan again: a live .partial read with allow_partial may have grown since
            self._heap = heap_map(self.path)
            i = bad_heap_id(self._dataset(path), self._heap)
        if i is not None:
            raise EpisodeFormatError(self.path, f"{path}[{i}]", "damaged heap id (points outside the file's heap)")

    def _item_checksums(self, path: str, n: int) -> np.ndarray | None:
        """The ``crc32`` dataset at ``path`` (uint32, ``n`` rows), or None when not verifying."""
        if not (self.verify and self.checksummed):
            return None
        crc = self._read_small(path)
        if crc.ndim != 1 or len(crc) != n:
            raise EpisodeFormatError(self.path, path, f"{len(crc)} checksums for {n} items")
        return crc

    # ----------------------------------------------------------- streams
    def audio(self, name: str | None = None) -> AudioStream:
        """A microphone stream (the first one when ``name`` is None)."""
        if name is None:
            if not self.audio_names:
                raise EpisodeFormatError(self.path, "audio", "episode has no audio stream")
            name = self.audio_names[0]
        key = ("audio", name)
        if key not in self._cache:
            if name not in self.audio_names:
                raise EpisodeFormatError(self.path, f"audio/{name}", "no such audio stream")
            self._cache[key] = AudioStream(self, name)
        return self._cache[key]

    def camera(self, name: str | None = None) -> CameraStream:
        if name is None:
            if not self.camera_names:
                raise EpisodeFormatError(self.path, "cameras", "episode has no camera")
            name = self.camera_names[0]
        key = ("camera", name)
        if key not in self._cache:
            if name not in self.camera_names:
                raise EpisodeFormatError(self.path, f"cameras/{name}", "no such camera")
            self._cache[key] = CameraStream(self, name)
        return self._cache[key]

    @property
    def robot(self) -> RobotStream:
        if "robot" not in self._cache:
            if not self.has_robot:
                raise EpisodeFormatError(self.path, "robot", "episode has no robot stream")
            self._cache["robot"] = RobotStream(self)
        return self._cache["robot"]

    def events(self, kind: str | None = None) -> list[Event]:
        """Time-stamped events, optionally of one kind. Schema 1.0 files have none."""
        if "events" not in self._cache:
            if "events" not in self._file:
                self._cache["events"] = []  # 1.0 layout: the events stream did not exist yet
            else:
                self._attrs("events")
                self._check_heap_ids("events/kind")
                self._check_heap_ids("events/data")
                times = self._read_small("events/time_ns")
                kinds = self._read_small("events/kind")
                datas = self._read_small("events/data")
                if not len(times) == len(kinds) == len(datas):
                    raise EpisodeFormatError(self.path, "events", "time_ns, kind and data lengths differ")
                crc = self._item_checksums(f"events/{checksums.CRC_NAME}", len(times))
                out = []
                for i, (t, k, d) in enumerate(zip(times, kinds, datas)):
                    if crc is not None and checksums.event_crc32(t, k, d) != int(crc[i]):
                        raise EpisodeFormatError(self.path, f"events[{i}]", "checksum mismatch: the event row is damaged")
                    try:
                        k = k.decode() if isinstance(k, bytes) else str(k)
                        d = d.decode() if isinstance(d, bytes) else str(d)
                        out.append(Event(int(t), k, json.loads(d) if d else {}))
                    except UnicodeError:
                        raise EpisodeFormatError(self.path, f"events[{i}]", "kind or data is not valid UTF-8") from None
                    except json.JSONDecodeError:
                        raise EpisodeFormatError(self.path, f"events/data[{i}]", f"event at {int(t)} ns is not JSON") from None
                self._cache["events"] = out
        evs = self._cache["events"]
        return [e for e in evs if kind is None or e.kind == kind]

    # ---------------------------------------------------------- summary
    def time_range_ns(self) -> tuple[int, int] | None:
        """Earliest and latest time over all streams, or None for an empty episode."""
        return episode_time_range_ns(self)

    @property
    def duration_s(self) -> float:
        r = self.time_range_ns()
        return 0.0 if r is None else (r[1] - r[0]) / 1e9

    def summary(self) -> dict:
        """JSON-safe description used by ``miccheck info``."""
        out = {
            "path": str(self.path),
            "episode_id": self.episode_id,
            "schema_version": str(self.attrs["schema_version"]),
            "created_utc": str(self.attrs.get("created_utc", "")),
            "robot_type": str(self.attrs.get("robot_type", "")),
            "task": self.task,
            "labels": self.labels,
            "control_rate_hz": self.control_rate_hz,
            "success": None if self.success is None else bool(self.success),
            "complete": bool(self.attrs.get("complete", False)),
            "recovered": bool(self.attrs.get("recovered", False)),
            "duration_s": round(self.duration_s, 6),
            "audio": {},
            "cameras": {},
        }
        for name in self.audio_names:
            a = self.audio(name)
            g = a.gaps
            out["audio"][name] = {
                "sample_rate": a.sample_rate, "channels": a.channels, "samples": a.n_samples,
                "duration_s": round(a.duration_s, 6), "blocks": int(len(a.blocks)),
                "gaps": int(len(g)), "overflows": int(np.count_nonzero(g["flags"] & schema.BLOCK_OVERFLOW)),
            }
        for name in self.camera_names:
            c = self.camera(name)
            span = (c.time_ns[-1] - c.time_ns[0]) / 1e9 if len(c) > 1 else 0.0
            out["cameras"][name] = {
                "frames": len(c), "width": c.width, "height": c.height, "encoding": c.encoding,
                "nominal_fps": c.fps, "measured_fps": round(float((len(c) - 1) / span), 3) if span > 0 else None,
            }
        if self.has_robot:
            r = self.robot
            span = (r.time_ns[-1] - r.time_ns[0]) / 1e9 if len(r) > 1 else 0.0
            out["robot"] = {
                "frames": len(r), "joints": r.joint_names, "state_units": r.state_units,
                "action_units": r.action_units, "measured_rate_hz": round(float((len(r) - 1) / span), 3) if span > 0 else None,
            }
        evs = self.events()
        kinds: dict[str, int] = {}
        for e in evs:
            kinds[e.kind] = kinds.get(e.kind, 0) + 1
        out["events"] = kinds
        return out
