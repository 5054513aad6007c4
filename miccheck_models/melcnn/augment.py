"""Waveform augmentation for Mel-CNN training: time shift, gain, added noise and mixing (mixup).

Applied to each training batch before the log-Mel front end, so the model sees a new variant of
every window each epoch; validation and test windows are never augmented. Small real sets (a
hundred or two clips) overfit in a few epochs without it.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import torch


@dataclass
class WaveAugment:
    """Per-example random transforms of a float waveform batch (B, 1, samples) in [-1, 1]."""

    max_shift: float = 0.1  # circular time shift, up to this fraction of the window, either way
    gain_db: float = 6.0  # uniform gain in [-gain_db, +gain_db] dB
    noise_p: float = 0.3  # probability of added white noise ...
    snr_db: tuple = (20.0, 45.0)  # ... at a signal-to-noise ratio drawn uniformly in this range (dB)
    mix_p: float = 0.3  # probability that an example is mixed with another of the batch (mixup) ...
    mix_alpha: float = 0.4  # ... with weight lam ~ Beta(alpha, alpha), kept >= 0.5 for the example itself

    def to_dict(self) -> dict:
        return asdict(self)

    def __call__(self, x: torch.Tensor, y: torch.Tensor, n_classes: int,
                 gen: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        """``x`` float (B, 1, N), ``y`` class indices (B,) -> augmented ``x`` and soft targets (B, n_classes)."""
        b, _, n = x.shape
        target = torch.nn.functional.one_hot(y, n_classes).to(x.dtype)
        if b == 0:
            return x, target
        dev = x.device  # ``gen`` must be a generator of this device
        u = lambda *shape: torch.rand(*shape, generator=gen, device=dev)  # noqa: E731
        shift = ((u(b) * 2 - 1) * self.max_shift * n).long()
        out = _roll_rows(x, shift)
        out *= 10 ** ((u(b, 1, 1) * 2 - 1) * self.gain_db / 20)
        if self.mix_p > 0 and b > 1:
            partner = torch.randperm(b, generator=gen, device=dev)
            lam = _beta(self.mix_alpha, b, gen, dev)
            lam = torch.maximum(lam, 1 - lam)
            lam = torch.where(u(b) < self.mix_p, lam, torch.ones(b, device=dev))
            # Only the mixed rows are touched (a mix_p share of the batch), from the unmixed batch.
            rows = (lam < 1).nonzero().flatten()
            out[rows] = torch.lerp(out[rows], out[partner[rows]], (1 - lam[rows])[:, None, None])
            target = lam[:, None] * target + (1 - lam[:, None]) * target[partner]
        if self.noise_p > 0:
            rows = (u(b) < self.noise_p).nonzero().flatten()  # noise drawn for these rows only
            rms = torch.linalg.vector_norm(out[rows], dim=(1, 2), keepdim=True).div_((out.shape[1] * n) ** 0.5)
            snr = self.snr_db[0] + u(len(rows), 1, 1) * (self.snr_db[1] - self.snr_db[0])
            noise = torch.randn((len(rows), *out.shape[1:]), generator=gen, device=dev)
            out[rows] += noise * (rms.clamp(min=1e-5) * 10 ** (-snr / 20))
        return out.clamp_(-1.0, 1.0), target


def _roll_rows(x: torch.Tensor, shift: torch.Tensor) -> torch.Tensor:
    """``x`` (B, C, N) with row i circularly shifted by ``shift[i]`` samples (``torch.roll`` per row). On the
    CPU as two slice copies per row (memory-copy speed; one gather with an index tensor measured 5x
    slower); on a GPU as one gather (no host sync per row)."""
    n = x.shape[-1]
    if x.device.type != "cpu":
        index = (torch.arange(n, device=x.device) - shift[:, None]) % n  # torch.roll: out[j] = x[(j - s) % n]
        return x.gather(-1, index[:, None, :].expand(-1, x.shape[1], -1))
    out = torch.empty_like(x)
    for i, s in enumerate((shift % n).tolist()):
        out[i, :, s:] = x[i, :, :n - s]
        out[i, :, :s] = x[i, :, n - s:]
    return out


def _beta(alpha: float, n: int, gen: torch.Generator, device: torch.device | str = "cpu") -> torch.Tensor:
    """``n`` draws of Beta(alpha, alpha) from ``gen`` (Johnk's algorithm: uniforms only, quick for alpha < 1;
    torch's Beta distribution takes no generator, and the augmentation must be seeded). Candidates are
    drawn in batches and the first accepted ones kept, so a batch costs a round or two of tensor ops."""
    out = torch.empty(0, device=device)
    while len(out) < n:
        a, b = torch.rand(2, 2 * n + 8, generator=gen, device=device).pow(1 / alpha)
        s = a + b
        out = torch.cat([out, (a / s)[(s > 0) & (s <= 1)]])
    return out[:n]
