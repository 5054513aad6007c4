"""Run folders saved in format miccheck-act-policy/1 still load and act exactly as they did.

The fixture (tests/fixtures/act_policy_v1, see its README) was saved by the code before the front end moved
into ACTConfig and the policy's normaliser; its expected chunk was computed by that code.
"""
from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from miccheck_data.errors import MicCheckError
from miccheck_models.act.config import ACTConfig
from miccheck_models.act.model import ACT
from miccheck_models.act.policy import FORMAT, ACTPolicy
from miccheck_models.act.runtime import ObservationEncoder

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "act_policy_v1"
WEIGHTS_SHA256 = "8ef17a399b37f95ceeec6529d409fea28e77fee727de2b5f1ba55c24328b2cb3"


def _digest(state: dict) -> str:
    h = hashlib.sha256()
    for key in sorted(state):
        h.update(key.encode())
        h.update(state[key].contiguous().numpy().tobytes())
    return h.hexdigest()


@pytest.fixture
def v1_run(tmp_path):
    """The committed format-1 folder plus its weights, rebuilt the way they were made."""
    from safetensors.torch import save_file

    run = tmp_path / "v1"
    shutil.copytree(FIXTURE, run, ignore=shutil.ignore_patterns("*.md", "*.npz"))
    act = dict(json.loads((run / "config.json").read_text())["act"])
    n_mels = act.pop("audio_n_mels")
    torch.manual_seed(0)
    from miccheck_data.features import LogMelConfig

    state = ACT(ACTConfig(**act, audio_features=LogMelConfig.policy(n_mels=n_mels))).state_dict()
    assert _digest(state) == WEIGHTS_SHA256, "the model's initialisation changed: the fixture cannot be rebuilt"
    save_file({k: v.contiguous() for k, v in state.items()}, str(run / "model.safetensors"))
    return run


def test_format_1_loads_with_its_front_end_and_acts_as_before(v1_run):
    policy = ACTPolicy.load(v1_run)
    c = policy.config
    assert (c.audio_window_s, c.control_rate_hz, c.state_velocity, c.image_size) == (0.25, 30.0, True, (24, 32))
    assert (c.audio_features.sample_rate, c.audio_features.n_fft, c.audio_n_mels) == (16_000, 512, 16)
    assert set(policy.stats) == {"observation.state", "action", "observation.audio"}
    want = np.load(FIXTURE / "expected.npz")
    enc = ObservationEncoder(policy)
    assert enc.n_samples == 4000 and enc.sample_rate == 16_000
    enc.encode({"front": want["image"]}, want["states"][0], want["audio"])  # the velocity needs a predecessor
    obs = enc.encode({"front": want["image"]}, want["states"][1], want["audio"])
    normalised = policy.observation_to_batch(obs)["observation.audio"][0].numpy()
    np.testing.assert_allclose(normalised, want["audio_features"], rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(policy.predict_chunk(obs), want["chunk"], rtol=1e-5, atol=1e-4)


def test_format_1_saved_again_is_format_2_and_identical(v1_run, tmp_path):
    policy = ACTPolicy.load(v1_run)
    again = ACTPolicy.load(policy.save(tmp_path / "v2"))
    assert json.loads((tmp_path / "v2" / "config.json").read_text())["format"] == FORMAT
    assert again.config == policy.config
    want = np.load(FIXTURE / "expected.npz")
    obs = ObservationEncoder(policy).encode({"front": want["image"]}, want["states"][1], want["audio"])
    np.testing.assert_array_equal(again.predict_chunk(obs), policy.predict_chunk(obs))


def test_format_1_with_contradicting_front_end_is_a_clear_error(v1_run):
    saved = json.loads((v1_run / "config.json").read_text())
    saved["feature_config"]["cameras"] = ["wrist"]
    (v1_run / "config.json").write_text(json.dumps(saved))
    with pytest.raises(MicCheckError, match="cameras"):
        ACTPolicy.load(v1_run)
