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

import shutil
from pathlib import Path

import h5py
import numpy as np

from .. import checksums, schema
from ..dataset import Dataset
from ..errors import DatasetError, MicCheckError, SchemaVersionError
from ..reader import check_version, decode_jpeg
from .rowchecks import blocks, check_rows, data_file, episode_file, inside, labels as parse_labels, positive
from ..writer import AudioSpec, CameraSpec, EpisodeWriter, RobotSpec
from ._common import (
    EPISODES_CONFIG, FRAMES_CONFIG, MARKER_NAME, SPLIT, attrs_from_json, camera_config, decode_audio,
    check_out, looks_like_repo_id, read_marker, sha256_file, staged_folder, write_attrs,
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
    from .network import download_snapshot

    return download_snapshot(str(source), "dataset", revision=revision, token=token, endpoint=endpoint,
                             local_dir=download_dir)


def check_export(folder: Path, *, verify: bool = True) -> dict:
    """The marker of a complete export whose schema this library reads (``SchemaVersionError`` otherwise).

    Every data file the marker lists must lie under ``data/`` (no ``..``, no symlink) and, with ``verify``,
    have the SHA-256 the marker recorded: a file changed after the export (or crafted) is refused by name.
    """
    meta = read_marker(folder)
    try:
        check_version(folder / MARKER_NAME, meta.get("schema_version"))
    except SchemaVersionError as exc:
        raise SchemaVersionError(folder / MARKER_NAME, "schema_version", exc.problem) from None
    configs = meta.get("configs", {})
    if not isinstance(configs, dict) or not all(isinstance(c, dict) and isinstance(c.get("files", []), list)
                                                for c in configs.values()):
        raise DatasetError(folder / MARKER_NAME, "configs", "expected an object of config -> {files: [...]}")
    cameras = meta.get("cameras", [])
    if not isinstance(cameras, list):
        raise DatasetError(folder / MARKER_NAME, "cameras", "expected a list of camera names")
    for c in cameras:
        schema.check_stream_name(c, path=folder / MARKER_NAME, field="cameras")
    for name, cfg in configs.items():
        for k, f in enumerate(cfg.get("files", [])):
            where = f"configs/{name}/files[{k}]"
            if not isinstance(f, dict):
                raise DatasetError(folder / MARKER_NAME, where, "expected an object {path, rows, bytes, sha256}")
            path = data_file(folder, f.get("path"), where)
            if verify:
                digest = sha256_file(path)
                if digest != f.get("sha256"):
                    raise DatasetError(path, "sha256", f"the file's SHA-256 {digest[:12]}... differs from the one the "
                                                       f"marker recorded ({str(f.get('sha256'))[:12]}...): "
                                                       "changed or damaged after the export")
    return meta


def load_config(folder: Path, config: str, meta: dict | None = None, *, cache_dir=None, streaming: bool = False,
                exact: bool = False):
    """``datasets.load_dataset(folder, config, split="train")`` with MicCheck errors.

    ``exact`` (what ``import hf`` uses, after ``check_export`` verified every file's SHA-256) reads just the
    data files the marker lists and rebuilds the ``datasets`` cache from them: the cache is keyed by a
    fingerprint that does not see every change of a file's bytes, and a stale cache would hand the
    importer rows other than the verified ones.
    """
    import datasets

    if meta is not None and config not in meta.get("configs", {}):
        raise DatasetError(folder, f"configs/{config}", "the export has no such config "
                           f"(it has {', '.join(sorted(meta.get('configs', {}))) or 'none'})")
    kwargs = {}
    if exact and meta is not None:
        kwargs = {"data_files": {SPLIT: [f["path"] for f in meta["configs"][config].get("files", [])]},
                  "download_mode": datasets.DownloadMode.FORCE_REDOWNLOAD}
    try:
        return datasets.load_dataset(str(folder), config, split=SPLIT, cache_dir=cache_dir, streaming=streaming,
                                     **kwargs)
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
def _write_episode(root: Path, row: dict, frames, frame_range, cams: dict, cam_ranges: dict, where: str) -> Path:
    ep_id, file = episode_file(row, where)
    root_attrs = attrs_from_json(row["attrs"], where=f"{where}/attrs")
    if str(root_attrs.get("episode_id", ep_id)) != ep_id:
        raise DatasetError(None, f"{where}/attrs/episode_id",
                           f"{str(root_attrs['episode_id'])!r} differs from the row's episode id {ep_id!r}"[:200])
    labels = parse_labels(row["labels"], f"{where}/labels")
    control_rate = positive(row["control_rate_hz"], f"{where}/control_rate_hz")
    audio_specs, audio_attrs, audio_blocks = {}, {}, {}
    for s in row["audio_streams"] or []:
        name = schema.check_stream_name(s["name"], field=f"{where}/audio_streams")
        ga = attrs_from_json(s["attrs"], where=f"{where}/audio_streams/{name}")
        rate = positive(s["sample_rate"], f"{where}/audio_streams/{name}/sample_rate")
        channels = positive(s["channels"], f"{where}/audio_streams/{name}/channels")
        n = positive(s["n_samples"], f"{where}/audio_streams/{name}/n_samples", allow_zero=True)
        audio_specs[name] = AudioSpec(int(rate), int(channels))
        audio_attrs[name] = ga
        audio_blocks[name] = blocks(s["blocks"], int(n), f"{where}/audio_streams/{name}/blocks")
    cam_specs, cam_attrs = {}, {}
    for c in row["cameras"] or []:
        name = schema.check_stream_name(c["name"], field=f"{where}/cameras")
        ga = attrs_from_json(c["attrs"], where=f"{where}/cameras/{name}")
        size = [int(positive(c[k], f"{where}/cameras/{name}/{k}")) for k in ("width", "height")]
        fps = positive(c["fps"], f"{where}/cameras/{name}/fps", allow_zero=True)
        cam_specs[name] = CameraSpec(size[0], size[1], fps, encoding=c["encoding"],
                                     jpeg_quality=int(ga.get(schema.JPEG_QUALITY, 90)))
        cam_attrs[name] = ga
    path = inside(root, file, where)  # only now is a path built, from checked parts
    robot = row["robot"]
    robot_spec = None
    if robot is not None:
        robot_spec = RobotSpec(joint_names=tuple(robot["joint_names"]), state_units=robot["state_units"],
                               action_names=tuple(robot["action_names"]), action_units=robot["action_units"])
    w = EpisodeWriter(path, episode_id=ep_id, task=row["task"], robot_type=row["robot_type"],
                      control_rate_hz=control_rate, labels=labels,
                      notes=row["notes"] or "", audio=audio_specs, cameras=cam_specs, robot=robot_spec,
                      flush_interval_s=3600.0, encoder_threads=1)
    try:
        for k, s in enumerate(row["audio_streams"] or []):
            data = (row["audio"] or {}).get("bytes") if k == 0 else s["data"]
            pcm = decode_audio(data, int(s["channels"]), int(s["n_samples"]), where=f"{where}/audio/{s['name']}")
            for first, t, n, flags in audio_blocks[s["name"]]:
                w.append_audio(s["name"], pcm[first:first + n], t, flags)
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
    ``SchemaVersionError`` for an export of a schema this library cannot read. Nothing is written
    outside ``out`` (built as a staging folder beside it, renamed at the end).
    """
    out = Path(out)
    check_out(out, what="imported dataset")  # before any download
    downloaded = not Path(str(source)).exists()
    folder = resolve_source(source, revision=revision, token=token, endpoint=endpoint)
    try:
        try:
            return _rebuild(folder, check_export(folder), out, cache_dir=cache_dir, progress=progress)
        except MicCheckError as exc:
            if downloaded and (exc.path or "").startswith(str(folder)):  # name the repo, not the download folder
                name = f"{source}" + (f"@{revision}" if revision else "")
                raise type(exc)(name + exc.path[len(str(folder)):], exc.field, exc.problem) from None
            raise
    finally:
        if downloaded:
            shutil.rmtree(folder, ignore_errors=True)


def _rebuild(folder: Path, meta: dict, out: Path, *, cache_dir, progress: bool) -> Dataset:
    """The import proper: every row checked, every episode rebuilt in a staging folder renamed to ``out``."""
    from ..progress import progress_bar

    episodes = load_config(folder, EPISODES_CONFIG, meta, cache_dir=cache_dir, exact=True)
    frames = load_config(folder, FRAMES_CONFIG, meta, cache_dir=cache_dir, exact=True) \
        if meta.get("has_robot") else None
    cams = {c: load_config(folder, camera_config(c), meta, cache_dir=cache_dir, exact=True)
            for c in meta.get("cameras", []) if camera_config(c) in meta.get("configs", {})}
    if episodes.num_rows != meta.get("episodes"):
        raise DatasetError(folder, f"configs/{EPISODES_CONFIG}",
                           f"{episodes.num_rows} episode rows, the marker says {meta.get('episodes')}")
    frame_ranges = episode_ranges(frames, where=f"configs/{FRAMES_CONFIG}") if frames is not None else {}
    cam_ranges = {c: episode_ranges(d, where=f"configs/{camera_config(c)}") for c, d in cams.items()}
    dmeta = meta.get("dataset")
    if not isinstance(dmeta, dict) or not isinstance(dmeta.get("name"), str) \
            or not isinstance(dmeta.get("splits", {}), dict) \
            or not isinstance(dmeta.get("created_utc") or "", str):
        raise DatasetError(folder / MARKER_NAME, "dataset", "expected {name: str, splits: {...}, created_utc: str}")
    check_rows(episodes, folder)  # every id and file name, before anything is created
    with staged_folder(out, what="imported dataset") as root:
        ds = Dataset.create(root, name=dmeta["name"])
        paths = []
        for i in progress_bar(range(episodes.num_rows), desc="import hf", unit="episode", disable=not progress):
            row = episodes[i]
            where = f"configs/{EPISODES_CONFIG}[{i}]"
            for c in row["cameras"] or []:
                if c["name"] not in cams:
                    raise DatasetError(folder, f"configs/{camera_config(c['name'])}",
                                       f"missing, but episode {row['episode_id']} has camera {c['name']!r}")
            if row["robot"] is not None and frames is None:
                raise DatasetError(folder, f"configs/{FRAMES_CONFIG}",
                                   f"missing, but episode {row['episode_id']} has a robot stream")
            try:
                paths.append(_write_episode(root, row, frames, frame_ranges.get(int(row["episode_index"]), (0, 0)),
                                            cams, cam_ranges, where))
            except MicCheckError as exc:
                raise type(exc)(exc.path or folder, exc.field, exc.problem) from None
            except (TypeError, ValueError, KeyError, AttributeError, IndexError) as exc:
                raise DatasetError(folder, where, f"malformed episode row ({type(exc).__name__}: {exc})"[:300]) from None
        ds.add_episodes(paths)
        with ds._locked() as m:
            m["splits"] = {k: list(v) if isinstance(v, list) else v for k, v in dmeta.get("splits", {}).items()}
            if dmeta.get("created_utc"):
                m["created_utc"] = dmeta["created_utc"]
        try:
            Dataset.open(root)  # the finished manifest is checked before the folder becomes OUT
        except MicCheckError as exc:
            raise DatasetError(folder / MARKER_NAME, f"dataset/{exc.field}", exc.problem) from None
    return Dataset.open(out)
