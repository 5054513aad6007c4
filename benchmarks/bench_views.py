"""View throughput against the cost of the work they cannot avoid, measured in the same run.

- PolicyFrames samples/s (batch 32, 2 workers, shuffled, one 640x480 JPEG camera at 30 fps,
  0.2 s log-Mel audio, 100-step chunks) beside a loader that only decodes the same JPEG frames
  with the same decoder (also 2 workers, batch 32): the ratio is the fraction of the decode limit.
  Target >= 60%, aim 80%.
- AudioWindows windows/s (1 s at 48 kHz, batch 64, 2 workers, 64-Mel log-Mel computed per batch in the
  workers) beside a bare torch.stft of the same samples from memory. Target >= 2,000 windows/s.
  Also printed: the view alone (int16 windows) and int16 windows with the log-Mel in the main process.

    python benchmarks/bench_views.py [--episodes 200] [--seconds 2] [--batches 40]
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset as TorchDataset
from tqdm import tqdm

from miccheck_data import AudioSpec, CameraSpec, Dataset, RobotSpec
from miccheck_data.features import FeatureFrontend, LogMelConfig
from miccheck_data.reader import decode_jpeg
from miccheck_data.views import AudioWindows, PolicyFrames
from miccheck_data.windowing import WindowSpec


def make_dataset(root: Path, episodes: int, seconds: float) -> Dataset:
    rng = np.random.default_rng(0)
    yy, xx = np.mgrid[0:480, 0:640]
    frames = []
    for i in range(6):
        scene = np.stack([(xx / 640 * 200), (yy / 480 * 180), np.full_like(xx, 90.0)], -1)
        scene += 30 * np.sin((xx + 9 * i) / 40.0)[..., None]
        frames.append(np.clip(scene + rng.normal(0, 4, scene.shape), 0, 255).astype(np.uint8))
    ds = Dataset.create(root, name="bench-views")
    sr, block = 48_000, 960
    with ds.deferred():
        for e in tqdm(range(episodes), desc="generate", unit="episode"):
            with ds.new_episode(labels={"object": f"obj{e % 5}"}, audio={"pin_mic": AudioSpec(sr, 1)},
                                cameras={"front": CameraSpec(640, 480, 30.0)},
                                robot=RobotSpec(joint_names=tuple(f"j{i}" for i in range(6)))) as w:
                n_blocks = int(seconds * sr / block)
                nf = nc = 0
                for b in range(n_blocks):
                    t = b * block * 1_000_000_000 // sr
                    w.append_audio("pin_mic", rng.integers(-3000, 3000, (block, 1)).astype(np.int16), t)
                    while nf * 33_333_333 <= t:
                        w.append_frame("front", frames[(nf + e) % 6], nf * 33_333_333)
                        nf += 1
                    while nc * 20_000_000 <= t:
                        w.append_robot(nc * 20_000_000, rng.normal(size=6), rng.normal(size=6))
                        nc += 1
    return Dataset.open(root)


class _DecodeOnly(TorchDataset):
    """The same JPEG bytes, decoded with the same decoder, nothing else."""

    def __init__(self, jpegs):
        self.jpegs = jpegs

    def __len__(self):
        return len(self.jpegs)

    def __getitem__(self, i):
        return torch.from_numpy(decode_jpeg(self.jpegs[i])).permute(2, 0, 1)  # CHW, as PolicyFrames gives


def _batches(loader):
    """Batches forever, epoch after epoch."""
    while True:
        yield from loader


def rate(loader, batches: int, key=None, warmup: int = 3, work=None) -> float:
    """Items per second over ``batches`` batches (after ``warmup``); ``work`` runs on each batch."""
    it = _batches(loader)
    for _ in range(warmup):
        next(it)
    n, t0 = 0, time.perf_counter()
    for _ in range(batches):
        b = next(it)
        if work is not None:
            work(b)
        x = b[key] if key else b
        n += len(x[0]) if isinstance(x, (list, tuple)) else len(x)
    return n / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--batches", type=int, default=40)
    ap.add_argument("--data", type=Path, help="reuse (or create) the generated dataset here")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = args.data or Path(tmp) / "views"
        ds = Dataset.open(root) if Dataset.is_dataset(root) else make_dataset(root, args.episodes, args.seconds)
        print(f"dataset: {len(ds)} episodes x {args.seconds} s, one 640x480 JPEG camera at 30 fps")

        pf = PolicyFrames(ds, cameras=["front"], chunk_size=100)
        g = torch.Generator().manual_seed(0)
        loader = DataLoader(pf, batch_size=32, shuffle=True, num_workers=2, generator=g, persistent_workers=True)
        pf_rate = rate(loader, args.batches, key="observation.state")
        # The decode limit: the frames those samples would use, decoded and batched the same way.
        picks = np.random.default_rng(0).choice(len(pf), size=min(len(pf), 32 * (args.batches + 3)), replace=False)
        jpegs = []
        for i in picks:
            e, f = int(pf.episode_index[i]), int(pf.frame_index[i])
            cam = pf.episodes[e].camera("front")
            jpegs.append(cam.frame_bytes(int(cam.index_at(int(pf._robot[e][0][f])))))
        dec_loader = DataLoader(_DecodeOnly(jpegs), batch_size=32, shuffle=True, num_workers=2)
        dec_rate = rate(dec_loader, args.batches)
        print(f"PolicyFrames: {pf_rate:.0f} samples/s (batch 32, 2 workers, shuffled); "
              f"JPEG decode limit {dec_rate:.0f} frames/s; ratio {pf_rate / dec_rate:.0%} (target >= 60%, aim 80%)")

        aw = AudioWindows(ds, window=WindowSpec(1.0, edge="drop"))
        al = DataLoader(aw, batch_size=64, shuffle=True, num_workers=2, generator=g, persistent_workers=True)
        raw_rate = rate(al, args.batches)  # the view alone: int16 windows, no features
        front = FeatureFrontend(LogMelConfig.classification())
        with torch.no_grad():
            main_rate = rate(al, args.batches, work=lambda b: front.logmel_of(b[0]))
        del al
        awf = AudioWindows(ds, window=WindowSpec(1.0, edge="drop"), features=LogMelConfig.classification())
        alf = DataLoader(awf, batch_size=64, shuffle=True, num_workers=2, generator=g, persistent_workers=True)
        aw_rate = rate(alf, args.batches)  # log-Mel per batch in the workers
        del alf
        wav = torch.stack([aw[i][0][0].float() / 32768 for i in range(64)])
        window = torch.hann_window(2048)
        t0 = time.perf_counter()
        reps = 10
        for _ in range(reps):
            torch.stft(wav, 2048, 1024, window=window, return_complex=True)
        stft_rate = reps * 64 / (time.perf_counter() - t0)
        print(f"AudioWindows: {aw_rate:.0f} windows/s (1 s @ 48 kHz -> 64-Mel log-Mel in the 2 workers, batch 64; "
              f"target >= 2000); bare STFT of the same samples {stft_rate:.0f} windows/s; "
              f"ratio {aw_rate / stft_rate:.0%}")
        print(f"  the view alone (int16 windows, no features) {raw_rate:.0f} windows/s; "
              f"int16 windows + log-Mel in the main process {main_rate:.0f} windows/s")

if __name__ == "__main__":
    main()
