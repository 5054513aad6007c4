"""Turn ``.partial`` files left by a killed recorder into valid, complete episodes.

A partial file is readable up to the writer's last flush, but its streams may
end at slightly different points (a flush writes them one after another).
Recovery copies each stream up to its last consistent row into a new file,
marks it ``recovered``, renames it into place atomically and only then removes
the partial.

Crash-safe and idempotent: every step can be killed and ``recover`` run again.
A ``.partial`` locked by a live writer is skipped. A leftover ``.recovering``
copy is redone; "final and partial both exist" means the rename happened, so
the partial is removed once the final file checks out; and in a dataset,
complete episode files that no manifest entry lists (left by a killed
``recover``, ``synth`` or recorder) are registered. Leftover manifest
temporaries are removed under the dataset lock.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from . import checksums, schema
from .errors import EpisodeFormatError
from .partial import try_lock
from .writer import FLUSHED_ROWS
from .heapcheck import heap_hazards

__all__ = ["recover_partial", "recover_path", "RecoveryReport", "PartialInUseError"]


_PARTIAL_ONLY_ATTRS = (FLUSHED_ROWS,)  # bookkeeping of a live .partial, not part of an episode


class PartialInUseError(EpisodeFormatError):
    """The ``.partial`` is locked by a writer that is still recording."""


@dataclass
class RecoveryReport:
    partial: Path | None
    episode: Path
    kept_s: float = 0.0  # recorded span kept, over all streams
    streams: dict = field(default_factory=dict)  # stream -> rows kept
    # "recovered", "already recovered" (partial removed), "registered" (an unlisted complete
    # episode), "skipped" (a live recording), "not registered" (an unlisted file that is not complete)
    action: str = "recovered"
    note: str = ""

    def __str__(self) -> str:
        if self.action == "recovered":
            parts = ", ".join(f"{k} {v}" for k, v in self.streams.items())
            return f"recovered {self.episode} ({self.kept_s:.3f} s kept: {parts})"
        if self.action == "skipped":
            return f"skipped {self.partial}: a live recording (locked by its writer)"
        if self.action == "already recovered":
            return f"already recovered {self.episode}; removed the leftover {self.partial.name}"
        if self.action == "registered":
            return f"registered {self.episode} (a complete episode the manifest did not list)"
        return f"{self.action} {self.episode}" + (f": {self.note}" if self.note else "")


def _lock_partial(partial: Path) -> int:
    """Hold the partial's writer lock (see partial.py); raises PartialInUseError when a writer holds it."""
    fd = try_lock(partial)
    if fd is None:
        raise PartialInUseError(partial, None, "a live recording (locked by its writer); not touching it")
    return fd


def _final_checks_out(final: Path) -> bool:
    """A finished episode file that is complete and passes a quick validate."""
    from .validate import validate_episode

    try:
        with h5py.File(final, "r", locking=False) as f:
            if not bool(f.attrs.get("complete", False)):
                return False
    except Exception:
        return False
    return not validate_episode(final, decode_frames=False)


def _flushed_rows(src: h5py.File) -> dict[str, int]:
    """Dataset path -> rows as of the writer's last fully successful flush (empty when unknown)."""
    try:
        return {str(k): int(v) for k, v in json.loads(src.attrs[FLUSHED_ROWS]).items()}
    except Exception:  # an older writer, or the attributes are damaged: rely on the readability checks
        return {}


def _readable_rows(ds: h5py.Dataset, n: int | None = None, flushed: dict | None = None) -> int:
    """How many leading rows of ``ds`` actually read back (a kill mid-flush can leave a tail
    whose chunks point past the end of the file), checked one chunk at a time, and never more
    than the writer's last successful flush recorded (a failed flush can leave shapes that
    point at chunks never written, which read back as zeros)."""
    n = ds.shape[0] if n is None else min(n, ds.shape[0])
    if flushed and ds.name in flushed:
        n = min(n, flushed[ds.name])
    step = ds.chunks[0] if ds.chunks else max(n, 1)
    m = 0
    while m < n:
        hi = min(n, m + step)
        try:
            ds[m:hi]
        except Exception:
            break
        m = hi
    return m


def _consistent_lengths(src: h5py.File) -> dict[str, int]:
    """Rows to keep per stream group path, so every kept row is complete and readable."""
    keep: dict[str, int] = {}
    flushed = _flushed_rows(src)

    def rows(ds):
        return _readable_rows(ds, flushed=flushed)

    for name in src.get("audio", {}):
        g = src["audio"][name]
        n_blocks = rows(g["blocks"])
        blocks = g["blocks"][:n_blocks]
        n_pcm = rows(g["pcm"])
        ends = blocks["first_sample"].astype(np.int64) + blocks["n_samples"]
        keep[f"audio/{name}"] = int(np.searchsorted(ends, n_pcm, side="right"))  # blocks whose samples all exist
    for name in src.get("cameras", {}):
        g = src["cameras"][name]
        keep[f"cameras/{name}"] = min(rows(g[k]) for k in ("frames", "time_ns", checksums.CRC_NAME) if k in g)
    if "robot" in src:
        g = src["robot"]
        keep["robot"] = min(rows(g[k]) for k in ("time_ns", "state", "action"))
    if "events" in src:
        g = src["events"]
        keep["events"] = min(rows(g[k]) for k in ("time_ns", "kind", "data", checksums.CRC_NAME) if k in g)
    return keep


def _copy_truncated(src_ds: h5py.Dataset, dst_group: h5py.Group, name: str, n: int) -> None:
    """Copy the first ``n`` rows of a dataset (same dtype, chunks, filters, attributes).

    Rows are read and written in slices: copying the whole object would also copy (or trip
    over) an unreadable tail.
    """
    dst = dst_group.create_dataset(name, shape=(n,) + src_ds.shape[1:], maxshape=src_ds.maxshape,
                                   dtype=src_ds.dtype, chunks=src_ds.chunks, fletcher32=src_ds.fletcher32)
    vlen = h5py.check_vlen_dtype(src_ds.dtype) is not None and h5py.check_string_dtype(src_ds.dtype) is None
    step = src_ds.chunks[0] if src_ds.chunks else max(n, 1)
    for lo in range(0, n, step):
        hi = min(n, lo + step)
        data = src_ds[lo:hi]
        if vlen:  # equal-length byte arrays would otherwise be taken for a 2-D block
            for i, item in enumerate(data):
                dst[lo + i] = item
        else:
            dst[lo:hi] = data
    for k, v in src_ds.attrs.items():
        dst.attrs[k] = v


def recover_partial(partial: str | Path, *, remove_partial: bool = True) -> RecoveryReport:
    """Rebuild ``<name>.partial`` as ``<name>`` marked recovered; returns what was kept."""
    partial = Path(partial)
    if not partial.name.endswith(schema.PARTIAL_SUFFIX):
        raise EpisodeFormatError(partial, None, f"not a partial recording (name must end in {schema.PARTIAL_SUFFIX})")
    final = partial.with_name(partial.name[: -len(schema.PARTIAL_SUFFIX)])
    lock = _lock_partial(partial)  # held to the end: no writer and no second recover meddles
    try:
        if final.exists():
            # A recover killed after its rename, before removing the partial (or a writer
            # killed between its rename and closing): the final file is the result.
            if not _final_checks_out(final):
                raise EpisodeFormatError(final, None, "a finished episode with this name already exists and "
                                         "does not check out; not overwriting (move one of the two away)")
            if remove_partial:
                partial.unlink()
            return RecoveryReport(partial, final, action="already recovered")
        return _rebuild(partial, final, remove_partial)
    finally:
        os.close(lock)


def _rebuild_in_child(partial: Path, final: Path, remove_partial: bool) -> RecoveryReport:
    """Rebuild a ``.partial`` whose global heap holds a collection HDF5 cannot walk (see heapcheck.py).

    A flush cut short by a full disk leaves one: a collection allocated for rows that were never
    committed. Recovery keeps only committed rows, which live in intact collections, so HDF5 never
    loads it; but a zeroed block can also hit a collection that kept data or attributes use, and then
    HDF5 loops forever in C. So such a file is rebuilt in a child process under a time limit.
    """
    limit_s = 60 + partial.stat().st_size / 5e6
    code = "from miccheck_data.recover import _child_main; _child_main()"
    try:
        r = subprocess.run([sys.executable, "-c", code, str(partial), str(final), str(int(remove_partial))],
                           capture_output=True, text=True, timeout=limit_s)
    except subprocess.TimeoutExpired:
        final.with_name(final.name + ".recovering").unlink(missing_ok=True)
        raise EpisodeFormatError(partial, None, "damaged global heap collection: HDF5 hangs reading it "
                                                f"(recovery stopped after {limit_s:.0f} s)") from None
    try:
        out = json.loads(r.stdout.strip().splitlines()[-1])
    except (IndexError, ValueError):
        raise EpisodeFormatError(partial, None, f"recovery failed (exit {r.returncode}): "
                                                f"{r.stderr.strip()[-300:]}") from None
    if "error" in out:
        raise EpisodeFormatError(partial, None, out["error"])
    return RecoveryReport(partial, Path(out["episode"]), out["kept_s"], out["streams"], note=out["note"])


def _child_main() -> None:
    """Entry of :func:`_rebuild_in_child`: rebuild, print the report as one JSON line."""
    partial, final, remove = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3] == "1"
    try:
        r = _rebuild(partial, final, remove, guarded=True)
        print(json.dumps({"episode": str(r.episode), "kept_s": r.kept_s, "streams": r.streams, "note": r.note}))
    except EpisodeFormatError as exc:
        print(json.dumps({"error": exc.problem if exc.path == str(partial) else str(exc)}))


def _rebuild(partial: Path, final: Path, remove_partial: bool, *, guarded: bool = False) -> RecoveryReport:
    tmp = final.with_name(final.name + ".recovering")
    tmp.unlink(missing_ok=True)  # left by a recover killed mid-copy; we hold the partial's lock
    if not guarded and heap_hazards(partial):
        return _rebuild_in_child(partial, final, remove_partial)
    try:
        src = h5py.File(partial, "r", locking=False)
    except OSError as exc:
        raise EpisodeFormatError(partial, None, f"unreadable: the recorder died before its first flush ({exc})") from None
    streams: dict[str, int] = {}
    span = [None, None]

    def see(t0, t1):
        span[0] = t0 if span[0] is None else min(span[0], t0)
        span[1] = t1 if span[1] is None else max(span[1], t1)

    try:
        with src, h5py.File(tmp, "w") as dst:
            if src.attrs.get("schema") != schema.SCHEMA_NAME:
                raise EpisodeFormatError(partial, "schema", "not a MicCheck episode")
            keep = _consistent_lengths(src)
            for k, v in src.attrs.items():
                if k not in _PARTIAL_ONLY_ATTRS:
                    dst.attrs[k] = v
            for top in ("audio", "cameras", "robot", "events"):
                if top in src:
                    dst.create_group(top)
            for name in src.get("audio", {}):
                g_src, g_dst = src["audio"][name], dst["audio"].create_group(name)
                for k, v in g_src.attrs.items():
                    g_dst.attrs[k] = v
                nb = keep[f"audio/{name}"]
                blocks = g_src["blocks"][:nb]
                n_samples = int(blocks["first_sample"][-1] + blocks["n_samples"][-1]) if nb else 0
                _copy_truncated(g_src["blocks"], g_dst, "blocks", nb)
                _copy_truncated(g_src["pcm"], g_dst, "pcm", n_samples)
                streams[f"audio/{name}"] = n_samples
                if n_samples:
                    sr = int(g_src.attrs[schema.SAMPLE_RATE])
                    see(int(blocks["host_time_ns"][0]), int(schema.sample_times_ns(blocks, sr, n_samples - 1)))
            for name in src.get("cameras", {}):
                g_src, g_dst = src["cameras"][name], dst["cameras"].create_group(name)
                for k, v in g_src.attrs.items():
                    g_dst.attrs[k] = v
                n = keep[f"cameras/{name}"]
                _copy_truncated(g_src["frames"], g_dst, "frames", n)
                _copy_truncated(g_src["time_ns"], g_dst, "time_ns", n)
                if checksums.CRC_NAME in g_src:  # schema 1.2: one checksum per kept frame
                    _copy_truncated(g_src[checksums.CRC_NAME], g_dst, checksums.CRC_NAME, n)
                streams[f"cameras/{name}"] = n
                if n:
                    t = g_dst["time_ns"]
                    see(int(t[0]), int(t[n - 1]))
            for top in ("robot", "events"):
                if top not in src:
                    continue
                g_src, g_dst = src[top], dst[top]
                for k, v in g_src.attrs.items():
                    g_dst.attrs[k] = v
                n = keep[top]
                for key in g_src:
                    _copy_truncated(g_src[key], g_dst, key, n)
                streams[top] = n
                if top == "robot" and n:
                    see(int(g_dst["time_ns"][0]), int(g_dst["time_ns"][n - 1]))
            kept_s = 0.0 if span[0] is None else (span[1] - span[0]) / 1e9
            dst.attrs["complete"] = True
            dst.attrs["recovered"] = True
            dst.attrs["recovery_note"] = (
                f"rebuilt from {partial.name}; kept {kept_s:.3f} s: " + ", ".join(f"{k}={v}" for k, v in streams.items())
            )
            if checksums.ATTRS_CRC_NAME in dst.attrs:
                checksums.seal_attrs(dst)  # the root attributes just changed
    except EpisodeFormatError:
        tmp.unlink(missing_ok=True)
        raise
    except Exception as exc:
        tmp.unlink(missing_ok=True)
        raise EpisodeFormatError(partial, None, f"cannot recover: {exc}") from None
    os.replace(tmp, final)
    if remove_partial:
        partial.unlink()
    return RecoveryReport(partial, final, kept_s, streams)


def recover_path(path: str | Path) -> list[RecoveryReport]:
    """Recover one ``.partial`` file, or every one in a dataset folder (and register them)."""
    from .dataset import Dataset

    path = Path(path)
    if path.is_file():
        partials = [path]
        dataset_root = path.parent.parent if Dataset.is_dataset(path.parent.parent) else None
    else:
        root = path
        ep_dir = root / schema.EPISODES_DIR if (root / schema.EPISODES_DIR).is_dir() else root
        partials = sorted(ep_dir.glob("*" + schema.PARTIAL_SUFFIX))
        dataset_root = ep_dir.parent if Dataset.is_dataset(ep_dir.parent) else None
    reports = []
    for p in partials:
        try:
            reports.append(recover_partial(p))
        except PartialInUseError:
            reports.append(RecoveryReport(p, p.with_name(p.name[: -len(schema.PARTIAL_SUFFIX)]), action="skipped"))
        except FileNotFoundError:
            if path.is_file():
                raise EpisodeFormatError(p, None, "no such file") from None
            # its writer finished (renamed it) since we listed the folder: nothing to recover
    if path.is_dir():
        for tmp in sorted(ep_dir.glob("*" + schema.EPISODE_SUFFIX + ".recovering")):
            if not tmp.with_name(tmp.name[: -len(".recovering")] + schema.PARTIAL_SUFFIX).exists():
                tmp.unlink(missing_ok=True)  # its partial is gone: a stray copy nobody will finish
    if dataset_root is not None:
        reports += _register_unlisted(Dataset.open(dataset_root), reports)
    return reports


def _register_unlisted(ds, reports: list[RecoveryReport]) -> list[RecoveryReport]:
    """Register every complete ``episodes/*.h5`` no manifest entry lists (recovered just now, or
    orphaned by a killed ``recover``/``synth``), and remove leftover manifest temporaries."""
    with ds._lock_file():  # serialises with every manifest writer: a leftover .tmp is nobody's
        for tmp in ds.root.glob(schema.MANIFEST_NAME + "*.tmp"):
            tmp.unlink(missing_ok=True)
    listed = {Path(e.get("file", "")).name for e in ds.entries}
    recovered_now = {r.episode for r in reports if r.action in ("recovered", "already recovered")}
    out, todo = [], []
    for p in sorted((ds.root / schema.EPISODES_DIR).glob("*" + schema.EPISODE_SUFFIX)):
        if p.name in listed:
            continue
        try:
            with h5py.File(p, "r", locking=False) as f:
                complete = bool(f.attrs.get("complete", False))
        except Exception as exc:
            out.append(RecoveryReport(None, p, action="not registered", note=f"unreadable ({exc})"))
            continue
        if not complete:
            out.append(RecoveryReport(None, p, action="not registered", note="not marked complete"))
            continue
        todo.append(p)
        if p not in recovered_now:
            out.append(RecoveryReport(None, p, action="registered"))
    if todo:
        ds.add_episodes(todo)
    return out
