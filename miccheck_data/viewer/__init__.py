"""``miccheck view``: self-contained HTML pages of episodes and datasets (camera frames, waveform, log-Mel
spectrogram, joints and events on one timeline, audio playback) and the dataset card's spectrogram preview.

``episode_page`` / ``dataset_page`` return HTML text; ``write_view`` writes the page(s) for a file or folder.
"""
from .episode_data import Budget, episode_data
from .episode_page import episode_page
from .pages import dataset_page, write_view

__all__ = ["Budget", "episode_data", "episode_page", "dataset_page", "write_view"]
