"""The dataset card's spectrogram preview: log-Mel spectrograms of a few episodes in one PNG, written next
to the card (``spectrogram_preview.png``) and shown in it.

Episodes are picked one per distinct label set first (in manifest order), at most ``MAX_PANELS``; each
panel is the first microphone's first ``MAX_SECONDS`` seconds. The PNG carries no timestamp, so the same
dataset gives the same bytes (``publish`` relies on a deterministic export).
"""
from __future__ import annotations

import json

from ..reader import EpisodeReader
from ..text import printable
from .spectrogram import PREVIEW_NAME, log_mel_db, preview_figure_png

__all__ = ["preview_png", "PREVIEW_NAME", "MAX_PANELS", "MAX_SECONDS"]

MAX_PANELS = 3
MAX_SECONDS = 20.0


def _title(ep: EpisodeReader) -> str:
    labels = ", ".join(f"{k}={v}" for k, v in sorted(ep.labels.items()) if v != "")
    return printable(f"{ep.episode_id}: {labels}" if labels else ep.episode_id)


def preview_png(readers: list[EpisodeReader]) -> bytes | None:
    """PNG bytes of the preview for open episodes (None when none has audio)."""
    with_audio = [ep for ep in readers if ep.audio_names and ep.audio().n_samples]
    picked, seen = [], set()
    for ep in with_audio:
        key = json.dumps(ep.labels, sort_keys=True)
        if key not in seen:
            seen.add(key)
            picked.append(ep)
    picked += [ep for ep in with_audio if ep not in picked]
    panels = []
    for ep in picked[:MAX_PANELS]:
        a = ep.audio()
        db, hop = log_mel_db(a.read(0, min(a.n_samples, int(MAX_SECONDS * a.sample_rate))), a.sample_rate)
        panels.append((_title(ep), db, hop, a.sample_rate))
    return preview_figure_png(panels) if panels else None
