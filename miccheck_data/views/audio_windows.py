"""AudioWindows: fixed-length audio windows with class labels, for the Mel-CNN classifier.

Each episode's microphone stream is tiled into windows (paper: 1 s, no
overlap). A window's label is the episode's label under ``label_key``
(``object`` by default; ``interaction`` works too), except that windows
without contact are the ``blank`` class: all windows of blank episodes, and,
where an episode has ``contact_on``/``contact_off`` events, the windows that
overlap no contact interval. ``contact_source`` picks which contact events count:
``"best"`` (default) the recorded ones (true or hand-made) where an episode has
any, else the automatic ones of ``miccheck annotate contacts`` (data
``source="auto"``); ``"recorded"`` or ``"auto"`` only those. ``clip=True`` treats each episode as one short
clip (e.g. a spoken digit) cropped or padded to one window.

Items are ``(waveform, label)``: int16 ``(channels, samples)`` at the view's
``sample_rate`` (resampled when an episode was recorded at another rate) and
an int class index. Features are computed by the model's front end (batched),
so samples stay compact until then; or, with ``features=LogMelConfig(...)``,
items are ``(log-Mel, label)``: float32 ``(1, n_mels, frames)`` in dB (channels
averaged, not normalised), computed per batch in the DataLoader workers, which
spreads the STFT over the workers' cores.

Example::

    view = AudioWindows("data/materials", window=WindowSpec(1.0))
    split = view.split("episode", seed=0)   # default: grouped by episode, train:val:test 60:20:20
    train, val, test = view.subset(split.train), view.subset(split.val), view.subset(split.test)
    x, y = view[0]            # torch.int16 (1, 48000), int
    view.classes[y]           # 'glass_cup'
    mels = AudioWindows("data/materials", features=LogMelConfig.classification())
    mels[0][0].shape          # torch.Size([1, 64, 47])
"""
from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import Dataset as TorchDataset, Subset

from ..annotate import is_auto_contact
from ..errors import DatasetError
from ..features import LogMel, LogMelConfig, mono_float
from ..splits import SPLIT_METHODS, Split, split_windows  # noqa: F401 (Split is part of this view's API)
from ..windowing import WindowSpec
from ._source import resolve_episodes

BLANK = "blank"
CONTACT_SOURCES = ("best", "recorded", "auto")


class AudioWindows(TorchDataset):
    def __init__(self, source, *, window: WindowSpec = WindowSpec(1.0), label_key: str = "object",
                 sample_rate: int | None = None, mic: str | None = None, classes: list[str] | None = None,
                 where: dict | None = None, split: str | None = None, clip: bool = False,
                 min_contact_s: float = 0.0, blank_label: str = BLANK, features: LogMelConfig | None = None,
                 contact_source: str = "best"):
        if contact_source not in CONTACT_SOURCES:
            raise ValueError(f"contact_source must be one of {CONTACT_SOURCES}, not {contact_source!r}")
        self.contact_source = contact_source
        self.window = window
        self.label_key = label_key
        self.clip = clip
        self.blank_label = blank_label
        self.episodes = resolve_episodes(source, where, split)
        self.mic = mic
        rates = {ep.audio(mic).sample_rate for ep in self.episodes}
        self.sample_rate = int(sample_rate or max(rates))
        self.n_samples = window.length(self.sample_rate)
        self.channels = self.episodes[0].audio(mic).channels
        self._build_index(min_contact_s)
        found = sorted(set(self._label_names))
        if classes is None:
            classes = [c for c in found if c != blank_label] + ([blank_label] if blank_label in found else [])
        unknown = sorted(set(found) - set(classes))
        if unknown:
            raise DatasetError(None, f"labels/{label_key}", f"labels {unknown} are not in classes {classes}")
        self.classes = list(classes)
        lookup = {c: i for i, c in enumerate(self.classes)}
        self.labels = np.array([lookup[n] for n in self._label_names], dtype=np.int64)
        self.features = features
        if features is not None:
            if (features.input_sample_rate or features.sample_rate) != self.sample_rate:
                raise ValueError(f"features expect {features.input_sample_rate or features.sample_rate} Hz input; "
                                 f"this view delivers {self.sample_rate} Hz (set input_sample_rate)")
            self._logmel = LogMel(features)

    # ----------------------------------------------------------------- index
    def _build_index(self, min_contact_s: float) -> None:
        ep_idx, starts, names = [], [], []
        for e, ep in enumerate(self.episodes):
            a = ep.audio(self.mic)
            if a.channels != self.channels:
                raise DatasetError(ep.path, f"audio/{a.name}", f"{a.channels} channels; other episodes have {self.channels}")
            src_len = self.window.length(a.sample_rate)
            label = ep.labels.get(self.label_key, "")
            if not label:
                raise DatasetError(ep.path, f"labels/{self.label_key}", "episode has no such label")
            if self.clip:
                ep_idx.append(e)
                starts.append(self._clip_start(a, src_len))
                names.append(label)
                continue
            intervals = self._contact_intervals(ep, a) if label != self.blank_label else None
            for start, stop in self.window.tile(a.n_samples, a.sample_rate):
                if intervals is not None and len(intervals):
                    overlap = np.clip(np.minimum(intervals[:, 1], stop) - np.maximum(intervals[:, 0], start), 0, None).sum()
                    names.append(label if overlap > min_contact_s * a.sample_rate else self.blank_label)
                else:
                    names.append(label)
                ep_idx.append(e)
                starts.append(start)
        self.episode_index = np.array(ep_idx, dtype=np.int64)
        self.starts = np.array(starts, dtype=np.int64)
        self._label_names = names

    def _contact_intervals(self, ep, audio) -> np.ndarray | None:
        """Contact intervals in sample indices from contact_on/contact_off events of ``contact_source``
        (None: no such events)."""
        evs = [e for e in ep.events() if e.kind in ("contact_on", "contact_off")]
        auto = [e for e in evs if is_auto_contact(e)]
        recorded = [e for e in evs if not is_auto_contact(e)]
        if self.contact_source == "auto":
            evs = auto
        elif self.contact_source == "recorded":
            evs = recorded
        else:
            evs = recorded or auto
        if not evs:
            return None
        out, on = [], None
        for e in sorted(evs, key=lambda e: e.time_ns):
            if e.kind == "contact_on" and on is None:
                on = e.time_ns
            elif e.kind == "contact_off" and on is not None:
                out.append((on, e.time_ns))
                on = None
        if on is not None:
            out.append((on, audio.time_of(audio.n_samples - 1) + 1))
        if not out:
            return np.zeros((0, 2), np.int64)
        return np.stack([audio.index_at(np.array(out)[:, 0]), audio.index_at(np.array(out)[:, 1])], axis=1)

    @staticmethod
    def _clip_start(audio, length: int) -> int:
        """Short clip: centred padding. Long clip: the loudest ``length`` samples."""
        n = audio.n_samples
        if n <= length:
            return -((length - n) // 2)
        x = audio.read().astype(np.float64).mean(axis=1)
        energy = np.concatenate([[0.0], np.cumsum(x * x)])
        return int(np.argmax(energy[length:] - energy[:-length]))

    # ----------------------------------------------------------------- items
    def __len__(self) -> int:
        return len(self.starts)

    def __getitem__(self, i: int):
        return self.__getitems__([i])[0]

    def __getitems__(self, indices) -> list:
        """Items ``indices`` (the DataLoader calls this with a whole batch). With ``features`` the log-Mel
        of the whole batch is one call, in the worker that read it."""
        items = [self._window(int(i)) for i in indices]
        if self.features is None:
            return items
        pcm = torch.stack([x for x, _ in items])  # (n, channels, samples) int16
        with torch.no_grad():
            mel = self._logmel(mono_float(pcm))  # (n, 1, n_mels, frames)
        return [(m, y) for m, (_, y) in zip(mel, items)]

    def _window(self, i: int):
        ep = self.episodes[self.episode_index[i]]
        a = ep.audio(self.mic)
        start = int(self.starts[i])
        if a.sample_rate == self.sample_rate:
            pcm = a.read(start, start + self.n_samples)
        else:
            src_len = self.window.length(a.sample_rate)
            pcm = self._resample(a.read(start, start + src_len), a.sample_rate)
        return torch.from_numpy(np.ascontiguousarray(pcm.T)), int(self.labels[i])

    def _resample(self, pcm: np.ndarray, rate: int) -> np.ndarray:
        import torchaudio.functional as AF

        x = torch.from_numpy(pcm.T.astype(np.float32))
        y = AF.resample(x, rate, self.sample_rate)[:, : self.n_samples]
        if y.shape[1] < self.n_samples:
            y = torch.nn.functional.pad(y, (0, self.n_samples - y.shape[1]))
        return torch.clamp(torch.round(y), -32768, 32767).to(torch.int16).numpy().T

    # ---------------------------------------------------------------- splits
    def group_ids(self) -> np.ndarray:
        return self.episode_index

    def class_counts(self, indices=None) -> dict[str, int]:
        labels = self.labels if indices is None else self.labels[np.asarray(indices, dtype=np.int64)]
        return {c: int((labels == k).sum()) for k, c in enumerate(self.classes)}

    def split(self, method: str = "episode", *, val_fraction: float = 0.2, test_fraction: float = 0.2, seed: int = 0,
              group_by: str | None = None, hold_out: str | None = None, train_split: str = "train",
              test_split: str = "test", dataset=None) -> Split:
        """Deterministic train / validation / test split of this view's windows (``miccheck_data.splits``).

        ``episode`` (default): whole episodes (or whole values of label ``group_by``) on one side,
        stratified by class. ``held-out``: ``hold_out="KEY=VALUE"`` episodes are the test side.
        ``manifest``: the dataset's ``test_split`` is the test side, untouched; validation comes from
        ``train_split``. ``window``: the paper's stratified window-level split (adjacent windows of a
        recording on both sides, which overstates accuracy).
        """
        manifest = None
        if method == "manifest":
            if dataset is None:
                raise DatasetError(None, "split", "a manifest split needs the Dataset (dataset=...)")
            manifest = dataset.manifest.get("splits", {})
        return split_windows(method, window_episode=self.episode_index, window_labels=self.labels,
                             episode_labels=[dict(ep.labels) for ep in self.episodes],
                             episode_ids=[ep.episode_id for ep in self.episodes], label_key=self.label_key,
                             seed=seed, val_fraction=val_fraction, test_fraction=test_fraction, group_by=group_by,
                             hold_out=hold_out, manifest_splits=manifest, train_split=train_split,
                             test_split=test_split, root=getattr(dataset, "root", None))

    def subset(self, indices) -> Subset:
        return Subset(self, list(indices))
