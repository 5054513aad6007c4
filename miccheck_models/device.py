"""Where the models run: the ``--device`` of training, evaluation and rollout, and what a device's
training uses (mixed precision, pinned host memory).

``resolve_device(None)`` (or ``"auto"``) is CUDA when ``torch.cuda.is_available()``, else the CPU, which
stays the tested default on machines without a GPU. Asking for ``cuda`` without one is a
``MicCheckError`` naming ``--device`` (the CLI's one ``miccheck: error:`` line, exit 2).

On CUDA, training runs its forward pass and loss under ``torch.autocast``: bfloat16 where the card
supports it (no loss scaling needed), else float16 with a ``GradScaler``. Weights and optimiser state
stay float32. On the CPU, ACT trains in float32 throughout; the Mel-CNN can train its convolutions under
bfloat16 autocast where the CPU has fast bfloat16 (``bfloat16_supported``: AVX512-BF16 or AMX), opt-in
(``miccheck train melcnn --precision bfloat16``).
"""
from __future__ import annotations

import contextlib

import torch

from miccheck_data.errors import MicCheckError


def resolve_device(name: str | torch.device | None = None) -> torch.device:
    """``None`` / ``"auto"``: ``cuda`` when a GPU is present, else ``cpu``; otherwise ``name`` itself
    (``cpu``, ``cuda``, ``cuda:1``), checked: ``MicCheckError(None, "--device", ...)`` for CUDA without a GPU
    (or a GPU index that does not exist) and for a name torch does not know."""
    if name is None or name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        device = torch.device(name)
    except (RuntimeError, TypeError):
        raise MicCheckError(None, "--device", f"unknown device {str(name)!r} (cpu, cuda or cuda:N)") from None
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise MicCheckError(None, "--device", f"{name}: no CUDA GPU is available to torch {torch.__version__} "
                                                  "on this machine (use --device cpu)")
        if device.index is not None and device.index >= torch.cuda.device_count():
            raise MicCheckError(None, "--device", f"{name}: this machine has {torch.cuda.device_count()} CUDA GPU(s)")
    elif device.type != "cpu":
        raise MicCheckError(None, "--device", f"unsupported device {str(name)!r} (cpu, cuda or cuda:N)")
    return device


def bfloat16_supported(device: torch.device | str = "cpu") -> bool:
    """Whether ``device`` runs bfloat16 convolutions fast (CPU: oneDNN with AVX512-BF16 or AMX; CUDA: Ampere on)."""
    device = torch.device(device)
    if device.type == "cuda":
        return torch.cuda.is_available() and torch.cuda.is_bf16_supported()
    if device.type == "cpu":
        check = getattr(torch.ops.mkldnn, "_is_mkldnn_bf16_supported", None)
        return bool(torch.backends.mkldnn.is_available() and check is not None and check())
    return False


def amp_dtype(device: torch.device) -> torch.dtype | None:
    """The autocast dtype of training on ``device``: bfloat16 or float16 on CUDA, None (float32) on the CPU."""
    if device.type != "cuda":
        return None
    return torch.bfloat16 if torch.cuda.is_bf16_supported() else torch.float16


def autocast(device: torch.device, dtype: torch.dtype | None):
    """``torch.autocast`` on ``device`` with ``dtype``; a no-op context for ``dtype`` None."""
    if dtype is None:
        return contextlib.nullcontext()
    return torch.autocast(device_type=device.type, dtype=dtype)


def grad_scaler(device: torch.device, dtype: torch.dtype | None) -> torch.amp.GradScaler:
    """A ``GradScaler`` that scales only float16 losses (bfloat16 and float32 need none: then a pass-through)."""
    return torch.amp.GradScaler(device.type, enabled=dtype == torch.float16)


def describe(device: torch.device, dtype: torch.dtype | None = None) -> dict:
    """JSON-safe facts of a run's device, for ``train_config.json`` and metrics."""
    d = {"device": str(device), "mixed_precision": None if dtype is None else str(dtype).removeprefix("torch.")}
    if device.type == "cuda":
        d["gpu"] = torch.cuda.get_device_name(device)
    return d
