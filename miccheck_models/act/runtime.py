"""Turn raw observations (camera RGB, joint state, recent pin-mic samples) into what ACT consumes,
with exactly the feature settings and statistics the policy was trained with.

The same encoder serves the simulator's closed-loop evaluation and a rollout on the robot.
"""
from __future__ import annotations

import numpy as np
import torch

from miccheck_data.features import LogMel, LogMelConfig, mono_float
from miccheck_data.views.policy_frames import joint_velocity

AUDIO_WINDOW_S = 0.2  # paper: 0.2 s audio frames


def normalize_audio(x: torch.Tensor, mean: torch.Tensor, std: torch.Tensor) -> torch.Tensor:
    """Per-Mel-bin standardisation of log-Mel (..., n_mels, frames)."""
    return (x - mean[:, None]) / (std[:, None] + 1e-6)


class ObservationEncoder:
    """Raw observation -> ACTPolicy observation dict (unbatched numpy).

    ``encode(image_rgb_by_camera: dict[str, (H, W, 3) uint8], state: (joints,), audio: int16 (samples, ch))``
    where ``audio`` holds at least the last ``audio_window_s`` seconds, newest last.
    """

    def __init__(self, policy):
        self.config = policy.config
        fc = policy.feature_config
        self.cameras = fc.get("cameras", [k.split(".")[-1] for k in self.config.image_keys])
        self.image_size = tuple(fc.get("image_size", self.config.image_size))
        self.use_audio = self.config.use_audio
        self.state_velocity = bool(fc.get("state_velocity", False))
        self.control_rate_hz = float(fc.get("control_rate_hz", 50.0))
        self._previous_state = None
        if self.use_audio:
            cfg = LogMelConfig(**fc["logmel"])
            self.sample_rate = cfg.input_sample_rate or cfg.sample_rate
            self.n_samples = int(round(fc.get("audio_window_s", AUDIO_WINDOW_S) * self.sample_rate))
            self.logmel = LogMel(cfg)
            self.mean = torch.tensor(fc["audio_mean"])
            self.std = torch.tensor(fc["audio_std"])

    def audio_features(self, audio: np.ndarray) -> np.ndarray:
        """int16 (samples, channels), newest last -> normalised log-Mel float32 (1, n_mels, frames)."""
        x = np.asarray(audio)
        if x.ndim == 1:
            x = x[:, None]
        window = np.zeros((self.n_samples, x.shape[1]), np.int16)
        take = x[-self.n_samples:]
        window[self.n_samples - len(take):] = take
        with torch.no_grad():
            return normalize_audio(self.logmel(mono_float(torch.from_numpy(window.T))), self.mean, self.std).numpy()

    def reset(self) -> None:
        """Start of an episode: the next state has no predecessor (velocity zero, as in training)."""
        self._previous_state = None

    def encode(self, images: dict, state: np.ndarray, audio: np.ndarray | None = None) -> dict:
        """Call once per control step (with ``state_velocity`` the velocity is the difference to the
        previous call's state times the control rate)."""
        import cv2

        state = np.asarray(state, np.float32)
        if self.state_velocity:
            previous = state if self._previous_state is None else self._previous_state
            self._previous_state = state.copy()
            state = np.concatenate([state, joint_velocity(np.stack([previous, state]), self.control_rate_hz)[1]])
        obs = {"observation.state": state}
        for cam in self.cameras:
            img = images[cam]
            if img.shape[:2] != self.image_size:
                img = cv2.resize(img, (self.image_size[1], self.image_size[0]), interpolation=cv2.INTER_AREA)
            obs[f"observation.images.{cam}"] = np.ascontiguousarray(img.transpose(2, 0, 1))
        if self.use_audio:
            if audio is None:
                raise ValueError("this policy was trained with audio: pass the recent microphone samples")
            obs["observation.audio"] = self.audio_features(audio)
        return obs
