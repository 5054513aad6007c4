"""Write the simulated material benchmark as a MicCheck dataset, through the same EpisodeWriter
path a recording takes: one episode per take, 48 kHz int16 audio in capture blocks, contact events,
labels ``object`` (material), ``interaction`` and ``condition``.
"""
from __future__ import annotations

import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from miccheck_data.dataset import Dataset
from miccheck_data.progress import progress_bar
from miccheck_data.writer import AudioSpec

from ..pin_mic import SAMPLE_RATE, STREAM, CaptureBlocks
from .synth import synthesize_take
from .tables import INTERACTIONS, MATERIALS


def dataset_mains_hz(seed: int) -> float:
    """The mains frequency of the simulated lab (50 or 60 Hz): one per dataset seed, from its own stream."""
    return 50.0 if np.random.default_rng([seed, 0x6D61696E]).random() < 0.5 else 60.0


def _take(args):
    seed, m, take, interaction, sample_rate, duration_s = args
    rng = np.random.default_rng([seed, m, take])
    return synthesize_take(MATERIALS[m], interaction, rng, sample_rate=sample_rate, duration_s=duration_s,
                           mains_hz=dataset_mains_hz(seed))


def write_materials_dataset(out: str | Path, *, seed: int = 0, takes_per_class: int = 40, duration_s: float = 4.0,
                            sample_rate: int = SAMPLE_RATE, workers: int = 2, progress: bool = True) -> Dataset:
    """Synthesise ``takes_per_class`` takes of each class (interactions in rotation) into dataset ``out``."""
    jobs = [(seed, m, k, INTERACTIONS[k % len(INTERACTIONS)], sample_rate, duration_s)
            for m in range(len(MATERIALS)) for k in range(takes_per_class)]
    ds = Dataset.create(out, name="materials-sim", exist_ok=True)
    host_ns = 1_000_000_000
    with ds.deferred(), ProcessPoolExecutor(max(1, workers)) as pool:
        takes = pool.map(_take, jobs, chunksize=4) if workers > 1 else map(_take, jobs)
        for (_, m, k, interaction, *_), take in progress_bar(zip(jobs, takes), total=len(jobs), desc="synth materials",
                                                    unit="take", disable=not progress):
            material = MATERIALS[m]
            w = ds.new_episode(
                task="materials", robot_type="so101_sim", control_rate_hz=50.0,
                labels={"object": material, "interaction": interaction, "condition": "", "take": str(k)},
                notes=json.dumps({"simulated": True, "seed": seed, "params": take.params}, default=str),
                audio={STREAM: AudioSpec(take.sample_rate, 1, {"name": "simulated pin mic (materials.py)"})})
            with w:
                blocks = CaptureBlocks(take.sample_rate, host_ns)
                for t_ns, block in blocks.push(take.pcm) + blocks.flush():
                    w.append_audio(STREAM, block, t_ns)
                for a, b in take.contact_intervals:
                    w.add_event(host_ns + a * 1_000_000_000 // take.sample_rate, "contact_on")
                    w.add_event(host_ns + b * 1_000_000_000 // take.sample_rate, "contact_off")
            host_ns += int((duration_s + 1.0) * 1e9)  # takes follow each other on one simulated clock
    return Dataset.open(out)
