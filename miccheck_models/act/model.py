"""ACT: Action Chunking with Transformers (Zhao et al. 2023), with audio tokens from a pin microphone.

Follows LeRobot's ``modeling_act.py`` closely (same modules, same parameter names, same parameter
count), with two differences: tensors are batch-first (B, S, D) throughout, and an optional audio
encoder adds ``n_audio_tokens`` tokens to the transformer encoder's input.

Data flow (training; at inference the VAE encoder is skipped and the latent is zero):

    action chunk, state ──► VAE encoder ──► (mu, logvar) ──► latent z
                                                               │
    [z, state, audio..., image feature pixels...] ──► transformer encoder ──► memory
    chunk_size learned queries ──► transformer decoder (cross-attends memory) ──► action head

Encoder token order: latent, state, audio tokens (learned 1-D position embeddings), then the image
feature-map pixels of every camera (fixed 2-D sinusoidal position embeddings).
"""
from __future__ import annotations

import math
from collections import OrderedDict
from pathlib import Path

import torch
import torch.nn.functional as F
import torchvision
from torch import Tensor, nn
from torchvision.ops import FrozenBatchNorm2d

from ..device import bfloat16_supported
from .config import ACTConfig

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


# ---------------------------------------------------------------------------------------------------
# Position embeddings
# ---------------------------------------------------------------------------------------------------


def sinusoidal_1d(num_positions: int, dim: int) -> Tensor:
    """(num_positions, dim) fixed sinusoidal embeddings of "Attention is all you need" (sin on even
    channels, cos on odd ones). Computed in float64 like the original code, returned as float32."""
    position = torch.arange(num_positions, dtype=torch.float64)[:, None]
    channel = torch.arange(dim)
    angle = position / torch.pow(10000.0, 2 * (channel // 2).double() / dim)
    return torch.where(channel % 2 == 0, angle.sin(), angle.cos()).float()


def sinusoidal_2d(height: int, width: int, dim: int, device: torch.device) -> Tensor:
    """(height * width, dim) fixed 2-D sinusoidal embeddings of a feature map, row-major like
    ``flatten(2)``. The first dim/2 channels encode the row, the last dim/2 the column; positions run
    1..H and 1..W scaled to (0, 2*pi] and sin/cos are interleaved (as in DETR, ACT and LeRobot)."""
    half = dim // 2
    eps, temperature = 1e-6, 10000
    y = torch.arange(1, height + 1, dtype=torch.float32, device=device)
    x = torch.arange(1, width + 1, dtype=torch.float32, device=device)
    y = y / (height + eps) * 2 * math.pi
    x = x / (width + eps) * 2 * math.pi
    inverse_frequency = temperature ** (2 * (torch.arange(half, device=device) // 2) / half)

    def interleave(angle: Tensor) -> Tensor:  # (N, half) -> (N, half), [sin, cos, sin, cos, ...]
        return torch.stack((angle[:, 0::2].sin(), angle[:, 1::2].cos()), dim=-1).flatten(1)

    pos_y = interleave(y[:, None] / inverse_frequency)  # (H, half)
    pos_x = interleave(x[:, None] / inverse_frequency)  # (W, half)
    pos_y = pos_y[:, None, :].expand(height, width, half)
    pos_x = pos_x[None, :, :].expand(height, width, half)
    pos = torch.cat((pos_y, pos_x), dim=-1)  # (H, W, dim)
    return pos.reshape(height * width, dim)


# ---------------------------------------------------------------------------------------------------
# Transformer layers (DETR-style: position embeddings are added to queries and keys at every layer)
# ---------------------------------------------------------------------------------------------------


def activation_fn(name: str):
    return {"relu": F.relu, "gelu": F.gelu}[name]


class EncoderLayer(nn.Module):
    def __init__(self, config: ACTConfig):
        super().__init__()
        d = config.dim_model
        self.self_attn = nn.MultiheadAttention(d, config.n_heads, dropout=config.dropout, batch_first=True)
        self.linear1 = nn.Linear(d, config.dim_feedforward)
        self.dropout = nn.Dropout(config.dropout)
        self.linear2 = nn.Linear(config.dim_feedforward, d)
        self.norm1 = nn.LayerNorm(d)
        self.norm2 = nn.LayerNorm(d)
        self.dropout1 = nn.Dropout(config.dropout)
        self.dropout2 = nn.Dropout(config.dropout)
        self.activation = activation_fn(config.feedforward_activation)
        self.pre_norm = config.pre_norm

    def forward(self, x: Tensor, pos: Tensor, key_padding_mask: Tensor | None = None) -> Tensor:
        # Self-attention block.
        h = self.norm1(x) if self.pre_norm else x
        q = k = h + pos
        x = x + self.dropout1(self.self_attn(q, k, h, key_padding_mask=key_padding_mask, need_weights=False)[0])
        if not self.pre_norm:
            x = self.norm1(x)
        # Feed-forward block.
        h = self.norm2(x) if self.pre_norm else x
        x = x + self.dropout2(self.linear2(self.dropout(self.activation(self.linear1(h)))))
        if not self.pre_norm:
            x = self.norm2(x)
        return x


class Encoder(nn.Module):
    def __init__(self, config: ACTConfig, num_layers: int):
        super().__init__()
        self.layers = nn.ModuleList([EncoderLayer(config) for _ in range(num_layers)])
        self.norm = nn.LayerNorm(config.dim_model) if config.pre_norm else nn.Identity()

    def forward(self, x: Tensor, pos: Tensor, key_padding_mask: Tensor | None = None) -> Tensor:
        for layer in self.layers:
            x = layer(x, pos, key_padding_mask)
        return self.norm(x)


class DecoderLayer(nn.Module):
    def __init__(self, config: ACTConfig):
        super().__init__()
        d = config.dim_model
        self.self_attn = nn.MultiheadAttention(d, config.n_heads, dropout=config.dropout, batch_first=True)
        self.multihead_attn = nn.MultiheadAttention(d, config.n_heads, dropout=config.dropout, batch_first=True)
        self.linear1 = nn.Linear(d, config.dim_feedforward)
        self.dropout = nn.Dropout(config.dropout)
        self.linear2 = nn.Linear(config.dim_feedforward, d)
        self.norm1 = nn.LayerNorm(d)
        self.norm2 = nn.LayerNorm(d)
        self.norm3 = nn.LayerNorm(d)
        self.dropout1 = nn.Dropout(config.dropout)
        self.dropout2 = nn.Dropout(config.dropout)
        self.dropout3 = nn.Dropout(config.dropout)
        self.activation = activation_fn(config.feedforward_activation)
        self.pre_norm = config.pre_norm

    def forward(self, x: Tensor, memory: Tensor, query_pos: Tensor, memory_pos: Tensor) -> Tensor:
        # Self-attention among the action queries.
        h = self.norm1(x) if self.pre_norm else x
        q = k = h + query_pos
        x = x + self.dropout1(self.self_attn(q, k, h, need_weights=False)[0])
        if not self.pre_norm:
            x = self.norm1(x)
        # Cross-attention to the encoder output.
        h = self.norm2(x) if self.pre_norm else x
        attn = self.multihead_attn(h + query_pos, memory + memory_pos, memory, need_weights=False)[0]
        x = x + self.dropout2(attn)
        if not self.pre_norm:
            x = self.norm2(x)
        # Feed-forward block.
        h = self.norm3(x) if self.pre_norm else x
        x = x + self.dropout3(self.linear2(self.dropout(self.activation(self.linear1(h)))))
        if not self.pre_norm:
            x = self.norm3(x)
        return x


class Decoder(nn.Module):
    def __init__(self, config: ACTConfig):
        super().__init__()
        self.layers = nn.ModuleList([DecoderLayer(config) for _ in range(config.n_decoder_layers)])
        self.norm = nn.LayerNorm(config.dim_model)

    def forward(self, x: Tensor, memory: Tensor, query_pos: Tensor, memory_pos: Tensor) -> Tensor:
        for layer in self.layers:
            x = layer(x, memory, query_pos, memory_pos)
        return self.norm(x)


# ---------------------------------------------------------------------------------------------------
# Vision backbone and audio encoder
# ---------------------------------------------------------------------------------------------------


def build_backbone(config: ACTConfig) -> tuple[nn.Module, int]:
    """Image feature extractor (stride 32) and its number of output channels.

    "resnet18": torchvision ResNet-18 up to layer4 (no avgpool/fc) with FrozenBatchNorm2d; submodule
    names match LeRobot's IntermediateLayerGetter (conv1, bn1, layer1..layer4). ImageNet weights are
    loaded only from ``config.pretrained_backbone_path`` when given, otherwise random init.
    """
    if config.backbone == "tiny":
        widths = (3, 32, 64, 128, 128, 256)
        layers: list[nn.Module] = []
        for c_in, c_out in zip(widths[:-1], widths[1:]):
            layers += [nn.Conv2d(c_in, c_out, 3, stride=2, padding=1), nn.GroupNorm(8, c_out), nn.ReLU()]
        return nn.Sequential(*layers), widths[-1]

    resnet = torchvision.models.resnet18(
        weights=None,
        norm_layer=FrozenBatchNorm2d,
        replace_stride_with_dilation=[False, False, config.replace_final_stride_with_dilation],
    )
    if config.pretrained_backbone_path is not None:
        state = load_resnet_state_dict(config.pretrained_backbone_path)
        missing, unexpected = resnet.load_state_dict(state, strict=False)
        missing = [k for k in missing if not k.startswith("fc.")]
        if missing or unexpected:
            raise ValueError(
                f"{config.pretrained_backbone_path}: not a torchvision ResNet-18 state dict "
                f"(missing {missing[:5]}, unexpected {unexpected[:5]})"
            )
    names = ("conv1", "bn1", "relu", "maxpool", "layer1", "layer2", "layer3", "layer4")
    backbone = nn.Sequential(OrderedDict((name, getattr(resnet, name)) for name in names))
    return backbone, resnet.fc.in_features


#: Where each backbone reaches stride 8 (128 channels): the map the keypoints are read from.
_STRIDE8_SPLIT = {"tiny": 9, "resnet18": 6}  # tiny: 3 conv blocks; resnet18: conv1 .. layer2
_STRIDE8_CHANNELS = 128


class SpatialSoftArgmax(nn.Module):
    """Feature map (B, C, h, w) -> (B, K, 2): the expected (x, y) in [-1, 1] under a softmax over the
    image of each of K learned 1x1-conv keypoint maps (Levine et al., 2016)."""

    def __init__(self, in_channels: int, n_keypoints: int):
        super().__init__()
        self.conv = nn.Conv2d(in_channels, n_keypoints, kernel_size=1)

    def forward(self, x: Tensor) -> Tensor:
        logits = self.conv(x)
        h, w = logits.shape[-2:]
        weights = logits.flatten(2).softmax(dim=-1)  # (B, K, h*w)
        ys = torch.linspace(-1.0, 1.0, h, device=x.device, dtype=weights.dtype)
        xs = torch.linspace(-1.0, 1.0, w, device=x.device, dtype=weights.dtype)
        gy, gx = torch.meshgrid(ys, xs, indexing="ij")
        return weights @ torch.stack([gx.flatten(), gy.flatten()], dim=-1)  # (B, K, 2)


def load_resnet_state_dict(path: str | Path) -> dict[str, Tensor]:
    """Read a local ResNet state dict (.safetensors, or a torch .pth/.pt holding a plain state dict)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: pretrained backbone weights not found (nothing is downloaded)")
    if path.suffix == ".safetensors":
        from safetensors.torch import load_file

        return load_file(str(path))
    state = torch.load(path, map_location="cpu", weights_only=True)
    return state.get("state_dict", state) if isinstance(state, dict) else state


class AudioEncoder(nn.Module):
    """Log-Mel frame (B, 1, n_mels, T) -> (B, n_audio_tokens, dim_model).

    Stride-2 3x3 convs (GroupNorm, ReLU), then adaptive average pooling to (4 mel bands x n_tokens time
    segments), so any T works; each token is a linear map of one time segment's (channels x 4 bands)
    features, which keeps a coarse spectral shape.
    """

    freq_bins = 4

    def __init__(self, config: ACTConfig):
        super().__init__()
        layers: list[nn.Module] = []
        c_in = 1
        for c_out in config.audio_channels:
            conv = nn.Conv2d(c_in, c_out, 3, stride=2, padding=1)
            layers += [conv, nn.GroupNorm(math.gcd(8, c_out), c_out), nn.ReLU()]
            c_in = c_out
        self.convs = nn.Sequential(*layers)
        self.pool = nn.AdaptiveAvgPool2d((self.freq_bins, config.n_audio_tokens))
        self.proj = nn.Linear(c_in * self.freq_bins, config.dim_model)

    def forward(self, mel: Tensor) -> Tensor:
        x = self.pool(self.convs(mel))  # (B, C, 4, n_tokens)
        x = x.flatten(1, 2).transpose(1, 2)  # (B, n_tokens, C * 4)
        return self.proj(x)


# ---------------------------------------------------------------------------------------------------
# ACT
# ---------------------------------------------------------------------------------------------------


INFERENCE_PRECISIONS = ("float32", "bfloat16")


class ACT(nn.Module):
    def __init__(self, config: ACTConfig):
        super().__init__()
        self.config = config
        self.inference_precision = "float32"  # of the eval-mode backbone: set_inference_precision
        d = config.dim_model

        # ImageNet normalisation of uint8 images (not saved: constants).
        self.register_buffer("image_mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("image_std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)

        # VAE encoder (BERT-like): [CLS, state, action_1..action_chunk] -> CLS output -> (mu, logvar).
        if config.use_vae:
            self.vae_encoder = Encoder(config, config.n_vae_encoder_layers)
            self.vae_encoder_cls_embed = nn.Embedding(1, d)
            self.vae_encoder_robot_state_input_proj = nn.Linear(config.state_dim, d)
            self.vae_encoder_action_input_proj = nn.Linear(config.action_dim, d)
            self.vae_encoder_latent_output_proj = nn.Linear(d, 2 * config.latent_dim)
            self.register_buffer("vae_encoder_pos_enc", sinusoidal_1d(2 + config.chunk_size, d).unsqueeze(0))

        # Image backbone (shared by all cameras) + 1x1 conv projection to dim_model.
        self.backbone, backbone_channels = build_backbone(config)
        self.encoder_img_feat_input_proj = nn.Conv2d(backbone_channels, d, kernel_size=1)
        n_keypoint_tokens = len(config.camera_names) if config.n_image_keypoints else 0
        if config.n_image_keypoints:
            self.image_keypoints = SpatialSoftArgmax(_STRIDE8_CHANNELS, config.n_image_keypoints)
            self.keypoint_input_proj = nn.Linear(2 * config.n_image_keypoints, d)

        # Audio encoder (absent, with no parameters, when use_audio is False).
        n_audio = config.n_audio_tokens if config.use_audio else 0
        if config.use_audio:
            self.audio_encoder = AudioEncoder(config)

        # Transformer encoder inputs: latent, state and audio tokens with learned position embeddings.
        self.encoder_robot_state_input_proj = nn.Linear(config.state_dim, d)
        self.encoder_latent_input_proj = nn.Linear(config.latent_dim, d)
        self.encoder_1d_feature_pos_embed = nn.Embedding(2 + n_audio + n_keypoint_tokens, d)

        # Transformer; the decoder's queries are learned embeddings, one per action in the chunk.
        self.encoder = Encoder(config, config.n_encoder_layers)
        self.decoder = Decoder(config)
        self.decoder_pos_embed = nn.Embedding(config.chunk_size, d)
        self.action_head = nn.Linear(d, config.action_dim)

        # Xavier-uniform init of the transformer's matrices, as in the original code.
        for p in [*self.encoder.parameters(), *self.decoder.parameters()]:
            if p.dim() > 1:
                nn.init.xavier_uniform_(p)

    # --- pieces of the forward pass ---

    def encode_latent(self, batch: dict[str, Tensor]) -> tuple[Tensor, Tensor | None, Tensor | None]:
        """Latent z (B, latent_dim) and (mu, logvar). Sampled from the VAE encoder when training with
        actions; zero (and mu = logvar = None) at inference or without the VAE."""
        state = batch["observation.state"]
        B = state.shape[0]
        if not (self.config.use_vae and self.training and "action" in batch):
            return state.new_zeros(B, self.config.latent_dim), None, None

        cls = self.vae_encoder_cls_embed.weight.expand(B, 1, -1)
        state_token = self.vae_encoder_robot_state_input_proj(state)[:, None]
        action_tokens = self.vae_encoder_action_input_proj(batch["action"])
        tokens = torch.cat([cls, state_token, action_tokens], dim=1)  # (B, 2 + chunk, D)

        not_pad = torch.zeros(B, 2, dtype=torch.bool, device=state.device)
        is_pad = batch.get("action_is_pad")
        if is_pad is None:
            is_pad = torch.zeros(B, self.config.chunk_size, dtype=torch.bool, device=state.device)
        key_padding_mask = torch.cat([not_pad, is_pad], dim=1)

        cls_out = self.vae_encoder(tokens, self.vae_encoder_pos_enc, key_padding_mask)[:, 0]
        mu, logvar = self.vae_encoder_latent_output_proj(cls_out).chunk(2, dim=-1)
        z = mu + (0.5 * logvar).exp() * torch.randn_like(mu)
        return z, mu, logvar

    def image_tokens(self, batch: dict[str, Tensor]) -> tuple[Tensor, Tensor, Tensor | None]:
        """Feature-map pixels of every camera as tokens (B, N, D), their 2-D position embeddings (N, D),
        and with ``n_image_keypoints`` one keypoint token per camera (B, cameras, D), else None."""
        tokens, pos, keypoints = [], [], []
        split = _STRIDE8_SPLIT[self.config.backbone]
        for key in self.config.image_keys:
            image = self.camera_image(batch, key)
            x = (image.float() / 255.0 - self.image_mean) / self.image_std
            if self.config.n_image_keypoints:
                mid = self.backbone[:split](x)  # stride 8
                features = self.backbone[split:](mid)
                keypoints.append(self.keypoint_input_proj(self.image_keypoints(mid).flatten(1)))
            else:
                features = self.backbone(x)  # (B, C, h, w)
            h, w = features.shape[-2:]
            tokens.append(self.encoder_img_feat_input_proj(features).flatten(2).transpose(1, 2))
            pos.append(sinusoidal_2d(h, w, self.config.dim_model, features.device))
        kp = torch.stack(keypoints, dim=1) if keypoints else None
        return torch.cat(tokens, dim=1), torch.cat(pos, dim=0), kp

    def camera_image(self, batch: dict[str, Tensor], key: str) -> Tensor:
        """``batch[key]``, checked: uint8 (B, 3, H, W) at the config's image size."""
        if key not in batch:
            raise KeyError(f"batch is missing {key!r} (camera_names={list(self.config.camera_names)})")
        image = batch[key]
        if image.dtype != torch.uint8 or image.dim() != 4 or image.shape[1] != 3:
            raise ValueError(f"{key}: expected uint8 (B, 3, H, W), got {image.dtype} {tuple(image.shape)}")
        if tuple(image.shape[-2:]) != tuple(self.config.image_size):
            raise ValueError(f"{key}: expected H, W = {self.config.image_size}, got {tuple(image.shape[-2:])}")
        return image

    def audio_tokens(self, batch: dict[str, Tensor]) -> Tensor:
        if "observation.audio" not in batch:
            raise KeyError("batch is missing 'observation.audio' (use_audio=True)")
        mel = batch["observation.audio"]
        if mel.dim() != 4 or mel.shape[1] != 1 or mel.shape[2] != self.config.audio_n_mels:
            raise ValueError(
                f"observation.audio: expected (B, 1, {self.config.audio_n_mels}, T), got {tuple(mel.shape)}"
            )
        return self.audio_encoder(mel.float())

    # --- forward and loss ---

    def set_inference_precision(self, precision: str) -> "ACT":
        """Precision of the image backbone in the eval-mode forward (``fast_eval``): ``"float32"`` (the
        default: equal to ``plain_forward`` up to float rounding) or ``"bfloat16"`` (its convolutions in
        bfloat16, for devices with fast bfloat16: CPUs with AMX or AVX512-BF16, GPUs from Ampere on; the
        rest stays float32, and chunks differ from float32 by about 1% of their spread). ``ValueError`` for
        another name or a device without bfloat16 support. Returns the module."""
        if precision not in INFERENCE_PRECISIONS:
            raise ValueError(f"inference precision {precision!r}: expected one of {', '.join(INFERENCE_PRECISIONS)}")
        if precision == "bfloat16" and not bfloat16_supported(self.image_mean.device):
            raise ValueError(f"inference precision bfloat16: {self.image_mean.device} has no fast bfloat16")
        self.inference_precision = precision
        return self

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, tuple[Tensor, Tensor] | None]:
        """Returns the action chunk (B, chunk_size, action_dim) (normalised units) and (mu, logvar) of
        the latent, or None when the latent is not sampled (eval mode, no VAE, or no actions).

        In eval mode without gradients (``torch.no_grad``/``inference_mode``) this is ``fast_eval.eval_forward``:
        the same function with batch norm and image normalisation folded into the convs, fused oneDNN
        kernels and cached position projections. ``plain_forward`` is this path always."""
        if not self.training and not torch.is_grad_enabled():
            from .fast_eval import eval_forward

            return eval_forward(self, batch)
        return self.plain_forward(batch)

    def plain_forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, tuple[Tensor, Tensor] | None]:
        """``forward`` step by step as written (the training path; the reference of the eval path)."""
        state = batch["observation.state"]
        B = state.shape[0]
        z, mu, logvar = self.encode_latent(batch)

        # Encoder input: [latent, state, audio..., keypoints...] (learned pos) + [image pixels...] (sinusoidal pos).
        tokens_1d = [self.encoder_latent_input_proj(z)[:, None], self.encoder_robot_state_input_proj(state)[:, None]]
        if self.config.use_audio:
            tokens_1d.append(self.audio_tokens(batch))
        img_tokens, img_pos, keypoint_tokens = self.image_tokens(batch)
        if keypoint_tokens is not None:
            tokens_1d.append(keypoint_tokens)
        tokens = torch.cat([*tokens_1d, img_tokens], dim=1)  # (B, S, D)
        pos = torch.cat([self.encoder_1d_feature_pos_embed.weight, img_pos.to(tokens.dtype)], dim=0)  # (S, D)

        memory = self.encoder(tokens, pos)

        # Decoder: learned queries added as position embeddings at every layer; the stream starts from
        # zeros (ACT) or from the queries themselves (config.decoder_input).
        queries = self.decoder_pos_embed.weight
        if self.config.decoder_input == "queries":
            x = queries.to(memory.dtype)[None].expand(B, -1, -1)
        elif self.config.decoder_input == "queries+state":
            x = queries.to(memory.dtype)[None] + memory[:, 1:2]  # token 1 is the state
        else:
            x = torch.zeros(B, self.config.chunk_size, self.config.dim_model, dtype=memory.dtype, device=memory.device)
        x = self.decoder(x, memory, query_pos=queries, memory_pos=pos)
        actions = self.action_head(x)

        return actions, (None if mu is None else (mu, logvar))

    def train(self, mode: bool = True) -> "ACT":
        if mode:
            self.__dict__.pop("_eval_plan", None)  # the eval path's folded weights (fast_eval.plan_for)
        return super().train(mode)

    def compute_loss(self, batch: dict[str, Tensor], forward=None) -> tuple[Tensor, dict[str, Tensor]]:
        """L1 over the action chunk, averaged over non-padded entries, plus kl_weight * KL(q(z) || N(0, I))
        (KL summed over latent dims, averaged over the batch). ``forward``: a wrapper of this model to call
        instead (DistributedDataParallel, whose gradient hooks run on its own forward). The parts ``l1`` and
        ``kl`` are detached 0-d tensors on the loss's device: reading them (``float()``) waits for the
        device, so the trainer sums them there and reads them once per log interval."""
        actions_hat, latent = (forward or self)(batch)
        target = batch["action"]
        is_pad = batch.get("action_is_pad")
        valid = torch.ones_like(target[..., :1]) if is_pad is None else (~is_pad)[..., None].to(target.dtype)
        n_valid = (valid.sum() * target.shape[-1]).clamp(min=1.0)
        l1 = ((actions_hat - target).abs() * valid).sum() / n_valid

        if latent is None:
            kl = torch.zeros((), device=target.device)
        else:
            mu, logvar = latent
            kl = (-0.5 * (1 + logvar - mu.pow(2) - logvar.exp())).sum(-1).mean()
        loss = l1 + self.config.kl_weight * kl
        return loss, {"l1": l1.detach(), "kl": kl.detach()}


# ---------------------------------------------------------------------------------------------------
# Helpers
# ---------------------------------------------------------------------------------------------------


def count_parameters(model: nn.Module, trainable_only: bool = False) -> int:
    return sum(p.numel() for p in model.parameters() if p.requires_grad or not trainable_only)


def make_optimizer(model: ACT, config: ACTConfig | None = None) -> torch.optim.AdamW:
    """AdamW with two groups: the image backbone at ``optimizer_lr_backbone``, the rest at ``optimizer_lr``."""
    config = config or model.config
    backbone = [p for n, p in model.named_parameters() if n.startswith("backbone.") and p.requires_grad]
    rest = [p for n, p in model.named_parameters() if not n.startswith("backbone.") and p.requires_grad]
    return torch.optim.AdamW(
        [{"params": rest}, {"params": backbone, "lr": config.optimizer_lr_backbone}],
        lr=config.optimizer_lr,
        weight_decay=config.optimizer_weight_decay,
    )
