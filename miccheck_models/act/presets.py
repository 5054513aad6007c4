"""Named ACT recipes: one frozen object per documented configuration.

A preset holds everything that makes a result: the model (``ACTConfig`` fields over the paper's
table), what the policy reads (chunk, audio window and tokens, image size), how it is trained (steps,
batch, oversampling; the learning-rate schedule is an ``ACTConfig`` field) and how it is run
(``n_action_steps``, temporal ensembling). A field left ``None`` takes the paper's value
(``ACTConfig``'s field default); the dataset supplies cameras, state/action sizes, the control rate
and the recording's audio rate.

    paper          the paper's table (the ACTConfig defaults)
    small          a CPU-sized ACT for tests and demos
    sound-sorting  the reported simulated sound-sorting table: small with a longer audio window in
                   several tokens, motion oversampling, more steps and part of each chunk executed
    material-sorting  simulated material sorting: sound-sorting's recipe run with temporal ensembling
    unplugging     the simulated unplugging task: sound-sorting's recipe, temporal ensembling toward the newest
    pick-and-pour  simulated pick-and-pour: sound-sorting's view, uniform frames, temporal ensembling

``miccheck train act --preset NAME``, ``python -m miccheck_models.act.train`` (torchrun) and
``benchmarks/bench_act_ablation.py`` all resolve a preset through ``ACTTrainConfig.from_preset``; the
run folder keeps the resolved preset (``train_config.json``) and its ``ACTConfig`` (``config.json``),
so ``miccheck eval act RUN`` runs the policy as the preset says.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Mapping

if TYPE_CHECKING:
    from .config import ACTConfig
# No torch here: the `miccheck` parser lists the presets before it chooses the OpenMP policy.

DEFAULT_PRESET = "paper"
# ACTConfig fields a preset may not set: they come from the dataset.
DATASET_FIELDS = ("camera_names", "image_size", "state_dim", "action_dim", "control_rate_hz")

# ACTConfig names of the preset's view and evaluation fields.
_VIEW_AND_EVAL = {"chunk_size": "chunk_size", "audio_window_s": "audio_window_s", "audio_tokens": "n_audio_tokens",
                  "image_size": "image_size", "n_action_steps": "n_action_steps",
                  "temporal_ensemble_coeff": "temporal_ensemble_coeff"}


@dataclass(frozen=True)
class ACTPreset:
    """One recipe. ``None``: the paper's value (the ``ACTConfig`` default) or, for ``image_size``, the
    dataset's own.

    Args:
        name: what ``--preset`` calls it.
        summary: one line for ``--help`` and the run folder.
        model: ``ACTConfig`` fields over the paper's table (backbone, widths, optimiser, lr schedule).
        chunk_size: actions per predicted chunk (``ACTConfig.action_delta_indices``).
        audio_window_s: seconds of audio ending at each control frame.
        audio_tokens: encoder tokens the audio window is split into (``ACTConfig.n_audio_tokens``).
        image_size: (H, W) every camera is resized to.
        steps: optimiser steps.
        batch_size: frames per step.
        oversample_motion: K of ``ACTTrainConfig.oversample_motion`` (0: uniform sampling).
        n_action_steps: actions executed from each chunk before predicting again (None: whole chunks).
        temporal_ensemble_coeff: ACT's temporal ensembling coefficient (None: off).
        image_shift_px: ``ACTTrainConfig.image_shift_px``, random shifts of the training images (0: off).
    """

    name: str
    summary: str
    model: Mapping[str, Any] = field(default_factory=dict)
    chunk_size: int | None = None
    audio_window_s: float | None = None
    audio_tokens: int | None = None
    image_size: tuple[int, int] | None = None
    steps: int = 3000
    batch_size: int = 16
    oversample_motion: float = 0.0
    n_action_steps: int | None = None
    temporal_ensemble_coeff: float | None = None
    image_shift_px: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "model", MappingProxyType(dict(self.model)))
        taken = sorted(set(self.model) & (set(DATASET_FIELDS) | set(_VIEW_AND_EVAL.values())))
        if taken:
            raise ValueError(f"preset {self.name!r}: set {taken} through the preset's own fields or the dataset")

    def model_settings(self) -> dict[str, Any]:
        """The ``ACTConfig`` fields this preset sets (model, view and evaluation), by ACTConfig name."""
        out = dict(self.model)
        for field_name, config_name in _VIEW_AND_EVAL.items():
            value = getattr(self, field_name)
            if value is not None:
                out[config_name] = tuple(value) if field_name == "image_size" else value
        return out

    def act_config(self, **overrides: Any) -> "ACTConfig":
        """``ACTConfig`` of this preset, updated by ``overrides`` (ACTConfig field names)."""
        from .config import ACTConfig

        return ACTConfig._preset(self.model_settings(), overrides)

    def describe(self) -> str:
        """``summary`` plus the preset's own view, training and evaluation values (for ``--help``)."""
        names = ("chunk_size", "audio_window_s", "audio_tokens", "image_size", "steps", "batch_size",
                 "oversample_motion", "n_action_steps", "temporal_ensemble_coeff", "image_shift_px")
        values = [f"{n}={getattr(self, n)}" for n in names if getattr(self, n) not in (None, 0.0)]
        return f"{self.summary}: {', '.join(values)}"

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe: tuples become lists."""
        def plain(value):
            return list(value) if isinstance(value, tuple) else value

        d = {f.name: plain(getattr(self, f.name)) for f in dataclasses.fields(self)}
        d["model"] = {k: plain(v) for k, v in self.model.items()}
        return d


PAPER = ACTPreset(
    name="paper",
    summary="the paper's table (ResNet-18, full-size transformer)",
)

# Why each setting (measured; the stories are in docs/architecture.md): the tiny backbone is trained from
# scratch, so it gets the transformer's lr; 32 soft-argmax keypoints place the cap to within a grasp; the
# decoder stream starting from the queries plus the encoded state learns motion within a chunk (the shake).
SMALL = ACTPreset(
    name="small",
    summary="CPU-sized, for tests and demos (tiny conv backbone, small transformer, image keypoints)",
    model={
        "backbone": "tiny",
        "dim_model": 128,
        "n_heads": 4,
        "dim_feedforward": 256,
        "n_encoder_layers": 2,
        "n_decoder_layers": 1,
        "latent_dim": 16,
        "n_vae_encoder_layers": 1,
        "audio_channels": (16, 32, 64),
        "n_image_keypoints": 32,
        "decoder_input": "queries+state",
        "optimizer_lr": 3e-4,
        "optimizer_lr_backbone": 3e-4,
        "lr_schedule": "cosine",
        "lr_warmup_steps": 200,
    },
    chunk_size=50,
    image_size=(96, 128),
)

# The reported sound-sorting table (benchmarks/bench_act_ablation.py): the audio window as five 0.2 s tokens,
# frames drawn by chunk acceleration (without it the policy never learned the shake), part of each chunk
# executed (the number chosen on scene sets 4000 and 5000, which the table does not use).
SOUND_SORTING = dataclasses.replace(
    SMALL,
    name="sound-sorting",
    summary="the reported sound-sorting table (small, longer audio in several tokens, motion oversampling)",
    audio_window_s=1.0,
    audio_tokens=5,
    steps=12000,
    oversample_motion=3.0,
    n_action_steps=40,
)

# Simulated material sorting (recorders/sim/material_sorting): sound sorting's recipe, the paper's protocol of
# 20 demonstrations, 10 per condition (film / paper), run with ACT's temporal ensembling (0.01: a chunk
# every step, averaged). Executing 40 actions of each chunk, the chunk that carries the pad to its bin was
# predicted after the slide had left the audio window (benchmarks/probe_rollout_listening.py); on scene
# seed 4000 (demo seed 0, 1 s window) temporal ensembling sorted 23/30 where 40 actions per chunk sorted
# 15/30 (benchmarks/results/act_material-sorting_demos0_*_scene4000*).
MATERIAL_SORTING = dataclasses.replace(
    SOUND_SORTING,
    name="material-sorting",
    summary="simulated material sorting (sound sorting's recipe, temporal ensembling; 20 demonstrations, 10 film "
            "and 10 paper)",
    n_action_steps=1,
    temporal_ensemble_coeff=0.01,
)

# The simulated unplugging task (recorders/sim/unplugging; the paper's protocol: 20 demonstrations, 10 per
# condition): sound-sorting's recipe run with temporal ensembling weighted toward the newest chunks (-0.1).
# After the release click a policy has 0.83 s (2.5 mm at the demonstrated 3 mm/s) to stop pulling before it
# yanks; the 1 s audio window keeps the click in view while it stops. While it pulls a tight plug, the far
# ends of older chunks hedge over a lift that may come, and averaging them in (0.01, the oldest weighing
# most) raised the tool 4-7 mm until the jaws slid off the seated plug. Chosen on scene seed 4000 (demo
# seed 0, vision+audio): -0.1 24/30, -0.05 23/30, 0.01 15/30, 10 actions of each chunk executed 11/30
# (vision only 8/30 at 0.01, 10/30 at 10 actions) (benchmarks/results/act_unplugging_demos0_*_scene4000*).
UNPLUGGING = dataclasses.replace(
    SOUND_SORTING,
    name="unplugging",
    summary="the simulated unplugging task (sound-sorting's recipe, temporal ensembling toward the newest chunks)",
    n_action_steps=1,
    temporal_ensemble_coeff=-0.1,
)

# Simulated pick-and-pour (recorders/sim/pick_and_pour; the paper's protocol: 20 demonstrations, 10 soft and
# 10 stiff caps): sound-sorting's view, frames sampled uniformly (the closing is slow, the motion
# oversampling would draw it rarely), run with temporal ensembling (0.01), since the policy has to stop
# closing when the press noise says the grip is firm, within a 0.3-0.6 s window. Chosen on scene seeds
# 4000-4001 (demo seed 0): vision+audio 13/32 with temporal ensembling, 0/32 executing 10 actions of each
# chunk (vision only 7/32 and 0/32) (benchmarks/results/act_pick-and-pour_demos0_*_scenes4000-4001*).
PICK_AND_POUR = dataclasses.replace(
    SOUND_SORTING,
    name="pick-and-pour",
    summary="simulated pick-and-pour (sound-sorting's view, uniform frames, temporal ensembling)",
    oversample_motion=0.0,
    n_action_steps=1,
    temporal_ensemble_coeff=0.01,
)

PRESETS: dict[str, ACTPreset] = {p.name: p for p in (PAPER, SMALL, SOUND_SORTING, MATERIAL_SORTING, UNPLUGGING, PICK_AND_POUR)}


def get_preset(preset: str | ACTPreset) -> ACTPreset:
    """The preset called ``preset`` (or ``preset`` itself); ``ValueError`` naming the known ones."""
    if isinstance(preset, ACTPreset):
        return preset
    try:
        return PRESETS[preset]
    except KeyError:
        raise ValueError(f"unknown ACT preset {preset!r}; known: {', '.join(PRESETS)}") from None
