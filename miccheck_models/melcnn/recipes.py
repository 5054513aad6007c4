"""Named Mel-CNN recipes: what ``miccheck train melcnn --recipe NAME`` uses for every flag left out.

``default``  the shipped recipe, for real (small, imbalanced) sets: at most 200 epochs with early
             stopping on validation (patience 20), class-balanced loss, waveform augmentation, and a
             pooling that keeps 4 coarse Mel bands (``freq_bands=4``).
``paper``    the paper's protocol: 2000 epochs, no early stopping, Adam 3e-4, batch 32, plain
             cross-entropy, no augmentation (so each window's log-Mel is computed once and the
             epochs train from the cached features), global average pooling (``freq_bands=1``).
             Max-pooling after blocks 1-2 (``pool=2``) and dropout 0.2 stay as shipped: the paper
             does not mention either. The split stays the chosen one (``--split``, grouped by
             episode by default; the paper's window-level split is ``--split window``); the
             checkpoint is still chosen on validation and reported on test beside the last epoch.

A recipe is two dicts of overrides: ``TrainConfig`` fields and ``MelCNNConfig`` fields.
"""
from __future__ import annotations

from dataclasses import fields

from miccheck_data.errors import MicCheckError

from .config import MelCNNConfig
from .train import TrainConfig

RECIPES: dict[str, dict[str, dict]] = {
    "default": {"train": {}, "model": {}},
    "paper": {"train": {"epochs": 2000, "patience": None, "lr": 3e-4, "batch_size": 32, "augment": False,
                        "balance": False},
              "model": {"freq_bands": 1}},
}


def recipe(name: str, train: dict | None = None, model: dict | None = None) -> tuple[TrainConfig, dict]:
    """``(TrainConfig, MelCNNConfig overrides)`` of recipe ``name``, with the explicit ``train`` / ``model``
    settings (those not None) taking precedence over the recipe's."""
    if name not in RECIPES:
        raise MicCheckError(None, "recipe", f"unknown Mel-CNN recipe {name!r} (known: {', '.join(RECIPES)})")
    given_t = {k: v for k, v in (train or {}).items() if v is not None}
    given_m = {k: v for k, v in (model or {}).items() if v is not None}
    known_t, known_m = {f.name for f in fields(TrainConfig)}, {f.name for f in fields(MelCNNConfig)}
    for what, given, known in (("train", given_t, known_t), ("model", given_m, known_m)):
        unknown = set(given) - known
        if unknown:
            raise MicCheckError(None, "recipe", f"unknown {what} settings: {', '.join(sorted(unknown))}")
    tc = TrainConfig(**{**RECIPES[name]["train"], **given_t})
    return tc, {**RECIPES[name]["model"], **given_m}
