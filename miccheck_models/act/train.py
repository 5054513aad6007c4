"""Train an ACT policy from a PolicyFrames view; single process or DistributedDataParallel (torchrun).

Run folder:
    config.json, model.safetensors, stats.safetensors   the policy (ACTPolicy.load), incl. its front end
    checkpoint.pt                                        last step: model, optimiser, history (for --resume)
    train_config.json                                    the resolved preset and run settings
    history.json, loss.png, train_result.json            loss curves and timing

Multi-GPU / multi-process: ``torchrun --nproc_per_node N -m miccheck_models.act.train --dataset D --out RUN
--preset NAME`` (the arguments of ``miccheck train act``; gloo on CPU, NCCL on CUDA). Each process reads
its own shard of frames (DistributedSampler).
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import DataLoader

from miccheck_data.progress import progress_bar
from miccheck_data.views import InMemoryFrames
from miccheck_data.views.in_memory import sample_nbytes

from ..device import amp_dtype, autocast, grad_scaler, resolve_device
from ..device import describe as describe_device
from ..metrics import plot_curves
from .config import ACTConfig
from .frontend import config_for_dataset, policy_frames
from .model import ACT, make_optimizer
from .normalize import ACTNormalizer
from .policy import ACTPolicy, normalize_batch
from .presets import DEFAULT_PRESET, get_preset

# Fields of ACTTrainConfig that a preset fills when they are None.
RECIPE_FIELDS = ("steps", "batch_size", "chunk_size", "audio_window_s", "audio_tokens", "image_size",
                 "oversample_motion", "n_action_steps", "temporal_ensemble_coeff", "image_shift_px")


@dataclass
class ACTTrainConfig:
    """Settings of one ACT training. ``None`` in a recipe field: the preset's value; ``from_preset``
    (which ``train_act`` calls) resolves them, so a saved config names every value it trained with."""

    preset: str = DEFAULT_PRESET  # a name in presets.PRESETS
    # --- the recipe (None: the preset's; see presets.ACTPreset for each) ---
    steps: int | None = None
    batch_size: int | None = None
    chunk_size: int | None = None
    audio_window_s: float | None = None
    audio_tokens: int | None = None
    image_size: tuple[int, int] | None = None  # also None after resolving: the dataset's own
    # Draw frames whose action chunk accelerates more, more often: weight 1 + k * a / mean(a), with a the
    # chunk's mean |second difference| of normalised actions. Brief fast motions (a shake) are a small
    # share of the frames, and an unweighted L1 fit learns the slow mean motion long before them. 0: off.
    oversample_motion: float | None = None
    n_action_steps: int | None = None  # saved in the policy's config: what `miccheck eval act` executes
    temporal_ensemble_coeff: float | None = None
    # Shift each training image by a random whole number of pixels in [-p, p] on both axes, edges repeated
    # (DrQ's random shift): with 20 demonstrations the policy otherwise learns the training scenes' cap
    # positions, not where the cap is. 0: off.
    image_shift_px: int | None = None
    # --- what to train on ---
    use_audio: bool = True  # False: the paper's ablation (no audio tokens)
    camera: str | None = None  # default: every camera of the dataset
    # --- experiments no preset uses (Python API only) ---
    state_velocity: bool = False  # append joint velocities to the state (made grasps fail, measured)
    model_overrides: dict[str, Any] = field(default_factory=dict)  # other ACTConfig fields, e.g. decoder_input
    # --- how to run (not part of a recipe) ---
    num_workers: int = 2
    seed: int = 0
    device: str | None = None  # None: cuda when present, else cpu (miccheck_models.device)
    # On cuda: forward and loss under bfloat16 autocast (float16 with loss scaling on cards without
    # bfloat16); weights and optimiser stay float32. Never on the CPU.
    mixed_precision: bool = True
    save_every: int = 500
    log_every: int = 25
    # Read every frame into memory once (None: when it fits in cache_max_gb). Demonstration sets are small
    # and trained for many epochs; decoding the same frames each epoch would cost more than the model.
    cache_in_memory: bool | None = None
    cache_max_gb: float = 4.0

    @classmethod
    def from_preset(cls, preset: str = DEFAULT_PRESET, **overrides: Any) -> "ACTTrainConfig":
        """The training config of ``preset`` with ``overrides`` (field names of this class); an override
        that is None takes the preset's value. The one place a preset becomes settings: the CLI, the
        torchrun entry and the ablation benchmark call it."""
        p = get_preset(preset)
        known = {f.name for f in dataclasses.fields(cls)} - {"preset"}
        unknown = sorted(set(overrides) - known)
        if unknown:
            raise TypeError(f"ACTTrainConfig.from_preset: unknown settings {unknown}")
        recipe = {name: getattr(p, name) for name in RECIPE_FIELDS}
        given = {k: v for k, v in overrides.items() if v is not None}
        tc = cls(preset=p.name, **{**recipe, **given})
        if tc.image_size is not None:
            tc.image_size = tuple(tc.image_size)
        tc.model_overrides = dict(tc.model_overrides)
        return tc

    def resolved(self) -> "ACTTrainConfig":
        """This config with every recipe field the preset fills filled."""
        return ACTTrainConfig.from_preset(self.preset, **{f.name: getattr(self, f.name)
                                                          for f in dataclasses.fields(self) if f.name != "preset"})

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["image_size"] = None if self.image_size is None else list(self.image_size)
        return d

    def declared_config(self) -> ACTConfig:
        """The ``ACTConfig`` this (resolved) config declares, before the dataset's facts are filled in."""
        p = get_preset(self.preset)
        kw = dict(use_audio=self.use_audio, state_velocity=self.state_velocity, **self.model_overrides)
        for name, config_name in (("chunk_size", "chunk_size"), ("audio_window_s", "audio_window_s"),
                                  ("audio_tokens", "n_audio_tokens"), ("n_action_steps", "n_action_steps"),
                                  ("temporal_ensemble_coeff", "temporal_ensemble_coeff")):
            if getattr(self, name) is not None:
                kw[config_name] = getattr(self, name)
        if self.image_size is not None:
            kw["image_size"] = tuple(self.image_size)
        return p.act_config(**kw)


def _dist() -> tuple[int, int, int]:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world > 1 and not torch.distributed.is_initialized():
        backend = "nccl" if torch.cuda.is_available() else "gloo"
        torch.distributed.init_process_group(backend)
    rank = torch.distributed.get_rank() if world > 1 else 0
    local = int(os.environ.get("LOCAL_RANK", "0"))
    return world, rank, local


def build_config(dataset, tc: ACTTrainConfig) -> ACTConfig:
    """The ``ACTConfig`` that training ``tc`` on ``dataset`` makes: the preset's declaration plus the
    dataset's cameras, image size, state/action sizes, control rate and audio rate."""
    tc = tc.resolved()
    return config_for_dataset(dataset, tc.declared_config(), cameras=[tc.camera] if tc.camera else None,
                              image_size=tc.image_size, audio_features=tc.model_overrides.get("audio_features"))


def train_record(tc: ACTTrainConfig, config: ACTConfig, dataset, world: int = 1) -> dict:
    """What ``train_config.json`` holds: the resolved training config (preset name and every recipe value),
    the preset's own entry and the resulting ACTConfig."""
    tc = tc.resolved()
    return {"train": tc.to_dict(), "preset": get_preset(tc.preset).to_dict(), "act": config.to_dict(),
            "dataset": str(dataset), "world_size": world}


def train_act(dataset, out: str | Path, tc: ACTTrainConfig | None = None, *, resume: bool = False,
              progress: bool = True) -> dict:
    tc = (tc or ACTTrainConfig()).resolved()
    world, rank, local = _dist()
    device = resolve_device(tc.device)
    if device.type == "cuda" and device.index is None:
        device = torch.device("cuda", local)  # one GPU per torchrun process
    if device.type == "cuda":
        torch.cuda.set_device(device)
    tc = dataclasses.replace(tc, device=device.type)  # train_config.json names the device it ran on
    amp = amp_dtype(device) if tc.mixed_precision else None
    scaler = grad_scaler(device, amp)
    out = Path(out)
    torch.manual_seed(tc.seed + rank)
    np.random.seed(tc.seed + rank)

    config = build_config(dataset, tc)
    view = policy_frames(dataset, config)  # the view the config declares
    stats = view.stats()
    normalizer = ACTNormalizer(config, stats).to(device)
    policy_stats = normalizer.stats()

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
        # Leave the cores the loader workers need: oversubscribed OpenMP threads spin and crawl. Never more
        # threads than torch already has (OMP_NUM_THREADS=1 lets two trainings share a 2-core machine).
        busy = 0 if cache else tc.num_workers
        torch.set_num_threads(max(1, min(torch.get_num_threads(), (os.cpu_count() or 1) // world - busy)))
    if cache:
        frames = InMemoryFrames(view, num_workers=tc.num_workers, progress=progress and rank == 0)
        if device.type == "cuda":
            frames.to(device)  # batches are gathered on the GPU: no host copy per step
        # Same seed on every rank: each takes its own stride of one permutation.
        generator = torch.Generator().manual_seed(tc.seed + step)
        weights = motion_weights(frames.tensors["action"], frames.tensors["action_is_pad"], policy_stats,
                                 tc.oversample_motion).cpu() if tc.oversample_motion else None  # drawn with a CPU generator
        loader = _Epochs(lambda: frames.batches(tc.batch_size, generator=generator, rank=rank, world_size=world,
                                                weights=weights))
        sampler = None
    else:
        if tc.oversample_motion:
            raise ValueError("ACTTrainConfig.oversample_motion needs the frames cached in memory (cache_in_memory)")
        sampler = torch.utils.data.DistributedSampler(view, num_replicas=world, rank=rank, seed=tc.seed) if world > 1 else None
        loader = DataLoader(view, batch_size=tc.batch_size, shuffle=sampler is None, sampler=sampler,
                            num_workers=tc.num_workers, drop_last=True, persistent_workers=tc.num_workers > 0,
                            generator=torch.Generator().manual_seed(tc.seed + step), pin_memory=device.type == "cuda")
    shift_gen = torch.Generator().manual_seed(tc.seed * 1_000_003 + rank * 7919 + step)
    if rank == 0:
        out.mkdir(parents=True, exist_ok=True)
        record = {**train_record(tc, config, dataset, world), "device": describe_device(device, amp)}
        (out / "train_config.json").write_text(json.dumps(record, indent=1))
    bar = progress_bar(total=tc.steps, initial=step, desc=f"train act ({'vision+audio' if tc.use_audio else 'vision only'})",
                       unit="step", disable=not progress or rank != 0)
    t0, c0, steps_run, model_s = time.perf_counter(), time.process_time(), 0, 0.0
    epoch = 0
    # The loss and its parts are summed on the device and read once per log interval (a read waits for it).
    n_running, running = 0, torch.zeros(3, device=device)  # loss, l1, kl
    ddp.train()  # _save puts the model back in training mode
    while step < tc.steps:
        if sampler is not None:
            sampler.set_epoch(epoch)
        for batch in loader:
            if step >= tc.steps:
                break
            batch = {k: v.to(device, non_blocking=True) for k, v in batch.items() if isinstance(v, torch.Tensor)}
            if tc.image_shift_px:
                for key in config.image_keys:
                    batch[key] = random_shift(batch[key], tc.image_shift_px, generator=shift_gen)
            batch = normalizer(batch)
            t_step = time.perf_counter()
            with autocast(device, amp):
                loss, parts = model.compute_loss(batch, forward=ddp)
            opt.zero_grad(set_to_none=True)
            scaler.scale(loss).backward()
            scaler.unscale_(opt)
            torch.nn.utils.clip_grad_norm_(model.parameters(), config.grad_clip_norm)
            factor = lr_factor(step, config, tc.steps)
            for group, base in zip(opt.param_groups, base_lrs):
                group["lr"] = base * factor
            scaler.step(opt)
            scaler.update()
            model_s += time.perf_counter() - t_step
            step += 1
            steps_run += 1
            running += torch.stack([loss.detach().float(), parts["l1"].float(), parts["kl"].float()])
            n_running += 1
            if step % tc.log_every == 0 or step == tc.steps:
                loss_avg, l1_avg, kl_avg = (running / n_running).tolist()
                history["step"].append(step)
                history["loss"].append(loss_avg)
                history["l1"].append(l1_avg)
                history["kl"].append(kl_avg)
                history["lr"].append(base_lrs[0] * factor)
                n_running, running = 0, torch.zeros(3, device=device)
                bar.set_postfix(loss=f"{history['loss'][-1]:.3f}", l1=f"{history['l1'][-1]:.3f}", refresh=False)
            bar.update(1)
            if rank == 0 and (step % tc.save_every == 0 or step == tc.steps):
                _save(out, model, config, normalizer, opt, history, step)
        epoch += 1
    bar.close()
    elapsed, cpu_s = time.perf_counter() - t0, time.process_time() - c0  # CPU: every thread of this process
    result = {"steps": step, "seconds": round(elapsed, 1), "cpu_seconds": round(cpu_s, 1),
              # of seconds: forward, backward, clipping and optimiser step; the rest is the trainer's own
              # work (batches, normalising, logging, checkpoints). On cuda queued kernels blur the split.
              "model_seconds": round(model_s, 1), "cached_in_memory": bool(cache), "steps_per_s": round(steps_run / elapsed, 3) if elapsed else None,
              "final_loss": history["loss"][-1] if history["loss"] else None, "world_size": world,
              **describe_device(device, amp)}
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


def _save(out: Path, model, config, normalizer, opt, history, step) -> None:
    ACTPolicy(model, config, normalizer, device=next(model.parameters()).device).save(out)
    model.train()
    torch.save({"model": model.state_dict(), "optimizer": opt.state_dict(), "history": history, "step": step},
               out / "checkpoint.pt")


def main(argv=None) -> int:
    """The torchrun entry: the arguments of ``miccheck train act`` (one parser, one preset resolution)."""
    from ..cli import cmd_train_act, train_act_parser

    args = train_act_parser().parse_args(argv)
    code = cmd_train_act(args, quiet=int(os.environ.get("RANK", "0")) != 0)
    if torch.distributed.is_initialized():
        torch.distributed.destroy_process_group()
    return code


if __name__ == "__main__":
    raise SystemExit(main())
