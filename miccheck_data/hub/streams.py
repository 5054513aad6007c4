"""The streams of a Hub episode: the ``AudioSource``, ``CameraSource`` and ``RobotSource`` interfaces of
``miccheck_data.views.episode`` over decoded samples, stored image bytes and joint rows of a ``datasets`` copy.
Each takes a loader (``loaders.py``) that reads its data on first use.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .. import schema
from ..errors import EpisodeFormatError
from ..reader import decode_jpeg

if TYPE_CHECKING:
    from .episodes import HubEpisode

__all__ = ["HubAudioStream", "HubCameraStream", "HubRobotStream"]


class HubAudioStream:
    """One microphone: the ``AudioStream`` interface over decoded samples and a block table or frame index."""

    def __init__(self, episode: "HubEpisode", name: str, sample_rate: int, channels: int, n_samples: int,
                 loader, *, blocks: np.ndarray | None = None, frame_times=None, frame_samples=None, device=None):
        self._episode = episode
        self.name = name
        self.sample_rate = int(sample_rate)
        self.channels = int(channels)
        self.n_samples = int(n_samples)
        self.device = device or {}
        self._loader = loader
        self._pcm = None
        self._blocks = blocks
        self._ft = None if frame_times is None else np.asarray(frame_times, np.int64)
        self._fs = None if frame_samples is None else np.asarray(frame_samples, np.int64)

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_pcm"] = None  # decoded again in each worker
        return state

    def _samples(self) -> np.ndarray:
        if self._pcm is None:
            pcm = self._loader()
            if pcm.shape != (self.n_samples, self.channels):
                raise EpisodeFormatError(self._episode.path, f"audio/{self.name}",
                                         f"decoded {pcm.shape}, expected ({self.n_samples}, {self.channels})")
            self._pcm = pcm
        return self._pcm

    @property
    def blocks(self) -> np.ndarray:
        if self._blocks is not None:
            return self._blocks
        # Frames-only copy: one pseudo-block per control frame (plus the samples before the first).
        starts = np.concatenate([[0], self._fs]) if len(self._fs) and self._fs[0] > 0 else self._fs
        starts = np.unique(starts)
        out = np.zeros(len(starts), dtype=schema.BLOCK_DTYPE)
        out["first_sample"] = starts
        out["host_time_ns"] = self.time_of(starts)
        out["n_samples"] = np.diff(np.append(starts, self.n_samples))
        return out

    @property
    def duration_s(self) -> float:
        return self.n_samples / self.sample_rate

    @property
    def gaps(self) -> np.ndarray:
        b = self.blocks
        return b[(b["flags"] & (schema.BLOCK_OVERFLOW | schema.BLOCK_GAP)) != 0]

    def read(self, start: int = 0, stop: int | None = None) -> np.ndarray:
        stop = self.n_samples if stop is None else stop
        n = max(0, stop - start)
        lo, hi = max(0, start), min(self.n_samples, stop)
        pcm = self._samples()
        if lo == start and hi == stop:
            return pcm[lo:hi].copy()
        out = np.zeros((n, self.channels), dtype=np.int16)
        if hi > lo:
            out[lo - start: hi - start] = pcm[lo:hi]
        return out

    def time_of(self, index) -> np.ndarray:
        if self._blocks is not None:
            return schema.sample_times_ns(self._blocks, self.sample_rate, index)
        i = np.asarray(index, dtype=np.int64)
        g = np.searchsorted(self._fs, i, side="right") - 1
        gc = np.clip(g, 0, len(self._fs) - 1)
        offset = i - self._fs[gc]
        after = self._ft[gc] + (offset * 1_000_000_000) // self.sample_rate
        before = self._ft[0] - ((-offset) * 1_000_000_000 + self.sample_rate - 1) // self.sample_rate
        return np.where(g < 0, before, after)

    def index_at(self, t_ns) -> np.ndarray:
        if self._blocks is not None:
            return schema.samples_before_ns(self._blocks, self.sample_rate, t_ns)
        t = np.asarray(t_ns, dtype=np.int64)
        sr = self.sample_rate
        f = np.searchsorted(self._ft, t, side="right") - 1
        fc = np.clip(f, 0, len(self._ft) - 1)
        nxt = np.append(self._fs[1:], self.n_samples)[fc]
        dt = t - self._ft[fc]
        inside = np.clip(self._fs[fc] + (-((-dt * sr) // 1_000_000_000)), self._fs[fc], nxt)
        before = np.clip(self._fs[0] - ((self._ft[0] - t) * sr) // 1_000_000_000, 0, self._fs[0])
        return np.where(f < 0, before, inside)

    def slice_time(self, t0_ns: int, t1_ns: int) -> np.ndarray:
        return self.read(int(self.index_at(t0_ns)), int(self.index_at(t1_ns)))

    def window_ending_at(self, t_ns: int, n_samples: int) -> np.ndarray:
        end = int(self.index_at(t_ns))
        return self.read(end - n_samples, end)


class HubCameraStream:
    """One camera: ``time_ns`` per frame, ``frame(i)`` decoded to RGB uint8 like ``CameraStream``."""

    def __init__(self, episode: "HubEpisode", name: str, time_ns: np.ndarray, payload, *, width=None, height=None,
                 fps=0.0, encoding="jpeg"):
        self._episode = episode
        self.name = name
        self.time_ns = np.asarray(time_ns, np.int64)
        self._payload = payload  # i -> stored bytes
        self.fps = float(fps or 0.0)
        self.encoding = encoding
        if (width is None or height is None) and len(self.time_ns):
            h, w = self.frame(0).shape[:2]
            width, height = w, h
        self.width, self.height = int(width or 0), int(height or 0)

    def __len__(self) -> int:
        return len(self.time_ns)

    def frame_bytes(self, i: int) -> bytes:
        if self.encoding != "jpeg":
            raise EpisodeFormatError(self._episode.path, f"cameras/{self.name}/frames", "raw camera has no JPEG bytes")
        return self._payload(i)

    def frame(self, i: int) -> np.ndarray:
        if not -len(self) <= i < len(self):
            raise IndexError(f"{self._episode.path}: cameras/{self.name}: frame {i} of {len(self)}")
        try:
            return decode_jpeg(self._payload(i % len(self)))  # OpenCV decodes the PNG of raw cameras too
        except ValueError:
            raise EpisodeFormatError(self._episode.path, f"cameras/{self.name}/frames[{i}]",
                                     "image data does not decode") from None

    def index_at(self, t_ns) -> np.ndarray:
        return np.searchsorted(self.time_ns, t_ns, side="right") - 1


class HubRobotStream:
    def __init__(self, time_ns, state, action, *, joint_names=(), action_names=(), state_units="", action_units=""):
        self.time_ns = np.asarray(time_ns, np.int64)
        self._state = np.asarray(state, np.float32)
        self._action = np.asarray(action, np.float32)
        self.joint_names = list(joint_names)
        self.action_names = list(action_names or joint_names)
        self.state_units, self.action_units = state_units, action_units

    def __len__(self) -> int:
        return len(self.time_ns)

    def state(self, start: int = 0, stop: int | None = None) -> np.ndarray:
        return self._state[start: len(self) if stop is None else stop].copy()

    def action(self, start: int = 0, stop: int | None = None) -> np.ndarray:
        return self._action[start: len(self) if stop is None else stop].copy()

    def index_at(self, t_ns) -> np.ndarray:
        return np.searchsorted(self.time_ns, t_ns, side="right") - 1
