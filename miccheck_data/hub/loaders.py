"""Reading a Hub copy's rows lazily: Arrow access, and the small loaders a ``HubEpisode`` keeps per stream.

The loaders are small callables (not closures) so that episodes pickle into DataLoader workers under any
multiprocessing start method; ``datasets`` objects pickle by their cache files.
"""
from __future__ import annotations

import numpy as np

from ._common import decode_audio
from .streams import HubCameraStream, HubRobotStream


def _arrow(ds):
    """The dataset formatted as Arrow (no image or audio decoding, dtypes kept); formatting once is ~100x
    cheaper than formatting per access."""
    return ds if (getattr(ds, "format", None) or {}).get("type") == "arrow" else ds.with_format("arrow")


def _rows(ds, lo: int, hi: int):
    """Rows ``[lo, hi)`` as an Arrow table."""
    return _arrow(ds)[lo:hi]


def _np(col, dtype=None) -> np.ndarray:
    arr = col.combine_chunks() if hasattr(col, "combine_chunks") else col
    out = arr.to_numpy(zero_copy_only=False)
    return out if dtype is None else np.asarray(out, dtype=dtype)


def _list2d(col, dtype) -> np.ndarray:
    arr = col.combine_chunks() if hasattr(col, "combine_chunks") else col
    values = np.asarray(arr.flatten().to_numpy(zero_copy_only=False), dtype=dtype)
    return values.reshape(len(arr), -1) if len(arr) else values.reshape(0, 0)


# ------------------------------------------------------------------------------------------ loaders
class _FlacAudio:
    def __init__(self, data, channels: int, n_samples: int, where: str):
        self.data, self.channels, self.n_samples, self.where = data, channels, n_samples, where

    def __call__(self) -> np.ndarray:
        return decode_audio(self.data, self.channels, self.n_samples, where=self.where)


class _FramesAudio:
    """The first microphone rebuilt from the frames config's per-frame ``observation.audio`` (channels, n)."""

    def __init__(self, frames, lo: int, hi: int, channels: int):
        self.frames, self.lo, self.hi, self.channels = frames, lo, hi, channels

    def __call__(self) -> np.ndarray:
        col = _rows(self.frames, self.lo, self.hi).column("observation.audio").combine_chunks()
        if self.channels == 1:
            return np.asarray(col.flatten().flatten().to_numpy(zero_copy_only=False), np.int16)[:, None]
        rows = col.to_pylist()
        return np.concatenate([np.asarray(r, np.int16).T for r in rows]) if rows else np.zeros((0, self.channels), np.int16)


class _FramesRobot:
    def __init__(self, frames, lo: int, hi: int, info: dict):
        self.frames, self.lo, self.hi, self.info = frames, lo, hi, info

    def __call__(self) -> HubRobotStream:
        tbl = _rows(self.frames, self.lo, self.hi).select(["time_ns", "observation.state", "action"])
        i = self.info
        return HubRobotStream(_np(tbl.column("time_ns"), np.int64), _list2d(tbl.column("observation.state"), np.float32),
                              _list2d(tbl.column("action"), np.float32), joint_names=i.get("joint_names", ()),
                              action_names=i.get("action_names", ()), state_units=i.get("state_units", ""),
                              action_units=i.get("action_units", ""))


class _EmptyRobot:
    def __init__(self, info: dict):
        self.info = info

    def __call__(self) -> HubRobotStream:
        i = self.info
        return HubRobotStream([], np.zeros((0, len(i["joint_names"]))), np.zeros((0, len(i["action_names"]))),
                              joint_names=i["joint_names"], action_names=i["action_names"],
                              state_units=i.get("state_units", ""), action_units=i.get("action_units", ""))


class _RowBytes:
    """Stored image bytes of row ``rows[i]`` (or ``lo + i``) of an image column."""

    def __init__(self, ds, column: str, lo: int = 0, rows: list | None = None):
        self.ds, self.column, self.lo, self.rows = ds, column, lo, rows

    def __call__(self, i: int) -> bytes:
        r = self.rows[i] if self.rows is not None else self.lo + i
        return _rows(self.ds, r, r + 1).column(self.column)[0].as_py()["bytes"]


class _ConfigCamera:
    """A camera from its ``<camera>_frames`` config: every frame."""

    def __init__(self, episode, ds, lo: int, hi: int, cam: str, info: dict):
        self.episode, self.ds, self.lo, self.hi, self.cam, self.info = episode, ds, lo, hi, cam, info

    def __call__(self) -> HubCameraStream:
        t = _np(_rows(self.ds, self.lo, self.hi).column("time_ns"), np.int64)
        i = self.info
        return HubCameraStream(self.episode, self.cam, t, _RowBytes(self.ds, "image", lo=self.lo), width=i.get("width"),
                               height=i.get("height"), fps=i.get("fps", 0.0), encoding=i.get("encoding", "jpeg"))


class _FramesCamera:
    """A camera from the frames config's images: the captures some control frame uses, in capture order."""

    def __init__(self, episode, frames, lo: int, hi: int, cam: str, info: dict):
        self.episode, self.frames, self.lo, self.hi, self.cam, self.info = episode, frames, lo, hi, cam, info

    def __call__(self) -> HubCameraStream:
        c = self.cam
        tbl = _rows(self.frames, self.lo, self.hi).select([f"camera.{c}.frame_index", f"camera.{c}.time_ns"])
        first_row, times = {}, {}
        for r, (k, t) in enumerate(zip(tbl.column(f"camera.{c}.frame_index").to_pylist(),
                                       tbl.column(f"camera.{c}.time_ns").to_pylist())):
            if k is not None and k not in first_row:
                first_row[k], times[k] = r, t
        order = sorted(first_row)
        i = self.info
        return HubCameraStream(self.episode, c, [times[k] for k in order],
                               _RowBytes(self.frames, f"observation.images.{c}", rows=[self.lo + first_row[k] for k in order]),
                               width=i.get("width"), height=i.get("height"), fps=i.get("fps", 0.0),
                               encoding=i.get("encoding", "jpeg"))


class _EmptyCamera:
    def __init__(self, episode, cam: str):
        self.episode, self.cam = episode, cam

    def __call__(self) -> HubCameraStream:
        return HubCameraStream(self.episode, self.cam, [], None, width=0, height=0)


def _list_lengths(col, channels: int) -> np.ndarray:
    """Samples per row of an ``observation.audio`` column (channels x n per row)."""
    arr = col.combine_chunks() if hasattr(col, "combine_chunks") else col
    inner = arr.flatten()
    import pyarrow.compute as pc

    lens = np.asarray(pc.list_value_length(inner).to_numpy(zero_copy_only=False), np.int64)
    return lens.reshape(-1, channels)[:, 0] if len(lens) else lens


def _rate(frames, lo, hi) -> float:
    t = _np(_rows(frames, lo, hi).column("time_ns"), np.int64)
    if len(t) < 2:
        return 50.0
    return float(round(1e9 / np.median(np.diff(t)), 6))
