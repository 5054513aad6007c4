"""What the scripted-expert benchmarks share (``bench_material_sorting_sim.py``, ``bench_sound_sorting_sim.py``):
each controller recorded closed loop through the recording session into a temporary dataset and scored by
``miccheck_data.rollouts.success_table``, and the result file around the arms and the audio margin."""
from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Callable

from benchmarks.provenance import stamp, write_result as save

#: controller -> (the expert's ``decision``: "audio", a fixed bin, or None for the informed one; swapped audio)
ARMS = {"listening": ("audio", False), "listening_swapped": ("audio", True), "informed": (None, False),
        "not_listening": ("right", False)}


def measure_arms(record: Callable[[Path, str | None, bool], object], *, arms: dict = ARMS,
                 keep: Callable[[str, object], None] | None = None) -> dict:
    """``record(folder, decision, swap)`` records one controller's rollouts and returns the ``Dataset``; each
    arm's success table (conditions, overall, scene pairs, swapped audio) and wall time, printed as it lands.
    ``keep(name, dataset)`` sees each dataset before its temporary folder goes."""
    from miccheck_data.rollouts import success_table

    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, (decision, swap) in arms.items():
            t0 = time.perf_counter()
            ds = record(Path(tmp) / name, decision, swap)
            table = success_table(ds)
            arm = {"decision": decision, "swap_audio": swap, "wall_s": round(time.perf_counter() - t0, 1),
                   "conditions": table["conditions"], "overall": table["overall"],
                   "scene_pairs": {k: v for k, v in table["scene_pairs"].items() if k != "scenes"}}
            if "swapped_audio" in table:
                arm["swapped_audio"] = table["swapped_audio"]
            if keep is not None:
                keep(name, ds)
            out[name] = arm
            rates = ", ".join(f"{c} {v['successes']}/{v['episodes']} {v['ci95']}" for c, v in table["conditions"].items())
            follow = table.get("swapped_audio")
            print(f"{name:<18s} {rates}" + (f"; follows the fed audio {follow['follows_audio']}/{follow['grasped']}"
                                            f" {follow['ci95']}" if follow else "") + f" ({arm['wall_s']} s)", flush=True)
    return out


def write_result(results: Path, *, name: str, task: str, script: str, argv, seeds: dict, simulator_version: int,
                 load_before, started: float, arms: dict, margin: dict | None) -> Path:
    """``results/<name>.json`` (kind ``sim_experts``): command, seeds, simulator version, commit, date, machine,
    load average before and after, wall time since ``started`` (``time.perf_counter()``), arms, audio margin."""
    result = {"name": name, "kind": "sim_experts", "task": task, **stamp(script, argv, load_before), "seeds": seeds,
              "simulator_version": simulator_version, "wall_s": round(time.perf_counter() - started, 1),
              "arms": arms, "audio_margin": margin}
    return save(results, f"{name}.json", result)
