"""The eval-mode forward of ``ACT``, computed with fewer passes over memory (same function, same weights).

``ACT.forward`` calls :func:`eval_forward` when the module is in eval mode and no gradient is recorded
(under ``torch.no_grad`` or ``torch.inference_mode``): what ``ACTPolicy``, the rollout and a user's own
loop run. Training, and eval mode with gradients on, take the plain path in ``model.py``, which is also
the reference the tests compare this one against (``tests/models/test_act_fast_eval.py``).

What differs from the plain path (each exact up to float rounding; measured gains in
``benchmarks/bench_act_latency.py``'s docstring):

* ResNet-18: every ``FrozenBatchNorm2d`` is folded into the weight and bias of the conv before it, and the
  ImageNet normalisation ``(x / 255 - mean) / std`` into the first conv, whose zero padding becomes
  explicit padding with the raw value ``255 * mean`` (which normalises to 0). The uint8 image is
  converted to float once, straight into that padded channels-last buffer.
* On CPU each conv runs through oneDNN with its bias and ReLU fused, and each residual block's second conv
  with the block's add and ReLU fused (``torch.ops.mkldnn._convolution_pointwise``); activations stay
  channels-last. Elsewhere (CUDA, no oneDNN, float64) plain ``conv2d`` with in-place add/ReLU.
* With one intra-op thread on CPU, the 3x3 stride-1 convs of layers 2-4 (>= 128 channels) run as Winograd
  F(2x2, 3x3) (``WinogradConv``): 2.25x fewer multiplications in those layers.
* All cameras go through one backbone call (stacked along the batch); the 1x1 input projection of the
  feature map is a matrix product on the channels-last map (no transpose copy).
* Transformer (eval: dropout is the identity): each attention's input projection is one matrix product
  on the un-shifted input, plus a cached ``pos @ W_q + b_q`` / ``pos @ W_k + b_k`` (the position
  embeddings are constant), instead of adding ``pos`` and projecting q, k and v apart.
* It all runs under ``torch.inference_mode``; the returned chunk is cloned into an ordinary tensor.
* ``ACT.set_inference_precision("bfloat16")`` (opt-in; ``miccheck rollout|eval act --precision bfloat16``):
  the folded ResNet's weights and activations in bfloat16 (folded in float32 first), through oneDNN, which
  uses AMX / AVX512-BF16 where the CPU has them; a non-ResNet backbone under ``torch.autocast``. The
  features come back as float32 and the transformer is unchanged. Not exact: the chunk differs from the
  float32 one by up to a few percent of its spread (``tests/models/test_act_fast_eval.py``).

The folded weights and projected position embeddings are cached on the module and rebuilt when any of its
parameters or buffers changes (in-place updates bump a tensor's version counter; ``load_state_dict`` and
optimiser steps do), when it moves to another device or dtype, or when the image size differs.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor
from torchvision.models.resnet import BasicBlock
from torchvision.ops import FrozenBatchNorm2d

_POINTWISE = getattr(torch.ops.mkldnn, "_convolution_pointwise", None)


# ---------------------------------------------------------------------------------------------------
# Folded convolutions
# ---------------------------------------------------------------------------------------------------


@dataclass
class FoldedConv:
    """A conv with its batch norm (and, for the stem, the image normalisation) folded in."""

    weight: Tensor  # (C_out, C_in, kh, kw)
    bias: Tensor  # (C_out,)
    stride: list[int]
    padding: list[int]
    dilation: list[int]
    onednn: bool  # run through mkldnn._convolution_pointwise (CPU, float32)

    def __call__(self, x: Tensor, relu: bool = False, add: Tensor | None = None) -> Tensor:
        """``relu(conv(x) + add)`` (``add`` and ``relu`` optional), fused where oneDNN is used."""
        unary = "relu" if relu else "none"
        if self.onednn:
            if add is None:
                return _POINTWISE(x, self.weight, self.bias, self.padding, self.stride, self.dilation, 1,
                                  unary, [], "")
            return _POINTWISE.binary(x, add, self.weight, self.bias, self.padding, self.stride, self.dilation,
                                     1, "add", None, unary, [], "")
        y = F.conv2d(x, self.weight, self.bias, self.stride, self.padding, self.dilation)
        if add is not None:
            y = y.add_(add)
        return y.relu_() if relu else y


def fold_batch_norm(conv: torch.nn.Conv2d, bn: FrozenBatchNorm2d, onednn: bool) -> FoldedConv:
    """``bn(conv(x))`` as one conv: weight scaled per output channel, bias = bn.bias - mean * scale."""
    scale = bn.weight * (bn.running_var + bn.eps).rsqrt()
    bias = bn.bias - bn.running_mean * scale
    if conv.bias is not None:
        bias = bias + conv.bias * scale
    weight = (conv.weight * scale[:, None, None, None]).contiguous()
    return FoldedConv(weight, bias.contiguous(), list(conv.stride), list(conv.padding), list(conv.dilation), onednn)


def _cast(conv: FoldedConv, dtype: torch.dtype | None) -> FoldedConv:
    """``conv`` with its weight and bias in ``dtype`` (None: unchanged)."""
    if dtype is None or conv.weight.dtype == dtype:
        return conv
    return FoldedConv(conv.weight.to(dtype).contiguous(), conv.bias.to(dtype), conv.stride, conv.padding,
                      conv.dilation, conv.onednn)


class WinogradConv:
    """A 3x3, stride-1, padding-1 conv as Winograd F(2x2, 3x3) (Lavin & Gray, 2016): 16 matrix products
    of (tiles, C_in) x (C_in, C_out) instead of 36 multiply-adds per 2x2 output per channel pair, 2.25x
    fewer multiplications; exact in real arithmetic, float rounding differs by ~1e-6 relative. Used on CPU
    for the wide layers (C_in >= ``WINOGRAD_MIN_CHANNELS``) where the products dominate the transforms, and
    only with one intra-op thread: its ~40 small ops per conv each open a parallel region, and with 2 threads
    on a shared 2-core machine those barriers cost more than the products save (``FoldedResNet``)."""

    G = ((1.0, 0.0, 0.0), (0.5, 0.5, 0.5), (0.5, -0.5, 0.5), (0.0, 0.0, 1.0))
    AT = ((1.0, 1.0, 1.0, 0.0), (0.0, 1.0, -1.0, -1.0))

    def __init__(self, conv: FoldedConv):
        w = conv.weight  # (K, C, 3, 3)
        g = torch.tensor(self.G, dtype=w.dtype, device=w.device)
        u = g @ w @ g.t()  # (K, C, 4, 4)
        self.u = u.reshape(w.shape[0], w.shape[1], 16).permute(2, 1, 0).contiguous()  # (16, C, K)
        at = torch.tensor(self.AT, dtype=w.dtype, device=w.device)
        self.output_transform = torch.kron(at, at)  # (4, 16)
        self.bias = conv.bias

    @staticmethod
    def _bt(d0: Tensor, d1: Tensor, d2: Tensor, d3: Tensor, out: Tensor) -> None:
        """The four rows of B^T d, B^T = [[1, 0, -1, 0], [0, 1, 1, 0], [0, -1, 1, 0], [0, 1, 0, -1]]."""
        torch.sub(d0, d2, out=out[0])
        torch.add(d1, d2, out=out[1])
        torch.sub(d2, d1, out=out[2])
        torch.sub(d1, d3, out=out[3])

    def __call__(self, x: Tensor, relu: bool = False, add: Tensor | None = None) -> Tensor:
        N, C, H, W = x.shape
        th, tw = (H + 1) // 2, (W + 1) // 2
        T, K = N * th * tw, self.u.shape[2]
        padded = x.new_zeros(N, 2 * th + 2, 2 * tw + 2, C)  # NHWC, 1 pixel of zeros (+1 to an even size)
        padded[:, 1:H + 1, 1:W + 1] = x.permute(0, 2, 3, 1)
        # The overlapping 4x4 tiles start every 2 pixels; tile row t holds padded rows 2t .. 2t+3, so B^T d
        # (over rows) is computed once for all tiles of a row band, then d B (over columns) per tile.
        r = [padded[:, k:k + 2 * th:2] for k in range(4)]  # (N, th, W', C) each
        rows = x.new_empty(4, N, th, padded.shape[2], C)
        self._bt(*r, rows)
        v = x.new_empty(4, 4, N, th, tw, C)  # [i, j] = (B^T d B)[i, j] of every tile
        for i in range(4):
            self._bt(*[rows[i][:, :, k:k + 2 * tw:2] for k in range(4)], v[i])
        v = v.view(16, T, C)
        m = x.new_empty(16, T, K)
        for p in range(16):
            torch.mm(v[p], self.u[p], out=m[p])
        y = (self.output_transform @ m.view(16, T * K)).view(2, 2, N, th, tw, K)
        y = y.permute(2, 3, 0, 4, 1, 5).reshape(N, 2 * th, 2 * tw, K).add_(self.bias)
        out = y[:, :H, :W].permute(0, 3, 1, 2)  # (N, K, H, W), channels-last strides
        if add is not None:
            out.add_(add)
        return out.relu_() if relu else out


WINOGRAD_MIN_CHANNELS = 128


class FastConv:
    """A ``FoldedConv`` that runs as a ``WinogradConv`` where that is faster: CPU, float32, 3x3, stride 1,
    padding 1, C_in >= ``WINOGRAD_MIN_CHANNELS``, and one intra-op thread (checked at each call)."""

    def __init__(self, conv: FoldedConv):
        w = conv.weight
        self.direct = conv
        self.winograd = WinogradConv(conv) if (
            w.device.type == "cpu" and w.dtype == torch.float32 and tuple(w.shape[2:]) == (3, 3)
            and conv.stride == [1, 1] and conv.padding == [1, 1] and conv.dilation == [1, 1]
            and w.shape[1] >= WINOGRAD_MIN_CHANNELS) else None

    def __call__(self, x: Tensor, relu: bool = False, add: Tensor | None = None) -> Tensor:
        if self.winograd is not None and torch.get_num_threads() == 1:
            return self.winograd(x, relu, add)
        return self.direct(x, relu, add)


def fold_image_normalisation(stem: FoldedConv, mean: Tensor, std: Tensor) -> tuple[FoldedConv, Tensor]:
    """``stem((x / 255 - mean) / std)`` with zero padding as a conv of the raw ``x`` padded with
    ``255 * mean`` (returned, (3,)) and no padding of its own."""
    scale = 1.0 / (255.0 * std)  # (3,)
    shift = mean / std  # (3,): x_norm = x * scale - shift
    weight = stem.weight * scale[None, :, None, None]
    bias = stem.bias - (stem.weight * shift[None, :, None, None]).sum(dim=(1, 2, 3))
    folded = FoldedConv(weight.contiguous(), bias, stem.stride, [0, 0], stem.dilation, stem.onednn)
    return folded, 255.0 * mean


def is_foldable_resnet(backbone: torch.nn.Module) -> bool:
    """Whether ``backbone`` is model.build_backbone's ResNet (conv1, bn1, relu, maxpool, layer1..4 of
    BasicBlocks with frozen batch norm)."""
    names = ("conv1", "bn1", "relu", "maxpool", "layer1", "layer2", "layer3", "layer4")
    if [n for n, _ in backbone.named_children()] != list(names) or not isinstance(backbone.bn1, FrozenBatchNorm2d):
        return False
    return all(isinstance(b, BasicBlock) and isinstance(b.bn1, FrozenBatchNorm2d) and isinstance(b.bn2, FrozenBatchNorm2d)
               for layer in names[4:] for b in getattr(backbone, layer))


class FoldedResNet:
    """uint8 images (N, 3, H, W) -> (stride-32 features (N, C, h, w), stride-8 map or None), channels-last."""

    def __init__(self, backbone: torch.nn.Module, mean: Tensor, std: Tensor, onednn: bool,
                 dtype: torch.dtype | None = None):
        """``dtype``: of the folded weights and activations (default: the backbone's); the folding itself is
        computed in the backbone's precision first. The outputs come back in the backbone's dtype."""
        def fold(conv, bn) -> FoldedConv:
            return _cast(fold_batch_norm(conv, bn, onednn), dtype)

        self.out_dtype = backbone.conv1.weight.dtype
        stem = fold_batch_norm(backbone.conv1, backbone.bn1, onednn)
        self.pad = stem.padding
        stem, pad_value = fold_image_normalisation(stem, mean.flatten(), std.flatten())
        self.stem, self.pad_value = _cast(stem, dtype), pad_value.to(dtype or pad_value.dtype)
        pool = backbone.maxpool
        self.pool = (pool.kernel_size, pool.stride, pool.padding)
        self.layers = []
        for name in ("layer1", "layer2", "layer3", "layer4"):
            blocks = []
            for b in getattr(backbone, name):
                down = None if b.downsample is None else fold(b.downsample[0], b.downsample[1])
                blocks.append((FastConv(fold(b.conv1, b.bn1)), FastConv(fold(b.conv2, b.bn2)), down))
            self.layers.append(blocks)

    def stem_input(self, images: Tensor) -> Tensor:
        """The raw images as float, channels-last, padded with the values that normalise to 0."""
        N, C, H, W = images.shape
        ph, pw = self.pad
        x = torch.empty((N, C, H + 2 * ph, W + 2 * pw), dtype=self.stem.weight.dtype, device=images.device,
                        memory_format=torch.channels_last)
        if ph or pw:
            x.copy_(self.pad_value.view(1, C, 1, 1).expand_as(x))
        x[:, :, ph:ph + H, pw:pw + W] = images
        return x

    def __call__(self, images: Tensor, stride8: bool = False) -> tuple[Tensor, Tensor | None]:
        x = self.stem(self.stem_input(images), relu=True)
        x = F.max_pool2d(x, *self.pool)
        mid = None
        for i, blocks in enumerate(self.layers):
            for conv1, conv2, down in blocks:
                identity = x if down is None else down(x)
                x = conv2(conv1(x, relu=True), relu=True, add=identity)
            if i == 1 and stride8:
                mid = x.to(self.out_dtype)
        return x.to(self.out_dtype), mid


# ---------------------------------------------------------------------------------------------------
# Transformer layers with cached position projections
# ---------------------------------------------------------------------------------------------------


def _attention(q: Tensor, k: Tensor, v: Tensor, heads: int) -> Tensor:
    """(B, Sq, D), (B, Sk, D), (B, Sk, D) -> (B, Sq, D), scaled dot-product attention per head."""
    B, Sq, D = q.shape
    Sk = k.shape[1]
    hd = D // heads
    out = F.scaled_dot_product_attention(q.view(B, Sq, heads, hd).transpose(1, 2),
                                         k.view(B, Sk, heads, hd).transpose(1, 2),
                                         v.view(B, Sk, heads, hd).transpose(1, 2))
    return out.transpose(1, 2).reshape(B, Sq, D)


def self_attention_bias(attn: torch.nn.MultiheadAttention, pos: Tensor) -> Tensor:
    """(S, 3D): what ``(x + pos) W_q + b_q``, ``(x + pos) W_k + b_k`` and ``x W_v + b_v`` add to ``x W``."""
    D = attn.embed_dim
    w, b = attn.in_proj_weight, attn.in_proj_bias
    qk = pos @ w[:2 * D].t() + b[:2 * D]
    return torch.cat([qk, b[2 * D:].expand(pos.shape[0], D)], dim=1).contiguous()


def self_attention(attn: torch.nn.MultiheadAttention, h: Tensor, bias: Tensor) -> Tensor:
    """``attn(h + pos, h + pos, h)`` with ``bias = self_attention_bias(attn, pos)``."""
    D = attn.embed_dim
    qkv = F.linear(h, attn.in_proj_weight).add_(bias)
    out = _attention(qkv[..., :D], qkv[..., D:2 * D], qkv[..., 2 * D:], attn.num_heads)
    return F.linear(out, attn.out_proj.weight, attn.out_proj.bias)


def feed_forward(layer, h: Tensor) -> Tensor:
    return layer.linear2(layer.activation(layer.linear1(h)))


def encoder_layer(layer, x: Tensor, bias: Tensor) -> Tensor:
    """``EncoderLayer.forward`` in eval mode (no padding mask)."""
    if layer.pre_norm:
        x = x + self_attention(layer.self_attn, layer.norm1(x), bias)
        return x + feed_forward(layer, layer.norm2(x))
    x = layer.norm1(x + self_attention(layer.self_attn, x, bias))
    return layer.norm2(x + feed_forward(layer, x))


def cross_attention_biases(attn: torch.nn.MultiheadAttention, query_pos: Tensor, memory_pos: Tensor):
    """(Sq, D) query bias and (Sk, 2D) key/value bias of ``attn(h + query_pos, memory + memory_pos, memory)``."""
    D = attn.embed_dim
    w, b = attn.in_proj_weight, attn.in_proj_bias
    q = (query_pos @ w[:D].t() + b[:D]).contiguous()
    kv = torch.cat([memory_pos @ w[D:2 * D].t() + b[D:2 * D], b[2 * D:].expand(memory_pos.shape[0], D)], dim=1)
    return q, kv.contiguous()


def decoder_layer(layer, x: Tensor, memory: Tensor, self_bias: Tensor, q_bias: Tensor, kv_bias: Tensor) -> Tensor:
    """``DecoderLayer.forward`` in eval mode."""
    attn = layer.multihead_attn
    D = attn.embed_dim

    def cross(h: Tensor) -> Tensor:
        q = F.linear(h, attn.in_proj_weight[:D]).add_(q_bias)
        kv = F.linear(memory, attn.in_proj_weight[D:]).add_(kv_bias)
        out = _attention(q, kv[..., :D], kv[..., D:], attn.num_heads)
        return F.linear(out, attn.out_proj.weight, attn.out_proj.bias)

    if layer.pre_norm:
        x = x + self_attention(layer.self_attn, layer.norm1(x), self_bias)
        x = x + cross(layer.norm2(x))
        return x + feed_forward(layer, layer.norm3(x))
    x = layer.norm1(x + self_attention(layer.self_attn, x, self_bias))
    x = layer.norm2(x + cross(x))
    return layer.norm3(x + feed_forward(layer, x))


# ---------------------------------------------------------------------------------------------------
# The cached plan and the eval forward
# ---------------------------------------------------------------------------------------------------


def fingerprint(model: torch.nn.Module) -> tuple:
    """Changes whenever a parameter or buffer is replaced, moved or updated in place."""
    return tuple((t.data_ptr(), t._version, t.dtype, t.device) for t in (*model.parameters(), *model.buffers()))


class EvalPlan:
    """What the eval forward precomputes from the weights of ``model`` (an ``ACT``) for one image size."""

    def __init__(self, model, image_hw: tuple[int, int], device: torch.device, dtype: torch.dtype,
                 precision: str = "float32"):
        from .model import sinusoidal_2d

        config = model.config
        self.backbone_dtype = torch.bfloat16 if precision == "bfloat16" else dtype
        onednn = device.type == "cpu" and self.backbone_dtype in (torch.float32, torch.bfloat16) \
            and _POINTWISE is not None and torch.backends.mkldnn.is_available()
        self.resnet = FoldedResNet(model.backbone, model.image_mean, model.image_std, onednn, self.backbone_dtype) \
            if is_foldable_resnet(model.backbone) else None
        # Feature-map size of the backbone at this image size, from a dry run on one image.
        probe = torch.zeros((1, 3, *image_hw), dtype=torch.uint8, device=device)
        features, _ = self.backbone(model, probe, stride8=False)
        h, w = features.shape[-2:]
        n_cams = len(config.camera_names)
        img_pos = sinusoidal_2d(h, w, config.dim_model, device).to(dtype).repeat(n_cams, 1)
        self.pos = torch.cat([model.encoder_1d_feature_pos_embed.weight, img_pos], dim=0)  # (S, D)
        self.encoder_bias = [self_attention_bias(layer.self_attn, self.pos) for layer in model.encoder.layers]
        queries = model.decoder_pos_embed.weight
        self.decoder_bias = [(self_attention_bias(layer.self_attn, queries),
                              *cross_attention_biases(layer.multihead_attn, queries, self.pos))
                             for layer in model.decoder.layers]
        w = model.encoder_img_feat_input_proj
        self.proj_weight = w.weight.flatten(1)  # (D, C): the 1x1 conv as a matrix
        self.proj_bias = w.bias
        self.key = (fingerprint(model), tuple(image_hw), precision)

    def backbone(self, model, images: Tensor, stride8: bool) -> tuple[Tensor, Tensor | None]:
        """uint8 (N, 3, H, W) -> (features (N, C, h, w), stride-8 map or None)."""
        if self.resnet is not None:
            return self.resnet(images, stride8)
        x = (images.to(model.image_mean.dtype) / 255.0 - model.image_mean) / model.image_std
        x = x.contiguous(memory_format=torch.channels_last)
        dtype = model.image_mean.dtype
        with torch.autocast(x.device.type, dtype=torch.bfloat16, enabled=self.backbone_dtype == torch.bfloat16):
            if not stride8:
                return model.backbone(x).to(dtype), None
            from .model import _STRIDE8_SPLIT

            split = _STRIDE8_SPLIT[model.config.backbone]
            mid = model.backbone[:split](x)
            return model.backbone[split:](mid).to(dtype), mid.to(dtype)


def plan_for(model, image_hw: tuple[int, int]) -> EvalPlan:
    """The model's cached plan, rebuilt when its weights, device, dtype, the image size or its
    ``inference_precision`` changed."""
    plan = model.__dict__.get("_eval_plan")
    precision = getattr(model, "inference_precision", "float32")
    if plan is None or plan.key != (fingerprint(model), tuple(image_hw), precision):
        p = model.encoder_latent_input_proj.weight
        plan = EvalPlan(model, image_hw, p.device, p.dtype, precision)
        model.__dict__["_eval_plan"] = plan
    return plan


def eval_forward(model, batch: dict[str, Tensor]) -> tuple[Tensor, None]:
    """``ACT.forward`` in eval mode without gradients: the chunk (B, chunk_size, action_dim) and None."""
    with torch.inference_mode():
        actions = _forward(model, batch)
    return actions.clone(), None


def _forward(model, batch: dict[str, Tensor]) -> Tensor:
    config = model.config
    state = batch["observation.state"]
    B = state.shape[0]
    images = [model.camera_image(batch, key) for key in config.image_keys]
    plan = plan_for(model, tuple(config.image_size))

    # Every camera through one backbone call, camera-major: (cameras * B, 3, H, W).
    stacked = images[0] if len(images) == 1 else torch.cat(images, dim=0)
    features, mid = plan.backbone(model, stacked, stride8=bool(config.n_image_keypoints))
    N, C, h, w = features.shape
    pixels = features.permute(0, 2, 3, 1).reshape(N, h * w, C)  # a view for a channels-last map
    img_tokens = F.linear(pixels, plan.proj_weight, plan.proj_bias)  # (N, h*w, D)
    n_cams = len(images)
    D = config.dim_model
    img_tokens = img_tokens.view(n_cams, B, h * w, D).transpose(0, 1).reshape(B, n_cams * h * w, D)

    z = state.new_zeros(B, config.latent_dim)
    tokens_1d = [model.encoder_latent_input_proj(z)[:, None], model.encoder_robot_state_input_proj(state)[:, None]]
    if config.use_audio:
        tokens_1d.append(model.audio_tokens(batch))
    if mid is not None:
        kp = model.keypoint_input_proj(model.image_keypoints(mid).flatten(1))  # (cameras * B, D)
        tokens_1d.append(kp.view(n_cams, B, D).transpose(0, 1))
    x = torch.cat([*tokens_1d, img_tokens], dim=1)  # (B, S, D)

    for layer, bias in zip(model.encoder.layers, plan.encoder_bias):
        x = encoder_layer(layer, x, bias)
    memory = model.encoder.norm(x)

    queries = model.decoder_pos_embed.weight
    if config.decoder_input == "queries":
        x = queries.to(memory.dtype)[None].expand(B, -1, -1)
    elif config.decoder_input == "queries+state":
        x = queries.to(memory.dtype)[None] + memory[:, 1:2]
    else:
        x = memory.new_zeros(B, config.chunk_size, D)
    for layer, biases in zip(model.decoder.layers, plan.decoder_bias):
        x = decoder_layer(layer, x, memory, *biases)
    return model.action_head(model.decoder.norm(x))
