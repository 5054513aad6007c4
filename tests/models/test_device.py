"""``--device``: cuda when present, else cpu; cuda without a GPU is one ``miccheck: error:`` line (exit 2)
from every command that takes the flag; the batched waveform augmentation (what the trainer runs on either
device) draws what the per-example version drew."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import torch

from miccheck_data.errors import MicCheckError
from miccheck_models.device import amp_dtype, describe, grad_scaler, resolve_device

no_gpu = pytest.mark.skipif(torch.cuda.is_available(), reason="checks a machine without a GPU")


def test_default_is_cuda_when_present_else_cpu_and_unknown_names_are_refused():
    assert resolve_device(None).type == ("cuda" if torch.cuda.is_available() else "cpu")
    assert resolve_device("auto") == resolve_device(None)
    assert resolve_device("cpu") == torch.device("cpu")
    for bad in ("tpu", "gpu0"):
        with pytest.raises(MicCheckError) as e:
            resolve_device(bad)
        assert e.value.field == "--device" and repr(bad) in e.value.problem
    cpu = torch.device("cpu")
    assert amp_dtype(cpu) is None and not grad_scaler(cpu, None).is_enabled()  # the CPU trains in float32
    assert describe(cpu) == {"device": "cpu", "mixed_precision": None}


@no_gpu
def test_cuda_without_a_gpu_is_refused():
    for name in ("cuda", "cuda:0"):
        with pytest.raises(MicCheckError) as e:
            resolve_device(name)
        assert e.value.field == "--device" and "no CUDA GPU" in e.value.problem


@pytest.fixture(scope="module")
def act_run(tmp_path_factory):
    from miccheck_models.act.config import ACTConfig
    from miccheck_models.act.policy import ACTPolicy

    config = ACTConfig.small(camera_names=("front",), chunk_size=4, use_audio=False)
    stats = {"observation.state": {"mean": np.zeros(6), "std": np.ones(6)}, "action": {"mean": np.zeros(6), "std": np.ones(6)}}
    return ACTPolicy.from_config(config, stats).save(tmp_path_factory.mktemp("act") / "run")


def test_rollout_loader_takes_the_device_and_names_it(act_run):
    from miccheck_models.act.rollout import load_action_source

    source = load_action_source(act_run, device="cpu")
    assert source.policy.device == torch.device("cpu") and source.describe()["device"] == "cpu"


@no_gpu
@pytest.mark.parametrize("command", ["train act", "train melcnn", "rollout"])
def test_cli_device_cuda_without_a_gpu_is_one_error_line(command, act_run, tmp_path):
    argv = {"train act": ["train", "act", "--dataset", str(tmp_path), "--out", str(tmp_path / "run")],
            "train melcnn": ["train", "melcnn", "--dataset", str(tmp_path), "--out", str(tmp_path / "run")],
            "rollout": ["rollout", str(act_run), str(tmp_path / "rollouts"), "--sim", "sound-sorting"]}[command]
    cli = subprocess.run([sys.executable, "-m", "miccheck_data.cli", *argv, "--device", "cuda"],
                         capture_output=True, text=True, timeout=120)
    assert cli.returncode == 2, cli.stderr
    lines = cli.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("miccheck: error: --device: cuda: no CUDA GPU"), cli.stderr
    assert not (tmp_path / "run").exists() and not (tmp_path / "rollouts").exists()  # refused before any work


def test_batched_augmentation_rolls_each_row_and_draws_beta():
    from miccheck_models.melcnn.augment import WaveAugment, _beta

    x = torch.randn(5, 1, 300)
    gen = torch.Generator().manual_seed(3)
    out, _ = WaveAugment(gain_db=0.0, noise_p=0.0, mix_p=0.0)(x, torch.zeros(5, dtype=torch.long), 2, gen)
    shifts = ((torch.rand(5, generator=torch.Generator().manual_seed(3)) * 2 - 1) * 0.1 * 300).long()
    assert torch.equal(out, torch.stack([torch.roll(x[i], int(shifts[i]), -1) for i in range(5)]).clamp(-1, 1))
    lam = _beta(0.4, 20_000, torch.Generator().manual_seed(0))
    assert lam.shape == (20_000,) and 0 <= float(lam.min()) and float(lam.max()) <= 1
    # Beta(a, a): mean 1/2, variance 1 / (4 (2a + 1)) = 0.1389 for a = 0.4
    assert abs(float(lam.mean()) - 0.5) < 0.01 and abs(float(lam.var()) - 1 / 7.2) < 0.01
