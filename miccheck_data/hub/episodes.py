"""The views' episode interface over a Hugging Face ``datasets`` copy of a MicCheck export.

``AudioWindows`` and ``PolicyFrames`` read episodes through a small interface (labels, episode_id,
control_rate_hz, audio(name), camera(name), robot, events(), ...). ``HubEpisode`` provides it from the
configs written by ``miccheck export hf``, so the views accept what ``datasets.load_dataset`` returns::

    from datasets import load_dataset
    AudioWindows(load_dataset(folder, "episodes", split="train"))     # exact audio + contact events
    PolicyFrames(load_dataset(folder, "frames", split="train"))       # one sample per control frame
    PolicyFrames(HubEpisodes.open(folder))                            # every config, joined per episode

What each config gives:

* ``episodes``: labels, splits, events, and every microphone with its capture-block table (exact
  sample <-> time conversions, like ``EpisodeReader``). No robot or cameras on its own.
* ``frames``: robot state/action/time, the per-frame images (a camera then shows the captures that
  some control frame uses, which is all ``PolicyFrames`` asks for) and the first microphone, rebuilt
  from the per-frame samples. Sample <-> time conversions are exact at control-frame times (what
  ``PolicyFrames`` uses) and follow the nominal rate between them; no events.
* ``<camera>_frames``: every frame of that camera with its time.

Several configs (a list, a dict, or ``HubEpisodes(episodes=..., frames=..., cameras=...)``) are joined
by ``episode_index``: audio and events from ``episodes``, joints from ``frames``, cameras from the
camera configs (else from ``frames``). Samples decode exactly as from the episode files: JPEG with the
same OpenCV decoder, audio from FLAC (lossless).

The streams are in ``streams.py``, the lazy loaders behind them in ``loaders.py``.

``iter_hub_episodes`` yields one ``HubEpisode`` per row of ``load_dataset(folder, "episodes",
streaming=True)``; the streaming view ``miccheck_data.views.stream_audio_windows`` stands on it. The views
stand above these adapters: nothing here imports ``miccheck_data.views``.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .. import schema
from ..errors import DatasetError, EpisodeFormatError
from ..reader import Event, episode_time_range_ns
from ._common import EPISODES_CONFIG, FRAMES_CONFIG, SPLIT, attrs_from_json
from .loaders import (_ConfigCamera, _EmptyCamera, _EmptyRobot, _FlacAudio, _FramesAudio, _FramesCamera, _FramesRobot,
                      _arrow, _list_lengths, _np, _rate, _rows)
from .streams import HubAudioStream, HubCameraStream, HubRobotStream

__all__ = ["HubAudioStream", "HubCameraStream", "HubEpisode", "HubEpisodes", "HubRobotStream", "hub_episodes",
           "is_hub_source", "iter_hub_episodes"]


def _is_hf(obj) -> bool:
    return type(obj).__module__.split(".")[0] == "datasets"


def _one_split(obj):
    """A ``DatasetDict`` / ``IterableDatasetDict`` -> its ``train`` split (or its only one)."""
    if isinstance(obj, dict) and _is_hf(obj):
        if SPLIT in obj:
            return obj[SPLIT]
        if len(obj) == 1:
            return next(iter(obj.values()))
        raise DatasetError(None, "split", f"pass one split of the dataset ({', '.join(obj)})")
    return obj


def _columns(ds) -> set:
    names = getattr(ds, "column_names", None)
    if names is None and getattr(ds, "features", None) is not None:
        names = list(ds.features)
    return set(names or [])


def _kind(ds) -> str:
    cols = _columns(ds)
    if "audio_streams" in cols:
        return EPISODES_CONFIG
    if "observation.state" in cols:
        return FRAMES_CONFIG
    if {"camera", "image", "time_ns"} <= cols:
        return "camera"
    raise DatasetError(None, "columns", "not a config of a MicCheck export (expected the episodes, frames or "
                                        f"<camera>_frames config; found columns {sorted(cols)[:8]})")


# ------------------------------------------------------------------------------------------ episode
class HubEpisode:
    """One episode of a Hub copy, with the ``EpisodeReader`` interface the views use."""

    def __init__(self, *, episode_id: str, labels: dict, control_rate_hz: float, path: str, index: int,
                 task: str = "", success=None, splits=(), attrs: dict | None = None):
        self.episode_id = episode_id
        self.labels = labels
        self.control_rate_hz = float(control_rate_hz)
        self.path = path
        self.episode_index = int(index)
        self.task = task
        self.success = success
        self.splits = list(splits or [])
        self.attrs = attrs or {}
        self._audio: dict[str, HubAudioStream] = {}
        self._cameras: dict[str, HubCameraStream] = {}
        self._camera_factories: dict = {}
        self._robot: HubRobotStream | None = None
        self._robot_factory = None
        self._events: list[Event] = []

    # the reader interface -------------------------------------------------------------------------
    @property
    def audio_names(self) -> list[str]:
        return list(self._audio)

    @property
    def camera_names(self) -> list[str]:
        return sorted(self._camera_factories)

    @property
    def has_robot(self) -> bool:
        return self._robot_factory is not None

    def audio(self, name: str | None = None) -> HubAudioStream:
        if name is None:
            if not self._audio:
                raise EpisodeFormatError(self.path, "audio", "episode has no audio stream in this copy")
            name = next(iter(self._audio))
        if name not in self._audio:
            raise EpisodeFormatError(self.path, f"audio/{name}", "no such audio stream in this copy")
        return self._audio[name]

    def camera(self, name: str | None = None) -> HubCameraStream:
        if name is None:
            if not self._camera_factories:
                raise EpisodeFormatError(self.path, "cameras", "episode has no camera in this copy")
            name = self.camera_names[0]
        if name not in self._camera_factories:
            raise EpisodeFormatError(self.path, f"cameras/{name}", "no such camera in this copy")
        if name not in self._cameras:
            self._cameras[name] = self._camera_factories[name]()
        return self._cameras[name]

    @property
    def robot(self) -> HubRobotStream:
        if self._robot_factory is None:
            raise EpisodeFormatError(self.path, "robot", "episode has no robot stream in this copy "
                                                         "(the frames config holds it)")
        if self._robot is None:
            self._robot = self._robot_factory()
        return self._robot

    def events(self, kind: str | None = None) -> list[Event]:
        return [e for e in self._events if kind is None or e.kind == kind]

    def time_range_ns(self):
        return episode_time_range_ns(self)

    @property
    def duration_s(self) -> float:
        r = self.time_range_ns()
        return 0.0 if r is None else (r[1] - r[0]) / 1e9

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        pass

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_cameras"] = {}
        state["_robot"] = None
        return state

    def __repr__(self) -> str:
        return f"HubEpisode({self.episode_id!r}, labels={self.labels})"

    # building -------------------------------------------------------------------------------------
    @classmethod
    def from_episode_row(cls, row: dict, *, source: str = "hub") -> "HubEpisode":
        """An episode from one row of the ``episodes`` config (a dict, as ``datasets`` yields it)."""
        raw_attrs = attrs_from_json(row.get("attrs") or "", where=f"{source}/attrs")
        ep = cls(episode_id=row["episode_id"], labels=json.loads(row["labels"]),
                 control_rate_hz=row["control_rate_hz"], path=f"{source}#{row['episode_id']}",
                 index=row["episode_index"], task=row.get("task", ""), success=row.get("success"),
                 splits=row.get("splits") or [], attrs={k: (v.item() if hasattr(v, "item") else v)
                                                        for k, v in raw_attrs.items()})
        audio_col = row.get("audio")
        for k, s in enumerate(row.get("audio_streams") or []):
            if k == 0:
                data = audio_col.get("bytes") if isinstance(audio_col, dict) else None
            else:
                data = s.get("data")
            b = s["blocks"]
            blocks = np.zeros(len(b["first_sample"]), dtype=schema.BLOCK_DTYPE)
            for f in schema.BLOCK_DTYPE.names:
                blocks[f] = b[f]
            gattrs = attrs_from_json(s.get("attrs") or "", where=f"{source}/audio/{s['name']}")
            device = json.loads(str(gattrs.get(schema.DEVICE, "{}")) or "{}")
            loader = _FlacAudio(data, int(s["channels"]), int(s["n_samples"]), f"{ep.path}: audio/{s['name']}")
            ep._audio[s["name"]] = HubAudioStream(ep, s["name"], s["sample_rate"], s["channels"], s["n_samples"],
                                                  loader, blocks=blocks, device=device)
        ep._events = [Event(int(e["time_ns"]), e["kind"], json.loads(e["data"]) if e["data"] else {})
                      for e in (row.get("events") or [])]
        ep._row_cameras = {c["name"]: c for c in (row.get("cameras") or [])}
        ep._row_robot = row.get("robot")
        return ep

    @classmethod
    def from_frames(cls, frames, lo: int, hi: int, *, source: str = "hub") -> "HubEpisode":
        """An episode from its rows ``[lo, hi)`` of the ``frames`` config alone."""
        head = _rows(frames, lo, lo + 1).to_pylist()[0]
        ep = cls(episode_id=head["episode_id"], labels=json.loads(head["labels"]),
                 control_rate_hz=head.get("control_rate_hz") or _rate(frames, lo, hi),
                 path=f"{source}#{head['episode_id']}", index=head["episode_index"], splits=head.get("splits") or [])
        ep._row_cameras, ep._row_robot = {}, None
        ep._attach_frames(frames, lo, hi, with_audio=True)
        return ep

    def _attach_frames(self, frames, lo: int, hi: int, *, with_audio: bool) -> None:
        self._robot_factory = _FramesRobot(frames, lo, hi, getattr(self, "_row_robot", None) or {})
        info = getattr(self, "_row_cameras", None) or {}
        for col in _columns(frames):
            if col.startswith("observation.images.") and col.count(".") >= 2:
                cam = col[len("observation.images."):]
                if cam in self._camera_factories:
                    continue  # the camera's own config is better: every frame
                self._camera_factories[cam] = _FramesCamera(self, frames, lo, hi, cam, info.get(cam, {}))
        if with_audio:
            tbl = _rows(frames, lo, hi).select(["time_ns", "audio.mic", "audio.sample_rate", "audio.channels",
                                                "audio.start_sample", "audio.frame_sample", "observation.audio"])
            mic = tbl.column("audio.mic")[0].as_py() if hi > lo else None
            if mic is not None:
                ch = int(tbl.column("audio.channels")[0].as_py())
                starts = _np(tbl.column("audio.start_sample"), np.int64)
                n = int(starts[0] + _list_lengths(tbl.column("observation.audio"), ch).sum())
                self._audio[mic] = HubAudioStream(self, mic, int(tbl.column("audio.sample_rate")[0].as_py()), ch, n,
                                                  _FramesAudio(frames, lo, hi, ch),
                                                  frame_times=_np(tbl.column("time_ns"), np.int64),
                                                  frame_samples=_np(tbl.column("audio.frame_sample"), np.int64))

    def _attach_camera(self, cams, lo: int, hi: int, cam: str) -> None:
        info = (getattr(self, "_row_cameras", None) or {}).get(cam, {})
        self._camera_factories[cam] = _ConfigCamera(self, cams, lo, hi, cam, info)


# ------------------------------------------------------------------------------------------ sources
class HubEpisodes:
    """Every episode of a Hub copy, joined across its configs by ``episode_index``.

    ``HubEpisodes(episodes=..., frames=..., cameras={"front": ...})`` takes ``datasets`` objects (any may be
    missing); ``HubEpisodes.open(folder_or_repo)`` loads every config of an export. The views accept it.
    """

    def __init__(self, episodes=None, frames=None, cameras: dict | None = None, *, source: str = "hub"):
        self.source = source
        self.episodes_ds = _arrow(_one_split(episodes)) if episodes is not None else None
        self.frames_ds = _arrow(_one_split(frames)) if frames is not None else None
        self.camera_ds = {k: _arrow(_one_split(v)) for k, v in (cameras or {}).items()}
        if self.episodes_ds is None and self.frames_ds is None:
            raise DatasetError(source, "configs", "a Hub copy needs the episodes or the frames config")
        self._episodes: list[HubEpisode] | None = None

    @classmethod
    def from_datasets(cls, *objs, source: str = "hub") -> "HubEpisodes":
        """Sort ``datasets`` objects (any configs of one export) by what their columns say they are."""
        episodes = frames = None
        cameras = {}
        for obj in objs:
            ds = _one_split(obj)
            kind = _kind(ds)
            if kind == EPISODES_CONFIG:
                episodes = ds
            elif kind == FRAMES_CONFIG:
                frames = ds
            else:
                if len(ds) == 0:
                    continue
                name = _rows(ds, 0, 1).column("camera")[0].as_py()
                cameras[name] = ds
        return cls(episodes, frames, cameras, source=source)

    @classmethod
    def open(cls, source, *, revision: str | None = None, token: str | None = None, endpoint: str | None = None,
             cache_dir=None) -> "HubEpisodes":
        """Load every config of an export folder (or a Hub repo id, downloaded first) with ``datasets``."""
        import shutil

        from ._common import camera_config
        from .importer import check_export, load_config, resolve_source

        downloaded = not Path(str(source)).exists()
        folder = resolve_source(source, revision=revision, token=token, endpoint=endpoint)
        try:
            meta = check_export(folder, verify=False)  # views read; the import verifies every SHA-256
            configs = meta.get("configs", {})
            episodes = load_config(folder, EPISODES_CONFIG, meta, cache_dir=cache_dir)
            frames = load_config(folder, FRAMES_CONFIG, meta, cache_dir=cache_dir) if FRAMES_CONFIG in configs else None
            cams = {c: load_config(folder, camera_config(c), meta, cache_dir=cache_dir)
                    for c in meta.get("cameras", []) if camera_config(c) in configs}
        finally:
            if downloaded:  # `datasets` has copied what it needs into its cache
                shutil.rmtree(folder, ignore_errors=True)
        return cls(episodes, frames, cams, source=str(source))

    def _build(self) -> list[HubEpisode]:
        from .importer import episode_ranges

        frame_ranges = episode_ranges(self.frames_ds) if self.frames_ds is not None else {}
        cam_ranges = {c: episode_ranges(d) for c, d in self.camera_ds.items()}
        out = []
        if self.episodes_ds is not None:
            for row in _rows(self.episodes_ds, 0, len(self.episodes_ds)).to_pylist():
                ep = HubEpisode.from_episode_row(row, source=self.source)
                i = ep.episode_index
                for cam, ranges in cam_ranges.items():
                    if i in ranges:
                        ep._attach_camera(self.camera_ds[cam], *ranges[i], cam)
                    elif cam in ep._row_cameras:  # a camera that never delivered a frame
                        ep._camera_factories[cam] = _EmptyCamera(ep, cam)
                if i in frame_ranges:
                    ep._attach_frames(self.frames_ds, *frame_ranges[i], with_audio=not ep._audio)
                    if ep._row_robot is None:
                        ep._robot_factory = None
                elif ep._row_robot is not None and ep._row_robot.get("n_frames", 0) == 0:
                    ep._robot_factory = _EmptyRobot(ep._row_robot)
                for cam in list(ep._camera_factories):
                    if cam not in ep._row_cameras:
                        del ep._camera_factories[cam]  # image columns of cameras this episode does not have
                out.append(ep)
        else:
            for i, (lo, hi) in sorted(frame_ranges.items()):
                ep = HubEpisode.from_frames(self.frames_ds, lo, hi, source=self.source)
                for cam, ranges in cam_ranges.items():
                    if i in ranges:
                        ep._attach_camera(self.camera_ds[cam], *ranges[i], cam)
                out.append(ep)
            for ep in out:  # frames-only: cameras whose image column is empty for this episode do not exist
                for cam in list(ep._camera_factories):
                    if len(ep.camera(cam)) == 0:
                        del ep._camera_factories[cam]
                        ep._cameras.pop(cam, None)
        return out

    @property
    def episodes(self) -> list[HubEpisode]:
        if self._episodes is None:
            self._episodes = self._build()
        return self._episodes

    def __len__(self) -> int:
        return len(self.episodes)

    def __iter__(self):
        return iter(self.episodes)

    def __getitem__(self, i: int) -> HubEpisode:
        return self.episodes[i]


def is_hub_source(obj) -> bool:
    """True for what ``hub_episodes`` reads: ``datasets`` objects (or a list/dict of them), ``HubEpisodes``,
    or a list of ``HubEpisode``."""
    if isinstance(obj, HubEpisodes) or _is_hf(obj):
        return True
    if isinstance(obj, dict) and obj:
        return all(_is_hf(v) for v in obj.values())
    if isinstance(obj, (list, tuple)) and obj:
        return all(isinstance(x, HubEpisode) for x in obj) or all(_is_hf(x) for x in obj)
    return False


def hub_episodes(source, where: dict | None = None, split: str | None = None) -> list[HubEpisode]:
    """Episodes of a Hub copy filtered by label values (``where``) and a MicCheck manifest split."""
    where = where or {}
    if isinstance(source, (list, tuple)) and source and all(isinstance(x, HubEpisode) for x in source):
        eps = list(source)
    else:
        if isinstance(source, HubEpisodes):
            hub = source
        elif isinstance(source, dict) and not _is_hf(source):
            hub = HubEpisodes.from_datasets(*source.values())
        elif isinstance(source, (list, tuple)):
            hub = HubEpisodes.from_datasets(*source)
        else:
            ds = _one_split(source)
            if type(ds).__name__ == "IterableDataset":
                raise DatasetError(None, "streaming", "a streaming dataset has no random access: use "
                                                      "miccheck_data.views.stream_audio_windows (or StreamingAudioWindows)")
            hub = HubEpisodes.from_datasets(ds)
        eps = hub.episodes
    eps = [e for e in eps if schema.labels_match(e.labels, where) and (split is None or split in e.splits)]
    if not eps:
        raise DatasetError(None, "episodes", f"no episodes match {where or 'the source'}"
                           + (f" in split {split!r}" if split else ""))
    return eps


def iter_hub_episodes(source, where: dict | None = None, split: str | None = None, *, name: str = "stream"):
    """One ``HubEpisode`` per row of an ``episodes`` config, in row order, read one at a time (so a
    ``streaming=True`` dataset works), filtered by label values (``where``) and a manifest split."""
    where = where or {}
    for row in _one_split(source):
        ep = HubEpisode.from_episode_row(row, source=name)
        if schema.labels_match(ep.labels, where) and (split is None or split in ep.splits):
            yield ep
