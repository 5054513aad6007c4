"""A trained Mel-CNN as a window classifier for a live stream (entry point ``miccheck.classifiers: melcnn``).

``miccheck listen`` (in ``recorders``, which never imports this package) asks the entry-point group
``miccheck.classifiers`` for a classifier; this module is the Mel-CNN one. The protocol::

    load_classifier(run, *, sample_rate=48000, threads=None) -> LiveMelCNN | None   (None: not a Mel-CNN run)

    classifier.window_s, .class_names, .blank_label, .sample_rate (the stream's), .model_rate
    classifier.predict(window int16 (n, channels) at sample_rate) -> float64 probabilities (n_classes,)
    classifier.describe() -> dict

A window is prepared as ``miccheck classify`` prepares a file's windows (``evaluate.classify_file``):
resampled to the model's rate (rounded back to int16), cut or zero-padded to the model's window length.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from miccheck_data.windowing import WindowSpec

from .model import MelCNN


class LiveMelCNN:
    """``predict(window)`` for windows of a ``sample_rate`` stream from a Mel-CNN (or its linear baseline)."""

    def __init__(self, model, *, sample_rate: int = 48_000, run: str | Path | None = None):
        self.model = model.eval()
        cfg = model.config
        self.class_names = list(cfg.class_names)
        self.window_s = float(cfg.window_s)
        self.blank_label = cfg.blank_label
        self.sample_rate = int(sample_rate)
        self.model_rate = int(cfg.features.input_sample_rate or cfg.features.sample_rate)
        self.model_n = WindowSpec(self.window_s).length(self.model_rate)
        self.run = None if run is None else str(run)
        self._resample = None
        if self.model_rate != self.sample_rate:
            import torchaudio

            self._resample = torchaudio.transforms.Resample(self.sample_rate, self.model_rate)

    @torch.no_grad()
    def predict(self, window: np.ndarray) -> np.ndarray:
        """int16 (n, channels) at ``sample_rate`` -> softmax probabilities (n_classes,)."""
        x = torch.from_numpy(np.ascontiguousarray(np.asarray(window, dtype=np.int16).T))  # (channels, n)
        if self._resample is not None:
            x = torch.clamp(torch.round(self._resample(x.float())), -32768, 32767).to(torch.int16)
        batch = torch.zeros(1, x.shape[0], self.model_n, dtype=torch.int16)
        m = min(self.model_n, x.shape[1])
        batch[0, :, :m] = x[:, x.shape[1] - m:]
        return torch.softmax(self.model(batch), -1)[0].double().numpy()

    def describe(self) -> dict:
        return {"classifier": "melcnn", "kind": self.model.config.classifier, "run": self.run,
                "classes": self.class_names, "window_s": self.window_s, "model_rate": self.model_rate}


def load_classifier(run, *, sample_rate: int = 48_000, threads: int | None = None) -> LiveMelCNN | None:
    """The ``miccheck.classifiers`` entry point ``melcnn``: a :class:`LiveMelCNN` for the Mel-CNN run folder
    ``run``, or None when ``run`` is a folder but not a Mel-CNN run. ``MicCheckError`` for a missing folder
    or a damaged run. ``threads``: torch threads for inference (the capture shares the cores)."""
    from ..run_folder import MELCNN, kind_of, read_json

    folder = Path(run)
    if folder.is_dir() and (not (folder / "config.json").is_file() or kind_of(read_json(folder / "config.json")) != MELCNN):
        return None
    if threads is not None:
        torch.set_num_threads(max(1, int(threads)))
    return LiveMelCNN(MelCNN.from_pretrained(folder), sample_rate=sample_rate, run=folder)
