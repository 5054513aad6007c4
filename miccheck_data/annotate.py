"""``miccheck annotate contacts``: store detected contacts as automatic ``contact_on``/``contact_off``
events in finished episodes.

Each event's data marks it as automatic: ``{"source": "auto", "detector": "contacts", "version":
DETECTOR_VERSION}`` (the ``contact_on`` rows also carry the detector's ``params``). Re-running removes
the automatic contact events of earlier runs and writes the new ones; every other event (recorded
``contact_on``/``contact_off`` included) is kept byte for byte. The audio, frames and joints are never
written (``events_rewrite.replace_events``: a copy, then ``os.replace``). In a dataset (a dataset
folder, or one file of its ``episodes/``), each episode's manifest entry (size, SHA-256) is refreshed
right after its file is replaced; a run killed between
the two leaves one entry stale, which the next run (or ``Dataset.refresh_entries``) puts right.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable

from .contacts import DETECTOR_VERSION, ContactParams, detect_contacts
from .events_rewrite import replace_events
from .reader import EpisodeReader, Event

__all__ = ["AUTO_SOURCE", "is_auto_contact", "annotate_episode", "annotate_contacts"]

AUTO_SOURCE = "auto"
CONTACT_KINDS = ("contact_on", "contact_off")


def is_auto_contact(event: Event) -> bool:
    """True for a contact event written by the detector (``data["source"] == "auto"``)."""
    return event.kind in CONTACT_KINDS and event.data.get("source") == AUTO_SOURCE


def annotate_episode(path: str | Path, *, mic: str | None = None,
                     params: ContactParams = ContactParams()) -> dict:
    """Detect contacts in episode ``path``'s microphone ``mic`` (default: its only / first) and replace its
    automatic contact events. Returns ``{"path", "contacts", "removed"}``."""
    with EpisodeReader(path) as ep:
        audio = ep.audio(mic)
        pcm = audio.read()
        intervals = detect_contacts(pcm, audio.sample_rate, params)
        stop_t = int(audio.time_of(audio.n_samples - 1)) + 1 if audio.n_samples else 0
        times = [(int(audio.time_of(a)), int(audio.time_of(b)) if b < audio.n_samples else stop_t)
                 for a, b in intervals]
        mic_name = audio.name
    mark = {"source": AUTO_SOURCE, "detector": "contacts", "version": DETECTOR_VERSION, "mic": mic_name}
    add = []
    for t_on, t_off in times:
        add.append((t_on, "contact_on", {**mark, "params": params.to_json()}))
        add.append((t_off, "contact_off", dict(mark)))
    removed, _ = replace_events(path, keep=lambda e: not is_auto_contact(e), add=add)
    return {"path": str(path), "contacts": len(times), "removed": removed}


def annotate_contacts(target: str | Path, *, mic: str | None = None, params: ContactParams = ContactParams(),
                      on_episode: Callable[[dict], None] | None = None) -> list[dict]:
    """Annotate one episode file or every episode of a dataset folder (refreshing its manifest entry
    after each file); ``on_episode`` gets each episode's report as it is done."""
    from .dataset import Dataset

    target = Path(target)
    if Dataset.is_dataset(target) or Path(target).is_dir():
        ds = Dataset.open(target)  # a folder that is not a dataset: one clear error (no manifest.json)
        jobs = [(ds.episode_path(e), e["episode_id"]) for e in ds.entries]
    else:
        ds, jobs = _owning_dataset(target), [(target, None)]
        if ds is not None:   # an episode file of a dataset: its manifest entry is refreshed too
            jobs = [(target, e["episode_id"]) for e in ds.entries
                    if ds.episode_path(e).resolve() == target.resolve()] or [(target, None)]
    out = []
    for path, episode_id in jobs:
        out.append(annotate_episode(path, mic=mic, params=params))
        if ds is not None and episode_id is not None:
            ds.refresh_entries([episode_id])
        if on_episode is not None:
            on_episode(out[-1])
    return out


def _owning_dataset(path: Path):
    """The dataset whose ``episodes/`` folder holds ``path``, or None."""
    from .dataset import Dataset

    root = path.resolve().parent.parent
    return Dataset.open(root) if path.resolve().parent.name == "episodes" and Dataset.is_dataset(root) else None
