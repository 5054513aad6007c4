"""The views' episode interface: what ``AudioWindows`` and ``PolicyFrames`` read from an episode.

Two classes provide it: ``miccheck_data.reader.EpisodeReader`` (an episode file) and
``miccheck_data.hub.episodes.HubEpisode`` (a row of a Hugging Face ``datasets`` copy). Neither imports
this module; they satisfy it structurally, and ``tests/data/test_views.py`` checks both with ``isinstance``
and by reading each through a view. A new episode source (a simulator, a remote store) that provides
these members can be handed to the views as a list.

Times are int64 nanoseconds on the episode's one host clock; audio samples are int16.
"""
from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["AudioSource", "CameraSource", "EpisodeSource", "RobotSource"]


@runtime_checkable
class AudioSource(Protocol):
    """One microphone: ``n_samples`` int16 samples of ``channels`` channels at ``sample_rate`` Hz, with exact
    sample <-> time conversions (from the capture-block table)."""

    name: str
    sample_rate: int
    channels: int
    n_samples: int

    def read(self, start: int = 0, stop: int | None = None) -> np.ndarray:
        """Samples ``[start, stop)``, int16 ``(n, channels)``, zero-padded outside the stream."""

    def time_of(self, index) -> np.ndarray:
        """Host time (int64 ns) of sample index/indices."""

    def index_at(self, t_ns) -> np.ndarray:
        """Number of samples strictly before ``t_ns``."""

    def slice_time(self, t0_ns: int, t1_ns: int) -> np.ndarray:
        """Every sample with ``t0_ns <= time < t1_ns``, int16 ``(n, channels)``."""

    def window_ending_at(self, t_ns: int, n_samples: int) -> np.ndarray:
        """The ``n_samples`` samples just before ``t_ns``, int16 ``(n_samples, channels)``."""


@runtime_checkable
class CameraSource(Protocol):
    """One camera: ``time_ns`` int64 ``(frames,)``; ``frame(i)`` RGB uint8 ``(height, width, 3)``."""

    name: str
    width: int
    height: int
    time_ns: np.ndarray

    def __len__(self) -> int: ...

    def frame(self, i: int) -> np.ndarray: ...

    def index_at(self, t_ns) -> np.ndarray:
        """Index of the latest frame at or before ``t_ns`` (-1: none)."""


@runtime_checkable
class RobotSource(Protocol):
    """Joint streams: ``state()`` float32 ``(frames, joints)``, ``action()`` float32 ``(frames, action_dims)``,
    ``time_ns`` int64 ``(frames,)``."""

    time_ns: np.ndarray
    joint_names: list
    action_names: list

    def __len__(self) -> int: ...

    def state(self, start: int = 0, stop: int | None = None) -> np.ndarray: ...

    def action(self, start: int = 0, stop: int | None = None) -> np.ndarray: ...

    def index_at(self, t_ns) -> np.ndarray: ...


@runtime_checkable
class EpisodeSource(Protocol):
    """One episode as the views read it.

    ``labels`` maps label keys to values (``object``, ``interaction``, ``condition``, ...); ``path`` names
    the episode in error messages; ``events(kind)`` returns objects with ``time_ns``, ``kind`` and ``data``
    (``AudioWindows`` uses ``contact_on``/``contact_off``). ``audio(None)`` / ``camera(None)`` give the first
    stream. ``robot`` exists when ``has_robot``.

    Before Python 3.12, ``isinstance(ep, EpisodeSource)`` reads every member, the ``robot`` property
    included, which raises ``EpisodeFormatError`` for an episode without a robot stream.
    """

    episode_id: str
    path: object
    labels: dict
    control_rate_hz: float
    audio_names: list
    camera_names: list
    has_robot: bool

    def audio(self, name: str | None = None) -> AudioSource: ...

    def camera(self, name: str | None = None) -> CameraSource: ...

    @property
    def robot(self) -> RobotSource: ...

    def events(self, kind: str | None = None) -> list: ...
