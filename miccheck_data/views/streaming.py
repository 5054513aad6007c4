"""Audio windows from a streaming Hub copy, one episode at a time.

``load_dataset(folder, "episodes", streaming=True)`` has no random access, so ``AudioWindows`` cannot index
it. ``stream_audio_windows`` reads one row (one episode) at a time through the Hub adapter
(``miccheck_data.hub.episodes.iter_hub_episodes``) and cuts and labels its windows exactly as
``AudioWindows`` does; ``StreamingAudioWindows`` is the same as a torch ``IterableDataset``::

    stream = load_dataset(folder, "episodes", split="train", streaming=True)
    for x, y in stream_audio_windows(stream, window=WindowSpec(1.0)):   # int16 (channels, samples), 'glass_cup'
        ...

The views stand above the Hub adapters: this module imports ``miccheck_data.hub``, never the other way.
"""
from __future__ import annotations

from torch.utils.data import IterableDataset

from ..hub.episodes import iter_hub_episodes
from ..windowing import WindowSpec
from .audio_windows import BLANK, AudioWindows

__all__ = ["stream_audio_windows", "StreamingAudioWindows"]


def stream_audio_windows(source, *, window: WindowSpec | None = None, label_key: str = "object",
                         classes: list[str] | None = None, sample_rate: int | None = None, mic: str | None = None,
                         clip: bool = False, min_contact_s: float = 0.05, blank_label: str = BLANK,
                         where: dict | None = None, split: str | None = None):
    """Yield ``(waveform int16 (channels, samples), label)`` windows from the ``episodes`` config, one episode
    at a time, exactly as ``AudioWindows`` cuts and labels them (contact events -> ``blank``).

    ``source`` is ``load_dataset(folder, "episodes", streaming=True)`` (or any iterable of its rows). With
    ``classes`` the label is that list's index (like ``AudioWindows``), without it the label name.
    ``sample_rate`` resamples every episode to one rate (default: each episode's own).
    """
    window = window or WindowSpec(1.0)
    for ep in iter_hub_episodes(source, where, split):
        if not ep.audio_names:
            continue
        view = AudioWindows([ep], window=window, label_key=label_key, sample_rate=sample_rate, mic=mic,
                            classes=classes, clip=clip, min_contact_s=min_contact_s, blank_label=blank_label)
        for i in range(len(view)):
            x, y = view[i]
            yield x, (y if classes is not None else view.classes[y])


class StreamingAudioWindows(IterableDataset):
    """A torch ``IterableDataset`` over ``stream_audio_windows`` (``datasets`` shards files across DataLoader
    workers itself when the source is a streaming ``datasets`` object)."""

    def __init__(self, source, **kwargs):
        super().__init__()
        self.source = source
        self.kwargs = kwargs

    def __iter__(self):
        return stream_audio_windows(self.source, **self.kwargs)
