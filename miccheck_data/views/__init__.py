"""Torch Dataset views over MicCheck datasets: what the models consume.

The views read episodes through one declared interface (``episode.EpisodeSource``), which the episode
reader and the Hub adapters (``miccheck_data.hub.episodes``) both satisfy. The views stand above the
Hub adapters: they import them, never the other way round.
"""
from .audio_windows import AudioWindows, Split
from .episode import AudioSource, CameraSource, EpisodeSource, RobotSource
from .in_memory import InMemoryFrames
from .policy_frames import PolicyFrames
from .streaming import StreamingAudioWindows, stream_audio_windows

__all__ = ["AudioSource", "AudioWindows", "CameraSource", "EpisodeSource", "InMemoryFrames", "PolicyFrames",
           "RobotSource", "Split", "StreamingAudioWindows", "stream_audio_windows"]
