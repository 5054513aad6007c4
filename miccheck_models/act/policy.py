"""ACTPolicy: the runtime around the ACT model.

Holds the model, its config (which also declares the policy's front end: cameras, image size, audio
window and log-Mel settings) and its normaliser (``ACTNormalizer``: state, action and audio statistics
as buffers). ``select_action`` turns one unbatched observation (as ``runtime.ObservationEncoder``
makes it) into one action in robot units, either by executing ``n_action_steps`` of each predicted
chunk (action queue) or, with ``temporal_ensemble_coeff``, by predicting every step and averaging all
predictions for the current step with weights w_i = exp(-m * i), i = 0 the oldest prediction.

Folder layout of ``save``/``load`` (format ``miccheck-act-policy/2``):
    config.json        {"format": ..., "act": ACTConfig.to_dict()}
    model.safetensors  model state dict
    stats.safetensors  "<feature>.mean" / "<feature>.std" for observation.state, action and (with audio)
                       observation.audio
``load`` also reads ``miccheck-act-policy/1`` folders (``legacy.py``).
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
from .normalize import ACTION, AUDIO, STATE, STD_EPS, ACTNormalizer, broadcast_stats

FORMAT = "miccheck-act-policy/2"
NORMALIZED_FEATURES = (STATE, ACTION, AUDIO)


def normalize_batch(batch: dict[str, Tensor], stats: Mapping[str, Mapping[str, Any]]) -> dict[str, Tensor]:
    """A shallow copy of a torch batch with every feature of ``stats`` ({feature: {"mean", "std"}}) that it
    holds normalised as ``ACTNormalizer`` does: observation.state and action per dimension,
    observation.audio (..., n_mels, frames) per Mel bin."""
    out = dict(batch)
    for feature in NORMALIZED_FEATURES:
        if feature in out and feature in stats:
            x = out[feature].float()
            mean, std = broadcast_stats(feature, np.asarray(stats[feature]["mean"]), np.asarray(stats[feature]["std"]), x)
            out[feature] = (x - mean) / (std + STD_EPS)
    return out


# ---------------------------------------------------------------------------------------------------
# Temporal ensembling (ACT paper, Algorithm 2)
# ---------------------------------------------------------------------------------------------------


class TemporalEnsembler:
    """Averages, for the current step, the actions that every still-live chunk predicted for it.

    A chunk predicted ``age`` steps ago covers the current step while age < chunk_size. Live chunks are
    ordered oldest first and weighted w_i = exp(-coeff * i), so the oldest prediction weighs most for
    coeff > 0 (same weighting as LeRobot's ACTTemporalEnsembler), all alike for 0 and the newest most for
    coeff < 0 (the far ends of old chunks, which hedge over what may come, weigh least).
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
        stats: Mapping[str, Mapping[str, Any]] | ACTNormalizer,
        device: str | torch.device = "cpu",
    ):
        """``stats``: {feature: {"mean", "std"}} for observation.state, action and, with audio,
        observation.audio (per Mel bin), or a ready ``ACTNormalizer``."""
        self.config = config
        self.device = torch.device(device)
        normalizer = stats if isinstance(stats, ACTNormalizer) else ACTNormalizer(config, stats)
        self.normalizer = normalizer.to(self.device)
        self.model = model.to(self.device).eval()
        self.reset()

    @classmethod
    def from_config(
        cls,
        config: ACTConfig,
        stats: Mapping[str, Mapping[str, Any]],
        device: str | torch.device = "cpu",
    ) -> "ACTPolicy":
        """A policy around a freshly initialised ACT model."""
        return cls(ACT(config), config, stats, device)

    @property
    def stats(self) -> dict[str, dict[str, np.ndarray]]:
        """The normalisation statistics, {feature: {"mean", "std"}} (float32 numpy)."""
        return self.normalizer.stats()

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
        """Unbatched numpy observation (raw state, un-normalised log-Mel) -> normalised batch of one."""
        keys = [*self.config.image_keys, STATE]
        if self.config.use_audio:
            keys.append(AUDIO)
        batch = {}
        for key in keys:
            if key not in observation:
                raise KeyError(f"observation is missing {key!r}")
            batch[key] = torch.as_tensor(np.asarray(observation[key]), device=self.device)[None]
        return self.normalizer(batch)

    @torch.no_grad()
    def predict_chunk(self, observation: Mapping[str, np.ndarray]) -> np.ndarray:
        """The full predicted chunk (chunk_size, action_dim) in robot units (float32)."""
        self.model.eval()
        actions, _ = self.model(self.observation_to_batch(observation))
        return self.normalizer.unnormalize(ACTION, actions[0].float()).cpu().numpy().astype(np.float32)

    def needs_observation(self) -> bool:
        """Whether the next :meth:`select_action` predicts a chunk (and so reads its observation) rather than
        returning an action queued from the last chunk; a caller may skip encoding inputs when it is False."""
        return self.ensembler is not None or not self.action_queue

    def select_action(self, observation: Mapping[str, np.ndarray] | None) -> np.ndarray:
        """One action (action_dim,) in robot units for this control step (``observation`` may be None
        when :meth:`needs_observation` is False: the action comes from the queue)."""
        if self.ensembler is not None:
            return self.ensembler.update(self.predict_chunk(observation)).astype(np.float32)
        if not self.action_queue:
            self.action_queue.extend(self.predict_chunk(observation)[: self.config.n_action_steps])
        return self.action_queue.popleft()

    # --- persistence ---

    def save(self, folder: str | Path) -> Path:
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        config = {"format": FORMAT, "act": self.config.to_dict()}
        (folder / "config.json").write_text(json.dumps(config, indent=2) + "\n")
        state = {k: v.detach().cpu().contiguous() for k, v in self.model.state_dict().items()}
        save_file(state, str(folder / "model.safetensors"))
        save_file(self.normalizer.to_tensors(), str(folder / "stats.safetensors"))
        return folder

    @classmethod
    def load(cls, folder: str | Path, device: str | torch.device = "cpu") -> "ACTPolicy":
        """The policy saved in a run folder (format 2, or 1 through ``legacy.py``); ``MicCheckError`` for a
        missing, damaged or other kind of run."""
        from ..run_folder import ACT as ACT_RUN, built, load_tensors, loaded, read_config
        from .legacy import FORMAT_V1, upgrade_v1

        folder = Path(folder)
        saved = read_config(folder, ACT_RUN)
        flat = load_tensors(folder / "stats.safetensors")
        stats = ACTNormalizer.stats_from_tensors(flat)
        if saved.get("format") == FORMAT_V1:
            act, stats = built(folder / "config.json", "ACT policy (format 1)", lambda: upgrade_v1(saved, stats))
        elif saved.get("format") == FORMAT:
            act = saved.get("act")
        else:
            from miccheck_data.errors import MicCheckError

            raise MicCheckError(folder / "config.json", "format", f"{saved.get('format')!r}, expected {FORMAT!r}")
        config = built(folder / "config.json", "ACT policy", lambda: ACTConfig.from_dict(act))
        # The saved weights already contain the backbone: do not read the ImageNet file again.
        model = built(folder / "config.json", "ACT policy",
                      lambda: ACT(dataclasses.replace(config, pretrained_backbone_path=None)))
        weights = load_tensors(folder / "model.safetensors")
        loaded(folder / "model.safetensors", lambda: model.load_state_dict(weights))
        return built(folder / "stats.safetensors", "ACT policy", lambda: cls(model, config, stats, device))
