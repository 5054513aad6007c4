"""ACTPolicy: the runtime around the ACT model.

Holds the model, its config, the normalisation statistics and an opaque ``feature_config`` (the
audio feature settings, owned by the audio front end). ``select_action`` turns one unbatched
observation into one action in robot units, either by executing ``n_action_steps`` of each predicted
chunk (action queue) or, with ``temporal_ensemble_coeff``, by predicting every step and averaging all
predictions for the current step with weights w_i = exp(-m * i), i = 0 the oldest prediction.

Normalisation (LeRobot's mean/std mode): x_norm = (x - mean) / (std + 1e-8); training batches must be
normalised the same way, e.g. with ``normalize_batch``.

Folder layout of ``save``/``load``:
    config.json        {"format": ..., "act": ACTConfig.to_dict(), "feature_config": {...}}
    model.safetensors  model state dict
    stats.safetensors  "<feature>.mean" / "<feature>.std" for observation.state and action
"""
from __future__ import annotations

import dataclasses
import json
from collections import deque
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import torch
from safetensors.torch import save_file
from torch import Tensor

from .config import ACTConfig
from .model import ACT

FORMAT = "miccheck-act-policy/1"
NORMALIZED_FEATURES = ("observation.state", "action")
STD_EPS = 1e-8


# ---------------------------------------------------------------------------------------------------
# Normalisation
# ---------------------------------------------------------------------------------------------------


def check_stats(stats: Mapping[str, Mapping[str, Any]], config: ACTConfig) -> dict[str, dict[str, np.ndarray]]:
    """Validate {"observation.state": {"mean", "std"}, "action": {"mean", "std"}} and return float32 arrays."""
    dims = {"observation.state": config.state_dim, "action": config.action_dim}
    out: dict[str, dict[str, np.ndarray]] = {}
    for feature in NORMALIZED_FEATURES:
        if feature not in stats:
            raise KeyError(f"normalisation stats are missing {feature!r}")
        out[feature] = {}
        for name in ("mean", "std"):
            value = np.asarray(stats[feature][name], dtype=np.float32).reshape(-1)
            if value.shape != (dims[feature],):
                raise ValueError(f"stats[{feature!r}][{name!r}] has shape {value.shape}, expected ({dims[feature]},)")
            out[feature][name] = value
    return out


def normalize(x, mean, std):
    return (x - mean) / (std + STD_EPS)


def unnormalize(x, mean, std):
    return x * (std + STD_EPS) + mean


def normalize_batch(batch: dict[str, Tensor], stats: Mapping[str, Mapping[str, Any]]) -> dict[str, Tensor]:
    """A shallow copy of a torch batch with observation.state and action (if present) normalised."""
    out = dict(batch)
    for feature in NORMALIZED_FEATURES:
        if feature in out:
            x = out[feature]
            mean = torch.as_tensor(np.asarray(stats[feature]["mean"]), dtype=x.dtype, device=x.device)
            std = torch.as_tensor(np.asarray(stats[feature]["std"]), dtype=x.dtype, device=x.device)
            out[feature] = normalize(x, mean, std)
    return out


# ---------------------------------------------------------------------------------------------------
# Temporal ensembling (ACT paper, Algorithm 2)
# ---------------------------------------------------------------------------------------------------


class TemporalEnsembler:
    """Averages, for the current step, the actions that every still-live chunk predicted for it.

    A chunk predicted ``age`` steps ago covers the current step while age < chunk_size. Live chunks are
    ordered oldest first and weighted w_i = exp(-coeff * i), so the oldest prediction weighs most for
    coeff > 0 (same weighting as LeRobot's ACTTemporalEnsembler).
    """

    def __init__(self, coeff: float, chunk_size: int):
        self.coeff = coeff
        self.chunk_size = chunk_size
        self.reset()

    def reset(self) -> None:
        self.chunks: deque[np.ndarray] = deque(maxlen=self.chunk_size)  # newest last

    def update(self, chunk: np.ndarray) -> np.ndarray:
        """Add the chunk (chunk_size, action_dim) predicted at this step; return this step's action."""
        self.chunks.append(chunk)
        n = len(self.chunks)
        # chunks[i] was predicted n - 1 - i steps ago, so its action for now is chunks[i][n - 1 - i].
        actions = np.stack([c[n - 1 - i] for i, c in enumerate(self.chunks)])  # (n, action_dim), oldest first
        weights = np.exp(-self.coeff * np.arange(n))
        return (weights[:, None] * actions).sum(0) / weights.sum()


# ---------------------------------------------------------------------------------------------------
# Policy
# ---------------------------------------------------------------------------------------------------


class ACTPolicy:
    def __init__(
        self,
        model: torch.nn.Module,
        config: ACTConfig,
        stats: Mapping[str, Mapping[str, Any]],
        feature_config: dict[str, Any] | None = None,
        device: str | torch.device = "cpu",
    ):
        self.config = config
        self.stats = check_stats(stats, config)
        self.feature_config = dict(feature_config or {})
        json.dumps(self.feature_config)  # must be JSON-safe: it goes into config.json
        self.device = torch.device(device)
        self.model = model.to(self.device).eval()
        self._state_mean = torch.from_numpy(self.stats["observation.state"]["mean"]).to(self.device)
        self._state_std = torch.from_numpy(self.stats["observation.state"]["std"]).to(self.device)
        self.reset()

    @classmethod
    def from_config(
        cls,
        config: ACTConfig,
        stats: Mapping[str, Mapping[str, Any]],
        feature_config: dict[str, Any] | None = None,
        device: str | torch.device = "cpu",
    ) -> "ACTPolicy":
        """A policy around a freshly initialised ACT model."""
        return cls(ACT(config), config, stats, feature_config, device)

    def reset(self) -> None:
        """Call at the start of every episode: forgets queued and ensembled actions."""
        self.action_queue: deque[np.ndarray] = deque()
        self.ensembler = (
            None
            if self.config.temporal_ensemble_coeff is None
            else TemporalEnsembler(self.config.temporal_ensemble_coeff, self.config.chunk_size)
        )

    # --- inference ---

    def observation_to_batch(self, observation: Mapping[str, np.ndarray]) -> dict[str, Tensor]:
        """Unbatched numpy observation -> batch of one on the device, with the state normalised."""
        keys = [*self.config.image_keys, "observation.state"]
        if self.config.use_audio:
            keys.append("observation.audio")
        batch = {}
        for key in keys:
            if key not in observation:
                raise KeyError(f"observation is missing {key!r}")
            batch[key] = torch.as_tensor(np.asarray(observation[key]), device=self.device)[None]
        state = batch["observation.state"].float()
        batch["observation.state"] = normalize(state, self._state_mean, self._state_std)
        if "observation.audio" in batch:
            batch["observation.audio"] = batch["observation.audio"].float()
        return batch

    @torch.no_grad()
    def predict_chunk(self, observation: Mapping[str, np.ndarray]) -> np.ndarray:
        """The full predicted chunk (chunk_size, action_dim) in robot units (float32)."""
        self.model.eval()
        actions, _ = self.model(self.observation_to_batch(observation))
        actions = actions[0].float().cpu().numpy()
        return unnormalize(actions, self.stats["action"]["mean"], self.stats["action"]["std"]).astype(np.float32)

    def select_action(self, observation: Mapping[str, np.ndarray]) -> np.ndarray:
        """One action (action_dim,) in robot units for this control step."""
        if self.ensembler is not None:
            return self.ensembler.update(self.predict_chunk(observation)).astype(np.float32)
        if not self.action_queue:
            self.action_queue.extend(self.predict_chunk(observation)[: self.config.n_action_steps])
        return self.action_queue.popleft()

    # --- persistence ---

    def save(self, folder: str | Path) -> Path:
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        config = {"format": FORMAT, "act": self.config.to_dict(), "feature_config": self.feature_config}
        (folder / "config.json").write_text(json.dumps(config, indent=2) + "\n")
        state = {k: v.detach().cpu().contiguous() for k, v in self.model.state_dict().items()}
        save_file(state, str(folder / "model.safetensors"))
        stats = {
            f"{feature}.{name}": torch.from_numpy(value)
            for feature, values in self.stats.items()
            for name, value in values.items()
        }
        save_file(stats, str(folder / "stats.safetensors"))
        return folder

    @classmethod
    def load(cls, folder: str | Path, device: str | torch.device = "cpu") -> "ACTPolicy":
        """The policy saved in a run folder; ``MicCheckError`` for a missing, damaged or other kind of run."""
        from ..run_folder import ACT as ACT_RUN, built, load_tensors, loaded, read_config

        folder = Path(folder)
        saved = read_config(folder, ACT_RUN)
        if saved.get("format") != FORMAT:
            from miccheck_data.errors import MicCheckError

            raise MicCheckError(folder / "config.json", "format", f"{saved.get('format')!r}, expected {FORMAT!r}")
        config = built(folder / "config.json", "ACT policy", lambda: ACTConfig.from_dict(saved["act"]))
        # The saved weights already contain the backbone: do not read the ImageNet file again.
        model = built(folder / "config.json", "ACT policy",
                      lambda: ACT(dataclasses.replace(config, pretrained_backbone_path=None)))
        weights = load_tensors(folder / "model.safetensors")
        flat = load_tensors(folder / "stats.safetensors")
        loaded(folder / "model.safetensors", lambda: model.load_state_dict(weights))
        stats: dict[str, dict[str, np.ndarray]] = {}
        for key, value in flat.items():
            feature, _, name = key.rpartition(".")
            stats.setdefault(feature, {})[name] = value.numpy()
        return built(folder / "stats.safetensors", "ACT policy",
                     lambda: cls(model, config, stats, saved.get("feature_config", {}), device))
