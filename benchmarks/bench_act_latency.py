"""Parameter counts and CPU latency of one ACT chunk prediction (paper preset, 480x640, batch 1).

    python benchmarks/bench_act_latency.py [--repeats 5] [--threads 1] [--n-frames 20]

Eval mode, torch.no_grad, one warm-up run, then --repeats timed runs of the eval path (``model(batch)``,
``fast_eval.py``) and of the plain path (``model.plain_forward(batch)``, what training runs) alternately,
with and without audio: median wall and process CPU milliseconds and their ratio. Random weights: latency
does not depend on their values. LeRobot's ACT beside it: ``benchmarks/bench_vs_lerobot.py``.

What each change of the eval path gained, CPU time of the whole chunk relative to the plain path (1 thread,
paper preset without audio, medians of 6-8 alternating runs in one process, torch 2.14, 2-core AMD EPYC
with load average 10-11 from other work, 2026-12-18):
frozen batch norm and image normalisation folded into the convs 0.77-0.85; + oneDNN conv+bias+ReLU and
residual add+ReLU fusion 0.76-0.83; + Winograd F(2x2, 3x3) for layers 2-4 0.71-0.77. With 2 threads: folding
0.66, + oneDNN fusion 0.60 (wall 0.54); Winograd made it worse there (0.94), so it is used only with one
thread. The transformer (4 encoder layers over 302 tokens, ~40% of the chunk after these changes) runs
at the matrix-product rate already; caching the position projections did not change it measurably.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from miccheck_models.act import ACT, ACTConfig, count_parameters  # noqa: E402


def dummy_observation(config: ACTConfig, n_frames: int) -> dict[str, torch.Tensor]:
    H, W = config.image_size
    batch = {key: torch.randint(0, 256, (1, 3, H, W), dtype=torch.uint8) for key in config.image_keys}
    batch["observation.state"] = torch.randn(1, config.state_dim)
    if config.use_audio:
        batch["observation.audio"] = torch.randn(1, 1, config.audio_n_mels, n_frames)
    return batch


def time_chunk_prediction(fns: dict, repeats: int) -> dict[str, tuple[list[float], list[float]]]:
    """Wall and CPU seconds of each of ``fns`` (name -> callable), alternating, after one warm-up each."""
    times = {name: ([], []) for name in fns}
    with torch.no_grad():
        for fn in fns.values():
            fn()
        for r in range(repeats):
            for name, fn in (list(fns.items()) if r % 2 == 0 else list(fns.items())[::-1]):
                start, cpu = time.perf_counter(), time.process_time()
                fn()
                times[name][0].append(time.perf_counter() - start)
                times[name][1].append(time.process_time() - cpu)
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--n-frames", type=int, default=20, help="log-Mel frames in the audio input")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)

    print(f"torch {torch.__version__}, CPU threads {torch.get_num_threads()}, repeats {args.repeats}, "
          f"load average {os.getloadavg()}")
    print(f"{'config':<34}{'params':>14}{'audio params':>14}{'eval ms (CPU)':>16}{'plain ms (CPU)':>16}"
          f"{'eval/plain wall':>17}{'eval/plain CPU':>16}")
    for use_audio in (False, True):
        config = ACTConfig.paper(use_audio=use_audio)
        model = ACT(config).eval()
        audio_params = count_parameters(model.audio_encoder) if use_audio else 0
        batch = dummy_observation(config, args.n_frames)
        t = time_chunk_prediction({"eval": lambda: model(batch), "plain": lambda: model.plain_forward(batch)},
                                  args.repeats)
        med = {k: (1000 * statistics.median(w), 1000 * statistics.median(c)) for k, (w, c) in t.items()}
        name = f"paper 480x640 {'audio' if use_audio else 'no audio'} chunk {config.chunk_size}"
        print(
            f"{name:<34}{count_parameters(model):>14,}{audio_params:>14,}"
            f"{med['eval'][0]:>8.0f} ({med['eval'][1]:>4.0f}){med['plain'][0]:>9.0f} ({med['plain'][1]:>4.0f})"
            f"{med['eval'][0] / med['plain'][0]:>17.2f}{med['eval'][1] / med['plain'][1]:>16.2f}"
        )


if __name__ == "__main__":
    main()
