"""Rebuild MicCheck episode files from a Hub dataset folder or repo (``miccheck import hf SOURCE OUT``).

Every config is read through ``datasets.load_dataset(folder, config)``, exactly as any Hub user would
read it, and every stream is written back through the ``EpisodeWriter``: audio block by block from the
FLAC samples and the capture-block table (so the table, flags included, comes back unchanged), camera
frames from their stored JPEG bytes (unchanged) or PNG (raw cameras, lossless), joints from the
float32 columns. Root and stream attributes and the events' JSON strings are then restored exactly as
exported; ``schema_version`` becomes this library's (the file now has its layout). The output folder is
built under a temporary name and renamed when complete.
"""
from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path

import h5py
import numpy as np

from .. import checksums, schema
from ..dataset import Dataset
from ..errors import DatasetError, SchemaVersionError
from ..reader import check_version, decode_jpeg
from ..writer import AudioSpec, CameraSpec, EpisodeWriter, RobotSpec
from ._common import (
    EPISODES_CONFIG, FRAMES_CONFIG, MARKER_NAME, SPLIT, attrs_from_json, camera_config, decode_audio,
    looks_like_repo_id, read_marker, staged_folder, write_attrs,
)

__all__ = ["import_hf", "resolve_source", "load_config", "episode_ranges"]


# ----------------------------------------------------------------------------------------- sources
def resolve_source(source, *, revision: str | None = None, token: str | None = None,
                   endpoint: str | None = None, download_dir: str | Path | None = None) -> Path:
    """A local export folder for ``source``: the folder itself, or a Hub repo id downloaded with
    ``huggingface_hub.snapshot_download`` into ``download_dir`` (a new temporary folder by default)."""
    path = Path(str(source))
    if path.exists():
        return path
    if not looks_like_repo_id(str(source)):
        raise DatasetError(source, None, "no such folder, and not a Hub repo id of the form owner/name")
    from huggingface_hub import snapshot_download
    from huggingface_hub.errors import HfHubHTTPError, RepositoryNotFoundError, RevisionNotFoundError

    target = Path(download_dir) if download_dir else Path(tempfile.mkdtemp(prefix="miccheck-hub-"))
    try:
        snapshot_download(repo_id=str(source), repo_type="dataset", revision=revision, token=token,
                          local_dir=target, endpoint=endpoint)
    except RevisionNotFoundError:
        raise DatasetError(source, "revision", f"the Hub repo has no revision {revision!r}") from None
    except RepositoryNotFoundError:
        raise DatasetError(source, None, "no such dataset repo on the Hub (or no access to it)") from None
    except HfHubHTTPError as exc:
        raise DatasetError(source, None, f"download from the Hub failed ({exc})") from None
    return target


def check_export(folder: Path) -> dict:
    """The marker of a complete export whose schema this library reads (``SchemaVersionError`` otherwise)."""
    meta = read_marker(folder)
    try:
        check_version(folder / MARKER_NAME, meta.get("schema_version"))
    except SchemaVersionError as exc:
        raise SchemaVersionError(folder / MARKER_NAME, "schema_version", exc.problem) from None
    for name, cfg in meta.get("configs", {}).items():
        for f in cfg.get("files", []):
            if not (folder / f["path"]).is_file():
                raise DatasetError(folder, f"configs/{name}", f"data file {f['path']} is missing")
    return meta


def load_config(folder: Path, config: str, meta: dict | None = None, *, cache_dir=None, streaming: bool = False):
    """``datasets.load_dataset(folder, config, split="train")`` with MicCheck errors."""
    import datasets

    if meta is not None and config not in meta.get("configs", {}):
        raise DatasetError(folder, f"configs/{config}", "the export has no such config "
                           f"(it has {', '.join(sorted(meta.get('configs', {}))) or 'none'})")
    try:
        return datasets.load_dataset(str(folder), config, split=SPLIT, cache_dir=cache_dir, streaming=streaming)
    except ValueError as exc:
        raise DatasetError(folder, f"configs/{config}", f"cannot load config ({exc})") from None


def episode_ranges(ds, *, where: str = "episode_index") -> dict[int, tuple[int, int]]:
    """Row range ``[lo, hi)`` of every episode in a config whose rows are grouped by episode."""
    import pyarrow.compute as pc

    col = ds.with_format("arrow")[:]["episode_index"]
    idx = np.asarray(pc.fill_null(col, -1).to_numpy(zero_copy_only=False), dtype=np.int64)
    if len(idx) == 0:
        return {}
    change = np.flatnonzero(np.diff(idx)) + 1
    starts = np.concatenate([[0], change])
    stops = np.concatenate([change, [len(idx)]])
    values = idx[starts]
    if len(set(values.tolist())) != len(values):
        raise DatasetError(None, where, "rows of one episode are not contiguous")
    return {int(v): (int(a), int(b)) for v, a, b in zip(values, starts, stops)}


def _list2d(column, dtype) -> np.ndarray:
    """Arrow list<T> column (equal lengths) -> numpy (rows, n)."""
    arr = column.combine_chunks() if hasattr(column, "combine_chunks") else column
    n = len(arr)
    values = np.asarray(arr.flatten().to_numpy(zero_copy_only=False), dtype=dtype)
    return values.reshape(n, -1) if n else values.reshape(0, 0)


# ------------------------------------------------------------------------------------------ import
def _safe_file(file: str, episode_id: str) -> str:
    p = Path(file or "")
    if p.parent.as_posix() == schema.EPISODES_DIR and p.suffix == schema.EPISODE_SUFFIX and p.name == Path(p.name).name:
        return p.as_posix()
    return f"{schema.EPISODES_DIR}/{episode_id}{schema.EPISODE_SUFFIX}"


def _write_episode(root: Path, row: dict, frames, frame_range, cams: dict, cam_ranges: dict, where: str) -> Path:
    ep_id = row["episode_id"]
    path = root / _safe_file(row["file"], ep_id)
    root_attrs = attrs_from_json(row["attrs"], where=f"{where}/attrs")
    audio_specs, audio_attrs = {}, {}
    for s in row["audio_streams"] or []:
        ga = attrs_from_json(s["attrs"], where=f"{where}/audio_streams/{s['name']}")
        audio_specs[s["name"]] = AudioSpec(int(s["sample_rate"]), int(s["channels"]))
        audio_attrs[s["name"]] = ga
    cam_specs, cam_attrs = {}, {}
    for c in row["cameras"] or []:
        ga = attrs_from_json(c["attrs"], where=f"{where}/cameras/{c['name']}")
        cam_specs[c["name"]] = CameraSpec(int(c["width"]), int(c["height"]), float(c["fps"]), encoding=c["encoding"],
                                          jpeg_quality=int(ga.get("jpeg_quality", 90)))
        cam_attrs[c["name"]] = ga
    robot = row["robot"]
    robot_spec = None
    if robot is not None:
        robot_spec = RobotSpec(joint_names=tuple(robot["joint_names"]), state_units=robot["state_units"],
                               action_names=tuple(robot["action_names"]), action_units=robot["action_units"])
    w = EpisodeWriter(path, episode_id=ep_id, task=row["task"], robot_type=row["robot_type"],
                      control_rate_hz=float(row["control_rate_hz"]), labels=json.loads(row["labels"]),
                      notes=row["notes"] or "", audio=audio_specs, cameras=cam_specs, robot=robot_spec,
                      flush_interval_s=3600.0, encoder_threads=1)
    try:
        for k, s in enumerate(row["audio_streams"] or []):
            data = (row["audio"] or {}).get("bytes") if k == 0 else s["data"]
            pcm = decode_audio(data, int(s["channels"]), int(s["n_samples"]), where=f"{where}/audio/{s['name']}")
            b = s["blocks"]
            for first, t, n, flags in zip(b["first_sample"], b["host_time_ns"], b["n_samples"], b["flags"]):
                w.append_audio(s["name"], pcm[first:first + n], int(t), int(flags))
        for c in row["cameras"] or []:
            name = c["name"]
            n = int(c["n_frames"])
            lo, hi = cam_ranges.get(name, {}).get(int(row["episode_index"]), (0, 0))
            if hi - lo != n:
                raise DatasetError(None, f"configs/{camera_config(name)}", f"episode {ep_id}: {hi - lo} frames, expected {n}")
            tbl = cams[name].with_format("arrow")[lo:hi] if n else None
            for j in range(n):
                img = tbl.column("image")[j].as_py()
                t = int(tbl.column("time_ns")[j].as_py())
                if int(tbl.column("frame_index")[j].as_py()) != j:
                    raise DatasetError(None, f"configs/{camera_config(name)}", f"episode {ep_id}: frames out of order")
                if c["encoding"] == "jpeg":
                    w.append_frame(name, None, t, jpeg=img["bytes"])
                else:
                    w.append_frame(name, decode_jpeg(img["bytes"]), t)  # cv2.imdecode reads the PNG too
        if robot is not None:
            n = int(robot["n_frames"])
            lo, hi = frame_range
            if hi - lo != n:
                raise DatasetError(None, f"configs/{FRAMES_CONFIG}", f"episode {ep_id}: {hi - lo} control frames, expected {n}")
            if n:
                tbl = frames.with_format("arrow")[lo:hi].select(["time_ns", "observation.state", "action"])
                times = tbl.column("time_ns").to_numpy().astype(np.int64)
                state = _list2d(tbl.column("observation.state"), np.float32)
                action = _list2d(tbl.column("action"), np.float32)
                for t, s_, a_ in zip(times, state, action):
                    w.append_robot(int(t), s_, a_)
        w.close()
    except BaseException:
        w.discard()
        raise
    with h5py.File(path, "a", locking=False) as f:
        root_attrs["schema_version"] = schema.SCHEMA_VERSION
        write_attrs(f, root_attrs)
        for name, ga in audio_attrs.items():
            write_attrs(f["audio"][name], ga)
        for name, ga in cam_attrs.items():
            write_attrs(f["cameras"][name], ga)
        if robot is not None:
            write_attrs(f["robot"], attrs_from_json(robot["attrs"], where=f"{where}/robot"))
        evs = row["events"] or []
        if evs:
            g = f["events"]
            for key, values in (("time_ns", np.array([e["time_ns"] for e in evs], np.int64)),
                                ("kind", [e["kind"] for e in evs]), ("data", [e["data"] for e in evs])):
                g[key].resize(len(evs), axis=0)
                g[key][:] = values
        checksums.add_checksums(f)  # the events and attributes were just rewritten: checksum what is there now
    return path


def import_hf(source, out: str | Path, *, revision: str | None = None, token: str | None = None,
              endpoint: str | None = None, cache_dir=None, progress: bool = True) -> Dataset:
    """Rebuild the MicCheck dataset in ``source`` (an export folder or a Hub repo id) at ``out``.

    Raises ``DatasetError`` for a folder that is not a complete MicCheck export (no marker: an
    interrupted export or upload), a missing config or data file, or rows that do not add up;
    ``SchemaVersionError`` for an export of a schema this library cannot read.
    """
    from tqdm.auto import tqdm

    out = Path(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):  # before any download
        raise DatasetError(out, None, "already exists; refusing to overwrite it with an imported dataset")
    downloaded = not Path(str(source)).exists()
    folder = resolve_source(source, revision=revision, token=token, endpoint=endpoint)
    try:
        try:
            meta = check_export(folder)
        except DatasetError as exc:
            if downloaded:  # name the repo, not the temporary download folder
                raise type(exc)(f"{source}" + (f"@{revision}" if revision else ""), exc.field, exc.problem) from None
            raise
        episodes = load_config(folder, EPISODES_CONFIG, meta, cache_dir=cache_dir)
        frames = load_config(folder, FRAMES_CONFIG, meta, cache_dir=cache_dir) if meta.get("has_robot") else None
        cams = {c: load_config(folder, camera_config(c), meta, cache_dir=cache_dir)
                for c in meta.get("cameras", []) if camera_config(c) in meta.get("configs", {})}
        if episodes.num_rows != meta.get("episodes"):
            raise DatasetError(folder, f"configs/{EPISODES_CONFIG}",
                               f"{episodes.num_rows} episode rows, the marker says {meta.get('episodes')}")
        frame_ranges = episode_ranges(frames, where=f"configs/{FRAMES_CONFIG}") if frames is not None else {}
        cam_ranges = {c: episode_ranges(d, where=f"configs/{camera_config(c)}") for c, d in cams.items()}
        with staged_folder(out, what="imported dataset") as root:
            ds = Dataset.create(root, name=meta["dataset"]["name"])
            paths = []
            for i in tqdm(range(episodes.num_rows), desc="import hf", unit="episode", disable=not progress):
                row = episodes[i]
                where = f"configs/{EPISODES_CONFIG}[{i}]"
                for c in row["cameras"] or []:
                    if c["name"] not in cams:
                        raise DatasetError(folder, f"configs/{camera_config(c['name'])}",
                                           f"missing, but episode {row['episode_id']} has camera {c['name']!r}")
                if row["robot"] is not None and frames is None:
                    raise DatasetError(folder, f"configs/{FRAMES_CONFIG}",
                                       f"missing, but episode {row['episode_id']} has a robot stream")
                paths.append(_write_episode(root, row, frames, frame_ranges.get(int(row["episode_index"]), (0, 0)),
                                            cams, cam_ranges, where))
            ds.add_episodes(paths)
            with ds._locked() as m:
                m["splits"] = {k: list(v) for k, v in meta["dataset"].get("splits", {}).items()}
                if meta["dataset"].get("created_utc"):
                    m["created_utc"] = meta["dataset"]["created_utc"]
        return Dataset.open(out)
    finally:
        if downloaded:
            shutil.rmtree(folder, ignore_errors=True)
