"""The eval-mode forward of ACT (fast_eval.py) gives the plain path's chunk on fixed weights."""
from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F
from torchvision.ops import FrozenBatchNorm2d

from miccheck_models.act import ACT, ACTConfig
from miccheck_models.act.fast_eval import FastConv, FoldedConv, WinogradConv, plan_for
from miccheck_models.act.model import bfloat16_supported


def _fixed_weights(model: ACT, seed: int = 0) -> ACT:
    """Frozen batch norms with non-trivial statistics (fresh ones are the identity, which would hide a wrong
    fold), every other weight from the seeded init."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for m in model.modules():
            if isinstance(m, FrozenBatchNorm2d):
                n = m.weight.numel()
                m.weight.copy_(torch.rand(n, generator=g) + 0.5)
                m.bias.copy_(0.1 * torch.randn(n, generator=g))
                m.running_mean.copy_(0.1 * torch.randn(n, generator=g))
                m.running_var.copy_(torch.rand(n, generator=g) + 0.5)
    return model.eval()


def _batch(config: ACTConfig, B: int = 2, seed: int = 1) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    H, W = config.image_size
    batch = {k: torch.randint(0, 256, (B, 3, H, W), dtype=torch.uint8, generator=g) for k in config.image_keys}
    batch["observation.state"] = torch.randn(B, config.state_dim, generator=g)
    if config.use_audio:
        batch["observation.audio"] = torch.randn(B, 1, config.audio_n_mels, 20, generator=g)
    return batch


# ResNet-18 (the paper's backbone, folded and partly Winograd in the fast path) under a narrow transformer:
# the transformer code is the same at any width, and a paper-width model takes a minute to build here.
NARROW = dict(dim_model=64, n_heads=4, dim_feedforward=128, n_encoder_layers=2, n_vae_encoder_layers=1,
              latent_dim=8, chunk_size=10, audio_channels=(8, 16, 32))


def _fast_and_plain(model: ACT, batch):
    with torch.no_grad():
        fast, latent = model(batch)
        plain, _ = model.plain_forward(batch)
    return fast, plain, latent


@pytest.mark.parametrize("use_audio", [False, True])
@pytest.mark.parametrize("threads", [1, 2])  # 1: the wide 3x3 convs as Winograd products; 2: direct convs
def test_resnet18_model_eval_forward_equals_plain_path(use_audio, threads):
    torch.manual_seed(0)
    config = ACTConfig.paper(use_audio=use_audio, image_size=(96, 128), **NARROW)
    model = _fixed_weights(ACT(config))
    batch = _batch(config)
    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        fast, plain, latent = _fast_and_plain(model, batch)
    finally:
        torch.set_num_threads(before)
    assert latent is None and fast.shape == (2, config.chunk_size, config.action_dim)
    torch.testing.assert_close(fast, plain, rtol=1e-4, atol=1e-4)
    assert not fast.is_inference() and not fast.requires_grad  # an ordinary tensor comes back
    # The fast path really ran: batch norms folded, the wide 3x3 convs with a Winograd form, the narrow without.
    plan = model.__dict__["_eval_plan"]
    assert plan.resnet is not None
    conv = plan.resnet.layers[3][1][0]
    assert isinstance(conv, FastConv) and isinstance(conv.winograd, WinogradConv)
    assert plan.resnet.layers[0][0][0].winograd is None


def test_two_cameras_keypoints_pre_norm_and_decoder_inputs_equal_plain_path():
    torch.manual_seed(1)
    config = ACTConfig.paper(image_size=(64, 96), camera_names=("wrist", "top"), n_image_keypoints=4,
                             pre_norm=True, decoder_input="queries+state", **NARROW)
    model = _fixed_weights(ACT(config))
    fast, plain, _ = _fast_and_plain(model, _batch(config))
    torch.testing.assert_close(fast, plain, rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("use_audio", [False, True])
def test_small_preset_tiny_backbone_equals_plain_path(use_audio):
    torch.manual_seed(2)
    config = ACTConfig.small(use_audio=use_audio, camera_names=("a", "b"))
    model = ACT(config).eval()
    fast, plain, _ = _fast_and_plain(model, _batch(config, B=3))
    torch.testing.assert_close(fast, plain, rtol=1e-5, atol=1e-5)


def test_folded_weights_follow_parameter_updates_and_train_mode():
    torch.manual_seed(3)
    config = ACTConfig.paper(use_audio=False, image_size=(64, 64), **NARROW)
    model = _fixed_weights(ACT(config))
    batch = _batch(config)
    before, _, _ = _fast_and_plain(model, batch)
    plan = plan_for(model, config.image_size)
    with torch.no_grad():  # an in-place update (what optimiser steps and load_state_dict do)
        model.backbone.layer4[1].conv2.weight.mul_(-2.0)
        model.encoder.layers[0].self_attn.in_proj_weight.mul_(0.5)
    after, plain, _ = _fast_and_plain(model, batch)
    assert plan_for(model, config.image_size) is not plan
    torch.testing.assert_close(after, plain, rtol=1e-4, atol=1e-4)
    assert (after - before).abs().max() > 1e-3
    model.train()
    assert "_eval_plan" not in model.__dict__


BF16 = pytest.mark.skipif(not bfloat16_supported("cpu"), reason="this CPU has no fast bfloat16 (AMX / AVX512-BF16)")


@BF16
@pytest.mark.parametrize("preset", ["paper", "small"])
def test_bfloat16_backbone_is_close_to_the_float32_path_and_can_be_switched_back(preset):
    """bfloat16 convolutions: the chunk within a few percent of its spread of the float32 one; back to
    float32 the plan is rebuilt and equal to the plain path again."""
    torch.manual_seed(5)
    if preset == "paper":
        config = ACTConfig.paper(image_size=(96, 128), n_image_keypoints=4, **NARROW)
        model = _fixed_weights(ACT(config))
    else:
        config = ACTConfig.small()
        model = ACT(config).eval()
    batch = _batch(config)
    fast32, plain, _ = _fast_and_plain(model, batch)
    assert model.set_inference_precision("bfloat16") is model
    fast16, plain16, _ = _fast_and_plain(model, batch)
    assert fast16.dtype == torch.float32 and torch.equal(plain16, plain)  # training's path is untouched
    spread = plain.std()
    assert (fast16 - plain).abs().max() < 0.05 * spread and not torch.equal(fast16, fast32)
    if preset == "paper":
        plan = model.__dict__["_eval_plan"]
        assert plan.resnet.stem.weight.dtype == torch.bfloat16
        assert plan.resnet.layers[3][1][0].winograd is None  # Winograd is float32 only
    model.set_inference_precision("float32")
    again, _, _ = _fast_and_plain(model, batch)
    torch.testing.assert_close(again, plain, rtol=1e-4, atol=1e-4)


def test_unknown_inference_precision_is_refused():
    model = ACT(ACTConfig.small(use_audio=False))
    with pytest.raises(ValueError, match="float16"):
        model.set_inference_precision("float16")


def test_eval_mode_with_gradients_takes_the_plain_path():
    torch.manual_seed(4)
    config = ACTConfig.small(use_audio=False)
    model = ACT(config).eval()
    actions, _ = model(_batch(config))
    assert actions.requires_grad
    actions.sum().backward()
    assert model.action_head.weight.grad is not None


@pytest.mark.parametrize("hw", [(15, 20), (8, 9)])
def test_winograd_conv_equals_conv2d_with_add_and_relu(hw):
    g = torch.Generator().manual_seed(5)
    x = torch.randn(2, 16, *hw, generator=g).contiguous(memory_format=torch.channels_last)
    residual = torch.randn(2, 24, *hw, generator=g)
    w, b = torch.randn(24, 16, 3, 3, generator=g), torch.randn(24, generator=g)
    conv = FoldedConv(w, b, [1, 1], [1, 1], [1, 1], onednn=False)
    expected = F.relu(F.conv2d(x, w, b, padding=1) + residual)
    torch.testing.assert_close(WinogradConv(conv)(x, relu=True, add=residual), expected, rtol=1e-4, atol=1e-4)
    torch.testing.assert_close(WinogradConv(conv)(x), F.conv2d(x, w, b, padding=1), rtol=1e-4, atol=1e-4)
