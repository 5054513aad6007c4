"""Dataset folders: ``episodes/*.h5`` plus ``manifest.json``, replaced atomically.

A dataset is a folder anyone can copy, with nothing in it but episode files
and one JSON manifest (name, schema version, one entry per episode with its
length and labels, named splits, and per-stream statistics that are merged in
as each episode is added, so they never need a full pass over the data).
"""
from __future__ import annotations

import fcntl
import json
import os
import tempfile
import time
from contextlib import contextmanager
from datetime import datetime, timezone
from pathlib import Path
from typing import Iterator


from . import manifest as manifest_check
from . import schema
from .errors import DatasetError, EpisodeExistsError, is_disk_full
from .reader import EpisodeReader
from .stats import RunningStats
from .writer import EpisodeWriter

__all__ = ["Dataset", "episode_stats"]


def episode_stats(ep: EpisodeReader) -> dict[str, RunningStats]:
    """Statistics of every numeric stream of one episode, keyed like ``audio/pin_mic``."""
    out: dict[str, RunningStats] = {}
    for name in ep.audio_names:
        out[f"audio/{name}"] = RunningStats.of(ep.audio(name).read())
    if ep.has_robot:
        out["robot/state"] = RunningStats.of(ep.robot.state())
        out["robot/action"] = RunningStats.of(ep.robot.action())
    return out


def _umask() -> int:
    """The process umask, read without changing it where Linux allows (``os.umask`` sets it, briefly
    to 0, which a file created by another thread at that moment would inherit)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _write_json_atomic(path: Path, obj: dict) -> None:
    """Write ``obj`` to ``path`` via a temporary file, fsync and rename, with the usual file mode
    (0o666 less the umask; ``mkstemp`` alone would leave it 0600, unreadable to other users)."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, "w") as fh:
            json.dump(obj, fh, indent=1, sort_keys=True)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(exc, OSError) and is_disk_full(exc):
            raise DatasetError(path, None, "disk full (No space left on device): the manifest was not updated "
                                           "(run `miccheck recover` on the dataset once there is free space)") from None
        raise


class Dataset:
    """A MicCheck dataset folder.

    Example::

        ds = Dataset.create("data/cups", name="cups")
        with ds.new_episode(labels={"object": "glass_cup"}, audio={"pin_mic": AudioSpec()}) as w:
            w.append_audio("pin_mic", block, t_ns)
        for ep in ds.filter(object="glass_cup"):
            print(ep.episode_id, ep.duration_s)
    """

    def __init__(self, root: str | Path, manifest: dict):
        self.root = Path(root)
        self.manifest = manifest
        self._pending: list | None = None
        self._pending_since = 0.0
        self._register_cost_s = 0.0

    # ------------------------------------------------------------- create/open
    @classmethod
    def create(cls, root: str | Path, *, name: str | None = None, exist_ok: bool = False) -> "Dataset":
        root = Path(root)
        if (root / schema.MANIFEST_NAME).exists():
            if exist_ok:
                return cls.open(root)
            raise DatasetError(root, schema.MANIFEST_NAME, "a dataset already exists here")
        (root / schema.EPISODES_DIR).mkdir(parents=True, exist_ok=True)
        manifest = {
            "format": schema.DATASET_FORMAT,
            "schema_version": schema.SCHEMA_VERSION,
            "name": name or root.name,
            "created_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "episodes": [],
            "splits": {},
            "stats": {},
        }
        _write_json_atomic(root / schema.MANIFEST_NAME, manifest)
        return cls(root, manifest)

    @classmethod
    def open(cls, root: str | Path) -> "Dataset":
        """Open a dataset folder; ``DatasetError`` (``SchemaVersionError`` for the version) naming the first
        problem of a manifest that is unreadable or not the right shape (``manifest.manifest_problems``)."""
        root = Path(root)
        path = root / schema.MANIFEST_NAME
        if not path.exists():
            raise DatasetError(root, schema.MANIFEST_NAME, "not a MicCheck dataset (no manifest.json)")
        manifest = manifest_check.load_manifest(path)
        manifest_check.check_manifest(path, manifest)
        for key in ("episodes", "splits", "stats"):
            manifest.setdefault(key, [] if key == "episodes" else {})
        return cls(root, manifest)

    @staticmethod
    def is_dataset(root: str | Path) -> bool:
        return (Path(root) / schema.MANIFEST_NAME).exists()

    @contextmanager
    def _lock_file(self):
        """Hold the dataset's manifest lock (``.lock``, ``flock``) for the block."""
        with open(self.root / ".lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(lock, fcntl.LOCK_UN)

    @contextmanager
    def _locked(self):
        """Serialise manifest updates between processes (one writer at a time)."""
        with self._lock_file():
            fresh = Dataset.open(self.root)
            self.manifest = fresh.manifest
            yield self.manifest
            _write_json_atomic(self.root / schema.MANIFEST_NAME, self.manifest)

    # ---------------------------------------------------------------- episodes
    @property
    def name(self) -> str:
        return self.manifest["name"]

    @property
    def entries(self) -> list[dict]:
        return self.manifest["episodes"]

    def __len__(self) -> int:
        return len(self.entries)

    def episode_path(self, entry: dict) -> Path:
        """The file of a manifest entry; ``DatasetError`` for one outside ``episodes/`` or behind a symlink."""
        return manifest_check.episode_file(self.root, entry.get("file"))

    def _next_id(self) -> str:
        used = {e["episode_id"] for e in self.entries} | {entry["episode_id"] for entry, _ in (self._pending or [])}
        i = len(self.entries) + len(self._pending or [])
        while f"ep_{i:06d}" in used or (self.root / schema.EPISODES_DIR / f"ep_{i:06d}{schema.EPISODE_SUFFIX}").exists() \
                or (self.root / schema.EPISODES_DIR / f"ep_{i:06d}{schema.EPISODE_SUFFIX}{schema.PARTIAL_SUFFIX}").exists():
            i += 1
        return f"ep_{i:06d}"

    def new_episode(self, *, episode_id: str | None = None, **writer_kwargs) -> "DatasetEpisodeWriter":
        """An EpisodeWriter for ``episodes/<id>.h5`` that registers the episode when it closes.

        Without ``episode_id`` the next free ``ep_NNNNNN`` is taken; the writer reserves it with an
        exclusive create, and when another writer (thread or process) got there first the next
        id is tried, so concurrent writers never share a file.
        """
        ep_dir = self.root / schema.EPISODES_DIR
        if episode_id is not None:
            schema.check_episode_id(episode_id, path=self.root)
            return DatasetEpisodeWriter(self, ep_dir / f"{episode_id}{schema.EPISODE_SUFFIX}",
                                        episode_id=episode_id, **writer_kwargs)
        for _ in range(10_000):
            episode_id = self._next_id()
            try:
                return DatasetEpisodeWriter(self, ep_dir / f"{episode_id}{schema.EPISODE_SUFFIX}",
                                            episode_id=episode_id, **writer_kwargs)
            except EpisodeExistsError:
                continue  # taken since _next_id looked: its file now exists, so the next look skips it
        raise DatasetError(self.root, "episodes", "could not reserve a free episode id")

    def add_episode(self, path: str | Path) -> dict:
        """Register a closed episode file that lies in ``episodes/``: manifest entry + stats merge."""
        return self.add_episodes([path])[0]

    def add_episodes(self, paths) -> list[dict]:
        """Register several closed episode files with one manifest update (imports, simulations).

        A file already registered under the same id and file name is left as it is (so a
        ``recover`` that registered an episode a moment before its writer did is harmless).
        """
        return self._commit([self._prepare(path) for path in map(Path, paths)])

    def _prepare(self, path: Path) -> tuple[dict, dict]:
        """Read a closed episode file for registration: its manifest entry and its statistics."""
        if path.parent.resolve() != (self.root / schema.EPISODES_DIR).resolve():
            raise DatasetError(path, None, f"episode files must lie in {self.root / schema.EPISODES_DIR}")
        manifest_check.episode_file(self.root, f"{schema.EPISODES_DIR}/{path.name}")  # name, no symlink
        with EpisodeReader(path) as ep:
            schema.check_episode_id(ep.episode_id, path=path)
            return self._entry(ep, path), episode_stats(ep)

    def _commit(self, prepared: list[tuple[dict, dict]]) -> list[dict]:
        """One manifest update registering prepared (entry, stats) pairs."""
        entries = []
        with self._locked() as m:
            known = {e["episode_id"]: e.get("file") for e in m["episodes"]}
            for entry, st in prepared:
                entries.append(entry)
                if entry["episode_id"] in known:
                    if known[entry["episode_id"]] == entry["file"]:
                        continue  # this very file is registered already
                    raise DatasetError(self.root, "episodes", f"episode id {entry['episode_id']!r} is already registered")
                known[entry["episode_id"]] = entry["file"]
                m["episodes"].append(entry)
                for key, s in st.items():
                    old = m["stats"].get(key)
                    m["stats"][key] = (RunningStats.from_json(old).merge(s) if old else s).to_json()
        return entries

    def refresh_entries(self, episode_ids=None) -> list[dict]:
        """Record the entries of ``episode_ids`` (default: all) afresh from their files: size, SHA-256,
        duration, labels, stream sizes. For files changed in place on purpose (``miccheck migrate``);
        the statistics are kept (a migration does not change samples). Returns the new entries."""
        wanted = None if episode_ids is None else set(episode_ids)
        out = []
        with self._locked() as m:
            for i, e in enumerate(m["episodes"]):
                if wanted is not None and e["episode_id"] not in wanted:
                    continue
                path = self.episode_path(e)
                with EpisodeReader(path) as ep:
                    fresh = self._entry(ep, path)
                if fresh["episode_id"] != e["episode_id"]:
                    raise DatasetError(path, "episode_id", f"the file is episode {fresh['episode_id']!r}, "
                                                           f"its entry says {e['episode_id']!r}; not refreshing it")
                m["episodes"][i] = fresh
                out.append(fresh)
        return out

    DEFERRED_FLUSH_S = 1.0  # deferred(): register closed episodes at least this often

    @contextmanager
    def deferred(self):
        """Batch the manifest updates of episodes closed inside this block.

        Each closed episode is read for registration when it closes (entry, SHA-256, statistics);
        the manifest update that records it runs as soon as that costs at most about a tenth of the
        time spent writing (an update rewrites the whole manifest, so with many entries several
        episodes share one update), and never later than ``DEFERRED_FLUSH_S`` after it
        closed (then at the end of the block). A run killed or stopped by an error midway so
        leaves at most about a second of finished episodes unregistered (``miccheck recover``
        registers those). An error while registering at the end never hides the error that
        ended the block.
        """
        self._pending = []
        self._pending_since = time.monotonic()
        self._register_cost_s = 0.0
        failed = False
        try:
            yield self
        except BaseException:
            failed = True
            raise
        finally:
            pending, self._pending = self._pending, None
            if pending:
                try:
                    self._commit(pending)
                except Exception:
                    if not failed:
                        raise

    def _register_closed(self, path: Path) -> None:
        """Called by DatasetEpisodeWriter.close(): register now, or batch inside ``deferred()``."""
        if self._pending is None:
            self.add_episode(path)
            return
        self._pending.append(self._prepare(Path(path)))  # reading the file is not what batching saves
        if time.monotonic() - self._pending_since >= min(self.DEFERRED_FLUSH_S, 10 * self._register_cost_s):
            pending, self._pending = self._pending, []
            t0 = time.monotonic()
            try:
                self._commit(pending)
            finally:
                self._pending_since = time.monotonic()
                self._register_cost_s = self._pending_since - t0

    @staticmethod
    def _entry(ep: EpisodeReader, path: Path) -> dict:
        """The manifest entry of a closed episode file, with its ``size`` (bytes) and ``sha256``."""
        return {**Dataset._entry_fields(ep, path), **manifest_check.file_record(path)}

    @staticmethod
    def _entry_fields(ep: EpisodeReader, path: Path) -> dict:
        """What a manifest entry says about an episode, read from the open file (no checksum)."""
        return {
            "episode_id": ep.episode_id,
            "file": f"{schema.EPISODES_DIR}/{path.name}",
            "duration_s": round(ep.duration_s, 6),
            "labels": ep.labels,
            "task": ep.task,
            "success": None if ep.success is None else bool(ep.success),
            "recovered": bool(ep.attrs.get("recovered", False)),
            "robot_frames": len(ep.robot) if ep.has_robot else 0,
            "audio": {n: {"samples": ep.audio(n).n_samples, "sample_rate": ep.audio(n).sample_rate}
                      for n in ep.audio_names},
            "cameras": {n: {"frames": len(ep.camera(n))} for n in ep.camera_names},
        }

    def reader(self, index_or_id: int | str) -> EpisodeReader:
        if isinstance(index_or_id, str):
            matches = [e for e in self.entries if e["episode_id"] == index_or_id]
            if not matches:
                raise DatasetError(self.root, "episodes", f"no episode {index_or_id!r}")
            return EpisodeReader(self.episode_path(matches[0]))
        return EpisodeReader(self.episode_path(self.entries[index_or_id]))

    def checked_readers(self) -> list[EpisodeReader]:
        """A reader for every entry (the caller closes them), each file checked against its entry (episode
        id, labels, duration, stream sizes; ``DatasetError`` for a swapped file, a symlink or a path
        outside ``episodes/``). On any error the readers already opened are closed."""
        readers: list[EpisodeReader] = []
        try:
            for e in self.entries:
                path = self.episode_path(e)
                readers.append(EpisodeReader(path))
                manifest_check.check_entry(e, path, self._entry_fields(readers[-1], path), content=False)
        except BaseException:
            for ep in readers:
                ep.close()
            raise
        return readers

    def __iter__(self) -> Iterator[EpisodeReader]:
        for e in self.entries:
            yield EpisodeReader(self.episode_path(e))

    def select(self, *, split: str | None = None, **labels: str) -> list[dict]:
        """Manifest entries whose labels match every ``key=value`` (value may be a list) and split."""
        ids = set(self.manifest["splits"][split]) if split else None
        return [e for e in self.entries
                if (ids is None or e["episode_id"] in ids) and schema.labels_match(e["labels"], labels)]

    def filter(self, *, split: str | None = None, **labels: str) -> list[EpisodeReader]:
        return [EpisodeReader(self.episode_path(e)) for e in self.select(split=split, **labels)]

    def set_split(self, name: str, episode_ids: list[str]) -> None:
        known = {e["episode_id"] for e in self.entries}
        unknown = sorted(set(episode_ids) - known)
        if unknown:
            raise DatasetError(self.root, f"splits/{name}", f"unknown episode ids {unknown[:5]}")
        with self._locked() as m:
            m["splits"][name] = list(episode_ids)

    def stats(self, key: str) -> RunningStats:
        """Merged statistics of a stream, e.g. ``robot/state`` or ``audio/pin_mic``."""
        if key not in self.manifest["stats"]:
            raise DatasetError(self.root, f"stats/{key}", "no statistics for this stream")
        return RunningStats.from_json(self.manifest["stats"][key])

    def summary(self) -> dict:
        labels: dict[str, dict[str, int]] = {}
        for e in self.entries:
            for k, v in e["labels"].items():
                labels.setdefault(k, {})
                labels[k][v] = labels[k].get(v, 0) + 1
        return {
            "path": str(self.root), "name": self.name, "schema_version": self.manifest["schema_version"],
            "episodes": len(self.entries),
            "duration_s": round(sum(e["duration_s"] for e in self.entries), 3),
            "labels": labels, "splits": {k: len(v) for k, v in self.manifest["splits"].items()},
            "recovered": sum(1 for e in self.entries if e.get("recovered")),
            "stats": {k: {"count": v["count"], "mean": v["mean"], "std": v["std"]} for k, v in self.manifest["stats"].items()},
        }


class DatasetEpisodeWriter(EpisodeWriter):
    """EpisodeWriter whose ``close()`` also registers the episode in its dataset."""

    def __init__(self, dataset: Dataset, path: Path, **kwargs):
        self.dataset = dataset
        super().__init__(path, **kwargs)

    def close(self, **kwargs) -> Path:
        was_closed = self.closed
        path = super().close(**kwargs)
        if not was_closed:
            self.dataset._register_closed(path)
        return path
