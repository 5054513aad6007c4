"""Train an ACT policy from a PolicyFrames view; single process or DistributedDataParallel (torchrun).

Run folder:
    config.json, model.safetensors, stats.safetensors   the policy (ACTPolicy.load), incl. feature settings
    checkpoint.pt                                        last step: model, optimiser, history (for --resume)
    train_config.json, history.json, loss.png            settings and loss curves

Multi-GPU / multi-process: ``torchrun --nproc_per_node N -m miccheck_models.act.train --dataset D --out RUN``
(gloo on CPU, NCCL on CUDA). Each process reads its own shard of frames (DistributedSampler).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader
from tqdm.auto import tqdm

from miccheck_data.views import InMemoryFrames, PolicyFrames
from miccheck_data.views.in_memory import sample_nbytes

from ..metrics import plot_curves
from .config import ACTConfig
from .model import ACT, make_optimizer
from .policy import ACTPolicy, normalize_batch
from .runtime import AUDIO_WINDOW_S, normalize_audio


@dataclass
class ACTTrainConfig:
    steps: int = 3000
    batch_size: int = 16
    num_workers: int = 2
    seed: int = 0
    preset: str = "small"  # "small" (CPU tests, demo) or "paper"
    use_audio: bool = True
    camera: str | None = None  # default: every camera of the dataset
    save_every: int = 500
    log_every: int = 25
    device: str = "cpu"
    chunk_size: int | None = None  # None = the preset's
    audio_window_s: float = AUDIO_WINDOW_S
    audio_tokens: int = 1  # the audio window is split into this many time segments, one token each
    state_velocity: bool = False  # append joint velocities to the state (PolicyFrames(state_velocity=True))
    # Read every frame into memory once (None: when it fits in cache_max_gb). Demonstration sets are small
    # and trained for many epochs; decoding the same frames each epoch would cost more than the model.
    cache_in_memory: bool | None = None
    cache_max_gb: float = 4.0
    # Draw frames whose action chunk accelerates more, more often: weight 1 + k * a / mean(a), with a the
    # chunk's mean |second difference| of normalised actions. Brief fast motions (a shake) are a small
    # share of the frames, and an unweighted L1 fit learns the slow mean motion long before them. 0: off.
    oversample_motion: float = 0.0
    # Shift each training image by a random whole number of pixels in [-p, p] on both axes, edges repeated
    # (DrQ's random shift). Twenty demonstrations show the scene from one camera pose only. 0: off.
    image_shift_px: int = 0


def _dist() -> tuple[int, int, int]:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world > 1 and not torch.distributed.is_initialized():
        backend = "nccl" if torch.cuda.is_available() else "gloo"
        torch.distributed.init_process_group(backend)
    rank = torch.distributed.get_rank() if world > 1 else 0
    local = int(os.environ.get("LOCAL_RANK", "0"))
    return world, rank, local


def build_config(view: PolicyFrames, tc: ACTTrainConfig) -> ACTConfig:
    kw = dict(camera_names=tuple(view.cameras), image_size=tuple(view.image_shape()), state_dim=view.state_dim,
              action_dim=view.action_dim, use_audio=tc.use_audio)
    if tc.use_audio:
        kw["audio_n_mels"] = view.audio_features.n_mels
    if tc.use_audio:
        kw["n_audio_tokens"] = tc.audio_tokens
    if tc.chunk_size:
        kw["chunk_size"] = tc.chunk_size
    return ACTConfig.paper(**kw) if tc.preset == "paper" else ACTConfig.small(**kw)


def train_act(dataset, out: str | Path, tc: ACTTrainConfig | None = None, *, resume: bool = False,
              progress: bool = True) -> dict:
    tc = tc or ACTTrainConfig()
    world, rank, local = _dist()
    device = torch.device(f"cuda:{local}" if tc.device == "cuda" else tc.device)
    out = Path(out)
    torch.manual_seed(tc.seed + rank)
    np.random.seed(tc.seed + rank)

    preset_chunk = tc.chunk_size or (100 if tc.preset == "paper" else 50)
    # Audio features default to the paper's policy settings at the recording's own rate.
    view = PolicyFrames(dataset, cameras=[tc.camera] if tc.camera else None, chunk_size=preset_chunk,
                        audio="logmel" if tc.use_audio else None,
                        audio_window=_audio_window(tc.audio_window_s), state_velocity=tc.state_velocity)
    if tc.preset == "small" and view.image_shape()[0] > 128:
        view.image_size = (96, 128)  # the small preset's images; frames are resized per sample
    config = build_config(view, tc)
    stats = view.stats()
    feature_config = {"audio_window_s": tc.audio_window_s, "cameras": list(view.cameras),
                      "state_velocity": tc.state_velocity,
                      "image_size": list(view.image_shape()), "control_rate_hz": view.control_rate_hz}
    if tc.use_audio:
        feature_config["logmel"] = view.audio_features.to_dict()
        feature_config["audio_mean"] = stats["observation.audio"]["mean"].tolist()
        feature_config["audio_std"] = stats["observation.audio"]["std"].tolist()
    policy_stats = {k: stats[k] for k in ("observation.state", "action")}

    model = ACT(config).to(device)
    opt = make_optimizer(model, config)
    base_lrs = [g["lr"] for g in opt.param_groups]  # before a resumed state overwrites them with decayed ones
    history = {"step": [], "loss": [], "l1": [], "kl": [], "lr": []}
    step = 0
    ckpt = out / "checkpoint.pt"
    if resume and ckpt.exists():
        state = torch.load(ckpt, map_location=device, weights_only=False)
        model.load_state_dict(state["model"])
        opt.load_state_dict(state["optimizer"])
        history, step = state["history"], state["step"]
        history.setdefault("lr", [])
    ddp = torch.nn.parallel.DistributedDataParallel(model) if world > 1 else model

    cache = tc.cache_in_memory
    if cache is None:
        cache = len(view) * sample_nbytes(view[0]) <= tc.cache_max_gb * 2**30
    if device.type == "cpu":
        # Leave the cores the loader workers need: oversubscribed OpenMP threads spin and crawl.
        busy = 0 if cache else tc.num_workers
        torch.set_num_threads(max(1, (os.cpu_count() or 1) // world - busy))
    if cache:
        frames = InMemoryFrames(view, num_workers=tc.num_workers, progress=progress and rank == 0)
        # Same seed on every rank: each takes its own stride of one permutation.
        generator = torch.Generator().manual_seed(tc.seed + step)
        weights = motion_weights(frames.tensors["action"], frames.tensors["action_is_pad"], policy_stats,
                                 tc.oversample_motion) if tc.oversample_motion else None
        loader = _Epochs(lambda: frames.batches(tc.batch_size, generator=generator, rank=rank, world_size=world,
                                                weights=weights))
        sampler = None
    else:
        if tc.oversample_motion:
            raise ValueError("ACTTrainConfig.oversample_motion needs the frames cached in memory (cache_in_memory)")
        sampler = torch.utils.data.DistributedSampler(view, num_replicas=world, rank=rank, seed=tc.seed) if world > 1 else None
        loader = DataLoader(view, batch_size=tc.batch_size, shuffle=sampler is None, sampler=sampler,
                            num_workers=tc.num_workers, drop_last=True, persistent_workers=tc.num_workers > 0,
                            generator=torch.Generator().manual_seed(tc.seed + step))
    shift_gen = torch.Generator().manual_seed(tc.seed * 1_000_003 + rank * 7919 + step)
    audio_mean = torch.tensor(feature_config.get("audio_mean", [0.0]))
    audio_std = torch.tensor(feature_config.get("audio_std", [1.0]))
    if rank == 0:
        out.mkdir(parents=True, exist_ok=True)
        (out / "train_config.json").write_text(json.dumps({"train": asdict(tc), "act": config.to_dict(),
                                                           "dataset": str(dataset), "world_size": world}, indent=1))
    bar = tqdm(total=tc.steps, initial=step, desc=f"train act ({'vision+audio' if tc.use_audio else 'vision only'})",
               unit="step", disable=not progress or rank != 0)
    t0, steps_run = time.perf_counter(), 0
    epoch = 0
    running = []
    while step < tc.steps:
        if sampler is not None:
            sampler.set_epoch(epoch)
        for batch in loader:
            if step >= tc.steps:
                break
            batch = {k: v.to(device) for k, v in batch.items() if isinstance(v, torch.Tensor)}
            if tc.image_shift_px:
                for key in config.image_keys:
                    batch[key] = random_shift(batch[key], tc.image_shift_px, generator=shift_gen)
            batch = normalize_batch(batch, policy_stats)
            if tc.use_audio:
                batch["observation.audio"] = normalize_audio(batch["observation.audio"], audio_mean.to(device), audio_std.to(device))
            ddp.train()
            loss, parts = model.compute_loss(batch, forward=ddp)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), config.grad_clip_norm)
            factor = lr_factor(step, config, tc.steps)
            for group, base in zip(opt.param_groups, base_lrs):
                group["lr"] = base * factor
            opt.step()
            step += 1
            steps_run += 1
            running.append((float(loss.detach()), parts["l1"], parts["kl"]))
            if step % tc.log_every == 0 or step == tc.steps:
                arr = np.array(running)
                history["step"].append(step)
                history["loss"].append(float(arr[:, 0].mean()))
                history["l1"].append(float(arr[:, 1].mean()))
                history["kl"].append(float(arr[:, 2].mean()))
                history["lr"].append(base_lrs[0] * factor)
                running = []
                bar.set_postfix(loss=f"{history['loss'][-1]:.3f}", l1=f"{history['l1'][-1]:.3f}")
            bar.update(1)
            if rank == 0 and (step % tc.save_every == 0 or step == tc.steps):
                _save(out, model, config, policy_stats, feature_config, opt, history, step)
        epoch += 1
    bar.close()
    elapsed = time.perf_counter() - t0
    result = {"steps": step, "seconds": round(elapsed, 1), "cached_in_memory": bool(cache), "steps_per_s": round(steps_run / elapsed, 3) if elapsed else None,
              "final_loss": history["loss"][-1] if history["loss"] else None, "world_size": world}
    if rank == 0:
        (out / "history.json").write_text(json.dumps(history, indent=1))
        plot_curves(history, out / "loss.png", x_label="step",
                    title=f"ACT ({config.dim_model}-d, {'vision+audio' if tc.use_audio else 'vision only'})")
        (out / "train_result.json").write_text(json.dumps(result, indent=1))
    if world > 1:
        torch.distributed.barrier()
    return result


def motion_weights(action: torch.Tensor, action_is_pad: torch.Tensor, stats: dict, k: float) -> torch.Tensor:
    """Sampling weights (N,) for ``oversample_motion``: 1 + k * a / mean(a), with ``a`` the mean absolute
    second difference over the unpadded steps of each normalised chunk (N, T, D)."""
    x = normalize_batch({"action": action}, stats)["action"]  # the space the model is trained in
    acc = (x[:, 2:] - 2 * x[:, 1:-1] + x[:, :-2]).abs().mean(-1)  # (N, T-2)
    valid = (~action_is_pad[:, 2:]).float()
    a = (acc * valid).sum(1) / valid.sum(1).clamp(min=1)
    return 1.0 + k * a / a.mean().clamp(min=1e-12)


def random_shift(images: torch.Tensor, pad: int, *, generator: torch.Generator | None = None) -> torch.Tensor:
    """Each image of ``images`` (B, C, H, W) moved by its own integer (dy, dx) in [-pad, pad]; pixels
    shifted in from outside repeat the nearest edge. Same shape and dtype (uint8 stays uint8)."""
    b, _, h, w = images.shape
    shift = torch.randint(-pad, pad + 1, (b, 2), generator=generator).to(images.device)
    rows = (torch.arange(h, device=images.device) + shift[:, :1]).clamp(0, h - 1)  # (B, H)
    cols = (torch.arange(w, device=images.device) + shift[:, 1:]).clamp(0, w - 1)  # (B, W)
    idx = torch.arange(b, device=images.device)[:, None, None]
    return images.permute(0, 2, 3, 1)[idx, rows[:, :, None], cols[:, None, :]].permute(0, 3, 1, 2).contiguous()


def lr_factor(step: int, config: ACTConfig, total_steps: int) -> float:
    """Multiplier of the configured learning rates at ``step`` (0-based) of ``total_steps``."""
    if config.lr_schedule == "constant":
        return 1.0
    warmup = config.lr_warmup_steps
    if step < warmup:
        return (step + 1) / warmup
    progress = min(1.0, (step - warmup) / max(1, total_steps - warmup))
    # Cosine to 5% of the peak: the last steps refine at a small rate instead of stopping.
    return 0.05 + 0.95 * 0.5 * (1.0 + math.cos(math.pi * progress))


class _Epochs:
    """Iterable whose every ``iter()`` is a fresh epoch from ``make()`` (as a DataLoader behaves)."""

    def __init__(self, make):
        self.make = make

    def __iter__(self):
        return iter(self.make())


def _audio_window(seconds: float):
    from miccheck_data.windowing import WindowSpec

    return WindowSpec(seconds, align="causal")


def _save(out: Path, model, config, stats, feature_config, opt, history, step) -> None:
    ACTPolicy(model, config, stats, feature_config, device=next(model.parameters()).device).save(out)
    model.train()
    torch.save({"model": model.state_dict(), "optimizer": opt.state_dict(), "history": history, "step": step},
               out / "checkpoint.pt")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Train ACT (use with torchrun for several processes)")
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--batch-size", type=int, default=16)
    ap.add_argument("--preset", choices=("small", "paper"), default="small")
    ap.add_argument("--no-audio", action="store_true")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--audio-window", type=float, default=AUDIO_WINDOW_S)
    ap.add_argument("--audio-tokens", type=int, default=1)
    ap.add_argument("--state-velocity", action="store_true")
    ap.add_argument("--oversample-motion", type=float, default=0.0)
    ap.add_argument("--image-shift", type=int, default=0, help="random-shift augmentation, pixels")
    ap.add_argument("--resume", action="store_true")
    a = ap.parse_args(argv)
    r = train_act(a.dataset, a.out, ACTTrainConfig(steps=a.steps, batch_size=a.batch_size, preset=a.preset,
                                                    use_audio=not a.no_audio, num_workers=a.workers,
                                                    device=a.device, seed=a.seed, audio_window_s=a.audio_window,
                                                    audio_tokens=a.audio_tokens, state_velocity=a.state_velocity,
                                                    oversample_motion=a.oversample_motion,
                                                    image_shift_px=a.image_shift),
                  resume=a.resume)
    if int(os.environ.get("RANK", "0")) == 0:
        print(json.dumps(r))
    if torch.distributed.is_initialized():
        torch.distributed.destroy_process_group()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
