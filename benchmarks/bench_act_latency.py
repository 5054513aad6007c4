"""Parameter counts and CPU latency of one ACT chunk prediction (paper preset, 480x640, batch 1).

    python benchmarks/bench_act_latency.py [--repeats 5] [--threads 1] [--n-frames 20]

Eval mode, torch.no_grad, one warm-up run, then the median of --repeats timed runs, with and without
audio. Random weights: latency does not depend on their values.
"""
from __future__ import annotations

import argparse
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


def time_chunk_prediction(model: ACT, batch: dict[str, torch.Tensor], repeats: int) -> list[float]:
    times = []
    with torch.no_grad():
        model(batch)  # warm-up
        for _ in range(repeats):
            start = time.perf_counter()
            model(batch)
            times.append(time.perf_counter() - start)
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--n-frames", type=int, default=20, help="log-Mel frames in the audio input")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)

    print(f"torch {torch.__version__}, CPU threads {torch.get_num_threads()}, repeats {args.repeats}")
    print(f"{'config':<34}{'params':>14}{'audio params':>14}{'median ms':>12}{'min ms':>10}")
    for use_audio in (False, True):
        config = ACTConfig.paper(use_audio=use_audio)
        model = ACT(config).eval()
        audio_params = count_parameters(model.audio_encoder) if use_audio else 0
        times = time_chunk_prediction(model, dummy_observation(config, args.n_frames), args.repeats)
        name = f"paper 480x640 {'audio' if use_audio else 'no audio'} chunk {config.chunk_size}"
        print(
            f"{name:<34}{count_parameters(model):>14,}{audio_params:>14,}"
            f"{1000 * statistics.median(times):>12.1f}{1000 * min(times):>10.1f}"
        )


if __name__ == "__main__":
    main()
