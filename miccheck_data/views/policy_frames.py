"""PolicyFrames: one sample per control frame, for ACT-style imitation learning.

Sample ``i`` is control frame ``f`` of some episode, at time ``t = robot.time_ns[f]``:

=============================  =====================================  ==========================================
key                            value                                  notes
=============================  =====================================  ==========================================
``observation.images.<cam>``   uint8 (3, H, W)                        latest capture at or before ``t``
``observation.state``          float32 (joints,)                      state at frame ``f`` (+ velocities, below)
``observation.audio``          float32 (1, n_mels, frames)            log-Mel (dB) of the window ending at ``t``
``observation.audio_raw``      int16 (channels, samples)              instead, with ``audio="raw"``
``action``                     float32 (chunk, action_dims)           actions ``f .. f + chunk - 1``, zero-padded
``action_is_pad``              bool (chunk,)                          True where the chunk ran past the episode
``episode_index``, ``frame_index``, ``timestamp_ns``                  int64 bookkeeping
=============================  =====================================  ==========================================

``state_velocity=True`` appends the joint velocities (backward difference times
the control rate, units per second) to ``observation.state``: one frame of
positions cannot tell which way an oscillation (a shake) is going.

Control frames before every named camera has delivered a frame are skipped
(there is no image yet that would not come from the future). Files are opened
lazily per process, so DataLoader workers work; joint streams and time tables
are small and read once when the index is built.

Example::

    view = PolicyFrames("data/sorting", cameras=["front"], chunk_size=100)
    stats = view.stats()                 # mean/std for observation.state, action, observation.audio
    loader = DataLoader(view, batch_size=32, shuffle=True, num_workers=2)
"""
from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import Dataset as TorchDataset

from ..errors import DatasetError
from ..features import LogMel, LogMelConfig, mono_float
from ..windowing import WindowSpec
from ._source import resolve_episodes

AUDIO_MODES = ("logmel", "raw", None)


def joint_velocity(state: np.ndarray, control_rate_hz: float) -> np.ndarray:
    """Backward difference of joint positions (frames, joints) in units per second; zero at frame 0.
    The policy runtime computes the same from its last two states (``ObservationEncoder``)."""
    v = np.zeros_like(state, dtype=np.float32)
    v[1:] = (state[1:] - state[:-1]) * np.float32(control_rate_hz)
    return v


class PolicyFrames(TorchDataset):
    def __init__(self, source, *, cameras: list[str] | None = None, chunk_size: int = 100,
                 chunk: WindowSpec | None = None, audio: str | None = "logmel",
                 audio_window: WindowSpec = WindowSpec(0.2, align="causal"),
                 audio_features: LogMelConfig | None = None, mic: str | None = None,
                 image_size: tuple[int, int] | None = None, where: dict | None = None, split: str | None = None,
                 state_velocity: bool = False):
        if audio not in AUDIO_MODES:
            raise ValueError(f"audio must be one of {AUDIO_MODES}, got {audio!r}")
        self.episodes = resolve_episodes(source, where, split)
        first = self.episodes[0]
        self.cameras = list(cameras) if cameras is not None else list(first.camera_names)
        self.control_rate_hz = first.control_rate_hz
        self.chunk = chunk or WindowSpec.frames(chunk_size, self.control_rate_hz, align="forward", edge="pad")
        self.chunk_size = self.chunk.length(self.control_rate_hz)
        self.audio_mode = audio
        self.audio_window = audio_window
        self.mic = mic
        self.image_size = image_size
        self.state_velocity = state_velocity
        if audio is not None:
            self.sample_rate = first.audio(mic).sample_rate
            self.audio_samples = audio_window.length(self.sample_rate)
            cfg = audio_features or LogMelConfig.policy(sample_rate=self.sample_rate)
            if cfg.sample_rate != self.sample_rate and cfg.input_sample_rate is None:
                cfg = LogMelConfig(**{**cfg.to_dict(), "input_sample_rate": self.sample_rate})
            self.audio_features = cfg
            self._logmel = LogMel(cfg) if audio == "logmel" else None
        self._build_index()

    def _build_index(self) -> None:
        self._robot, self._cam_times = [], []
        ep_idx, frame_idx = [], []
        for e, ep in enumerate(self.episodes):
            if not ep.has_robot:
                raise DatasetError(ep.path, "robot", "PolicyFrames needs a robot stream")
            missing = [c for c in self.cameras if c not in ep.camera_names]
            if missing:
                raise DatasetError(ep.path, f"cameras/{missing[0]}", "camera missing from this episode")
            if self.audio_mode is not None:
                a = ep.audio(self.mic)
                if a.sample_rate != self.sample_rate:
                    raise DatasetError(ep.path, f"audio/{a.name}", f"{a.sample_rate} Hz; other episodes have {self.sample_rate} Hz")
            r = ep.robot
            times = r.time_ns
            state = r.state()
            if self.state_velocity:
                state = np.concatenate([state, joint_velocity(state, self.control_rate_hz)], axis=1)
            self._robot.append((times, state, r.action()))
            cams = [ep.camera(c).time_ns for c in self.cameras]
            self._cam_times.append(cams)
            first_ok = max([int(np.searchsorted(times, ct[0])) if len(ct) else len(times) for ct in cams] or [0])
            n = len(times) - first_ok
            ep_idx.append(np.full(n, e, dtype=np.int64))
            frame_idx.append(np.arange(first_ok, len(times), dtype=np.int64))
        self.episode_index = np.concatenate(ep_idx) if ep_idx else np.zeros(0, np.int64)
        self.frame_index = np.concatenate(frame_idx) if frame_idx else np.zeros(0, np.int64)
        if len(self.episode_index) == 0:
            raise DatasetError(None, "episodes", "no control frames with images in the selected episodes")

    def __len__(self) -> int:
        return len(self.frame_index)

    @property
    def state_dim(self) -> int:
        return self._robot[0][1].shape[1]

    @property
    def action_dim(self) -> int:
        return self._robot[0][2].shape[1]

    def image_shape(self) -> tuple[int, int]:
        if self.image_size is not None:
            return tuple(self.image_size)
        cam = self.episodes[0].camera(self.cameras[0])
        return cam.height, cam.width

    def __getitem__(self, i: int) -> dict:
        return self.__getitems__([i])[0]

    def __getitems__(self, indices) -> list[dict]:
        """Samples ``indices`` (the DataLoader calls this with a whole batch): the log-Mel of the batch's
        audio windows is one batched call, which costs a fraction of one call per sample."""
        samples = [self._sample(int(i)) for i in indices]
        if self.audio_mode == "logmel":
            raw = torch.stack([s.pop("observation.audio_raw") for s in samples])  # (n, channels, samples)
            with torch.no_grad():
                mel = self._logmel(mono_float(raw))  # (n, 1, mels, frames)
            for s, m in zip(samples, mel):
                s["observation.audio"] = m
        return samples

    def _sample(self, i: int) -> dict:
        e, f = int(self.episode_index[i]), int(self.frame_index[i])
        ep = self.episodes[e]
        times, state, action = self._robot[e]
        t = int(times[f])
        out = {"episode_index": e, "frame_index": f, "timestamp_ns": t,
               "observation.state": torch.from_numpy(state[f].copy())}
        for cam, ct in zip(self.cameras, self._cam_times[e]):
            k = int(np.searchsorted(ct, t, side="right")) - 1  # latest capture at or before t
            img = ep.camera(cam).frame(k)
            if self.image_size is not None and img.shape[:2] != tuple(self.image_size):
                import cv2

                img = cv2.resize(img, (self.image_size[1], self.image_size[0]), interpolation=cv2.INTER_AREA)
            # A CHW view of the decoded HWC frame: collating copies it into the batch anyway.
            out[f"observation.images.{cam}"] = torch.from_numpy(img).permute(2, 0, 1)
        start, stop, valid = self.chunk.bounds(f, self.control_rate_hz, len(times))
        chunk = np.zeros((self.chunk_size, action.shape[1]), dtype=np.float32)
        chunk[valid] = action[max(start, 0): min(stop, len(times))]
        out["action"] = torch.from_numpy(chunk)
        out["action_is_pad"] = torch.from_numpy(~valid)
        if self.audio_mode is not None:
            pcm = ep.audio(self.mic).window_ending_at(t, self.audio_samples)
            out["observation.audio_raw"] = torch.from_numpy(np.ascontiguousarray(pcm.T))
        return out

    def stats(self, *, audio_frames: int = 2000, seed: int = 0) -> dict:
        """Normalisation statistics of the selected episodes: mean/std/min/max for state and action,
        and per-Mel-bin mean/std of the audio features over ``audio_frames`` frames spread evenly."""
        states = np.concatenate([s for _, s, _ in self._robot]).astype(np.float64)
        actions = np.concatenate([a for _, _, a in self._robot]).astype(np.float64)
        out = {}
        for key, x in (("observation.state", states), ("action", actions)):
            out[key] = {"mean": x.mean(0).astype(np.float32), "std": x.std(0).astype(np.float32),
                        "min": x.min(0).astype(np.float32), "max": x.max(0).astype(np.float32)}
        if self.audio_mode == "logmel":
            picks = np.linspace(0, len(self) - 1, min(audio_frames, len(self))).astype(np.int64)
            feats = []
            for i in picks:
                e, f = int(self.episode_index[i]), int(self.frame_index[i])
                pcm = self.episodes[e].audio(self.mic).window_ending_at(int(self._robot[e][0][f]), self.audio_samples)
                feats.append(torch.from_numpy(np.ascontiguousarray(pcm.T)))
            with torch.no_grad():
                mel = self._logmel(mono_float(torch.stack(feats)))  # (n, 1, n_mels, frames)
            per_bin = mel.transpose(-2, -1).reshape(-1, mel.shape[-2]).double()
            out["observation.audio"] = {"mean": per_bin.mean(0).float().numpy(), "std": per_bin.std(0).float().numpy()}
        return out
