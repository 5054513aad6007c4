"""Audio features (torchaudio): log-Mel spectrograms, the paper's high-frequency emphasis,
per-Mel-bin normalisation, and resampling. Small modules that do one thing, batched, CPU or GPU.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
import torchaudio
from torch import nn

__all__ = ["LogMelConfig", "LogMel", "HighFrequencyEmphasis", "MelNormalizer", "Resample", "FeatureFrontend",
           "mono_float"]


@dataclass
class LogMelConfig:
    """Every setting that turns a waveform into the features a model was trained on."""

    sample_rate: int = 48_000
    n_fft: int = 2048
    hop_length: int = 1024
    n_mels: int = 64
    f_min: float = 0.0
    f_max: float | None = None  # None = Nyquist
    top_db: float | None = 80.0
    amin: float = 1e-10  # log floor on the power spectrum
    emphasis_cutoff: float | None = None  # fraction of Nyquist above which bins are boosted (paper: 0.3)
    emphasis_gain: float = 2.0  # paper: 2.0
    input_sample_rate: int | None = None  # resample from this rate first (None = already at sample_rate)

    @classmethod
    def classification(cls, **kw) -> "LogMelConfig":
        """Paper defaults for material classification: 1 s windows at 48 kHz to 64 log-Mel bins."""
        return cls(**kw)

    @classmethod
    def policy(cls, **kw) -> "LogMelConfig":
        """Paper defaults for the ACT audio token: 0.2 s frames, 32 Mels, x2 above 0.3 Nyquist."""
        base = dict(n_fft=1024, hop_length=480, n_mels=32, emphasis_cutoff=0.3, emphasis_gain=2.0)
        base.update(kw)
        return cls(**base)

    def to_dict(self) -> dict:
        return asdict(self)


class Resample(nn.Module):
    """Band-limited resampling ``orig_freq`` -> ``new_freq`` (identity when they are equal)."""

    def __init__(self, orig_freq: int, new_freq: int):
        super().__init__()
        self.orig_freq, self.new_freq = int(orig_freq), int(new_freq)
        self.inner = torchaudio.transforms.Resample(self.orig_freq, self.new_freq) if self.orig_freq != self.new_freq else None

    def forward(self, waveform: torch.Tensor) -> torch.Tensor:
        return waveform if self.inner is None else self.inner(waveform)


class HighFrequencyEmphasis(nn.Module):
    """Multiply Mel bins whose centre frequency is above ``cutoff`` x Nyquist by ``gain``.

    Applied to the Mel power spectrogram before the log, so in dB the boost is
    ``10 log10(gain)``. Input/output: (..., n_mels, time).
    """

    def __init__(self, n_mels: int, sample_rate: int, f_min: float = 0.0, f_max: float | None = None,
                 cutoff: float = 0.3, gain: float = 2.0):
        super().__init__()
        nyquist = sample_rate / 2
        f_max = nyquist if f_max is None else f_max
        # Mel-scale centre frequencies as torchaudio's HTK Mel filterbank places them.
        m = torch.linspace(_hz_to_mel(f_min), _hz_to_mel(f_max), n_mels + 2)[1:-1]
        centres = 700.0 * (10 ** (m / 2595.0) - 1.0)
        weights = torch.where(centres > cutoff * nyquist, torch.tensor(float(gain)), torch.tensor(1.0))
        self.register_buffer("weights", weights[:, None], persistent=False)

    def forward(self, mel: torch.Tensor) -> torch.Tensor:
        return mel * self.weights


def _hz_to_mel(f: float) -> float:
    import math

    return 2595.0 * math.log10(1.0 + f / 700.0)


class LogMel(nn.Module):
    """Waveform (..., time) float in [-1, 1] -> log-Mel (..., n_mels, frames) in dB.

    ``frames = 1 + time // hop_length`` (centred STFT). Parameters are named as
    in torchaudio. ``top_db`` clamps each example to ``top_db`` below its own
    peak; ``amin`` floors the power before the log.
    """

    def __init__(self, config: LogMelConfig | None = None, **kwargs):
        super().__init__()
        cfg = config or LogMelConfig(**kwargs)
        self.config = cfg
        self.resample = Resample(cfg.input_sample_rate or cfg.sample_rate, cfg.sample_rate)
        self.register_buffer("window", torch.hann_window(cfg.n_fft), persistent=False)
        fb = torchaudio.functional.melscale_fbanks(
            n_freqs=cfg.n_fft // 2 + 1, f_min=cfg.f_min, f_max=cfg.f_max if cfg.f_max is not None else cfg.sample_rate / 2,
            n_mels=cfg.n_mels, sample_rate=cfg.sample_rate, norm=None, mel_scale="htk")  # (freqs, n_mels)
        # One row per (re, im) of each bin: (re, im)^2 @ this = |X|^2 @ fb in one matmul.
        self.register_buffer("_fb_pairs", fb.repeat_interleave(2, dim=0), persistent=False)
        self.emphasis = (HighFrequencyEmphasis(cfg.n_mels, cfg.sample_rate, cfg.f_min, cfg.f_max,
                                               cfg.emphasis_cutoff, cfg.emphasis_gain)
                         if cfg.emphasis_cutoff is not None else nn.Identity())

    def mel_power(self, waveform: torch.Tensor) -> torch.Tensor:
        """Mel power spectrogram (..., n_mels, frames), equal to torchaudio's ``MelSpectrogram`` (power 2,
        centred, reflect padding, periodic Hann window, HTK Mel scale, no filter normalisation)."""
        n_fft, hop = self.config.n_fft, self.config.hop_length
        lead, n = waveform.shape[:-1], waveform.shape[-1]
        x = nn.functional.pad(waveform.reshape(-1, 1, n), (n_fft // 2, n_fft // 2), mode="reflect")[:, 0]
        # Frames stay (batch, frames, bins) throughout: torch.stft's (bins, frames) layout makes the
        # magnitude step walk memory with a stride and cost more than the FFT itself.
        spec = torch.view_as_real(torch.fft.rfft(x.unfold(-1, n_fft, hop) * self.window))
        mel = spec.square().flatten(-2) @ self._fb_pairs  # (batch, frames, n_mels)
        return mel.transpose(-1, -2).reshape(*lead, self.config.n_mels, mel.shape[-2])

    def forward(self, waveform: torch.Tensor) -> torch.Tensor:
        x = self.emphasis(self.mel_power(self.resample(waveform)))
        db = 10.0 * torch.log10(torch.clamp(x, min=self.config.amin))
        if self.config.top_db is not None:
            peak = db.amax(dim=(-2, -1), keepdim=True)
            db = torch.maximum(db, peak - self.config.top_db)
        return db

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs):
        # Models saved before the filterbank became a non-persistent buffer carry torchaudio's copies of
        # the window and filterbank; both are derived from the config, so they are dropped.
        for key in ("mel.spectrogram.window", "mel.mel_scale.fb"):
            state_dict.pop(prefix + key, None)
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    def n_frames(self, n_samples: int) -> int:
        if self.config.input_sample_rate and self.config.input_sample_rate != self.config.sample_rate:
            n_samples = -(-n_samples * self.config.sample_rate // self.config.input_sample_rate)
        return 1 + n_samples // self.config.hop_length


def mono_float(waveform: torch.Tensor) -> torch.Tensor:
    """int16 or float (..., channels, samples) -> float32 (..., 1, samples): int16 scaled to [-1, 1),
    channels averaged (a single pin mic is mono; a stereo file still works). A float32 mono input is
    returned itself, not a copy."""
    x = waveform.to(torch.float32)
    if waveform.dtype == torch.int16:
        x = x * (1 / 32768)  # exact: a power of two
    # One channel is its own mean (a reduction over a size-1 axis costs 10x the conversion, measured).
    return x if x.shape[-2] == 1 else x.mean(dim=-2, keepdim=True)


class MelNormalizer(nn.Module):
    """Per-Mel-bin standardisation ``(x - mean) / std``, statistics fitted on the training split only.

    Input/output (..., n_mels, frames). Statistics are buffers, so they are
    saved with the model's state dict. Per-example z-scoring is deliberately
    not offered: it would erase the loudness that separates contact from none.
    """

    def __init__(self, n_mels: int):
        super().__init__()
        self.register_buffer("mean", torch.zeros(n_mels, 1))
        self.register_buffer("std", torch.ones(n_mels, 1))

    @torch.no_grad()
    def fit(self, batches) -> "MelNormalizer":
        """Fit from an iterable of log-Mel tensors (..., n_mels, frames)."""
        total, s, s2 = 0, None, None
        for x in batches:
            x = x.detach().to(torch.float64).transpose(-2, -1).reshape(-1, x.shape[-2])
            s = x.sum(0) if s is None else s + x.sum(0)
            s2 = (x**2).sum(0) if s2 is None else s2 + (x**2).sum(0)
            total += x.shape[0]
        if not total:
            raise ValueError("cannot fit normalisation statistics on an empty split")
        mean = s / total
        std = torch.sqrt(torch.clamp(s2 / total - mean**2, min=1e-8))
        self.mean.copy_(mean[:, None].to(self.mean.dtype))
        self.std.copy_(std[:, None].to(self.std.dtype))
        return self

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std


class FeatureFrontend(nn.Module):
    """int16 or float waveform (batch, channels, time) -> normalised log-Mel (batch, 1, n_mels, frames).

    Channels are averaged (a single pin mic is mono; a stereo file still works).
    This is the part of a model that must match training exactly, so models own one.
    """

    def __init__(self, config: LogMelConfig):
        super().__init__()
        self.config = config
        self.logmel = LogMel(config)
        self.norm = MelNormalizer(config.n_mels)

    def logmel_of(self, waveform: torch.Tensor) -> torch.Tensor:
        """Un-normalised log-Mel (batch, 1, n_mels, frames)."""
        return self.logmel(mono_float(waveform if waveform.dim() > 2 else waveform[:, None]))

    def forward(self, waveform: torch.Tensor) -> torch.Tensor:
        return self.norm(self.logmel_of(waveform))
