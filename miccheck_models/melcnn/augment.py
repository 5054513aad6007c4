"""Waveform augmentation for Mel-CNN training: time shift, gain, added noise and mixing (mixup).

Applied to each training batch before the log-Mel front end, so the model sees a new variant of
every window each epoch; validation and test windows are never augmented. Small real sets (a
hundred or two clips) overfit in a few epochs without it.

The trainer hands over the stored int16 windows and the batch's row numbers: gathering, the int16 ->
float conversion and the time shift are one copy per row, and added noise is cut from a bank of white
noise drawn once, so a batch costs a few passes over its samples (what is left between a training step
and the model's own: ``benchmarks/bench_train_overhead.py``).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import torch

NOISE_BANK_WINDOWS = 8  # the noise bank holds this many windows of white noise; rows take random slices


@dataclass
class WaveAugment:
    """Per-example random transforms of a waveform batch (B, 1, samples) in [-1, 1]."""

    max_shift: float = 0.1  # circular time shift, up to this fraction of the window, either way
    gain_db: float = 6.0  # uniform gain in [-gain_db, +gain_db] dB
    noise_p: float = 0.3  # probability of added white noise ...
    snr_db: tuple = (20.0, 45.0)  # ... at a signal-to-noise ratio drawn uniformly in this range (dB)
    mix_p: float = 0.3  # probability that an example is mixed with another of the batch (mixup) ...
    mix_alpha: float = 0.4  # ... with weight lam ~ Beta(alpha, alpha), kept >= 0.5 for the example itself
    noise_seed: int = 0  # the noise bank's own seed (``bank``), so a result depends on the batch generator only
    _bank: dict = field(default_factory=dict, repr=False, compare=False)  # (device, samples) -> noise (L,)

    def to_dict(self) -> dict:
        return {k: v for k, v in asdict(self).items() if not k.startswith("_")}

    def __call__(self, x: torch.Tensor, y: torch.Tensor, n_classes: int, gen: torch.Generator,
                 rows: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """``x`` float (B, 1, N) in [-1, 1], ``y`` class indices (B,) -> augmented float ``x`` and soft targets
        (B, n_classes). With ``rows`` (B,): the batch is ``x[rows]`` of a store ``x`` (M, C, N), int16 (scaled
        by 1/32768, channels averaged) or float, gathered in the same pass as the shift; ``y`` is the batch's."""
        b = len(rows) if rows is not None else x.shape[0]
        n = x.shape[-1]
        target = torch.nn.functional.one_hot(y, n_classes).to(torch.float32)
        dev = x.device  # ``gen`` must be a generator of this device
        if b == 0:
            return torch.zeros(0, 1, n, device=dev), target
        scale = 1 / 32768 if x.dtype == torch.int16 else 1.0  # exact: a power of two
        if x.shape[-2] != 1:  # several channels: averaged first (a pin mic is mono; a stereo file still works)
            x = (x[rows] if rows is not None else x).to(torch.float32).mean(dim=-2, keepdim=True)
            rows = None
        u = lambda *shape: torch.rand(*shape, generator=gen, device=dev)  # noqa: E731
        # Every draw first, in one order on every device: shift, gain, partner, weight, mixed?, noisy?, SNR, noise.
        shift = ((u(b) * 2 - 1) * self.max_shift * n).long() % n
        gain = 10 ** ((u(b) * 2 - 1) * self.gain_db / 20)
        lam = torch.ones(b, device=dev)
        partner = torch.arange(b, device=dev)
        if self.mix_p > 0 and b > 1:
            partner = torch.randperm(b, generator=gen, device=dev)
            w = _beta(self.mix_alpha, b, gen, dev)
            lam = torch.where(u(b) < self.mix_p, torch.maximum(w, 1 - w), lam)
            target = lam[:, None] * target + (1 - lam[:, None]) * target[partner]
        noisy = u(b) < self.noise_p if self.noise_p > 0 else torch.zeros(b, dtype=torch.bool, device=dev)
        snr = self.snr_db[0] + u(b) * (self.snr_db[1] - self.snr_db[0])
        bank = self.bank(n, dev) if bool(noisy.any()) else None
        start = (u(b) * (len(bank) - n + 1)).long() if bank is not None else None
        draws = dict(shift=shift, gain=gain, partner=partner, lam=lam, noisy=noisy, snr=snr, start=start)
        run = _rows_cpu if dev.type == "cpu" else _rows_batched
        return run(x, rows, scale, bank, **draws), target

    def bank(self, n: int, device) -> torch.Tensor:
        """Unit white Gaussian noise (``NOISE_BANK_WINDOWS`` * n,) from ``noise_seed``, drawn on first use, that
        noisy rows take slices of at random offsets (a fresh draw per row costs more than the rest together)."""
        key = (str(device), n)
        if key not in self._bank:
            gen = torch.Generator(device).manual_seed(self.noise_seed)
            self._bank[key] = torch.randn(NOISE_BANK_WINDOWS * n, generator=gen, device=device)
        return self._bank[key]


def _rows_cpu(x, rows, scale, bank, *, shift, gain, partner, lam, noisy, snr, start) -> torch.Tensor:
    """The batch on the CPU, one row at a time so that each row stays in the cache through every step:
    ``lam * gain * shifted(x_i) + (1 - lam) * gain_p * shifted(x_p)`` written while converting (the partner
    from the store, so it is unmixed), then noise at the row's SNR, then clipping to [-1, 1]. (Splitting the
    rows between two threads measured slower on 2 cores: the row kernels are too short.)"""
    n = x.shape[-1]
    b = len(shift)
    picks = rows.tolist() if rows is not None else list(range(b))
    sh, g, par, lm, nz, sn = (t.tolist() for t in (shift, gain, partner, lam, noisy, snr))
    st = start.tolist() if start is not None else None
    out = torch.empty(b, 1, n, dtype=torch.float32)
    for i in range(b):
        row, src, s = out[i], x[picks[i]], sh[i]
        a = scale * g[i] * lm[i]
        torch.mul(src[:, :n - s], a, out=row[:, s:])
        torch.mul(src[:, n - s:], a, out=row[:, :s])
        if lm[i] < 1:
            other, sp, c = x[picks[par[i]]], sh[par[i]], scale * g[par[i]] * (1 - lm[i])
            row[:, sp:].add_(other[:, :n - sp], alpha=c)
            row[:, :sp].add_(other[:, n - sp:], alpha=c)
        if nz[i]:
            rms = max(float(torch.linalg.vector_norm(row)) / n ** 0.5, 1e-5)
            row.add_(bank[st[i]:st[i] + n], alpha=rms * 10 ** (-sn[i] / 20))
        row.clamp_(-1.0, 1.0)
    return out


def _rows_batched(x, rows, scale, bank, *, shift, gain, partner, lam, noisy, snr, start) -> torch.Tensor:
    """The batch as whole-batch tensor ops (a GPU: no host sync per row), the same arithmetic as ``_rows_cpu``."""
    n = x.shape[-1]
    src = x[rows] if rows is not None else x
    index = (torch.arange(n, device=x.device) - shift[:, None]) % n  # torch.roll: out[j] = x[(j - s) % n]
    out = src.gather(-1, index[:, None, :].expand(-1, src.shape[1], -1)).to(torch.float32)
    out *= (scale * gain)[:, None, None]
    out = lam[:, None, None] * out + (1 - lam[:, None, None]) * out[partner]
    if bank is not None:
        rms = torch.linalg.vector_norm(out, dim=(1, 2), keepdim=True).div_(n ** 0.5).clamp_(min=1e-5)
        noise = bank.unfold(0, n, 1)[start][:, None, :]
        out += noise * (rms * 10 ** (-snr / 20)[:, None, None] * noisy[:, None, None])
    return out.clamp_(-1.0, 1.0)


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
