"""Writer throughput: 48 kHz audio + two 640x480 JPEG cameras at 30 fps + 50 Hz joints, as fast as possible.

Prints the real-time factor (recorded seconds written per wall second), CPU
seconds per recorded second, and bytes on disk per recorded second beside the
raw size. Target: real-time factor >= 10 on a 2-core machine.

    python benchmarks/bench_writer.py [--seconds 60] [--raw]
"""
from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time
from pathlib import Path

import numpy as np

from miccheck_data import AudioSpec, CameraSpec, EpisodeWriter, RobotSpec


def make_frames(n: int, rng) -> list[np.ndarray]:
    """Camera-like frames: a smooth scene plus sensor noise (noise is what makes JPEG work hard)."""
    yy, xx = np.mgrid[0:480, 0:640]
    base = np.stack([(xx / 640 * 200), (yy / 480 * 180), np.full_like(xx, 90.0)], -1)
    out = []
    for i in range(n):
        scene = base + 30 * np.sin((xx + 7 * i) / 40.0)[..., None]
        out.append(np.clip(scene + rng.normal(0, 4, scene.shape), 0, 255).astype(np.uint8))
    return out


def cpu_seconds() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def run(seconds: float, encoding: str, out_dir: Path) -> dict:
    rng = np.random.default_rng(0)
    frames = make_frames(8, rng)
    sr, block = 48_000, 480
    audio = [rng.integers(-3000, 3000, (block, 1)).astype(np.int16) for _ in range(16)]
    path = out_dir / f"bench_{encoding}.h5"
    cams = {n: CameraSpec(640, 480, 30.0, encoding=encoding) for n in ("front", "wrist")}
    w = EpisodeWriter(path, audio={"pin_mic": AudioSpec(sr, 1)}, cameras=cams,
                      robot=RobotSpec(joint_names=tuple(f"j{i}" for i in range(6))))
    n_blocks = int(seconds * sr / block)
    next_frame = next_ctrl = 0
    c0, t0 = cpu_seconds(), time.perf_counter()
    for b in range(n_blocks):
        t = b * block * 1_000_000_000 // sr
        w.append_audio("pin_mic", audio[b % 16], t)
        while next_frame <= t:
            k = next_frame // 33_333_333
            for name in cams:
                w.append_frame(name, frames[k % 8], next_frame)
            next_frame += 33_333_333
        while next_ctrl <= t:
            w.append_robot(next_ctrl, np.full(6, b, np.float32), np.full(6, b, np.float32))
            next_ctrl += 20_000_000
    w.close()
    wall, cpu = time.perf_counter() - t0, cpu_seconds() - c0
    n_frames = 2 * (next_frame // 33_333_333)
    raw = n_blocks * block * 2 + n_frames * 640 * 480 * 3 + (next_ctrl // 20_000_000) * (6 * 4 * 2 + 8)
    size = os.path.getsize(path)
    return {"encoding": encoding, "recorded_s": seconds, "wall_s": wall, "rtf": seconds / wall,
            "cpu_per_recorded_s": cpu / seconds, "disk_bytes_per_s": size / seconds, "raw_bytes_per_s": raw / seconds}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--raw", action="store_true", help="also measure lossless raw frames")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        for enc in (["jpeg", "raw"] if args.raw else ["jpeg"]):
            r = run(args.seconds, enc, Path(d))
            print(f"[{enc}] {r['recorded_s']:.0f} s recorded in {r['wall_s']:.2f} s wall: "
                  f"real-time factor {r['rtf']:.1f}x (target >= 10), "
                  f"CPU {r['cpu_per_recorded_s']:.3f} s per recorded s, "
                  f"disk {r['disk_bytes_per_s'] / 1e6:.2f} MB/s vs raw {r['raw_bytes_per_s'] / 1e6:.2f} MB/s "
                  f"({r['raw_bytes_per_s'] / r['disk_bytes_per_s']:.1f}x smaller)")


if __name__ == "__main__":
    main()
