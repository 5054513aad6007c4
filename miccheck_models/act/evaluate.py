"""Closed-loop evaluation of an ACT run in the simulated sound-sorting task."""
from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

from .policy import ACTPolicy
from .runtime import ObservationEncoder


def evaluate_act_sim(run: str | Path, *, episodes_per_condition: int = 10, seed: int = 1000,
                     out: str | Path | None = None, save_frames: bool = True,
                     temporal_ensemble: float | None = None, n_action_steps: int | None = None,
                     max_steps: int | None = None) -> dict:
    """Roll the policy out in the simulator; writes ``eval_sound_sorting.json`` (+ a frame strip and video
    per condition: ``rollout_<condition>.png`` / ``.mp4``) into ``out`` (default: the run folder).

    The simulator runs at the policy's control rate and audio rate, renders its image size and keeps at
    least its audio window of microphone history (all from the run's ``ACTConfig``).

    ``temporal_ensemble``: run with ACT's temporal ensembling (coefficient, e.g. 0.01: a chunk is
    predicted every step and all predictions for a step are averaged) instead of the run's setting.
    ``n_action_steps``: execute this many actions of each chunk before predicting again (default: the
    run's, set by its preset); fewer re-plans more often and so corrects a reach sooner.
    ``max_steps``: control steps per episode (default: the simulator's 15 s).
    """
    # TODO(eval helper): models must not import recorders; this file is replaced by the recorded rollout path.
    from recorders.sim.sound_sorting import evaluate_policy, frame_strip, save_video

    import torch

    # Batch-of-one inference gains nothing from threads, and spinning OpenMP threads stall on a busy machine.
    torch.set_num_threads(1)
    run = Path(run)
    policy = ACTPolicy.load(run)
    if temporal_ensemble is not None:
        policy.config = dataclasses.replace(policy.config, temporal_ensemble_coeff=temporal_ensemble, n_action_steps=1)
        policy.reset()
    elif n_action_steps is not None:
        policy.config = dataclasses.replace(policy.config, n_action_steps=int(n_action_steps))
        policy.reset()
    enc = ObservationEncoder(policy)
    cam = enc.cameras[0]
    latency = []

    def policy_fn(obs):
        t0 = time.perf_counter()
        action = policy.select_action(enc.encode({cam: obs["image"]}, obs["state"], obs["audio_history"]))
        latency.append(time.perf_counter() - t0)
        return action

    t0 = time.perf_counter()
    config = policy.config
    res = evaluate_policy(policy_fn, episodes_per_condition=episodes_per_condition, seed=seed, max_steps=max_steps,
                          reset_fn=lambda info: (policy.reset(), enc.reset()), image_size=enc.image_size,
                          control_rate_hz=config.control_rate_hz, audio_rate=enc.sample_rate,
                          history_s=max(0.5, config.audio_window_s), record_frames=save_frames)
    out = Path(out) if out else run
    out.mkdir(parents=True, exist_ok=True)
    frames = res.pop("frames", {})
    summary = {
        "run": str(run), "use_audio": policy.config.use_audio, "seed": seed,
        "control_rate_hz": config.control_rate_hz, "audio_rate": enc.sample_rate,
        "temporal_ensemble_coeff": policy.config.temporal_ensemble_coeff,
        "n_action_steps": policy.config.n_action_steps,
        "episodes_per_condition": episodes_per_condition,
        "success_rate": res["success_rate"], "overall_success_rate": res["overall_success_rate"],
        "successes": res["successes"], "outcomes": res["outcomes"],
        "seconds": round(time.perf_counter() - t0, 1),
        "mean_step_ms": round(1000 * sum(latency) / max(len(latency), 1), 2),
        "details": res.get("details", []),  # per episode: outcome, grasped, where the cap ended
    }
    (out / "eval_sound_sorting.json").write_text(json.dumps(summary, indent=1, default=str))
    for cond, fr in frames.items():
        if fr:
            frame_strip(fr, out / f"rollout_{cond}.png")
            save_video(fr, out / f"rollout_{cond}.mp4")
    return summary
