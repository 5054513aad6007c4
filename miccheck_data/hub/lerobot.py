"""Export a MicCheck dataset in the LeRobotDataset v3.0 layout (``miccheck export lerobot DATASET OUT``).

Layout written (``CODEBASE_VERSION = "v3.0"``)::

    OUT/
      meta/info.json                      codebase_version, robot_type, totals, chunks_size, file size limits,
                                          fps, splits, data_path / video_path templates, features
      meta/stats.json                     per feature: min, max, mean, std, count (images: per channel, (3, 1, 1), in [0, 1])
      meta/tasks.parquet                  index "task" (the episode's task text) -> column task_index
      meta/episodes/chunk-000/file-000.parquet
                                          one row per episode: episode_index, tasks, length, data/chunk_index,
                                          data/file_index, dataset_from_index, dataset_to_index,
                                          videos/<key>/{chunk_index,file_index,from_timestamp,to_timestamp},
                                          meta/episodes/{chunk_index,file_index}, stats/<feature>/<stat>,
                                          and miccheck/{episode_id,labels,success}
      data/chunk-000/file-000.parquet     one row per control frame: observation.state, action, timestamp,
                                          frame_index, episode_index, index, task_index (many episodes per file)
      videos/observation.images.<cam>/chunk-000/file-000.mp4
                                          one frame per data row, episodes back to back
      audio/info.json                     what the audio side folder holds (not part of LeRobot's format)
      audio/<mic>/chunk-000/episode_000000.flac   the episode's samples exactly (FLAC, int16)
      audio/<mic>/chunk-000/episode_000000.json   sample rate, channels, n_samples, the offset of the first
                                          sample relative to the episode's first frame, and the capture-block
                                          table with times relative to that frame

Semantics: ``fps`` is the control rate; row ``f`` of an episode is its control frame ``f`` with the
nominal ``timestamp = frame_index / fps`` (LeRobot checks timestamps against that grid with
``tolerance_s = 1e-4``). Each camera is resampled to that grid: frame ``f`` of the video is the latest
capture at or before the control frame's host time (the first capture for control frames before it),
decoded from its JPEG and encoded at ``fps``. Episodes without a robot stream (audio-only imports) have
no rows in LeRobot's model and are skipped (listed in the result).

Checked against LeRobot's own code (``lerobot/datasets/utils.py``: ``DEFAULT_*_PATH``, ``INFO_PATH``,
``DEFAULT_FEATURES``, ``create_empty_dataset_info``, ``get_hf_features_from_features``,
``update_chunk_file_indices``, ``write_tasks``; ``dataset_metadata.py``: ``CODEBASE_VERSION``,
``_save_episode_metadata``, ``save_episode``; ``dataset_writer.py``: ``_save_episode_data``,
``_save_episode_video``, ``add_frame``; ``compute_stats.py``: ``get_feature_stats``,
``compute_episode_stats``, ``sample_indices``, ``aggregate_feature_stats``), read through the code
search, field by field: the path templates, the info keys, the default features and their dtypes and
shapes, video features (``dtype: video``, shape ``[H, W, 3]``, names ``[height, width, channels]``,
``info`` with ``video.*`` keys), the episode-row columns and from/to index and timestamp arithmetic,
stats keys and shapes, and the chunk/file rollover. The tests check this structure, the features,
the Parquet columns and row counts, video frame counts and timestamps.

Video codec: as LeRobot, AV1 through PyAV's FFmpeg (libsvtav1, yuv420p, g=2, crf=30, preset 12).
OpenCV's FFmpeg here has no AV1 encoder (and its VP9 runs at a few dozen frames a second), so it is
only the fallback when PyAV or its SVT-AV1 encoder is missing: the first of AV1, VP9, MPEG-4 part 2
that opens, with GOP 2 and CRF 30 where the encoder takes them. ``info.json`` records what was used
(``video.codec``, ``video.g``, ``video.crf``, ``video.preset``) and the pixel format the decoder reports.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..dataset import Dataset
from ..errors import DatasetError, MicCheckError
from ..reader import EpisodeReader
from ..text import markdown_text
from ._common import encode_audio, hf_list, staged_folder

__all__ = ["export_lerobot", "CODEBASE_VERSION"]

CODEBASE_VERSION = "v3.0"
DEFAULT_CHUNK_SIZE = 1000
DEFAULT_DATA_FILE_SIZE_IN_MB = 100
DEFAULT_VIDEO_FILE_SIZE_IN_MB = 500
CHUNK_FILE_PATTERN = "chunk-{chunk_index:03d}/file-{file_index:03d}"
DATA_PATH = "data/" + CHUNK_FILE_PATTERN + ".parquet"
VIDEO_PATH = "videos/{video_key}/" + CHUNK_FILE_PATTERN + ".mp4"
EPISODES_PATH = "meta/episodes/" + CHUNK_FILE_PATTERN + ".parquet"
AUDIO_PATH = "audio/{mic}/chunk-{chunk_index:03d}/episode_{episode_index:06d}"
DEFAULT_FEATURES = {
    "timestamp": {"dtype": "float32", "shape": [1], "names": None},
    "frame_index": {"dtype": "int64", "shape": [1], "names": None},
    "episode_index": {"dtype": "int64", "shape": [1], "names": None},
    "index": {"dtype": "int64", "shape": [1], "names": None},
    "task_index": {"dtype": "int64", "shape": [1], "names": None},
}
# (fourcc, codec name in info.json), best first: LeRobot's AV1 when this OpenCV can encode it.
VIDEO_CODECS = (("av01", "av1"), ("vp09", "vp9"), ("mp4v", "mpeg4"))
VIDEO_GOP, VIDEO_CRF, VIDEO_PRESET = 2, 30, 12  # LeRobot: libsvtav1, g=2, crf=30


def update_chunk_file_indices(chunk_idx: int, file_idx: int, chunks_size: int) -> tuple[int, int]:
    """LeRobot's rollover: ``chunks_size`` files per chunk folder."""
    if file_idx == chunks_size - 1:
        return chunk_idx + 1, 0
    return chunk_idx, file_idx + 1


# ------------------------------------------------------------------------------------------- video
class _VideoFile:
    """One open MP4 of one camera; frames are RGB uint8, written at the dataset fps.

    PyAV (FFmpeg with SVT-AV1), as LeRobot encodes: AV1, yuv420p, GOP 2, CRF 30. Without PyAV or its
    AV1 encoder, OpenCV's FFmpeg: the first of AV1, VP9, MPEG-4 that opens, with GOP 2 / CRF 30 where
    the encoder takes them. ``codec``, ``gop``, ``crf``, ``preset`` say what was used.
    """

    def __init__(self, path: Path, fps: float, size: tuple[int, int]):
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)
        self.frames = 0
        self.writer = self._container = self._stream = None
        self.preset = None
        if not self._open_pyav(fps, size):
            self._open_cv2(fps, size)

    def _open_pyav(self, fps, size) -> bool:
        try:
            import av
        except ImportError:
            return False
        if "libsvtav1" not in av.codecs_available:
            return False
        import os
        from fractions import Fraction

        os.environ.setdefault("SVT_LOG", "1")  # SVT-AV1 prints a banner per file at its default level: errors only
        rate = Fraction(fps).limit_denominator(1001)
        try:
            container = av.open(str(self.path), "w")
            stream = container.add_stream("libsvtav1", rate=rate,
                                          options={"g": str(VIDEO_GOP), "crf": str(VIDEO_CRF), "preset": str(VIDEO_PRESET)})
            stream.width, stream.height, stream.pix_fmt = int(size[0]), int(size[1]), "yuv420p"
        except Exception:
            return False
        self._container, self._stream, self._av = container, stream, av
        self.codec, self.gop, self.crf, self.preset = "av1", VIDEO_GOP, VIDEO_CRF, VIDEO_PRESET
        return True

    def _open_cv2(self, fps, size) -> None:
        import cv2

        for fourcc, name in VIDEO_CODECS:
            for params in ([cv2.VIDEOWRITER_PROP_GOP_SIZE, VIDEO_GOP, cv2.VIDEOWRITER_PROP_CRF, VIDEO_CRF],
                           [cv2.VIDEOWRITER_PROP_GOP_SIZE, VIDEO_GOP], []):
                vw = cv2.VideoWriter(str(self.path), cv2.CAP_FFMPEG, cv2.VideoWriter_fourcc(*fourcc), float(fps),
                                     (int(size[0]), int(size[1])), params)
                if vw.isOpened():
                    self.writer, self.codec = vw, name
                    self.gop = VIDEO_GOP if params else None
                    self.crf = VIDEO_CRF if len(params) == 4 else None
                    return
                vw.release()
        raise MicCheckError(self.path, None, "no video encoder: install PyAV (`pip install av`) or an OpenCV with FFmpeg")

    def write(self, rgb: np.ndarray) -> None:
        if self._stream is not None:
            frame = self._av.VideoFrame.from_ndarray(np.ascontiguousarray(rgb), format="rgb24")
            for packet in self._stream.encode(frame):
                self._container.mux(packet)
        else:
            import cv2

            self.writer.write(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        self.frames += 1

    def size_mb(self) -> float:
        return self.path.stat().st_size / 1024**2 if self.path.exists() else 0.0

    def close(self) -> None:
        if self._stream is not None:
            for packet in self._stream.encode():
                self._container.mux(packet)
            self._container.close()
            self._stream = self._container = None
        if self.writer is not None:
            self.writer.release()
            self.writer = None


def _pixel_format(path: Path) -> str:
    """The pixel format the decoder reports for a written video (PyAV, else OpenCV's FOURCC code)."""
    try:
        import av

        with av.open(str(path)) as c:
            fmt = c.streams.video[0].codec_context.pix_fmt
        if fmt:
            return str(fmt)
    except Exception:
        pass
    import cv2

    cap = cv2.VideoCapture(str(path))
    code = int(cap.get(cv2.CAP_PROP_CODEC_PIXEL_FORMAT)) if hasattr(cv2, "CAP_PROP_CODEC_PIXEL_FORMAT") else 0
    cap.release()
    fourcc = code.to_bytes(4, "little").decode("ascii", "replace") if code else ""
    names = {"I420": "yuv420p", "IYUV": "yuv420p", "J420": "yuvj420p", "Y42B": "yuv422p", "444P": "yuv444p"}
    return names.get(fourcc, fourcc or "unknown")


# ------------------------------------------------------------------------------------------- stats
def _feature_stats(x: np.ndarray) -> dict:
    """LeRobot's ``get_feature_stats`` for a (frames, dims) or (frames,) array (population std)."""
    x = np.asarray(x, np.float64)
    keep = x.ndim == 1
    return {"min": np.min(x, axis=0, keepdims=keep), "max": np.max(x, axis=0, keepdims=keep),
            "mean": np.mean(x, axis=0, keepdims=keep), "std": np.std(x, axis=0, keepdims=keep),
            "count": np.array([len(x)])}


def _image_stats(images: np.ndarray) -> dict:
    """Per-channel stats of sampled frames (n, 3, H, W) uint8, normalised to [0, 1], shape (3, 1, 1)."""
    x = images.astype(np.float64)
    out = {k: f(x, axis=(0, 2, 3), keepdims=True)[0] / 255.0
           for k, f in (("min", np.min), ("max", np.max), ("mean", np.mean), ("std", np.std))}
    out["count"] = np.array([len(images)])
    return out


def _aggregate(stats_list: list[dict]) -> dict:
    """LeRobot's ``aggregate_feature_stats``: weighted means, parallel variance, min of mins, max of maxes."""
    means = np.stack([s["mean"] for s in stats_list])
    variances = np.stack([s["std"] ** 2 for s in stats_list])
    counts = np.stack([s["count"] for s in stats_list])
    total = counts.sum(axis=0)
    while counts.ndim < means.ndim:
        counts = np.expand_dims(counts, -1)
    mean = (means * counts).sum(axis=0) / total
    var = ((variances + (means - mean) ** 2) * counts).sum(axis=0) / total
    return {"min": np.min(np.stack([s["min"] for s in stats_list]), axis=0),
            "max": np.max(np.stack([s["max"] for s in stats_list]), axis=0),
            "mean": mean, "std": np.sqrt(var), "count": total}


def _sample_indices(n: int) -> list[int]:
    """LeRobot's ``sample_indices`` (``estimate_num_samples`` with its defaults)."""
    num = max(min(100, n), min(int(n ** 0.75), 10_000))
    return np.round(np.linspace(0, n - 1, num)).astype(int).tolist()


def _jsonable(stats: dict) -> dict:
    return {k: {s: np.asarray(v).tolist() for s, v in d.items()} for k, d in stats.items()}


# ------------------------------------------------------------------------------------------ export
def _check_episodes(readers: list[EpisodeReader]):
    first = readers[0]
    fps = first.control_rate_hz
    cams = sorted(first.camera_names)
    r0 = first.robot
    sizes = {c: (first.camera(c).height, first.camera(c).width) for c in cams}
    for ep in readers[1:]:
        if ep.control_rate_hz != fps:
            raise DatasetError(ep.path, "control_rate_hz", f"{ep.control_rate_hz} Hz; LeRobot needs one fps "
                                                           f"({first.episode_id} has {fps} Hz)")
        if sorted(ep.camera_names) != cams:
            raise DatasetError(ep.path, "cameras", f"cameras {sorted(ep.camera_names)}; every episode needs {cams}")
        for c in cams:
            if (ep.camera(c).height, ep.camera(c).width) != sizes[c]:
                raise DatasetError(ep.path, f"cameras/{c}", f"{ep.camera(c).width}x{ep.camera(c).height}; "
                                                            f"other episodes have {sizes[c][1]}x{sizes[c][0]}")
        if (ep.robot.joint_names, ep.robot.action_names) != (r0.joint_names, r0.action_names):
            raise DatasetError(ep.path, "robot/attrs", "joint or action names differ from the other episodes")
    for ep in readers:
        for c in cams:
            if len(ep.camera(c)) == 0:
                raise DatasetError(ep.path, f"cameras/{c}", "camera has no frames; a LeRobot video needs one per row")
    return fps, cams, sizes, r0


def export_lerobot(dataset, out: str | Path, *, chunks_size: int = DEFAULT_CHUNK_SIZE,
                   data_files_size_in_mb: float = DEFAULT_DATA_FILE_SIZE_IN_MB,
                   video_files_size_in_mb: float = DEFAULT_VIDEO_FILE_SIZE_IN_MB, license: str = "cc-by-4.0",
                   progress: bool = True) -> dict:
    """Write ``dataset`` (folder or ``Dataset``) as a LeRobotDataset v3.0 at ``out``.

    Returns ``{"info": info.json, "skipped": [episode ids without a robot stream], "root": out}``.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq
    from ..progress import progress_bar

    ds = dataset if isinstance(dataset, Dataset) else Dataset.open(dataset)
    all_readers = ds.checked_readers()
    try:
        readers = [ep for ep in all_readers if ep.has_robot and len(ep.robot) > 0]
        skipped = [ep.episode_id for ep in all_readers if ep not in readers]
        if not readers:
            raise DatasetError(ds.root, "robot", "no episode has a robot stream; LeRobot datasets are control frames")
        fps_f, cams, sizes, r0 = _check_episodes(readers)
        fps = int(round(fps_f)) if abs(fps_f - round(fps_f)) < 1e-9 else fps_f
        video_keys = {c: f"observation.images.{c}" for c in cams}
        features = {
            "observation.state": {"dtype": "float32", "shape": [len(r0.joint_names)], "names": list(r0.joint_names)},
            "action": {"dtype": "float32", "shape": [len(r0.action_names)], "names": list(r0.action_names)},
        }
        for c in cams:
            h, w = sizes[c]
            features[video_keys[c]] = {"dtype": "video", "shape": [h, w, 3], "names": ["height", "width", "channels"],
                                       "info": None}
        features.update(json.loads(json.dumps(DEFAULT_FEATURES)))
        tasks: list[str] = []
        for ep in readers:
            t = ep.task or "miccheck"
            if t not in tasks:
                tasks.append(t)

        from datasets import Features, Value


        hf = Features({"observation.state": hf_list(Value("float32"), length=len(r0.joint_names)),
                       "action": hf_list(Value("float32"), length=len(r0.action_names)),
                       "timestamp": Value("float32"), "frame_index": Value("int64"), "episode_index": Value("int64"),
                       "index": Value("int64"), "task_index": Value("int64")})
        data_schema = hf.arrow_schema.with_metadata({"huggingface": json.dumps({"info": {"features": hf.to_dict()}})})

        with staged_folder(out, what="LeRobot export") as root:
            ep_rows, ep_stats_all = [], []
            data_ci = data_fi = 0
            data_writer, data_path, data_bytes = None, None, 0
            videos = {c: None for c in cams}
            video_idx = {c: (0, 0) for c in cams}
            video_info: dict = {}
            audio_mics: dict = {}
            global_index = 0
            for e, ep in enumerate(progress_bar(readers, desc="export lerobot", unit="episode", disable=not progress)):
                r = ep.robot
                n = len(r)
                t = r.time_ns.astype(np.int64)
                frame_index = np.arange(n, dtype=np.int64)
                cols = {
                    "observation.state": r.state().astype(np.float32), "action": r.action().astype(np.float32),
                    "timestamp": (frame_index / fps_f).astype(np.float32), "frame_index": frame_index,
                    "episode_index": np.full(n, e, np.int64), "index": global_index + frame_index,
                    "task_index": np.full(n, tasks.index(ep.task or "miccheck"), np.int64),
                }
                # data file (rollover like LeRobot: when the file would pass its size limit)
                if data_writer is not None and data_bytes / 1024**2 >= data_files_size_in_mb:
                    data_writer.close()
                    data_writer = None
                    data_ci, data_fi = update_chunk_file_indices(data_ci, data_fi, chunks_size)
                if data_writer is None:
                    data_path = root / DATA_PATH.format(chunk_index=data_ci, file_index=data_fi)
                    data_path.parent.mkdir(parents=True, exist_ok=True)
                    data_writer = pq.ParquetWriter(data_path, data_schema, compression="snappy")
                    data_bytes = 0
                arrays = []
                for name in hf:
                    v = cols[name]
                    if v.ndim == 2:
                        arrays.append(pa.FixedSizeListArray.from_arrays(pa.array(v.reshape(-1)), v.shape[1]))
                    else:
                        arrays.append(pa.array(v))
                table = pa.Table.from_arrays(arrays, schema=data_schema)
                data_writer.write_table(table)
                data_bytes += table.nbytes
                row = {"episode_index": e, "tasks": [ep.task or "miccheck"], "length": n,
                       "data/chunk_index": data_ci, "data/file_index": data_fi,
                       "dataset_from_index": global_index, "dataset_to_index": global_index + n}
                stats = {k: _feature_stats(cols[k]) for k in cols}
                # videos: one frame per control frame, the latest capture at or before it
                for c in cams:
                    cam = ep.camera(c)
                    vf = videos[c]
                    if vf is not None and vf.size_mb() >= video_files_size_in_mb:
                        vf.close()
                        videos[c] = vf = None
                        video_idx[c] = update_chunk_file_indices(*video_idx[c], chunks_size)
                    if vf is None:
                        ci, fi = video_idx[c]
                        vf = videos[c] = _VideoFile(root / VIDEO_PATH.format(video_key=video_keys[c], chunk_index=ci,
                                                                             file_index=fi), fps_f, (sizes[c][1], sizes[c][0]))
                        video_info.setdefault(c, vf)
                    start_frames = vf.frames
                    k = np.clip(np.searchsorted(cam.time_ns, t, side="right") - 1, 0, len(cam) - 1)
                    sample_at = set(_sample_indices(n))
                    sampled = []
                    last_k, rgb = -1, None
                    for f, ki in enumerate(k.tolist()):
                        if ki != last_k:
                            rgb, last_k = cam.frame(ki), ki
                        vf.write(rgb)
                        if f in sample_at:
                            sampled.append(rgb.transpose(2, 0, 1))
                    stats[video_keys[c]] = _image_stats(np.stack(sampled))
                    ci, fi = video_idx[c]
                    row.update({f"videos/{video_keys[c]}/chunk_index": ci, f"videos/{video_keys[c]}/file_index": fi,
                                f"videos/{video_keys[c]}/from_timestamp": start_frames / fps_f,
                                f"videos/{video_keys[c]}/to_timestamp": (start_frames + n) / fps_f})
                row.update({"meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0})
                for feat, st in stats.items():
                    for s, v in st.items():
                        row[f"stats/{feat}/{s}"] = np.asarray(v).tolist()
                row.update({"miccheck/episode_id": ep.episode_id, "miccheck/labels": json.dumps(ep.labels, sort_keys=True),
                            "miccheck/success": None if ep.success is None else bool(ep.success)})
                ep_rows.append(row)
                ep_stats_all.append(stats)
                _write_audio(root, ep, e, t[0], chunks_size, audio_mics)
                global_index += n
            if data_writer is not None:
                data_writer.close()
            for vf in videos.values():
                if vf is not None:
                    vf.close()
            # video info from the first file of each camera (as LeRobot's update_video_info does)
            for c in cams:
                first = video_info[c]
                h, w = sizes[c]
                info = {"video.height": h, "video.width": w, "video.codec": first.codec,
                        "video.pix_fmt": _pixel_format(first.path), "video.is_depth_map": False, "video.fps": fps,
                        "video.channels": 3, "has_audio": False}
                if first.gop is not None:
                    info["video.g"] = first.gop
                if first.crf is not None:
                    info["video.crf"] = first.crf
                if first.preset is not None:
                    info["video.preset"] = first.preset
                features[video_keys[c]]["info"] = info
            ep_path = root / EPISODES_PATH.format(chunk_index=0, file_index=0)
            ep_path.parent.mkdir(parents=True, exist_ok=True)
            pq.write_table(pa.Table.from_pylist(ep_rows), ep_path, compression="snappy")
            _write_tasks(root, tasks)
            stats = {k: _aggregate([s[k] for s in ep_stats_all]) for k in ep_stats_all[0]}
            info = {
                "codebase_version": CODEBASE_VERSION, "robot_type": str(readers[0].attrs.get("robot_type", "")) or None,
                "total_episodes": len(readers), "total_frames": global_index, "total_tasks": len(tasks),
                "chunks_size": chunks_size, "data_files_size_in_mb": data_files_size_in_mb,
                "video_files_size_in_mb": video_files_size_in_mb, "fps": fps,
                "splits": {"train": f"0:{len(readers)}"}, "data_path": DATA_PATH,
                "video_path": VIDEO_PATH if cams else None, "features": features,
            }
            meta = root / "meta"
            (meta / "info.json").write_text(json.dumps(info, indent=4))
            (meta / "stats.json").write_text(json.dumps(_jsonable(stats), indent=4))
            if audio_mics:
                (root / "audio").mkdir(exist_ok=True)
                (root / "audio" / "info.json").write_text(json.dumps({
                    "format": "miccheck.lerobot_audio", "version": 1,
                    "path": AUDIO_PATH + ".flac", "metadata_path": AUDIO_PATH + ".json",
                    "mics": audio_mics, "chunks_size": chunks_size,
                    "description": "Pin-microphone samples of each episode, exactly as recorded (int16, FLAC). "
                                   "first_sample_offset_ns is the host time of sample 0 minus the host time of the "
                                   "episode's first frame (frame_index 0); frame0_sample is the index of the first "
                                   "sample at or after that frame; blocks is the capture-block table with "
                                   "host_time_ns relative to that frame (flags: 1 overflow, 2 gap).",
                }, indent=2))
            (root / "README.md").write_text(_card(info, ds.name, license, skipped, audio_mics))
        return {"info": info, "skipped": skipped, "root": str(out)}
    finally:
        for ep in all_readers:
            ep.close()


def _write_tasks(root: Path, tasks: list[str]) -> None:
    import pandas as pd

    df = pd.DataFrame({"task_index": np.arange(len(tasks), dtype=np.int64)}, index=pd.Index(tasks, name="task"))
    df.to_parquet(root / "meta" / "tasks.parquet")


def _write_audio(root: Path, ep: EpisodeReader, e: int, t_frame0: int, chunks_size: int, mics: dict) -> None:
    chunk = e // chunks_size
    for name in ep.audio_names:
        a = ep.audio(name)
        base = root / AUDIO_PATH.format(mic=name, chunk_index=chunk, episode_index=e)
        base.parent.mkdir(parents=True, exist_ok=True)
        data, fmt = encode_audio(a.read(), a.sample_rate)
        if data is not None:
            base.with_name(base.name + "." + ("flac" if fmt == "flac" else "wav")).write_bytes(data)
        first_t = int(a.time_of(0)) if a.n_samples else None
        meta = {
            "episode_index": e, "episode_id": ep.episode_id, "mic": name, "sample_rate": a.sample_rate,
            "channels": a.channels, "n_samples": a.n_samples, "format": fmt,
            "file": None if data is None else base.name + "." + ("flac" if fmt == "flac" else "wav"),
            "first_sample_offset_ns": None if first_t is None else first_t - int(t_frame0),
            "first_sample_offset_s": None if first_t is None else (first_t - int(t_frame0)) / 1e9,
            "frame0_sample": int(a.index_at(int(t_frame0))),
            "blocks": {"first_sample": a.blocks["first_sample"].tolist(),
                       "host_time_ns": (a.blocks["host_time_ns"].astype(np.int64) - int(t_frame0)).tolist(),
                       "n_samples": a.blocks["n_samples"].tolist(), "flags": a.blocks["flags"].tolist()},
            "device": a.device,
        }
        base.with_name(base.name + ".json").write_text(json.dumps(meta, indent=1))
        mics.setdefault(name, {"sample_rate": a.sample_rate, "channels": a.channels})


def _card(info: dict, name: str, license: str, skipped: list[str], mics: dict) -> str:
    from huggingface_hub import DatasetCardData

    cd = DatasetCardData(license=license, task_categories=["robotics"], tags=["LeRobot", "miccheck", "audio"],
                         configs=[{"config_name": "default", "data_files": "data/*/*.parquet"}])
    audio = (", ".join(f"`{m}` ({v['sample_rate']} Hz, {v['channels']} ch)" for m, v in mics.items()) or "none")
    return (f"---\n{cd.to_yaml()}\n---\n\n# {markdown_text(name)}\n\nA MicCheck dataset exported in the "
            f"[LeRobot](https://github.com/huggingface/lerobot) v3.0 format: one row per control frame at "
            f"{info['fps']} fps, camera videos resampled to that grid, and the gripper pin-microphone audio in "
            f"the `audio/` side folder (microphones: {audio}; see `audio/info.json`)."
            + (f" {len(skipped)} episodes without a robot stream were left out." if skipped else "")
            + f"\n\n[meta/info.json](meta/info.json):\n```json\n{json.dumps(info, indent=4)}\n```\n")
