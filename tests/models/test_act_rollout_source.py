"""The ACT policy as an action source (entry point ``miccheck.policies: act``): it feeds the policy what the
old simulator harness fed it (the run's image size, state with velocity, the newest audio window of the
episode, zero-padded at its start) and resets at each episode start."""
from __future__ import annotations

import json
from dataclasses import dataclass
from importlib.metadata import entry_points

import numpy as np
import pytest

from miccheck_data.errors import MicCheckError
from miccheck_data.features import LogMelConfig
from miccheck_models.act.config import ACTConfig
from miccheck_models.act.policy import ACTPolicy
from miccheck_models.act.rollout import PolicyActionSource, load_action_source
from miccheck_models.act.runtime import ObservationEncoder

RATE, SR = 25.0, 16_000


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    config = ACTConfig.small(camera_names=("front",), control_rate_hz=RATE, audio_window_s=0.3, chunk_size=8,
                             n_action_steps=3, state_velocity=True, state_dim=12,
                             audio_features=LogMelConfig.policy(sample_rate=SR))
    stats = {"observation.state": {"mean": np.zeros(12), "std": np.ones(12)},
             "action": {"mean": np.zeros(6), "std": np.ones(6)},
             "observation.audio": {"mean": np.zeros(32), "std": np.ones(32)}}
    return ACTPolicy.from_config(config, stats).save(tmp_path_factory.mktemp("act") / "run")


@dataclass
class Frame:
    rgb: np.ndarray


@dataclass
class Obs:  # the fields of recorders.sources.Observation that a source reads
    state: np.ndarray
    frames: dict
    mic: np.ndarray
    elapsed_s: float

    def audio(self, name=None, seconds=1.0):
        return self.mic[-int(round(seconds * SR)):]


def test_the_entry_point_group_names_the_loader():
    (ep,) = [e for e in entry_points(group="miccheck.policies") if e.name == "act"]
    assert ep.load() is load_action_source


def test_loader_declines_other_folders_and_reports_a_missing_one(tmp_path):
    (tmp_path / "melcnn").mkdir()
    (tmp_path / "melcnn" / "config.json").write_text(json.dumps({"model": "miccheck-melcnn"}))
    (tmp_path / "empty").mkdir()
    assert load_action_source(tmp_path / "melcnn") is None
    assert load_action_source(tmp_path / "empty") is None
    with pytest.raises(MicCheckError, match="no such ACT run folder"):
        load_action_source(tmp_path / "nothing")


def test_loader_options_and_description(run):
    s = load_action_source(run, temporal_ensemble=0.01, mic="pin_mic", camera_map={"front": "top"})
    d = s.describe()
    assert (d["n_action_steps"], d["temporal_ensemble_coeff"], d["control_rate_hz"], d["audio_rate"]) == (1, 0.01, RATE, SR)
    assert s.image_size == (96, 128) and s.cameras == ("front",) and s.audio_s == pytest.approx(0.3)
    assert s.task == "rollout:vision+audio" and s.mic == "pin_mic" and s.camera_map == {"front": "top"}
    assert load_action_source(run, n_action_steps=5).policy.config.n_action_steps == 5


def test_source_feeds_the_policy_what_the_old_harness_fed_it(run):
    """Two episodes of 12 steps: the old harness (a zeroed ring of max(0.5, window) s per episode, reset hook)
    against the source reading a microphone that also holds samples from before the episode."""
    rng = np.random.default_rng(0)
    old, src = ACTPolicy.load(run), load_action_source(run)
    enc = ObservationEncoder(old)
    per_step = int(SR / RATE)
    mic = rng.integers(-3000, 3000, (SR, 1)).astype(np.int16)  # what the mic heard before the first episode
    for episode in range(2):
        old.reset(), enc.reset()
        history = np.zeros((int(0.5 * SR), 1), np.int16)
        state = rng.normal(0, 5, 6).astype(np.float32)
        for k in range(12):
            image = rng.integers(0, 255, (120, 160, 3), dtype=np.uint8)  # resized to the run's 96x128 by both
            expected = old.select_action(enc.encode({"front": image}, state, history.copy()))
            got = src.next_action(Obs(state, {"cam0": Frame(image)}, mic, k / RATE))
            np.testing.assert_array_equal(got, expected)
            block = rng.integers(-3000, 3000, (per_step, 1)).astype(np.int16)
            history = np.concatenate([history[per_step:], block])
            mic = np.concatenate([mic, block])
            state = state + rng.normal(0, 1, 6).astype(np.float32)
        mic = np.concatenate([mic, rng.integers(-3000, 3000, (SR // 2, 1)).astype(np.int16)])  # the reset pause
    assert src.calls == 24


def test_source_holds_without_state_or_image(run):
    src = load_action_source(run)
    image = np.zeros((96, 128, 3), np.uint8)
    mic = np.zeros((100, 1), np.int16)
    assert src.next_action(Obs(None, {"front": Frame(image)}, mic, 0.0)) is None
    assert src.next_action(Obs(np.zeros(6, np.float32), {}, mic, 0.0)) is None
    assert src.next_action(Obs(np.zeros(6, np.float32), {"front": Frame(None)}, mic, 0.0)) is None
    assert src.next_action(Obs(np.zeros(6, np.float32), {"front": Frame(image)}, mic, 0.0)).shape == (6,)
    assert src.calls == 1 and src.mean_step_ms > 0
    assert isinstance(src, PolicyActionSource)
