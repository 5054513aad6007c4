"""Configuration of the ACT policy (Action Chunking with Transformers) with audio tokens.

The field defaults are the paper's table (``ACTConfig.paper()``), which follows LeRobot's ACT
defaults. ``ACTConfig.small()`` is a cheap variant for CPU tests and demos. Named recipes (model,
view, training and evaluation settings together) are in ``presets.py``.

The config also declares what the policy reads from a dataset (LeRobot's "the config tells the
dataset what to load"): cameras, image size, state (with or without velocities), the causal audio
window and its log-Mel settings (``audio_features``, a typed ``LogMelConfig``), the action chunk
(``action_delta_indices``) and the control rate. ``frontend.policy_frames`` builds the view from it,
and the runtime (``runtime.ObservationEncoder``) reads the same fields, with no defaults of its own.

Batch keys the model reads (see ``model.py``):
    observation.images.<camera>  uint8   (B, 3, H, W)       one per name in ``camera_names``
    observation.state            float32 (B, state_dim)     normalised
    observation.audio            float32 (B, 1, n_mels, T)  normalised log-Mel, only if ``use_audio``
    action                       float32 (B, chunk_size, action_dim)  normalised, training only
    action_is_pad                bool    (B, chunk_size)                training only
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from miccheck_data.features import LogMelConfig

BACKBONES = ("resnet18", "tiny")
ACTIVATIONS = ("relu", "gelu")
LR_SCHEDULES = ("constant", "cosine")
DECODER_INPUTS = ("zeros", "queries", "queries+state")

# Fields stored as tuples; JSON turns them into lists, from_dict turns them back.
_TUPLE_FIELDS = ("camera_names", "image_size", "audio_channels")


@dataclass
class ACTConfig:
    # --- inputs and outputs ---
    camera_names: tuple[str, ...] = ("wrist",)  # batch key: observation.images.<name>
    image_size: tuple[int, int] = (480, 640)  # (H, W) of every camera
    state_dim: int = 6  # joints, twice that with state_velocity
    action_dim: int = 6
    control_rate_hz: float = 50.0  # the dataset's control rate (paper: 50 Hz)
    # Append joint velocities (backward difference x control rate) to the state. Experimental: made grasps
    # fail in closed loop (docs/architecture.md); no preset uses it.
    state_velocity: bool = False

    # --- action chunking ---
    chunk_size: int = 100  # actions predicted per forward pass
    n_action_steps: int = 100  # actions executed from each chunk before predicting again
    temporal_ensemble_coeff: float | None = None  # ACT paper uses 0.01; needs n_action_steps == 1

    # --- vision backbone ---
    # "resnet18": torchvision ResNet-18 up to layer4 with FrozenBatchNorm2d (the paper's backbone).
    # "tiny": five stride-2 conv layers (also stride 32), random init; only for fast CPU tests/demos.
    backbone: str = "resnet18"
    # Local file with torchvision ResNet-18 ImageNet weights (.pth state dict or .safetensors).
    # None: random init. Nothing is ever downloaded.
    pretrained_backbone_path: str | None = None
    replace_final_stride_with_dilation: bool = False
    # Spatial soft-argmax keypoints (Levine et al. 2016) from the stride-8 feature map: K expected (x, y)
    # image positions per camera, one extra token per camera. Stride-32 tokens place a small object only
    # to within a cell (a third of a 96x128 image); keypoints give sub-cell positions. 0: none (as in ACT).
    n_image_keypoints: int = 0

    # --- transformer ---
    pre_norm: bool = False  # False: post-norm, as in the paper
    dim_model: int = 512
    n_heads: int = 8
    dim_feedforward: int = 3200
    feedforward_activation: str = "relu"
    n_encoder_layers: int = 4
    n_decoder_layers: int = 1  # the original ACT code only ever used the first decoder layer
    # What the decoder's residual stream starts from. "zeros" (ACT, DETR): the learned queries enter only as
    # position embeddings of attention queries/keys, so an action's dependence on its place in the chunk
    # must come through attention weights alone, which DETR-style decoders learn slowly. "queries": the
    # stream also starts from the learned queries, so the feed-forward blocks see where in the chunk they are.
    # "queries+state": the queries plus the encoder's output at the state token, so every feed-forward block
    # sees position and context together (as an MLP from observation to chunk would).
    decoder_input: str = "zeros"
    dropout: float = 0.1

    # --- VAE (CVAE objective; latent is zero at inference) ---
    use_vae: bool = True
    latent_dim: int = 32
    n_vae_encoder_layers: int = 4
    kl_weight: float = 10.0

    # --- audio (pin microphone): log-Mel frame -> n_audio_tokens encoder tokens ---
    use_audio: bool = True  # False: the audio encoder does not exist and audio is not read
    audio_window_s: float = 0.2  # seconds of audio ending at each control frame (causal; paper: 0.2)
    n_audio_tokens: int = 1  # the audio window is split into this many time segments, one token each
    # log-Mel of the window; sample_rate is the recording's (input_sample_rate set when resampled)
    audio_features: LogMelConfig = field(default_factory=LogMelConfig.policy)
    audio_channels: tuple[int, ...] = (32, 64, 128)  # widths of the stride-2 conv layers

    # --- optimisation ---
    optimizer_lr: float = 1e-5
    optimizer_weight_decay: float = 1e-4
    optimizer_lr_backbone: float = 1e-5
    grad_clip_norm: float = 10.0
    lr_schedule: str = "constant"  # "constant" (ACT) or "cosine": linear warmup, then cosine decay to 5%
    lr_warmup_steps: int = 0

    def __post_init__(self) -> None:
        for name in _TUPLE_FIELDS:
            setattr(self, name, tuple(getattr(self, name)))
        if isinstance(self.audio_features, dict):
            self.audio_features = LogMelConfig(**self.audio_features)
        self.validate()

    def validate(self) -> None:
        def need(ok: bool, problem: str) -> None:
            if not ok:
                raise ValueError(f"ACTConfig: {problem}")

        need(len(self.camera_names) >= 1, "camera_names must name at least one camera")
        need(len(set(self.camera_names)) == len(self.camera_names), "camera_names has duplicates")
        need(len(self.image_size) == 2 and min(self.image_size) > 0,
             f"image_size must be (H, W), got {self.image_size}")
        need(self.state_dim > 0 and self.action_dim > 0, "state_dim and action_dim must be positive")
        need(self.chunk_size > 0, "chunk_size must be positive")
        need(1 <= self.n_action_steps <= self.chunk_size,
             f"n_action_steps must be in [1, chunk_size={self.chunk_size}], got {self.n_action_steps}")
        if self.temporal_ensemble_coeff is not None:
            need(self.n_action_steps == 1,
                 "temporal ensembling predicts every step: set n_action_steps=1 with temporal_ensemble_coeff")
        need(self.backbone in BACKBONES, f"backbone must be one of {BACKBONES}, got {self.backbone!r}")
        need(self.pretrained_backbone_path is None or self.backbone == "resnet18",
             "pretrained_backbone_path is only for backbone='resnet18'")
        need(self.dim_model % self.n_heads == 0, "dim_model must be divisible by n_heads")
        need(self.dim_model % 2 == 0, "dim_model must be even (2-D sinusoidal embeddings)")
        need(self.feedforward_activation in ACTIVATIONS,
             f"feedforward_activation must be one of {ACTIVATIONS}")
        need(self.n_encoder_layers >= 1 and self.n_decoder_layers >= 1, "need >= 1 encoder and decoder layer")
        need(not self.use_vae or (self.latent_dim > 0 and self.n_vae_encoder_layers >= 1),
             "use_vae needs latent_dim > 0 and n_vae_encoder_layers >= 1")
        need(self.latent_dim > 0, "latent_dim must be positive (the latent token is always present)")
        need(0.0 <= self.dropout < 1.0, "dropout must be in [0, 1)")
        need(self.n_audio_tokens >= 1, "n_audio_tokens must be >= 1")
        need(self.n_image_keypoints >= 0, "n_image_keypoints must be >= 0")
        need(self.decoder_input in DECODER_INPUTS, f"decoder_input must be one of {DECODER_INPUTS}")
        need(self.lr_schedule in LR_SCHEDULES, f"lr_schedule must be one of {LR_SCHEDULES}")
        need(self.audio_features.n_mels >= 1 and len(self.audio_channels) >= 1, "bad audio encoder settings")
        need(self.audio_window_s > 0, "audio_window_s must be positive")
        need(self.control_rate_hz > 0, "control_rate_hz must be positive")

    # --- derived names and the data contract ---
    @property
    def image_keys(self) -> tuple[str, ...]:
        return tuple(f"observation.images.{name}" for name in self.camera_names)

    @property
    def audio_n_mels(self) -> int:
        return self.audio_features.n_mels

    @property
    def audio_sample_rate(self) -> int:
        """Rate of the microphone samples the policy reads (before any resampling)."""
        return self.audio_features.input_sample_rate or self.audio_features.sample_rate

    @property
    def audio_window_samples(self) -> int:
        """Samples in one audio window at ``audio_sample_rate`` (as ``PolicyFrames`` cuts it)."""
        from miccheck_data.windowing import WindowSpec

        return WindowSpec(self.audio_window_s, align="causal").length(self.audio_sample_rate)

    @property
    def action_delta_indices(self) -> list[int]:
        """Control frames, relative to the observation's, whose actions make up one training chunk."""
        return list(range(self.chunk_size))

    # --- JSON round trip ---
    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)  # audio_features becomes a dict; __post_init__ turns it back
        for name in _TUPLE_FIELDS:
            d[name] = list(d[name])
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "ACTConfig":
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"ACTConfig.from_dict: unknown fields {unknown}")
        return cls(**d)

    # --- presets (the values live in presets.py) ---
    @classmethod
    def paper(cls, **overrides: Any) -> "ACTConfig":
        """The paper's table: ResNet-18, dim 512, 8 heads, FFN 3200, 4+1 layers, VAE (latent 32, 4 layers),
        chunk 100, dropout 0.1, KL weight 10, AdamW lr 1e-5 / wd 1e-4 / backbone lr 1e-5, grad clip 10,
        0.2 s of audio in one token."""
        from .presets import PAPER

        return PAPER.act_config(**overrides)

    @classmethod
    def small(cls, **overrides: Any) -> "ACTConfig":
        """The CPU-sized ACT of ``presets.SMALL`` (for tests and demos)."""
        from .presets import SMALL

        return SMALL.act_config(**overrides)

    @classmethod
    def _preset(cls, settings: dict[str, Any], overrides: dict[str, Any]) -> "ACTConfig":
        """``settings`` (a preset's) updated by ``overrides``. Unless one of them names ``n_action_steps``:
        execute whole chunks, or one step per chunk when ensembling."""
        merged = {**settings, **overrides}
        if "n_action_steps" not in overrides:
            if merged.get("temporal_ensemble_coeff") is not None:
                merged["n_action_steps"] = 1
            elif "n_action_steps" not in settings:
                merged["n_action_steps"] = merged.get("chunk_size", cls.chunk_size)
        return cls(**merged)
