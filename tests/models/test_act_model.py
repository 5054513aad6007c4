"""Tests of the ACT policy model (miccheck_models/act). CPU only, a few seconds."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from miccheck_models.act import ACT, ACTConfig, ACTPolicy, TemporalEnsembler, count_parameters, make_optimizer

torch.set_num_threads(1)

LEROBOT_ACT_PARAMS = 51_597_190  # LeRobot ACT, default config, 1 camera 480x640, 6-D state and action


def make_batch(config: ACTConfig, batch_size: int = 2, n_frames: int = 20, seed: int = 0) -> dict:
    g = torch.Generator().manual_seed(seed)
    H, W = config.image_size
    batch = {
        key: torch.randint(0, 256, (batch_size, 3, H, W), dtype=torch.uint8, generator=g)
        for key in config.image_keys
    }
    batch["observation.state"] = torch.randn(batch_size, config.state_dim, generator=g)
    batch["action"] = torch.randn(batch_size, config.chunk_size, config.action_dim, generator=g)
    batch["action_is_pad"] = torch.zeros(batch_size, config.chunk_size, dtype=torch.bool)
    batch["action_is_pad"][0, config.chunk_size // 2 :] = True
    if config.use_audio:
        batch["observation.audio"] = torch.randn(batch_size, 1, config.audio_n_mels, n_frames, generator=g)
    return batch


def make_observation(config: ACTConfig, seed: int = 0) -> dict:
    batch = make_batch(config, batch_size=1, seed=seed)
    keys = [*config.image_keys, "observation.state"] + (["observation.audio"] if config.use_audio else [])
    return {key: batch[key][0].numpy() for key in keys}


def make_stats(config: ACTConfig) -> dict:
    stats = {
        "observation.state": {"mean": np.linspace(-1, 1, config.state_dim), "std": np.full(config.state_dim, 2.0)},
        "action": {"mean": np.arange(config.action_dim, dtype=np.float32), "std": np.full(config.action_dim, 0.5)},
    }
    if config.use_audio:  # per Mel bin
        stats["observation.audio"] = {"mean": np.linspace(-60, -20, config.audio_n_mels),
                                      "std": np.full(config.audio_n_mels, 8.0)}
    return stats


# --- parameter count ---------------------------------------------------------------------------------


def test_paper_parameter_count_matches_lerobot():
    config = ACTConfig.paper(
        use_audio=False, camera_names=("wrist",), image_size=(480, 640), state_dim=6, action_dim=6
    )
    with torch.device("meta"):  # no memory, no init cost, no forward
        model = ACT(config)
    assert count_parameters(model) == LEROBOT_ACT_PARAMS
    assert count_parameters(model.backbone) == 11_166_912  # ResNet-18 convs up to layer4 (frozen BN: buffers)


def test_audio_adds_encoder_and_its_position_embeddings():
    with torch.device("meta"):
        plain = ACT(ACTConfig.paper(use_audio=False))
        audio = ACT(ACTConfig.paper(use_audio=True, n_audio_tokens=3))
    extra = count_parameters(audio.audio_encoder) + 3 * audio.config.dim_model
    assert count_parameters(audio) == count_parameters(plain) + extra


def test_no_audio_means_no_audio_parameters_and_no_audio_input():
    config = ACTConfig.small(use_audio=False)
    model = ACT(config)
    assert not hasattr(model, "audio_encoder")
    assert not any("audio" in name for name, _ in model.named_parameters())
    assert model.encoder_1d_feature_pos_embed.num_embeddings == 3  # latent, state, image keypoints
    batch = make_batch(config)
    assert "observation.audio" not in batch
    loss, _ = model.compute_loss(batch)
    assert torch.isfinite(loss)


# --- forward / backward ------------------------------------------------------------------------------


@pytest.mark.parametrize("use_audio", [False, True])
def test_small_forward_backward(use_audio):
    torch.manual_seed(0)
    config = ACTConfig.small(use_audio=use_audio, n_audio_tokens=2)
    model = ACT(config).train()
    batch = make_batch(config)
    actions, latent = model(batch)
    assert actions.shape == (2, config.chunk_size, config.action_dim)
    mu, logvar = latent
    assert mu.shape == logvar.shape == (2, config.latent_dim)

    loss, info = model.compute_loss(batch)
    assert set(info) == {"l1", "kl"} and all(v.dim() == 0 and not v.requires_grad for v in info.values())
    assert loss.item() == pytest.approx(float(info["l1"]) + config.kl_weight * float(info["kl"]), rel=1e-5)
    loss.backward()
    grads = {n: p.grad for n, p in model.named_parameters()}
    assert all(g is not None and torch.isfinite(g).all() for g in grads.values())
    if use_audio:
        assert any(grads[n].abs().sum() > 0 for n in grads if n.startswith("audio_encoder."))


@pytest.mark.parametrize("decoder_input", ["zeros", "queries", "queries+state"])
def test_decoder_inputs(decoder_input):
    torch.manual_seed(0)
    config = ACTConfig.small(decoder_input=decoder_input)
    model = ACT(config).eval()
    batch = make_batch(config)
    with torch.no_grad():
        actions, _ = model(batch)
        assert actions.shape == (2, config.chunk_size, config.action_dim)
        spread = actions.std(dim=1).mean().item()  # the chunk's steps are not all the same action
    assert np.isfinite(spread) and spread > 0
    assert ACTConfig.from_dict(config.to_dict()).decoder_input == decoder_input
    with pytest.raises(ValueError, match="decoder_input"):
        ACTConfig.small(decoder_input="ones")


def test_config_saved_before_decoder_input_loads_as_act():
    d = ACTConfig.small().to_dict()
    del d["decoder_input"]
    assert ACTConfig.from_dict(d).decoder_input == "zeros"


def test_small_with_resnet18_backbone_and_two_cameras():
    torch.manual_seed(0)
    config = ACTConfig.small(backbone="resnet18", camera_names=("wrist", "front"), chunk_size=10)
    model = ACT(config)
    loss, _ = model.compute_loss(make_batch(config, batch_size=1))
    loss.backward()
    assert model.backbone.conv1.weight.grad is not None
    assert config.n_action_steps == 10


@pytest.mark.parametrize("n_frames", [1, 7, 20, 57])
def test_audio_encoder_accepts_any_number_of_frames(n_frames):
    config = ACTConfig.small(n_audio_tokens=3)
    model = ACT(config).eval()
    with torch.no_grad():
        tokens = model.audio_tokens(make_batch(config, n_frames=n_frames))
        actions, _ = model(make_batch(config, n_frames=n_frames))
    assert tokens.shape == (2, 3, config.dim_model)
    assert actions.shape == (2, config.chunk_size, config.action_dim)


def test_bad_inputs_are_named():
    config = ACTConfig.small()
    model = ACT(config)
    batch = make_batch(config)
    with pytest.raises(KeyError, match="observation.audio"):
        model({k: v for k, v in batch.items() if k != "observation.audio"})
    with pytest.raises(ValueError, match="uint8"):
        model({**batch, "observation.images.wrist": batch["observation.images.wrist"].float()})


# --- loss ---------------------------------------------------------------------------------------------


def test_masked_l1_ignores_padded_steps():
    config = ACTConfig.small()
    model = ACT(config).train()
    batch = make_batch(config)
    changed = dict(batch)
    changed["action"] = batch["action"].clone()
    changed["action"][batch["action_is_pad"]] += 100.0  # padded targets (and VAE inputs) only

    torch.manual_seed(1)  # same dropout masks and latent noise in both runs
    loss_a, info_a = model.compute_loss(batch)
    torch.manual_seed(1)
    loss_b, info_b = model.compute_loss(changed)
    assert torch.allclose(loss_a, loss_b, rtol=1e-6, atol=1e-6)
    assert float(info_a["kl"]) == pytest.approx(float(info_b["kl"]), rel=1e-6, abs=1e-7)


def test_l1_is_mean_over_non_padded_entries():
    config = ACTConfig.small()
    model = ACT(config).eval()  # latent zero, KL 0, deterministic
    batch = make_batch(config)
    loss, info = model.compute_loss(batch)
    with torch.no_grad():
        actions, _ = model(batch)
    valid = ~batch["action_is_pad"]
    expected = (actions - batch["action"]).abs()[valid].mean()
    assert float(info["kl"]) == 0.0
    assert loss.item() == pytest.approx(expected.item(), rel=1e-5)


# --- inference ----------------------------------------------------------------------------------------


def test_latent_is_zero_at_inference_and_output_deterministic():
    config = ACTConfig.small()
    model = ACT(config).eval()
    batch = make_batch(config)
    z, mu, logvar = model.encode_latent(batch)
    assert mu is None and logvar is None and torch.equal(z, torch.zeros(2, config.latent_dim))
    with torch.no_grad():
        a1, latent = model(batch)
        a2, _ = model({k: v for k, v in batch.items() if k not in ("action", "action_is_pad")})
    assert latent is None
    assert torch.equal(a1, a2)


class StubModel(torch.nn.Module):
    """Returns chunk number k (0, 1, ...) with entries 10 * k + j at position j (normalised units)."""

    def __init__(self, chunk_size: int, action_dim: int):
        super().__init__()
        self.chunk_size, self.action_dim, self.calls = chunk_size, action_dim, 0

    def forward(self, batch):
        chunk = 10.0 * self.calls + torch.arange(self.chunk_size, dtype=torch.float32)
        self.calls += 1
        return chunk[None, :, None].expand(1, self.chunk_size, self.action_dim).clone(), None


def test_select_action_action_queue():
    config = ACTConfig.small(chunk_size=5, n_action_steps=3)
    stats = make_stats(config)
    stub = StubModel(config.chunk_size, config.action_dim)
    policy = ACTPolicy(stub, config, stats)
    obs = make_observation(config)
    mean, std = stats["action"]["mean"], stats["action"]["std"]

    got = [policy.select_action(obs) for _ in range(7)]
    normalised = [0, 1, 2, 10, 11, 12, 20]  # 3 steps of each chunk, then a new prediction
    assert stub.calls == 3
    for action, value in zip(got, normalised):
        assert action.shape == (config.action_dim,) and action.dtype == np.float32
        np.testing.assert_allclose(action, value * std + mean, rtol=1e-6)

    policy.reset()
    np.testing.assert_allclose(policy.select_action(obs), 30 * std + mean, rtol=1e-6)


def reference_ensemble(chunks: list[np.ndarray], m: float) -> list[np.ndarray]:
    """The ACT paper's original (offline) formulation: all_time_actions[t, t:t+k] = chunk_t."""
    steps, k = len(chunks), len(chunks[0])
    table = np.full((steps, steps + k, chunks[0].shape[-1]), np.nan)
    out = []
    for t, chunk in enumerate(chunks):
        table[t, t : t + k] = chunk
        column = table[:, t]
        column = column[~np.isnan(column[:, 0])]  # predictions for step t, oldest first
        w = np.exp(-m * np.arange(len(column)))
        out.append((w[:, None] * column).sum(0) / w.sum())
    return out


@pytest.mark.parametrize("m", [0.01, 0.5])
def test_select_action_temporal_ensembling(m):
    config = ACTConfig.small(chunk_size=4, temporal_ensemble_coeff=m)
    assert config.n_action_steps == 1
    stats = {
        "observation.state": {"mean": np.zeros(config.state_dim), "std": np.ones(config.state_dim)},
        "action": {"mean": np.zeros(config.action_dim), "std": np.ones(config.action_dim)},
        "observation.audio": {"mean": np.zeros(config.audio_n_mels), "std": np.ones(config.audio_n_mels)},
    }
    stub = StubModel(config.chunk_size, config.action_dim)
    policy = ACTPolicy(stub, config, stats)
    obs = make_observation(config)
    steps = 9
    got = [policy.select_action(obs) for _ in range(steps)]
    assert stub.calls == steps  # a prediction at every step

    chunks = [(10.0 * k + np.arange(config.chunk_size))[:, None].repeat(config.action_dim, 1) for k in range(steps)]
    for action, want in zip(got, reference_ensemble(chunks, m)):
        np.testing.assert_allclose(action, want, rtol=1e-5)
    # Step 2 by hand: chunks 0, 1, 2 predict 2, 11, 20 for it; the oldest gets weight exp(0) = 1.
    w = np.exp(-m * np.arange(3))
    np.testing.assert_allclose(got[2][0], (w * [2.0, 11.0, 20.0]).sum() / w.sum(), rtol=1e-6)


def test_temporal_ensembler_favours_oldest_prediction():
    ens = TemporalEnsembler(coeff=20.0, chunk_size=3)
    ens.update(np.array([[1.0], [2.0], [3.0]]))
    out = ens.update(np.array([[100.0], [200.0], [300.0]]))
    assert out[0] == pytest.approx(2.0, abs=1e-6)


def test_temporal_ensembler_with_a_negative_coefficient_favours_the_newest_prediction():
    ens = TemporalEnsembler(coeff=-20.0, chunk_size=3)
    ens.update(np.array([[1.0], [2.0], [3.0]]))
    out = ens.update(np.array([[100.0], [200.0], [300.0]]))
    assert out[0] == pytest.approx(100.0, abs=1e-6)
    assert TemporalEnsembler(coeff=0.0, chunk_size=3).update(np.array([[4.0], [5.0], [6.0]]))[0] == 4.0


# --- persistence and config ---------------------------------------------------------------------------


def test_save_load_round_trip_gives_identical_actions(tmp_path):
    torch.manual_seed(0)
    from miccheck_data.features import LogMelConfig

    config = ACTConfig.small(chunk_size=8, n_action_steps=4, audio_window_s=0.5, control_rate_hz=30.0,
                             audio_features=LogMelConfig.policy(sample_rate=16_000))
    stats = make_stats(config)
    policy = ACTPolicy.from_config(config, stats)
    obs = make_observation(config, seed=3)
    before = [policy.select_action(obs) for _ in range(5)]

    policy.save(tmp_path / "ckpt")
    files = sorted(p.name for p in (tmp_path / "ckpt").iterdir())
    assert files == ["config.json", "model.safetensors", "stats.safetensors"]
    saved = json.loads((tmp_path / "ckpt" / "config.json").read_text())
    assert saved["format"] == "miccheck-act-policy/2" and "feature_config" not in saved
    assert saved["act"]["audio_features"]["sample_rate"] == 16_000 and saved["act"]["audio_window_s"] == 0.5

    loaded = ACTPolicy.load(tmp_path / "ckpt")
    assert loaded.config == config and loaded.config.audio_features == LogMelConfig.policy(sample_rate=16_000)
    for feature in stats:
        for name in ("mean", "std"):
            np.testing.assert_array_equal(loaded.stats[feature][name], np.asarray(stats[feature][name], np.float32))
    after = [loaded.select_action(obs) for _ in range(5)]
    for a, b in zip(before, after):
        np.testing.assert_array_equal(a, b)


def test_normalize_batch_matches_the_policy_normaliser_on_every_feature():
    """Offline tools (the listening probe, motion weights) normalise through normalize_batch: it must give
    what the trained model saw, audio per Mel bin included."""
    from miccheck_models.act import ACTNormalizer, normalize_batch

    config = ACTConfig.small(chunk_size=8)
    stats = make_stats(config)
    batch = make_batch(config)
    ours, theirs = normalize_batch(batch, stats), ACTNormalizer(config, stats)(batch)
    for feature in ("observation.state", "action", "observation.audio"):
        torch.testing.assert_close(ours[feature], theirs[feature])
        assert not torch.equal(ours[feature], batch[feature])


def test_config_json_round_trip_and_validation():
    for config in (ACTConfig.paper(), ACTConfig.small(use_audio=False, temporal_ensemble_coeff=0.01)):
        d = json.loads(json.dumps(config.to_dict()))
        assert ACTConfig.from_dict(d) == config
    paper = ACTConfig.paper()
    assert (paper.chunk_size, paper.dim_model, paper.n_heads, paper.dim_feedforward) == (100, 512, 8, 3200)
    assert (paper.n_encoder_layers, paper.n_decoder_layers, paper.n_vae_encoder_layers) == (4, 1, 4)
    assert (paper.latent_dim, paper.kl_weight, paper.dropout, paper.pre_norm) == (32, 10.0, 0.1, False)
    with pytest.raises(ValueError, match="n_action_steps"):
        ACTConfig(temporal_ensemble_coeff=0.01, n_action_steps=10)
    with pytest.raises(ValueError, match="unknown"):
        ACTConfig.from_dict({"no_such_field": 1})


def test_make_optimizer_groups_backbone_at_backbone_lr():
    config = ACTConfig.small(optimizer_lr=3e-4, optimizer_lr_backbone=2e-5)
    model = ACT(config)
    opt = make_optimizer(model, config)
    main, backbone = opt.param_groups
    assert main["lr"] == 3e-4 and backbone["lr"] == 2e-5
    assert all(g["weight_decay"] == config.optimizer_weight_decay for g in opt.param_groups)
    backbone_ids = {id(p) for p in model.backbone.parameters()}
    assert {id(p) for p in backbone["params"]} == backbone_ids
    assert len(main["params"]) + len(backbone["params"]) == len(list(model.parameters()))


def test_pretrained_backbone_is_read_from_a_local_file(tmp_path):
    import torchvision

    reference = torchvision.models.resnet18(weights=None)  # plain BatchNorm, with fc: torchvision's format
    path = tmp_path / "resnet18-imagenet.pth"
    torch.save(reference.state_dict(), path)
    model = ACT(ACTConfig.small(backbone="resnet18", pretrained_backbone_path=str(path)))
    assert torch.equal(model.backbone.conv1.weight, reference.conv1.weight)
    assert torch.equal(model.backbone.layer4[1].bn2.running_var, reference.layer4[1].bn2.running_var)
    with pytest.raises(FileNotFoundError):
        ACT(ACTConfig.small(backbone="resnet18", pretrained_backbone_path=str(tmp_path / "missing.pth")))


def test_keypoints_follow_a_bright_spot_with_sub_cell_precision():
    from miccheck_models.act.model import SpatialSoftArgmax

    kp = SpatialSoftArgmax(1, 1)
    with torch.no_grad():
        kp.conv.weight.fill_(20.0)
        kp.conv.bias.zero_()
    for col in (3, 4, 5, 11):  # a 12x16 map: positions finer than a stride-32 token (a third of the width)
        x = torch.zeros(1, 1, 12, 16)
        x[0, 0, 6, col] = 1.0
        (px, py), = kp(x)[0].tolist()
        assert abs(px - (-1 + 2 * col / 15)) < 0.05 and abs(py - (-1 + 2 * 6 / 11)) < 0.05


def test_keypoint_tokens_per_camera_and_paper_preset_has_none():
    config = ACTConfig.small(camera_names=("a", "b"), n_image_keypoints=8)
    model = ACT(config)
    assert model.encoder_1d_feature_pos_embed.num_embeddings == 2 + 1 + 2  # latent, state, audio, 2 cameras
    loss, _ = model.compute_loss(make_batch(config))
    loss.backward()
    assert model.image_keypoints.conv.weight.grad.abs().sum() > 0
    assert ACTConfig.paper().n_image_keypoints == 0
