"""Export a MicCheck dataset as a Hugging Face Hub dataset folder (Parquet shards in named configs).

Layout of the folder (``miccheck export hf DATASET OUT``)::

    OUT/
      README.md                        dataset card: YAML header (configs, features, license, tags) + description
      spectrogram_preview.png          log-Mel spectrograms of a few episodes, shown in the card (when any has audio)
      miccheck_export.json             completion marker, written last: format, schema version, manifest,
                                       every data file with its row count and SHA-256
      data/episodes/train-00000-of-00001.parquet      config "episodes": one row per episode
      data/frames/train-0000i-of-0000n.parquet         config "frames": one row per control frame
      data/<camera>_frames/train-...parquet            config "<camera>_frames": every captured frame

``datasets.load_dataset(OUT, "<config>")`` loads each config (one split, ``train``; MicCheck's own
manifest splits are the ``splits`` column). What each config holds:

* ``episodes``: ids, task, robot type, control rate, labels (``labels`` JSON plus ``object`` /
  ``interaction`` / ``condition`` columns), ``success``, ``splits``, every root attribute with its type
  (``attrs``), the first microphone as FLAC bytes in an ``Audio(decode=False)`` column (the Hub plays
  it; FLAC is lossless for int16), every microphone's capture-block table (``audio_streams``; further
  microphones carry their FLAC bytes there), camera and robot stream descriptions, and the events.
* ``frames`` (episodes with a robot stream): ``time_ns`` (host clock, int64 ns), ``timestamp`` (seconds
  since the episode's ``start_time_ns``, the earliest sample of any stream), ``observation.state`` and
  ``action`` (float32), for each camera the latest capture at or before the frame time as its JPEG
  bytes unchanged (``observation.images.<camera>``, an ``Image`` column; raw cameras as lossless PNG;
  empty before the camera's first frame) with that capture's index and time, and the first
  microphone's samples of the frame interval as int16 ``(channels, n)`` (``observation.audio``):
  row ``f`` holds samples ``[index_at(t_f), index_at(t_f+1))``, where the first row also holds the
  samples before the first control frame and the last row those after it, so the rows together are
  the whole recording; ``audio.frame_sample`` is ``index_at(t_f)``.
* ``<camera>_frames``: every captured frame with its index and time, bytes unchanged, so that
  ``miccheck import hf`` rebuilds the episode files bit-exact.

The folder is written under a temporary name and renamed when complete; ``miccheck_export.json`` is
its last file, so a folder (or a Hub repo) without it is an interrupted export or upload.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .. import schema
from ..dataset import Dataset
from ..errors import DatasetError, MicCheckError
from ..layout import library_version
from ..reader import EpisodeReader
from .card import dataset_card
from ._common import (
    CARD_NAME, DATA_DIR, EPISODES_CONFIG, EXPORT_FORMAT, EXPORT_FORMAT_VERSION, FRAMES_CONFIG, MARKER_NAME, SPLIT,
    attrs_to_json, camera_config, encode_audio, hf_list as List, sha256_file, staged_folder,
)

__all__ = ["export_hf", "episodes_features", "frames_features", "camera_features"]

DEFAULT_SHARD_MB = 256.0


# ----------------------------------------------------------------------------------------- features
def _blocks_feature():
    from datasets import Value

    return {"first_sample": List(Value("int64")), "host_time_ns": List(Value("int64")),
            "n_samples": List(Value("int32")), "flags": List(Value("uint8"))}


def episodes_features():
    from datasets import Audio, Features, Value

    s = Value("string")
    return Features({
        "episode_index": Value("int64"), "episode_id": s, "file": s, "task": s, "robot_type": s,
        "control_rate_hz": Value("float64"), "object": s, "interaction": s, "condition": s, "labels": s,
        "success": Value("bool"), "splits": List(s), "start_time_ns": Value("int64"), "duration_s": Value("float64"),
        "notes": s,
        "audio": Audio(decode=False), "audio_mic": s,
        "audio_streams": List({"name": s, "sample_rate": Value("int64"), "channels": Value("int64"),
                               "n_samples": Value("int64"), "format": s, "data": Value("binary"),
                               "blocks": _blocks_feature(), "attrs": s}),
        "cameras": List({"name": s, "width": Value("int64"), "height": Value("int64"), "fps": Value("float64"),
                         "encoding": s, "n_frames": Value("int64"), "attrs": s}),
        "robot": {"joint_names": List(s), "action_names": List(s), "state_units": s, "action_units": s,
                  "n_frames": Value("int64"), "attrs": s},
        "events": List({"time_ns": Value("int64"), "kind": s, "data": s}),
        "attrs": s,
    })


def frames_features(cameras: list[str]):
    from datasets import Features, Image, Value

    f = {"episode_index": Value("int64"), "episode_id": Value("string"), "frame_index": Value("int64"),
         "time_ns": Value("int64"), "timestamp": Value("float64"), "control_rate_hz": Value("float64"),
         "labels": Value("string"), "splits": List(Value("string")),
         "observation.state": List(Value("float32")), "action": List(Value("float32"))}
    for cam in cameras:
        f[f"observation.images.{cam}"] = Image()
        f[f"camera.{cam}.frame_index"] = Value("int64")
        f[f"camera.{cam}.time_ns"] = Value("int64")
    f.update({"observation.audio": List(List(Value("int16"))), "audio.mic": Value("string"),
              "audio.sample_rate": Value("int64"), "audio.channels": Value("int64"),
              "audio.start_sample": Value("int64"), "audio.frame_sample": Value("int64")})
    return Features(f)


def camera_features():
    from datasets import Features, Image, Value

    return Features({"episode_index": Value("int64"), "episode_id": Value("string"), "camera": Value("string"),
                     "frame_index": Value("int64"), "time_ns": Value("int64"), "timestamp": Value("float64"),
                     "image": Image()})


# ------------------------------------------------------------------------------------------ parquet
class _ShardWriter:
    """Append Arrow tables to ``data/<config>/`` Parquet shards of about ``shard_mb`` each."""

    def __init__(self, root: Path, config: str, features, shard_mb: float, row_group_rows: int):
        import pyarrow as pa

        self.root, self.config, self.features = root, config, features
        meta = {"huggingface": json.dumps({"info": {"features": features.to_dict()}})}
        self.schema = features.arrow_schema.with_metadata(meta)
        self.limit = max(1, int(shard_mb * 1024 * 1024))
        self.row_group_rows = row_group_rows
        self.folder = root / DATA_DIR / config
        self.folder.mkdir(parents=True, exist_ok=True)
        self.files: list[Path] = []
        self.rows = 0
        self._writer = None
        self._bytes = 0
        self._pa = pa

    def write(self, table) -> None:
        import pyarrow.parquet as pq

        if table.num_rows == 0:
            return
        table = table.cast(self.schema) if table.schema != self.schema else table
        try:
            if self._writer is not None and self._bytes >= self.limit:
                self._writer.close()
                self._writer = None
            if self._writer is None:
                path = self.folder / f"part-{len(self.files):05d}.parquet"
                self.files.append(path)
                self._writer = pq.ParquetWriter(path, self.schema, compression="zstd")
                self._bytes = 0
            self._writer.write_table(table, row_group_size=self.row_group_rows)
        except BaseException:
            self._abort()  # a failed write (a full disk): close now, not in the garbage collector
            raise
        self._bytes += table.nbytes
        self.rows += table.num_rows

    def _abort(self) -> None:
        w, self._writer = self._writer, None
        if w is not None:
            try:
                w.close()
            except Exception:
                pass

    def close(self) -> list[dict]:
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        n = len(self.files)
        out = []
        for i, path in enumerate(self.files):
            final = path.with_name(f"{SPLIT}-{i:05d}-of-{n:05d}.parquet")
            path.rename(final)
            import pyarrow.parquet as pq

            rows = pq.read_metadata(final).num_rows
            out.append({"path": final.relative_to(self.root).as_posix(), "rows": int(rows),
                        "bytes": final.stat().st_size, "sha256": sha256_file(final)})
        return out


def _list_array(values: np.ndarray, lengths: np.ndarray, value_type):
    """Arrow list array from flat ``values`` and per-row ``lengths``."""
    import pyarrow as pa

    offsets = np.zeros(len(lengths) + 1, np.int32)
    np.cumsum(lengths, out=offsets[1:])
    return pa.ListArray.from_arrays(pa.array(offsets, pa.int32()), pa.array(values, value_type))


def _fixed_rows(x: np.ndarray, value_type):
    x = np.ascontiguousarray(x)
    return _list_array(x.reshape(-1), np.full(len(x), x.shape[1] if x.ndim == 2 else 1), value_type)


def _image_array(payloads: list):
    """``Image`` struct array (bytes, path); ``None`` entries become nulls."""
    import pyarrow as pa

    mask = np.array([p is None for p in payloads], dtype=bool)
    data = pa.array([p if p is not None else b"" for p in payloads], pa.binary())
    paths = pa.array([None] * len(payloads), pa.string())
    return pa.StructArray.from_arrays([data, paths], names=["bytes", "path"], mask=pa.array(mask))


def _png(image_rgb: np.ndarray) -> bytes:
    import cv2

    ok, buf = cv2.imencode(".png", cv2.cvtColor(image_rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise MicCheckError(None, "frame", "OpenCV failed to encode a PNG")
    return buf.tobytes()


def _frame_payload(cam, i: int) -> bytes:
    """A camera frame as stored bytes: JPEG unchanged, raw frames as lossless PNG."""
    return cam.frame_bytes(i) if cam.encoding == "jpeg" else _png(cam.frame(i))


# ------------------------------------------------------------------------------------------ episode
def _group_attrs(ep: EpisodeReader, path: str) -> str:
    return attrs_to_json(ep._group(path).attrs)


def _episode_row(ep: EpisodeReader, index: int, file: str, splits: list[str], start_ns: int) -> dict:
    labels = ep.labels
    streams, primary_bytes = [], None
    for k, name in enumerate(ep.audio_names):
        a = ep.audio(name)
        pcm = a.read()
        covered = int(a.blocks["n_samples"].astype(np.int64).sum()) if len(a.blocks) else 0
        if covered != a.n_samples:
            raise DatasetError(ep.path, f"audio/{name}/blocks",
                               f"capture-block table covers {covered} of {a.n_samples} samples (run `miccheck validate`)")
        data, fmt = encode_audio(pcm, a.sample_rate)
        if k == 0:
            primary_bytes = data
        streams.append({
            "name": name, "sample_rate": a.sample_rate, "channels": a.channels, "n_samples": a.n_samples,
            "format": fmt, "data": None if k == 0 else data,
            "blocks": {f: a.blocks[f].tolist() for f in schema.BLOCK_DTYPE.names},
            "attrs": _group_attrs(ep, f"audio/{name}"),
        })
    cameras = []
    for name in ep.camera_names:
        c = ep.camera(name)
        cameras.append({"name": name, "width": c.width, "height": c.height, "fps": c.fps, "encoding": c.encoding,
                        "n_frames": len(c), "attrs": _group_attrs(ep, f"cameras/{name}")})
    robot = None
    if ep.has_robot:
        r = ep.robot
        robot = {"joint_names": list(r.joint_names), "action_names": list(r.action_names),
                 "state_units": r.state_units, "action_units": r.action_units, "n_frames": len(r),
                 "attrs": _group_attrs(ep, "robot")}
    events = [{"time_ns": e.time_ns, "kind": e.kind, "data": d} for e, d in zip(ep.events(), _raw_event_data(ep))]
    return {
        "episode_index": index, "episode_id": ep.episode_id, "file": file, "task": ep.task,
        "robot_type": str(ep.attrs.get("robot_type", "")), "control_rate_hz": ep.control_rate_hz,
        "object": labels.get("object", ""), "interaction": labels.get("interaction", ""),
        "condition": labels.get("condition", ""), "labels": str(ep.attrs["labels"]),
        "success": None if ep.success is None else bool(ep.success), "splits": splits,
        "start_time_ns": start_ns, "duration_s": round(ep.duration_s, 9), "notes": str(ep.attrs.get("notes", "")),
        "audio": None if primary_bytes is None else {"bytes": primary_bytes, "path": None},
        "audio_mic": ep.audio_names[0] if ep.audio_names else None,
        "audio_streams": streams, "cameras": cameras, "robot": robot, "events": events,
        "attrs": attrs_to_json(ep._file.attrs),
    }


def _raw_event_data(ep: EpisodeReader) -> list[str]:
    """The events' JSON strings exactly as stored (``Event.data`` is the parsed dict)."""
    if "events" not in ep._file:
        return []
    raw = ep._read_small("events/data")
    return [d.decode() if isinstance(d, bytes) else str(d) for d in raw]


FRAMES_PER_TABLE = 1024  # bounded memory for long episodes: rows are built and written in slices


def _frames_tables(ep: EpisodeReader, index: int, cameras: list[str], splits: list[str], start_ns: int,
                   frame_images: bool):
    """The episode's rows of the frames config, as Arrow tables of at most ``FRAMES_PER_TABLE`` rows."""
    import pyarrow as pa

    r = ep.robot
    n_all = len(r)
    t_all = r.time_ns.astype(np.int64)
    cams = {cam: ep.camera(cam) for cam in cameras if cam in ep.camera_names}
    k_all = {cam: np.searchsorted(c.time_ns, t_all, side="right") - 1 for cam, c in cams.items()}
    a = ep.audio() if ep.audio_names else None
    if a is not None:
        at_all = a.index_at(t_all).astype(np.int64)
        starts_all = at_all.copy()
        starts_all[0] = 0  # the first row also holds the samples before the first control frame ...
        ends_all = np.maximum(np.append(at_all[1:], a.n_samples), starts_all)  # ... and the last those after it
    payload_cache: dict = {}
    for lo in range(0, n_all, FRAMES_PER_TABLE):
        hi = min(n_all, lo + FRAMES_PER_TABLE)
        n = hi - lo
        t = t_all[lo:hi]
        cols = {
            "episode_index": pa.array(np.full(n, index, np.int64)),
            "episode_id": pa.array([ep.episode_id] * n, pa.string()),
            "frame_index": pa.array(np.arange(lo, hi, dtype=np.int64)),
            "time_ns": pa.array(t),
            "timestamp": pa.array((t - start_ns) / 1e9),
            "control_rate_hz": pa.array(np.full(n, ep.control_rate_hz, np.float64)),
            "labels": pa.array([str(ep.attrs["labels"])] * n, pa.string()),
            "splits": pa.array([splits] * n, pa.list_(pa.string())),
            "observation.state": _fixed_rows(r.state(lo, hi).astype(np.float32), pa.float32()),
            "action": _fixed_rows(r.action(lo, hi).astype(np.float32), pa.float32()),
        }
        for cam in cameras:
            if cam in cams:
                c, k = cams[cam], k_all[cam][lo:hi]
                payloads = []
                for i in k.tolist():
                    if i < 0 or not frame_images:
                        payloads.append(None)
                        continue
                    key = (cam, i)
                    if key not in payload_cache:
                        payload_cache.clear()  # consecutive rows share a capture; keep only the current one
                        payload_cache[key] = _frame_payload(c, i)
                    payloads.append(payload_cache[key])
                valid = k >= 0
                cols[f"observation.images.{cam}"] = _image_array(payloads)
                cols[f"camera.{cam}.frame_index"] = pa.array(np.where(valid, k, 0), pa.int64(), mask=~valid)
                tk = c.time_ns[np.clip(k, 0, None)].astype(np.int64) if len(c) else np.zeros(n, np.int64)
                cols[f"camera.{cam}.time_ns"] = pa.array(np.where(valid, tk, 0), pa.int64(), mask=~valid)
            else:
                cols[f"observation.images.{cam}"] = _image_array([None] * n)
                cols[f"camera.{cam}.frame_index"] = pa.nulls(n, pa.int64())
                cols[f"camera.{cam}.time_ns"] = pa.nulls(n, pa.int64())
        if a is not None:
            starts, ends = starts_all[lo:hi], ends_all[lo:hi]
            base = int(starts[0])
            pcm = a.read(base, int(ends[-1]))
            ch = a.channels
            pieces = [pcm[s - base:e - base].T.reshape(-1) for s, e in zip(starts, ends)]
            values = np.concatenate(pieces) if pieces else np.zeros(0, np.int16)
            inner = _list_array(values, np.repeat(ends - starts, ch), pa.int16())
            cols["observation.audio"] = pa.ListArray.from_arrays(pa.array(np.arange(n + 1, dtype=np.int32) * ch,
                                                                          pa.int32()), inner)
            cols["audio.mic"] = pa.array([a.name] * n, pa.string())
            cols["audio.sample_rate"] = pa.array(np.full(n, a.sample_rate, np.int64))
            cols["audio.channels"] = pa.array(np.full(n, ch, np.int64))
            cols["audio.start_sample"] = pa.array(starts)
            cols["audio.frame_sample"] = pa.array(at_all[lo:hi])
        else:
            cols["observation.audio"] = pa.nulls(n, pa.list_(pa.list_(pa.int16())))
            for key, typ in (("audio.mic", pa.string()), ("audio.sample_rate", pa.int64()),
                             ("audio.channels", pa.int64()), ("audio.start_sample", pa.int64()),
                             ("audio.frame_sample", pa.int64())):
                cols[key] = pa.nulls(n, typ)
        yield pa.table(cols)


def _camera_table(ep: EpisodeReader, index: int, cam: str, start_ns: int, lo: int, hi: int):
    import pyarrow as pa

    c = ep.camera(cam)
    t = c.time_ns[lo:hi].astype(np.int64)
    n = len(t)
    return pa.table({
        "episode_index": pa.array(np.full(n, index, np.int64)),
        "episode_id": pa.array([ep.episode_id] * n, pa.string()),
        "camera": pa.array([cam] * n, pa.string()),
        "frame_index": pa.array(np.arange(lo, hi, dtype=np.int64)),
        "time_ns": pa.array(t),
        "timestamp": pa.array((t - start_ns) / 1e9),
        "image": _image_array([_frame_payload(c, i) for i in range(lo, hi)]),
    })


# ------------------------------------------------------------------------------------------- export
def export_hf(dataset, out: str | Path, *, license: str = "cc-by-4.0", pretty_name: str | None = None,
              shard_mb: float = DEFAULT_SHARD_MB, frame_images: bool = True, progress: bool = True) -> dict:
    """Write ``dataset`` (folder or ``Dataset``) as a Hub dataset folder at ``out``; returns the marker dict.

    ``frame_images=False`` leaves the ``frames`` config's image columns empty (the ``<camera>_frames``
    configs always hold every frame). Raises ``DatasetError`` for a folder that is not a dataset, an
    episode whose capture-block table does not cover its samples, or an existing ``out``.
    """
    from ..progress import progress_bar

    ds = dataset if isinstance(dataset, Dataset) else Dataset.open(dataset)
    if not ds.entries:
        raise DatasetError(ds.root, "episodes", "dataset has no episodes to export")
    readers = ds.checked_readers()
    try:
        cameras = sorted({c for ep in readers for c in ep.camera_names})
        any_robot = any(ep.has_robot for ep in readers)
        split_of: dict[str, list[str]] = {}
        for name, ids in ds.manifest["splits"].items():
            for i in ids:
                split_of.setdefault(i, []).append(name)
        with staged_folder(out, what="Hub export") as root:
            feats = {EPISODES_CONFIG: episodes_features()}
            writers = {EPISODES_CONFIG: _ShardWriter(root, EPISODES_CONFIG, feats[EPISODES_CONFIG], shard_mb, 1)}
            if any_robot:
                feats[FRAMES_CONFIG] = frames_features(cameras)
                writers[FRAMES_CONFIG] = _ShardWriter(root, FRAMES_CONFIG, feats[FRAMES_CONFIG], shard_mb, 256)
            for cam in cameras:
                cfg = camera_config(cam)
                if cfg in feats:
                    raise DatasetError(ds.root, f"cameras/{cam}", f"camera name clashes with config {cfg!r}")
                feats[cfg] = camera_features()
                writers[cfg] = _ShardWriter(root, cfg, feats[cfg], shard_mb, 256)
            import pyarrow as pa

            versions = set()
            for index, (entry, ep) in enumerate(progress_bar(list(zip(ds.entries, readers)), desc="export hf",
                                                     unit="episode", disable=not progress)):
                versions.add(str(ep.attrs["schema_version"]))
                rng = ep.time_range_ns()
                start = int(rng[0]) if rng is not None else 0
                splits = split_of.get(ep.episode_id, [])
                row = _episode_row(ep, index, entry["file"], splits, start)
                writers[EPISODES_CONFIG].write(pa.Table.from_pylist([row], schema=writers[EPISODES_CONFIG].schema))
                if ep.has_robot and len(ep.robot):
                    for table in _frames_tables(ep, index, cameras, splits, start, frame_images):
                        writers[FRAMES_CONFIG].write(table)
                for cam in ep.camera_names:
                    n = len(ep.camera(cam))
                    for lo in range(0, n, 256):  # bounded memory for long episodes
                        writers[camera_config(cam)].write(_camera_table(ep, index, cam, start, lo, min(n, lo + 256)))
            files = {name: w.close() for name, w in writers.items()}
            rows = {name: w.rows for name, w in writers.items()}
            for name in list(feats):
                if rows[name] == 0:  # e.g. cameras that never delivered a frame: no empty configs
                    for f in files[name]:
                        (root / f["path"]).unlink()
                    (root / DATA_DIR / name).rmdir()
                    feats.pop(name)
                    files.pop(name)
            meta = {
                "format": EXPORT_FORMAT, "format_version": EXPORT_FORMAT_VERSION,
                "schema_version": schema.SCHEMA_VERSION, "episode_schema_versions": sorted(versions),
                "dataset": {"name": ds.name, "created_utc": ds.manifest.get("created_utc"),
                            "manifest_schema_version": ds.manifest.get("schema_version"),
                            "splits": ds.manifest["splits"], "stats": ds.manifest["stats"]},
                "episodes": len(readers), "cameras": cameras, "has_robot": any_robot,
                "configs": {name: {"rows": sum(f["rows"] for f in files[name]), "files": files[name]} for name in feats},
                "writer": library_version(),
            }
            from ..viewer.card_preview import PREVIEW_NAME, preview_png

            png = preview_png(readers)
            if png is not None:
                (root / PREVIEW_NAME).write_bytes(png)
            (root / CARD_NAME).write_text(dataset_card(ds, meta, feats, {k: meta["configs"][k]["rows"] for k in feats},
                                                license, pretty_name, PREVIEW_NAME if png is not None else None))
            (root / MARKER_NAME).write_text(json.dumps(meta, indent=1, sort_keys=True) + "\n")
        return meta
    finally:
        for ep in readers:
            ep.close()

