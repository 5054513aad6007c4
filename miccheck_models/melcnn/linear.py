"""The linear baseline beside every Mel-CNN figure: logistic regression on log-Mel band statistics.

    waveform (B, C, samples) --FeatureFrontend--> (B, 1, n_mels, frames)
      -> per band: mean and standard deviation over time -> (B, 2 * n_mels)
      -> standardised (statistics of the training split) -> Linear(n_classes)

Trained with torch (L-BFGS, class-balanced cross-entropy, L2 penalty chosen on validation) on the
same training split as the CNN. It has the Mel-CNN's interface and run-folder format
(``config.json`` with ``"classifier": "linear"``), so ``train melcnn`` can ship it when the CNN does
not beat it on validation, and ``miccheck classify`` / ``MelCNN.from_pretrained`` use it as they would
the CNN.
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import torch
from torch import nn

from miccheck_data.features import FeatureFrontend

from .config import MelCNNConfig

L2_GRID = (1e-4, 1e-3, 1e-2, 1e-1)  # penalties tried; the best on validation is kept


class LogMelLinear(nn.Module):
    def __init__(self, config: MelCNNConfig):
        super().__init__()
        self.config = replace(config, classifier="linear")
        self.frontend = FeatureFrontend(config.features)
        n = 2 * config.features.n_mels
        self.register_buffer("stat_mean", torch.zeros(n))
        self.register_buffer("stat_std", torch.ones(n))
        self.classifier = nn.Linear(n, config.n_classes)

    @staticmethod
    def statistics(feats: torch.Tensor) -> torch.Tensor:
        """Log-Mel (B, 1, n_mels, frames) -> per-band mean and std over time (B, 2 * n_mels)."""
        x = feats.flatten(1, 2) if feats.dim() == 4 else feats
        return torch.cat([x.mean(-1), x.std(-1, unbiased=False)], dim=-1)

    def classify_stats(self, stats: torch.Tensor) -> torch.Tensor:
        return self.classifier((stats - self.stat_mean) / self.stat_std)

    def classify_features(self, feats: torch.Tensor) -> torch.Tensor:
        """Normalised log-Mel (B, 1, n_mels, frames) -> logits (B, n_classes)."""
        return self.classify_stats(self.statistics(feats))

    def forward(self, waveform: torch.Tensor) -> torch.Tensor:
        """Waveform int16 or float (B, C, samples) -> logits (B, n_classes)."""
        return self.classify_features(self.frontend(waveform))

    def save_pretrained(self, folder: str | Path) -> Path:
        from .model import save_classifier

        return save_classifier(self, folder)


def class_weights(labels: torch.Tensor, n_classes: int) -> torch.Tensor:
    """Inverse-frequency weights ``n / (K_present * n_k)`` (0 for a class absent from ``labels``)."""
    counts = torch.bincount(labels, minlength=n_classes).to(torch.float32)
    present = counts > 0
    w = torch.zeros(n_classes)
    w[present] = len(labels) / (present.sum() * counts[present])
    return w


def balanced_accuracy(y_true: torch.Tensor, y_pred: torch.Tensor, n_classes: int) -> float:
    """Mean recall over the classes present in ``y_true``."""
    recalls = [float((y_pred[y_true == k] == k).float().mean()) for k in range(n_classes) if (y_true == k).any()]
    return sum(recalls) / len(recalls) if recalls else 0.0


def fit_linear(config: MelCNNConfig, frontend: FeatureFrontend, x_tr: torch.Tensor, y_tr: torch.Tensor,
               x_va: torch.Tensor, y_va: torch.Tensor, *, balance: bool = True, max_iter: int = 200) -> tuple[LogMelLinear, dict]:
    """Fit on un-normalised log-Mel ``x_tr`` (n, 1, n_mels, frames) and choose the L2 penalty on ``x_va``.

    ``frontend`` is the CNN's (its normalisation fitted on the training split), copied into the
    baseline. Returns the model and ``{"l2", "val_balanced_accuracy", "tried"}``.
    """
    model = LogMelLinear(config)
    model.frontend.load_state_dict(frontend.state_dict())
    with torch.no_grad():
        s_tr, s_va = model.statistics(frontend.norm(x_tr)), model.statistics(frontend.norm(x_va))
        model.stat_mean.copy_(s_tr.mean(0))
        model.stat_std.copy_(s_tr.std(0, unbiased=False).clamp(min=1e-6))
    k = config.n_classes
    weight = class_weights(y_tr, k) if balance else None
    best, tried = None, {}
    for l2 in L2_GRID:
        torch.manual_seed(0)
        lin = nn.Linear(s_tr.shape[1], k)
        nn.init.zeros_(lin.weight)
        nn.init.zeros_(lin.bias)
        opt = torch.optim.LBFGS(lin.parameters(), lr=1.0, max_iter=max_iter, line_search_fn="strong_wolfe")
        z_tr = (s_tr - model.stat_mean) / model.stat_std

        def closure():
            opt.zero_grad()
            loss = nn.functional.cross_entropy(lin(z_tr), y_tr, weight=weight) + l2 * lin.weight.pow(2).sum()
            loss.backward()
            return loss

        opt.step(closure)
        with torch.no_grad():
            pred = lin((s_va - model.stat_mean) / model.stat_std).argmax(-1)
        score = balanced_accuracy(y_va, pred, k)
        tried[str(l2)] = round(score, 4)
        if best is None or score > best[0]:
            best = (score, l2, lin.state_dict())
    model.classifier.load_state_dict(best[2])
    return model.eval(), {"l2": best[1], "val_balanced_accuracy": best[0], "tried": tried}
