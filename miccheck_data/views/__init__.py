"""Torch Dataset views over MicCheck datasets: what the models consume."""
from .audio_windows import AudioWindows, Split
from .in_memory import InMemoryFrames
from .policy_frames import PolicyFrames

__all__ = ["AudioWindows", "InMemoryFrames", "PolicyFrames", "Split"]
