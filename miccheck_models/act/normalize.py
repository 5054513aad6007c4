"""ACTNormalizer: the mean/std statistics of state, action and audio, as buffers of one module.

LeRobot's mean/std mode, with one epsilon for every feature: ``x_norm = (x - mean) / (std + STD_EPS)``.
Shapes: ``observation.state`` (..., state_dim), ``action`` (..., action_dim), ``observation.audio``
(..., n_mels, frames) with per-Mel-bin statistics (n_mels,). Training batches and inference
observations go through the same module, so a saved policy normalises exactly as it was trained.

Saved as one safetensors file with keys ``"<feature>.mean"`` / ``"<feature>.std"`` (``to_tensors``).
"""
from __future__ import annotations

from typing import Any, Mapping

import numpy as np
import torch
from torch import Tensor, nn

from .config import ACTConfig

STD_EPS = 1e-8
STATE, ACTION, AUDIO = "observation.state", "action", "observation.audio"
_BUFFERS = {STATE: "state", ACTION: "action", AUDIO: "audio"}


def features_of(config: ACTConfig) -> dict[str, int]:
    """The normalised features of a policy and their sizes."""
    sizes = {STATE: config.state_dim, ACTION: config.action_dim}
    if config.use_audio:
        sizes[AUDIO] = config.audio_n_mels
    return sizes


def check_stats(stats: Mapping[str, Mapping[str, Any]], config: ACTConfig) -> dict[str, dict[str, np.ndarray]]:
    """Validate {feature: {"mean", "std"}} for every feature of ``features_of(config)``; float32 arrays."""
    out: dict[str, dict[str, np.ndarray]] = {}
    for feature, size in features_of(config).items():
        if feature not in stats:
            raise KeyError(f"normalisation stats are missing {feature!r}")
        out[feature] = {}
        for name in ("mean", "std"):
            value = np.asarray(stats[feature][name], dtype=np.float32).reshape(-1)
            if value.shape != (size,):
                raise ValueError(f"stats[{feature!r}][{name!r}] has shape {value.shape}, expected ({size},)")
            out[feature][name] = value
    return out


def broadcast_stats(feature: str, mean, std, x: Tensor) -> tuple[Tensor, Tensor]:
    """``mean`` and ``std`` of ``feature`` (tensors or arrays, (size,)) on ``x``'s device and dtype, shaped to
    broadcast against it: per dimension for state and action, per Mel bin ((n_mels, 1) against
    (..., n_mels, frames)) for audio."""
    mean = torch.as_tensor(mean).to(x.device, x.dtype)
    std = torch.as_tensor(std).to(x.device, x.dtype)
    if feature == AUDIO:
        mean, std = mean[:, None], std[:, None]
    return mean, std


class ACTNormalizer(nn.Module):
    """Normalises a batch's state, action and audio; un-normalises predicted actions.

    Buffers ``state_mean``/``state_std`` (state_dim,), ``action_mean``/``action_std`` (action_dim,) and,
    with audio, ``audio_mean``/``audio_std`` (n_mels,).
    """

    def __init__(self, config: ACTConfig, stats: Mapping[str, Mapping[str, Any]]):
        super().__init__()
        checked = check_stats(stats, config)
        self.features = tuple(checked)
        for feature, values in checked.items():
            for name, value in values.items():
                self.register_buffer(f"{_BUFFERS[feature]}_{name}", torch.from_numpy(value.copy()))

    def _mean_std(self, feature: str, x: Tensor) -> tuple[Tensor, Tensor]:
        return broadcast_stats(feature, getattr(self, f"{_BUFFERS[feature]}_mean"),
                               getattr(self, f"{_BUFFERS[feature]}_std"), x)

    def normalize(self, feature: str, x: Tensor) -> Tensor:
        mean, std = self._mean_std(feature, x)
        return (x - mean) / (std + STD_EPS)

    def unnormalize(self, feature: str, x: Tensor) -> Tensor:
        mean, std = self._mean_std(feature, x)
        return x * (std + STD_EPS) + mean

    def forward(self, batch: dict[str, Tensor]) -> dict[str, Tensor]:
        """A shallow copy of ``batch`` with every normalised feature present in it normalised (as float)."""
        out = dict(batch)
        for feature in self.features:
            if feature in out:
                out[feature] = self.normalize(feature, out[feature].float())
        return out

    def stats(self) -> dict[str, dict[str, np.ndarray]]:
        """{feature: {"mean", "std"}} as float32 numpy arrays."""
        return {f: {n: getattr(self, f"{_BUFFERS[f]}_{n}").detach().cpu().numpy() for n in ("mean", "std")}
                for f in self.features}

    def to_tensors(self) -> dict[str, Tensor]:
        """``{"<feature>.mean": ..., "<feature>.std": ...}``, the layout of ``stats.safetensors``."""
        return {f"{f}.{n}": getattr(self, f"{_BUFFERS[f]}_{n}").detach().cpu().contiguous()
                for f in self.features for n in ("mean", "std")}

    @staticmethod
    def stats_from_tensors(flat: Mapping[str, Tensor]) -> dict[str, dict[str, np.ndarray]]:
        """The inverse of ``to_tensors``."""
        stats: dict[str, dict[str, np.ndarray]] = {}
        for key, value in flat.items():
            feature, _, name = key.rpartition(".")
            stats.setdefault(feature, {})[name] = value.numpy()
        return stats
