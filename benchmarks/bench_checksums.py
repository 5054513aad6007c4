"""Cost of the reader's checksum verification (schema 1.2) on PolicyFrames, measured in one process.

PolicyFrames samples/s (one 640x480 JPEG camera at 30 fps, 50 Hz control, 100-step chunks, the
bench_views scene) read through readers with ``verify=True`` and with ``verify=False``, alternating
runs over the same shuffled indices, in the main process (no DataLoader workers, so the two settings
see the same machine). Also the cost of the global-heap scan each reader does once when it opens a
file (``heapcheck.heap_hazards``). Prints the load average before and after: on a shared machine the
spread between runs of the same setting is the honest error bar.

    python benchmarks/bench_checksums.py [--episodes 12] [--seconds 2] [--samples 300] [--rounds 5]
"""
from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from miccheck_data.heapcheck import heap_hazards
from miccheck_data.reader import EpisodeReader
from miccheck_data.views import PolicyFrames

from bench_views import make_dataset


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=12)
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--samples", type=int, default=60)
    ap.add_argument("--rounds", type=int, default=30)
    args = ap.parse_args()
    print(f"load average before: {os.getloadavg()}")
    with tempfile.TemporaryDirectory() as tmp:
        ds = make_dataset(Path(tmp) / "v", args.episodes, args.seconds)
        paths = [ds.episode_path(e) for e in ds.entries]
        views = {v: PolicyFrames([EpisodeReader(p, verify=v) for p in paths], cameras=["front"], chunk_size=100)
                 for v in (True, False)}
        idx = np.random.default_rng(0).permutation(len(views[True]))[: args.samples]
        for v in views.values():  # warm: open handles, caches
            for i in idx[:20]:
                v[int(i)]
        for clock in (time.process_time, time.perf_counter):  # CPU time of this process, then wall time
            rates = {True: [], False: []}
            for r in range(args.rounds):
                for v in ((True, False) if r % 2 == 0 else (False, True)):
                    t0 = clock()
                    for i in idx:
                        views[v][int(i)]
                    rates[v].append(len(idx) / (clock() - t0))
            on, off = statistics.median(rates[True]), statistics.median(rates[False])
            pairs = sorted(1 - a / b for a, b in zip(rates[True], rates[False]))
            q = len(pairs) // 4
            print(f"[{clock.__name__}] PolicyFrames samples/s, median of {args.rounds} rounds x {len(idx)} samples: "
                  f"verify=True {on:.0f} (range {min(rates[True]):.0f}-{max(rates[True]):.0f}), "
                  f"verify=False {off:.0f} (range {min(rates[False]):.0f}-{max(rates[False]):.0f}); "
                  f"cost {1 - on / off:+.1%} (per-round pairs: median {statistics.median(pairs):+.1%}, "
                  f"quartiles {pairs[q]:+.1%} to {pairs[-q - 1]:+.1%})")
        size = sum(p.stat().st_size for p in paths)
        t0 = time.perf_counter()
        for p in paths:
            heap_hazards(p)
        dt = time.perf_counter() - t0
        print(f"heap scan at open: {dt / len(paths) * 1e3:.2f} ms per {size / len(paths) / 1e6:.1f} MB file "
              f"({size / dt / 1e9:.2f} GB/s)")
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
