"""Turn raw observations (camera RGB, joint state, recent pin-mic samples) into what ACT consumes,
exactly as the policy's config declares its front end (``ACTConfig``: cameras, image size, state
velocities at the control rate, audio window and log-Mel settings). Nothing here has a default of its
own; normalisation is the policy's (``ACTPolicy.normalizer``).

The same encoder serves the simulator's closed-loop evaluation and a rollout on the robot.
"""
from __future__ import annotations

import numpy as np
import torch

from miccheck_data.features import LogMel, mono_float
from miccheck_data.views.policy_frames import joint_velocity


class ObservationEncoder:
    """Raw observation -> ACTPolicy observation dict (unbatched numpy).

    ``encode(image_rgb_by_camera: dict[str, (H, W, 3) uint8], state: (joints,), audio: int16 (samples, ch))``
    where ``audio`` holds at least the last ``config.audio_window_s`` seconds at ``sample_rate``, newest last.
    """

    def __init__(self, policy):
        self.config = config = policy.config
        self.cameras = list(config.camera_names)
        self.image_size = tuple(config.image_size)
        self.use_audio = config.use_audio
        self.state_velocity = config.state_velocity
        self.control_rate_hz = config.control_rate_hz
        self._previous_state = None
        self.sample_rate = config.audio_sample_rate  # of the microphone samples passed to encode
        self.n_samples = config.audio_window_samples
        if self.use_audio:
            self.logmel = LogMel(config.audio_features)

    def audio_features(self, audio: np.ndarray) -> np.ndarray:
        """int16 (samples, channels), newest last -> log-Mel float32 (1, n_mels, frames), in dB (the policy
        normalises it). Fewer samples than the window are zero-padded at the start (an episode's first
        steps, as in training)."""
        x = np.asarray(audio)
        if x.ndim == 1:
            x = x[:, None]
        window = np.zeros((self.n_samples, x.shape[1]), np.int16)
        take = x[-self.n_samples:]
        window[self.n_samples - len(take):] = take
        with torch.no_grad():
            return self.logmel(mono_float(torch.from_numpy(window.T))).numpy()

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
