"""MelCNN: a compact 2-D CNN on single-channel log-Mel spectrograms (the paper's classifier).

    waveform (B, C, samples) --FeatureFrontend--> (B, 1, n_mels, frames)
      -> [Conv3x3 -> BatchNorm -> ReLU (-> MaxPool)] x 3
      -> AdaptiveAvgPool2d((freq_bands, 1)) -> Dropout -> Linear(n_classes)

Pooling averages over time but keeps a few coarse Mel bands (``freq_bands``, 1 = fully global),
because where in the spectrum a resonance sits is what tells materials apart.

The front end (log-Mel + per-bin normalisation fitted on the training split)
is part of the model, so a saved model classifies raw audio exactly as it was
trained, from a file or a live stream.

The convolutions run channels-last (NHWC): on a 2-core AVX2 CPU (oneDNN) a paper-recipe epoch
(960 windows, batch 32) took 0.96 s instead of 1.63 s with one thread, 0.78 s instead of 0.95 s with
two; NCHW max-pooling alone was a fifth of the step. The layout is internal: inputs, outputs and
saved weights are the usual NCHW tensors, and the results equal the NCHW network's to float
rounding (``tests/models/test_melcnn.py``).
"""
from __future__ import annotations

import json
from pathlib import Path

import torch
from torch import nn

from miccheck_data.features import FeatureFrontend

from .config import MelCNNConfig


class ConvBlock(nn.Sequential):
    def __init__(self, c_in: int, c_out: int, kernel_size: int, pool: int):
        layers = [nn.Conv2d(c_in, c_out, kernel_size, padding=kernel_size // 2, bias=False),
                  nn.BatchNorm2d(c_out), nn.ReLU(inplace=True)]
        if pool > 1:
            layers.append(nn.MaxPool2d(pool))
        super().__init__(*layers)


class MelCNN(nn.Module):
    def __init__(self, config: MelCNNConfig):
        super().__init__()
        self.config = config
        self.frontend = FeatureFrontend(config.features)
        c = config.channels
        self.blocks = nn.Sequential(
            ConvBlock(1, c[0], config.kernel_size, config.pool),
            ConvBlock(c[0], c[1], config.kernel_size, config.pool),
            ConvBlock(c[1], c[2], config.kernel_size, 1),
        )
        self.pool = nn.AdaptiveAvgPool2d((config.freq_bands, 1))
        self.dropout = nn.Dropout(config.dropout)
        self.classifier = nn.Linear(c[2] * config.freq_bands, config.n_classes)
        self.blocks.to(memory_format=torch.channels_last)

    def classify_features(self, feats: torch.Tensor) -> torch.Tensor:
        """Normalised log-Mel (B, 1, n_mels, frames) -> logits (B, n_classes)."""
        x = self.blocks(feats.contiguous(memory_format=torch.channels_last))
        x = self.pool(x).contiguous().flatten(1)
        return self.classifier(self.dropout(x))

    def forward(self, waveform: torch.Tensor) -> torch.Tensor:
        """Waveform int16 or float (B, C, samples) -> logits (B, n_classes)."""
        return self.classify_features(self.frontend(waveform))

    # --------------------------------------------------------- save / load
    def save_pretrained(self, folder: str | Path) -> Path:
        """``config.json`` + ``model.safetensors`` (weights, BN statistics and feature normalisation)."""
        return save_classifier(self, folder)

    @classmethod
    def from_pretrained(cls, folder: str | Path, map_location: str = "cpu") -> "MelCNN":
        """The classifier saved in a run folder; ``MicCheckError`` for a missing, damaged or other kind of run.

        A run whose ``config.json`` says ``"classifier": "linear"`` holds the linear baseline
        (``LogMelLinear``, same interface: waveform -> logits) and loads as one.
        """
        from ..run_folder import MELCNN, built, load_tensors, loaded, read_config

        folder = Path(folder)
        d = dict(read_config(folder, MELCNN))
        d.pop("model", None)
        config = built(folder / "config.json", "Mel-CNN", lambda: MelCNNConfig.from_dict(d))
        if config.classifier == "linear":
            from .linear import LogMelLinear

            make = LogMelLinear
        elif config.classifier == "cnn":
            make = cls
        else:
            from miccheck_data.errors import MicCheckError

            raise MicCheckError(folder / "config.json", "classifier", f"unknown classifier {config.classifier!r}")
        model = built(folder / "config.json", "Mel-CNN", lambda: make(config))
        state = load_tensors(folder / "model.safetensors", device=map_location)
        loaded(folder / "model.safetensors", lambda: model.load_state_dict(state))
        return model.eval()


def save_classifier(model: nn.Module, folder: str | Path) -> Path:
    """Write ``model`` (a MelCNN or LogMelLinear, with its ``config``) as a run folder's ``config.json`` +
    ``model.safetensors``."""
    from safetensors.torch import save_file

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "config.json").write_text(json.dumps({"model": "miccheck-melcnn", **model.config.to_dict()}, indent=1))
    state = {k: v.contiguous() for k, v in model.state_dict().items()}
    save_file(state, str(folder / "model.safetensors"))
    return folder
