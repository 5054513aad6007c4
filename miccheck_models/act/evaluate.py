"""Closed-loop evaluation of an ACT run in a simulated task (sound-sorting by default), as recorded rollouts.

``evaluate_act_sim`` (behind ``miccheck eval act [--sim TASK]``) runs the very command a user runs,

    miccheck rollout RUN OUT/rollouts --policy act --sim TASK --episodes N --seed S

in this process through the ``miccheck`` dispatcher (so this package never imports ``recorders``): the
policy drives the simulated rig through the recording session, exactly as it drives the SO-101, and every
rollout is an episode of the dataset ``OUT/rollouts``. ``swap_audio`` adds ``--swap-audio``: the control in
which each episode's policy hears the same scene under the other condition. The success table is then computed from that
dataset (``miccheck_data.rollouts``), so a failed rollout can be opened like any recording.
"""
from __future__ import annotations

import contextlib
import io
import json
import time
from pathlib import Path

from miccheck_data.errors import MicCheckError

from .rollout import load_action_source


def _summary(run: Path, source, table: dict, seed: int, episodes_per_condition: int, seconds: float,
             swap_audio: bool = False) -> dict:
    """``eval_sound_sorting.json``: the keys of the old harness (read by benchmarks/) plus the table."""
    d = source.describe()
    conditions = table["conditions"]
    details = [{"condition": r["condition"], "episode": int(r["scene"]) if r["scene"].lstrip("-").isdigit() else r["scene"],
                **{k: r[k] for k in ("episode_id", "outcome", "success", "grasped", "failure", "decision",
                                      "impacts", "steps", "duration_s", "audio_condition", "audio_bin")}}
               for r in table["details"]]
    return {
        "run": str(run), "use_audio": d["use_audio"], "seed": seed, "control_rate_hz": d["control_rate_hz"],
        "audio_rate": d["audio_rate"], "temporal_ensemble_coeff": d["temporal_ensemble_coeff"],
        "n_action_steps": d["n_action_steps"], "episodes_per_condition": episodes_per_condition,
        "success_rate": {c: v["success_rate"] for c, v in conditions.items()},
        "overall_success_rate": table["overall"]["success_rate"],
        "successes": {c: v["successes"] for c, v in conditions.items()},
        "outcomes": {c: [r["outcome"] for r in details if r["condition"] == c] for c in conditions},
        "seconds": round(seconds, 1), "dataset": table["dataset"], "details": details, "table": table,
        "swap_audio": bool(swap_audio), "scene_pairs": {k: v for k, v in table["scene_pairs"].items() if k != "scenes"},
        **({"swapped_audio": table["swapped_audio"]} if "swapped_audio" in table else {}),
    }


def default_out_name(seed: int, swap_audio: bool = False, task: str = "sound-sorting") -> str:
    """The evaluation folder's name inside the run folder: ``eval_seed<seed>[_swapped_audio]`` for
    sound-sorting, ``eval_<task>_seed<seed>[...]`` for another task."""
    prefix = "eval_" if task == "sound-sorting" else f"eval_{task}_"
    return f"{prefix}seed{seed}" + ("_swapped_audio" if swap_audio else "")


def results_name(task: str = "sound-sorting") -> str:
    """The results file an evaluation writes: ``eval_sound_sorting.json`` for sound-sorting, ``eval_<task>.json``."""
    return f"eval_{task.replace('-', '_')}.json"


def evaluate_act_sim(run: str | Path, *, episodes_per_condition: int = 10, seed: int = 1000,
                     out: str | Path | None = None, save_frames: bool = True,
                     temporal_ensemble: float | None = None, n_action_steps: int | None = None,
                     max_seconds: float | None = None, swap_audio: bool = False, task: str = "sound-sorting",
                     device: str | None = None, precision: str | None = None) -> dict:
    """Record ``episodes_per_condition`` rollouts per condition (scene i: seed ``(seed, i)``, the same scenes
    under every condition) of simulated ``task`` (a ``miccheck rollout --sim`` name) into ``out/rollouts`` and
    write ``out/eval_<task>.json`` (``results_name``; + a frame strip
    and video of each condition's first rollout, ``rollout_<condition>.png`` / ``.mp4``, made from the
    recorded episode). ``out`` defaults to ``RUN/eval_seed<seed>``; an ``out/rollouts`` that already holds
    episodes is refused (a table must not mix two evaluations).

    The rig runs at the policy's control rate and audio rate and renders its image size; the policy hears
    the newest ``audio_window_s`` of each episode (all from the run's ``ACTConfig``, through
    ``PolicyActionSource``). ``temporal_ensemble``: ACT temporal ensembling with this coefficient instead
    of the run's setting; ``n_action_steps``: actions executed from each chunk before predicting again
    (default: the run's); ``max_seconds``: episode length limit (default: the rig's, 15 s). ``swap_audio``:
    the swapped-audio control (each episode hears the same scene under the other condition; ``out``
    defaults to ``RUN/eval_seed<seed>_swapped_audio``). ``device``: where the policy runs (``miccheck rollout
    --device``; None: cuda when present, else cpu); ``precision``: its inference precision (``miccheck
    rollout --precision``; None: float32).

    Returns the JSON written: ``success_rate`` / ``successes`` / ``outcomes`` per condition,
    ``overall_success_rate``, ``details`` (per rollout: condition, episode (scene index), episode_id,
    outcome, success, grasped, failure, impacts, steps), ``table`` (``miccheck_data.rollouts.success_table``),
    ``dataset``, ``scene_pairs`` (the table's, without the per-scene list: ``same_bin``, ``vision_ceiling``),
    ``swapped_audio`` (with ``swap_audio``: ``follow_rate`` ...), and what ran (``use_audio``, rates,
    ``n_action_steps``, ``seed``, ``swap_audio``).
    """
    from miccheck_data import Dataset
    from miccheck_data.cli import main as miccheck
    from miccheck_data.pictures import episode_frame_strip, episode_video

    t0 = time.perf_counter()
    run = Path(run)
    source = load_action_source(run, n_action_steps=n_action_steps, temporal_ensemble=temporal_ensemble,
                                device="cpu")  # read for its description only
    if source is None:  # a folder, but not an ACT run: say exactly why
        from ..run_folder import ACT, read_config

        read_config(run, ACT)
        raise MicCheckError(run, None, "not an ACT run folder")
    out = Path(out) if out else run / default_out_name(seed, swap_audio, task)
    data = out / "rollouts"
    if Dataset.is_dataset(data) and len(Dataset.open(data)):
        raise MicCheckError(data, None, f"already holds {len(Dataset.open(data))} recorded rollouts: "
                                        "give another --out, or remove it to evaluate again")
    argv = ["rollout", str(run), str(data), "--policy", "act", "--sim", task,
            "--episodes", str(int(episodes_per_condition)), "--seed", str(int(seed)), "--threads", "1", "--quiet", "--json"]
    if temporal_ensemble is not None:
        argv += ["--temporal-ensemble", str(temporal_ensemble)]
    elif n_action_steps is not None:
        argv += ["--n-action-steps", str(int(n_action_steps))]
    if max_seconds is not None:
        argv += ["--seconds", str(float(max_seconds))]
    if swap_audio:
        argv.append("--swap-audio")
    if device is not None:
        argv += ["--device", str(device)]
    if precision is not None:
        argv += ["--precision", str(precision)]
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):  # the table, as JSON, with the task's own bins
        code = miccheck(argv)
    if code != 0:
        raise MicCheckError(data, None, f"recording the rollouts failed (`miccheck {' '.join(argv)}` exited {code})")
    table = json.loads(printed.getvalue())
    table.pop("policy", None)
    summary = _summary(run, source, table, seed, int(episodes_per_condition), time.perf_counter() - t0, swap_audio)
    out.mkdir(parents=True, exist_ok=True)
    summary["task"] = task
    from ..device import resolve_device

    summary["device"] = str(resolve_device(device))
    (out / results_name(task)).write_text(json.dumps(summary, indent=1, default=str) + "\n")
    if save_frames:
        ds = Dataset.open(data)
        for cond in table["conditions"]:
            first = next(r["episode_id"] for r in table["details"] if r["condition"] == cond)
            path = ds.episode_path(next(e for e in ds.entries if e["episode_id"] == first))
            episode_frame_strip(path, out / f"rollout_{cond}.png")
            episode_video(path, out / f"rollout_{cond}.mp4")
    return summary
