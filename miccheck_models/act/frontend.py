"""The dataset side of ACT's front end: the ``PolicyFrames`` view an ``ACTConfig`` declares.

LeRobot's idea that the policy config tells the dataset what to load (``action_delta_indices``):
``policy_frames(source, config)`` reads the config's cameras at its image size, the state (with
velocities if declared), the causal audio window of ``audio_window_s`` with ``audio_features`` and the
action chunk of ``action_delta_indices``. ``config_for_dataset`` fills the fields that only a dataset
knows (cameras, native image size, state/action sizes, control rate, the recording's audio rate).
"""
from __future__ import annotations

import dataclasses

from miccheck_data.errors import DatasetError
from miccheck_data.features import LogMelConfig
from miccheck_data.views import PolicyFrames
from miccheck_data.windowing import WindowSpec

from .config import ACTConfig


def _chunk_size(config: ACTConfig) -> int:
    indices = config.action_delta_indices
    if indices != list(range(len(indices))):
        raise ValueError("PolicyFrames reads chunks of consecutive actions starting at the observation's frame")
    return len(indices)


def policy_frames(source, config: ACTConfig, **view_kw) -> PolicyFrames:
    """The training view ``config`` declares, over ``source`` (a dataset folder, ``Dataset``, episode
    files or a Hub copy; ``view_kw``: ``where``, ``split``, ``mic``). A dataset that does not match the
    declaration (another control or audio rate, a missing camera) is a ``DatasetError``."""
    view = PolicyFrames(source, cameras=list(config.camera_names), chunk_size=_chunk_size(config),
                        audio="logmel" if config.use_audio else None,
                        audio_window=WindowSpec(config.audio_window_s, align="causal"),
                        audio_features=config.audio_features if config.use_audio else None,
                        image_size=tuple(config.image_size), state_velocity=config.state_velocity, **view_kw)
    if abs(view.control_rate_hz - config.control_rate_hz) > 1e-6:
        raise DatasetError(None, "robot", f"control rate {view.control_rate_hz} Hz; the policy declares "
                                          f"{config.control_rate_hz} Hz")
    if config.use_audio and view.sample_rate != config.audio_sample_rate:
        raise DatasetError(None, "audio", f"{view.sample_rate} Hz; the policy declares {config.audio_sample_rate} Hz")
    return view


def config_for_dataset(source, declared: ACTConfig, *, cameras: list[str] | None = None,
                       image_size: tuple[int, int] | None = None, audio_features: LogMelConfig | None = None,
                       **view_kw) -> ACTConfig:
    """``declared`` with the dataset's facts: ``cameras`` (default: every camera of the first episode),
    ``image_size`` (default: the cameras' own), state and action sizes, control rate, and the log-Mel
    settings (default: ``LogMelConfig.policy`` at the recording's rate; given ones resample from it)."""
    probe = PolicyFrames(source, cameras=cameras, chunk_size=1, audio=None, image_size=image_size,
                         state_velocity=declared.state_velocity, **view_kw)
    kw = dict(camera_names=tuple(probe.cameras), image_size=tuple(probe.image_shape()), state_dim=probe.state_dim,
              action_dim=probe.action_dim, control_rate_hz=float(probe.control_rate_hz))
    if declared.use_audio:
        rate = probe.episodes[0].audio(view_kw.get("mic")).sample_rate
        cfg = audio_features or LogMelConfig.policy(sample_rate=rate)
        if cfg.sample_rate != rate and cfg.input_sample_rate is None:
            cfg = dataclasses.replace(cfg, input_sample_rate=rate)
        kw["audio_features"] = cfg
    return dataclasses.replace(declared, **kw)
