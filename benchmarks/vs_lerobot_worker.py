"""One measurement of ``bench_vs_lerobot.py`` in a fresh process; prints one JSON line (its last).

    python benchmarks/vs_lerobot_worker.py MODE [options]

Modes: versions; loader-miccheck DATASET, loader-decode DATASET, loader-lerobot EXPORTED [--backend B];
latency-miccheck [--audio], latency-lerobot, latency-paired; train-miccheck, train-lerobot. LeRobot modes import lerobot
(run them with the LeRobot venv's interpreter); MicCheck modes need the repository on PYTHONPATH.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import torch

CAMERA = "observation.images.wrist"
IMAGENET_MEAN = torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1)
IMAGENET_STD = torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1)


def versions(_args) -> dict:
    out = {"python": sys.version.split()[0], "torch": torch.__version__}
    try:
        from importlib.metadata import version

        out["lerobot"] = version("lerobot")
    except Exception:  # noqa: BLE001 - absent in the project venv
        pass
    return out


# --- loaders -----------------------------------------------------------------------------------------


def _rate(loader, batches: int, key: str, warmup: int = 8) -> float:
    """Samples/s over ``batches`` batches after ``warmup`` (enough to drain the 2 x 2 batches the workers
    prefetch, so the rate is the steady one); image tensors become float32 in [0, 1]."""
    def batches_forever():
        while True:
            yield from loader

    it = batches_forever()
    for _ in range(warmup):
        next(it)
    n, t0 = 0, time.perf_counter()
    for _ in range(batches):
        b = next(it)
        x = b[key] if key else b
        if x.dtype == torch.uint8:
            x = x.float().div_(255.0)
        n += len(x)
    return n / (time.perf_counter() - t0)


def _loader(dataset, seed: int = 0):
    from torch.utils.data import DataLoader

    g = torch.Generator().manual_seed(seed)
    return DataLoader(dataset, batch_size=32, shuffle=True, num_workers=2, generator=g, persistent_workers=True)


def loader_miccheck(args) -> dict:
    from miccheck_data.views import PolicyFrames

    pf = PolicyFrames(args.path, cameras=["front"], chunk_size=100, audio=None)
    return {"samples_per_s": _rate(_loader(pf), args.batches, "observation.images.front"), "samples": len(pf)}


def loader_miccheck_in_memory(args) -> dict:
    """What ``miccheck train act`` reads from (``InMemoryFrames``: every sample of the PolicyFrames view decoded
    once, then shuffled batches gathered from memory). The decode pass (``build_s``) is timed apart; the rate
    is the batches after it, as every epoch of a training but the first sees them."""
    from miccheck_data.views import InMemoryFrames, PolicyFrames

    pf = PolicyFrames(args.path, cameras=["front"], chunk_size=100, audio=None)
    t0 = time.perf_counter()
    frames = InMemoryFrames(pf, batch_size=32, num_workers=2, progress=False)
    build_s = time.perf_counter() - t0
    g = torch.Generator().manual_seed(0)

    def batches():
        while True:
            yield from frames.batches(32, shuffle=True, generator=g)
    return {"samples_per_s": _rate(batches(), args.batches, "observation.images.front"), "samples": len(pf),
            "build_s": build_s, "build_samples_per_s": len(pf) / build_s}


def loader_decode(args) -> dict:
    import numpy as np
    from benchmarks.bench_views import _DecodeOnly
    from miccheck_data.views import PolicyFrames

    pf = PolicyFrames(args.path, cameras=["front"], chunk_size=100, audio=None)
    picks = np.random.default_rng(0).choice(len(pf), size=min(len(pf), 32 * (args.batches + 3)), replace=False)
    jpegs = []
    for i in picks:
        e, f = int(pf.episode_index[i]), int(pf.frame_index[i])
        cam = pf.episodes[e].camera("front")
        jpegs.append(cam.frame_bytes(int(cam.index_at(int(pf._robot[e][0][f])))))
    return {"samples_per_s": _rate(_loader(_DecodeOnly(jpegs)), args.batches, None)}


def loader_lerobot(args) -> dict:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    info = json.loads((Path(args.path) / "meta" / "info.json").read_text())
    fps = info["fps"]
    ds = LeRobotDataset("local/miccheck-bench", root=args.path, video_backend=args.backend,
                        delta_timestamps={"action": [i / fps for i in range(100)]})
    return {"samples_per_s": _rate(_loader(ds), args.batches, "observation.images.front"), "samples": len(ds),
            "backend": args.backend}


# --- ACT models --------------------------------------------------------------------------------------


def miccheck_act(audio: bool, image_hw=(480, 640)):
    from miccheck_models.act import ACT, ACTConfig

    config = ACTConfig.paper(use_audio=audio, image_size=tuple(image_hw), camera_names=("wrist",))
    return ACT(config), config


def lerobot_act(image_hw=(480, 640)):
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot.policies.act.configuration_act import ACTConfig
    from lerobot.policies.act.modeling_act import ACTPolicy

    config = ACTConfig(input_features={"observation.state": PolicyFeature(type=FeatureType.STATE, shape=(6,)),
                                       CAMERA: PolicyFeature(type=FeatureType.VISUAL, shape=(3, *image_hw))},
                       output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(6,))},
                       pretrained_backbone_weights=None, device="cpu")
    return ACTPolicy(config), config


def _timed(fn, runs: int) -> tuple[list[float], list[float]]:
    """Wall-clock and process CPU milliseconds of ``runs`` calls after one warm-up."""
    fn()
    wall, cpu = [], []
    for _ in range(runs):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(1000 * (time.perf_counter() - t0))
        cpu.append(1000 * (time.process_time() - c0))
    return wall, cpu


def _latency_record(times: tuple[list[float], list[float]]) -> dict:
    """Median wall time (what a caller waits) and median CPU time (the work: on a shared machine it is less
    inflated by other processes than wall time, though their cache traffic still shows)."""
    wall, cpu = times
    return {"median_ms": statistics.median(wall), "min_ms": min(wall), "cpu_median_ms": statistics.median(cpu),
            "times_ms": wall, "cpu_ms": cpu, "torch": torch.__version__, "threads": torch.get_num_threads(),
            "load_average": os.getloadavg()}


def latency_miccheck(args) -> dict:
    model, config = miccheck_act(args.audio)
    model.eval()
    batch = {CAMERA: torch.randint(0, 256, (1, 3, 480, 640), dtype=torch.uint8), "observation.state": torch.randn(1, 6)}
    if args.audio:
        batch["observation.audio"] = torch.randn(1, 1, config.audio_n_mels, 20)
    with torch.no_grad():
        return _latency_record(_timed(lambda: model(batch), args.runs))


def latency_lerobot(args) -> dict:
    policy, _ = lerobot_act()
    policy.eval()
    image = (torch.randint(0, 256, (1, 3, 480, 640), dtype=torch.uint8).float() / 255 - IMAGENET_MEAN) / IMAGENET_STD
    batch = {CAMERA: image, "observation.state": torch.randn(1, 6)}
    return _latency_record(_timed(lambda: policy.predict_action_chunk(batch), args.runs))


def _bf16_cpu() -> bool:
    """Whether this CPU runs bfloat16 convolutions fast (oneDNN with AMX / AVX512-BF16)."""
    check = getattr(torch.ops.mkldnn, "_is_mkldnn_bf16_supported", None)
    return bool(torch.backends.mkldnn.is_available() and check is not None and check())


def latency_paired(args) -> dict:
    """LeRobot's ACT and MicCheck's (eval path audio off and on, and the plain path; where the CPU has fast
    bfloat16 also MicCheck's bfloat16 backbone and LeRobot under bfloat16 autocast) in one process under one
    torch, called in turn ``--runs`` rounds (the order rotating each round) after one warm-up each: load
    changes hit all of them alike. Per-round ratios against LeRobot, wall and CPU."""
    policy, _ = lerobot_act()
    policy.eval()
    image = torch.randint(0, 256, (1, 3, 480, 640), dtype=torch.uint8)
    state = torch.randn(1, 6)
    le_batch = {CAMERA: (image.float() / 255 - IMAGENET_MEAN) / IMAGENET_STD, "observation.state": state}
    model, _ = miccheck_act(False)
    model_audio, config_audio = miccheck_act(True)
    model.eval()
    model_audio.eval()
    batch = {CAMERA: image, "observation.state": state}
    batch_audio = {**batch, "observation.audio": torch.randn(1, 1, config_audio.audio_n_mels, 20)}
    calls = {"lerobot": lambda: policy.predict_action_chunk(le_batch), "miccheck": lambda: model(batch),
             "miccheck_audio": lambda: model_audio(batch_audio), "miccheck_plain": lambda: model.plain_forward(batch)}
    if _bf16_cpu():  # each library's bfloat16: MicCheck's backbone precision, LeRobot's whole model under autocast
        model_bf16, _ = miccheck_act(False)
        model_bf16.load_state_dict(model.state_dict())
        model_bf16.eval().set_inference_precision("bfloat16")

        def lerobot_autocast():
            with torch.autocast("cpu", dtype=torch.bfloat16):
                return policy.predict_action_chunk(le_batch)

        calls.update(miccheck_bf16=lambda: model_bf16(batch), lerobot_autocast_bf16=lerobot_autocast)
    names = list(calls)
    wall = {n: [] for n in names}
    cpu = {n: [] for n in names}
    with torch.no_grad():
        for fn in calls.values():
            fn()
        for r in range(args.runs):
            for n in names[r % len(names):] + names[:r % len(names)]:
                t0, c0 = time.perf_counter(), time.process_time()
                calls[n]()
                wall[n].append(1000 * (time.perf_counter() - t0))
                cpu[n].append(1000 * (time.process_time() - c0))
    out = {"torch": torch.__version__, "threads": torch.get_num_threads(), "load_average": os.getloadavg(),
           "wall_ms": wall, "cpu_ms": cpu}
    for key, times in (("", wall), ("_cpu", cpu)):
        for n in names[1:]:
            out[f"ratio_{n}{key}"] = statistics.median(a / b for a, b in zip(times[n], times["lerobot"]))
        out["audio_overhead" + key] = statistics.median(a / b - 1 for a, b in zip(times["miccheck_audio"],
                                                                                  times["miccheck"]))
        if "miccheck_bf16" in times:  # bfloat16 against bfloat16
            out["ratio_miccheck_bf16_vs_autocast" + key] = statistics.median(
                a / b for a, b in zip(times["miccheck_bf16"], times["lerobot_autocast_bf16"]))
        out["median_ms" + key] = {n: statistics.median(v) for n, v in times.items()}
    return out


def _train_batch(B: int, hw, uint8: bool) -> dict:
    g = torch.Generator().manual_seed(0)
    images = torch.randint(0, 256, (B, 3, *hw), dtype=torch.uint8, generator=g)
    if not uint8:
        images = (images.float() / 255 - IMAGENET_MEAN) / IMAGENET_STD
    return {CAMERA: images, "observation.state": torch.randn(B, 6, generator=g),
            "action": torch.randn(B, 100, 6, generator=g), "action_is_pad": torch.zeros(B, 100, dtype=torch.bool)}


def _train_record(step, steps: int) -> dict:
    step()  # warm-up
    t0 = time.perf_counter()
    for _ in range(steps):
        step()
    dt = time.perf_counter() - t0
    return {"steps_per_s": steps / dt, "step_s": dt / steps, "torch": torch.__version__,
            "threads": torch.get_num_threads(), "load_average": os.getloadavg()}


def train_miccheck(args) -> dict:
    from miccheck_models.act import make_optimizer

    model, config = miccheck_act(False, args.image)
    model.train()
    opt = make_optimizer(model)
    batch = _train_batch(args.batch, args.image, uint8=True)

    def step():
        loss, _ = model.compute_loss(batch)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), config.grad_clip_norm)
        opt.step()

    return _train_record(step, args.steps)


def train_lerobot(args) -> dict:
    policy, config = lerobot_act(args.image)
    policy.train()
    opt = torch.optim.AdamW(policy.get_optim_params(), lr=config.optimizer_lr, weight_decay=config.optimizer_weight_decay)
    batch = _train_batch(args.batch, args.image, uint8=False)

    def step():
        loss, _ = policy.forward(batch)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(policy.parameters(), 10.0)
        opt.step()

    return _train_record(step, args.steps)


MODES = {"versions": versions, "loader-miccheck": loader_miccheck, "loader-decode": loader_decode,
         "loader-lerobot": loader_lerobot, "loader-miccheck-in-memory": loader_miccheck_in_memory,
         "latency-miccheck": latency_miccheck, "latency-lerobot": latency_lerobot,
         "latency-paired": latency_paired,
         "train-miccheck": train_miccheck, "train-lerobot": train_lerobot}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("mode", choices=sorted(MODES))
    ap.add_argument("path", nargs="?")
    ap.add_argument("--backend", default="torchcodec")
    ap.add_argument("--batches", type=int, default=20)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--audio", action="store_true")
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--image", type=int, nargs=2, default=(240, 320))
    ap.add_argument("--steps", type=int, default=3)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    print(json.dumps(MODES[args.mode](args)))


if __name__ == "__main__":
    main()
