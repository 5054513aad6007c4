"""The audio front end: log-Mel equals torchaudio's, the paper's emphasis, top_db, normaliser."""
from __future__ import annotations

import math

import pytest
import torch
import torchaudio

from miccheck_data.features import FeatureFrontend, LogMel, LogMelConfig


@pytest.mark.parametrize("cfg", [LogMelConfig.classification(), LogMelConfig.policy(),
                                 LogMelConfig(sample_rate=16_000, n_fft=400, hop_length=160, n_mels=40,
                                              f_min=50.0, f_max=7000.0)])
@pytest.mark.parametrize("n", [9600, 48_000, 12_345])
def test_mel_power_equals_torchaudio(cfg, n):
    x = torch.randn(3, 2, n, generator=torch.Generator().manual_seed(n)) * 0.2
    ref = torchaudio.transforms.MelSpectrogram(sample_rate=cfg.sample_rate, n_fft=cfg.n_fft,
                                               hop_length=cfg.hop_length, n_mels=cfg.n_mels, f_min=cfg.f_min,
                                               f_max=cfg.f_max, power=2.0)(x)
    got = LogMel(cfg).mel_power(x)
    assert got.shape == ref.shape == (3, 2, cfg.n_mels, 1 + n // cfg.hop_length)
    torch.testing.assert_close(got, ref, rtol=1e-4, atol=1e-6 * float(ref.max()))


def test_emphasis_boosts_only_bins_above_the_cutoff():
    x = torch.randn(2, 48_000, generator=torch.Generator().manual_seed(1)) * 0.1
    plain = LogMel(LogMelConfig.policy(emphasis_cutoff=None, top_db=None))(x)
    boosted = LogMel(LogMelConfig.policy(top_db=None))(x)
    diff = (boosted - plain).mean(dim=(0, 2))  # per Mel bin, dB
    gain_db = 10 * math.log10(2.0)
    assert torch.all((diff.abs() < 1e-3) | ((diff - gain_db).abs() < 1e-3))
    nyquist = 24_000
    m = torch.linspace(0, 2595 * math.log10(1 + nyquist / 700), 34)[1:-1]
    centres = 700 * (10 ** (m / 2595) - 1)
    torch.testing.assert_close((diff > 1.0), centres > 0.3 * nyquist)


def test_top_db_clamps_each_example_to_its_own_peak():
    x = torch.zeros(2, 9600)
    x[0, 4800] = 1.0      # a click in silence
    x[1] = 1e-3 * torch.randn(9600)
    db = LogMel(LogMelConfig.policy(top_db=60.0))(x)
    for i in range(2):
        assert float(db[i].max() - db[i].min()) <= 60.0 + 1e-4


def test_old_state_dicts_with_torchaudio_buffers_still_load():
    front = FeatureFrontend(LogMelConfig.classification())
    state = front.state_dict()
    state["logmel.mel.spectrogram.window"] = torch.hann_window(2048)
    state["logmel.mel.mel_scale.fb"] = torch.zeros(1025, 64)
    FeatureFrontend(LogMelConfig.classification()).load_state_dict(state)  # strict: no unexpected keys
