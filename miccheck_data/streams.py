"""The streams of an open episode file: one microphone, one camera, the robot's joints.

Each stream is made by ``EpisodeReader`` (``reader.py``) and reads through it: the reader owns the HDF5
handle (re-opened per process), the checked attributes and the cached small tables; a stream turns them
into samples, frames and times. Shapes and dtypes: audio int16 ``(samples, channels)``, frames RGB uint8
``(H, W, 3)``, joints float32 ``(frames, joints)``, times int64 nanoseconds.
"""
from __future__ import annotations

import json
from typing import TYPE_CHECKING

import h5py
import numpy as np

from . import checksums, schema
from .errors import EpisodeFormatError

if TYPE_CHECKING:
    from .reader import EpisodeReader

__all__ = ["AudioStream", "CameraStream", "RobotStream", "decode_jpeg"]


def decode_jpeg(data) -> np.ndarray:
    """JPEG bytes -> RGB uint8 (H, W, 3), decoded straight to RGB (no extra channel flip)."""
    import cv2

    buf = np.frombuffer(data, dtype=np.uint8) if not isinstance(data, np.ndarray) else data
    img = cv2.imdecode(buf, cv2.IMREAD_COLOR_RGB)
    if img is None:
        raise ValueError("not a decodable JPEG")
    return img


class _Stream:
    def __init__(self, reader: "EpisodeReader", group_path: str):
        self._reader = reader
        self.group_path = group_path

    def _ds(self, name: str) -> h5py.Dataset:
        return self._reader._dataset(f"{self.group_path}/{name}")

    def _fail(self, field: str, problem: str) -> EpisodeFormatError:
        return EpisodeFormatError(self._reader.path, f"{self.group_path}/{field}", problem)


class AudioStream(_Stream):
    """One microphone. Samples are int16 ``(samples, channels)``; times come from the block table."""

    def __init__(self, reader, name):
        super().__init__(reader, f"audio/{name}")
        self.name = name
        attrs = reader._attrs(self.group_path)
        try:
            self.sample_rate = int(attrs[schema.SAMPLE_RATE])
            self.channels = int(attrs[schema.CHANNELS])
            self.device = json.loads(attrs.get(schema.DEVICE, "{}"))
        except Exception as exc:
            raise self._fail("attrs", f"missing or bad attribute: {exc}") from None
        self.blocks = reader._read_small(f"{self.group_path}/blocks")
        if self.blocks.dtype.names is None or set(schema.BLOCK_DTYPE.names) - set(self.blocks.dtype.names):
            raise self._fail("blocks", "capture-block table lacks fields " + ", ".join(schema.BLOCK_DTYPE.names))
        # Contiguous int64 columns for the per-sample scalar lookups of views (field views of a
        # structured array make every searchsorted copy).
        self._block_time = np.ascontiguousarray(self.blocks["host_time_ns"], dtype=np.int64)
        self._block_first = np.ascontiguousarray(self.blocks["first_sample"], dtype=np.int64)
        self._block_n = np.ascontiguousarray(self.blocks["n_samples"], dtype=np.int64)
        pcm = self._ds("pcm")
        if pcm.dtype != np.int16 or pcm.ndim != 2:
            raise self._fail("pcm", f"expected int16 (samples, channels), found {pcm.dtype} {pcm.shape}")
        self.n_samples = int(pcm.shape[0])

    @property
    def duration_s(self) -> float:
        return self.n_samples / self.sample_rate

    @property
    def gaps(self) -> np.ndarray:
        """Rows of the block table flagged as overflow or gap."""
        return self.blocks[(self.blocks["flags"] & (schema.BLOCK_OVERFLOW | schema.BLOCK_GAP)) != 0]

    def read(self, start: int = 0, stop: int | None = None) -> np.ndarray:
        """Samples ``[start, stop)`` as int16 ``(n, channels)``; out-of-range parts are zero-padded."""
        stop = self.n_samples if stop is None else stop
        n = max(0, stop - start)
        lo, hi = max(0, start), min(self.n_samples, stop)
        if lo == start and hi == stop:
            return self._reader._read_slice(f"{self.group_path}/pcm", lo, hi)
        out = np.zeros((n, self.channels), dtype=np.int16)
        if hi > lo:
            out[lo - start: hi - start] = self._reader._read_slice(f"{self.group_path}/pcm", lo, hi)
        return out

    def time_of(self, index) -> np.ndarray:
        """Host time (int64 ns) of sample index/indices."""
        return schema.sample_times_ns(self.blocks, self.sample_rate, index)

    def index_at(self, t_ns) -> np.ndarray:
        """Number of samples strictly before ``t_ns`` = index of the first sample at or after it."""
        if np.ndim(t_ns) == 0:
            return np.int64(self._index_at_scalar(int(t_ns)))
        return schema.samples_before_ns(self.blocks, self.sample_rate, t_ns)

    def _index_at_scalar(self, t: int) -> int:
        # schema.samples_before_ns for one time, in Python integers (exact; what views call per sample).
        b = int(np.searchsorted(self._block_time, t, side="left")) - 1
        if b < 0:
            return 0
        count = -((-(t - int(self._block_time[b])) * self.sample_rate) // 1_000_000_000)
        return int(self._block_first[b]) + min(max(count, 0), int(self._block_n[b]))

    def slice_time(self, t0_ns: int, t1_ns: int) -> np.ndarray:
        """Every sample with ``t0_ns <= time < t1_ns``, exact to the sample."""
        return self.read(int(self.index_at(t0_ns)), int(self.index_at(t1_ns)))

    def window_ending_at(self, t_ns: int, n_samples: int) -> np.ndarray:
        """The ``n_samples`` samples just before ``t_ns`` (causal), zero-padded before the start."""
        end = int(self.index_at(t_ns))
        return self.read(end - n_samples, end)


class CameraStream(_Stream):
    """One camera: ``frame(i)`` decodes to RGB uint8 (H, W, 3); ``time_ns`` per frame."""

    def __init__(self, reader, name):
        super().__init__(reader, f"cameras/{name}")
        self.name = name
        attrs = reader._attrs(self.group_path)
        try:
            self.encoding = str(attrs[schema.ENCODING])
            self.width = int(attrs[schema.WIDTH])
            self.height = int(attrs[schema.HEIGHT])
            self.fps = float(attrs[schema.FPS])
        except Exception as exc:
            raise self._fail("attrs", f"missing or bad attribute: {exc}") from None
        if self.encoding not in schema.CAMERA_ENCODINGS:
            raise self._fail(f"attrs/{schema.ENCODING}", f"unknown encoding {self.encoding!r}")
        self.time_ns = reader._read_small(f"{self.group_path}/time_ns")
        n_frames = self._ds("frames").shape[0]
        if n_frames != len(self.time_ns):
            raise self._fail("time_ns", f"{len(self.time_ns)} times for {n_frames} frames")
        if self.encoding == "jpeg":
            reader._check_heap_ids(f"{self.group_path}/frames")
        # Per-frame CRC-32 (schema 1.2); None = not verified (verify=False, or an older file).
        self._crc = reader._item_checksums(f"{self.group_path}/{checksums.CRC_NAME}", n_frames)

    def __len__(self) -> int:
        return len(self.time_ns)

    def frame_bytes(self, i: int) -> bytes:
        """The stored JPEG bytes of frame ``i`` (JPEG cameras only)."""
        if self.encoding != "jpeg":
            raise self._fail("frames", "raw camera has no JPEG bytes")
        return self._stored(i).tobytes()

    def _stored(self, i: int) -> np.ndarray:
        """The stored item ``i`` of ``frames``, checked against its CRC-32 when the reader verifies."""
        data = self._reader._read_item(f"{self.group_path}/frames", i)
        if self._crc is not None and checksums.crc32(data) != int(self._crc[i]):
            raise self._fail(f"frames[{int(i) % len(self)}]", "checksum mismatch: the frame's stored bytes are damaged")
        return data

    def frame(self, i: int) -> np.ndarray:
        """Frame ``i`` as RGB uint8 (H, W, 3)."""
        if not -len(self) <= i < len(self):
            raise IndexError(f"{self._reader.path}: {self.group_path}: frame {i} of {len(self)}")
        data = self._stored(i)
        if self.encoding == "raw":
            return data
        try:
            return decode_jpeg(data)
        except ValueError:
            raise self._fail(f"frames[{i}]", "JPEG data does not decode") from None

    def index_at(self, t_ns) -> np.ndarray:
        """Index of the latest frame captured at or before ``t_ns`` (-1 when there is none)."""
        return np.searchsorted(self.time_ns, t_ns, side="right") - 1


class RobotStream(_Stream):
    """Joint streams: ``state`` and ``action`` float32 (frames, joints), ``time_ns`` per frame."""

    def __init__(self, reader):
        super().__init__(reader, "robot")
        attrs = reader._attrs("robot")
        try:
            self.joint_names = json.loads(attrs[schema.JOINT_NAMES])
            self.action_names = json.loads(attrs.get(schema.ACTION_NAMES, attrs[schema.JOINT_NAMES]))
            self.state_units = str(attrs[schema.STATE_UNITS])
            self.action_units = str(attrs[schema.ACTION_UNITS])
        except Exception as exc:
            raise self._fail("attrs", f"missing or bad attribute: {exc}") from None
        self.time_ns = reader._read_small("robot/time_ns")
        for key in ("state", "action"):
            ds = self._ds(key)
            if ds.dtype != np.float32 or ds.ndim != 2:
                raise self._fail(key, f"expected float32 (frames, joints), found {ds.dtype} {ds.shape}")
            if ds.shape[0] != len(self.time_ns):
                raise self._fail(key, f"{ds.shape[0]} rows for {len(self.time_ns)} times")

    def __len__(self) -> int:
        return len(self.time_ns)

    def state(self, start: int = 0, stop: int | None = None) -> np.ndarray:
        return self._reader._read_slice("robot/state", start, len(self) if stop is None else stop)

    def action(self, start: int = 0, stop: int | None = None) -> np.ndarray:
        return self._reader._read_slice("robot/action", start, len(self) if stop is None else stop)

    def index_at(self, t_ns) -> np.ndarray:
        """Index of the latest control frame at or before ``t_ns`` (-1 when there is none)."""
        return np.searchsorted(self.time_ns, t_ns, side="right") - 1
