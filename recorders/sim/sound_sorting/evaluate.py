"""Closed-loop evaluation of a policy function on both conditions of the sound-sorting simulator.

Its observation dict is its own (``state``, ``image``, ``audio_block``, ``audio_history``, ``time_ns``,
``step``); recorded rollouts through ``RecordingSession`` are to replace it.
"""
from __future__ import annotations

from typing import Any, Callable, Iterable

import numpy as np

from ..pin_mic import SAMPLE_RATE
from .env import SoundSortingSim


def evaluate_policy(policy_fn: Callable[[dict], np.ndarray], *, episodes_per_condition: int = 10,
                    seed: int = 1000, max_steps: int | None = None,
                    on_frame: Callable[[np.ndarray, dict], None] | None = None,
                    reset_fn: Callable[[dict], None] | None = None,
                    image_size: tuple[int, int] = (96, 128), control_rate_hz: float = 50.0,
                    audio_rate: int = SAMPLE_RATE, history_s: float = 0.5, stop_on_outcome: bool = True,
                    record_frames: bool = False, conditions: Iterable[str] = ("has_screw", "no_screw")) -> dict:
    """Run ``policy_fn`` closed loop on both conditions; returns success rates and outcomes.

    Episode i of either condition uses the scene of seed ``(seed, i)``: the two
    conditions see the same scenes, so a policy that does not listen scores
    exactly the same on both scene sets and must guess the bin.

    Per step the policy gets a dict: ``state`` float32 (6,), ``image`` uint8
    (H, W, 3), ``audio_block`` int16 (n, 1) samples of the last step,
    ``audio_history`` int16 (history_s * audio_rate, 1) the latest samples,
    oldest first, zero before the episode start (take ``[-int(0.2 * sr):]`` for a
    0.2 s causal window), ``time_ns`` int64, ``step`` int. It returns joint
    targets (6,) deg/%.

    ``reset_fn(info)`` is called after each ``sim.reset()`` and before the first
    policy call, with info = {condition, episode, seed, sim}; ``sim`` is
    privileged (scripted baselines only). ``on_frame(image, info)`` is called
    after every step with info = {condition, episode, step, time_ns}.
    ``max_steps`` defaults to 15 s of control. With ``stop_on_outcome`` an
    episode ends as soon as the cap rests in a bin (or fell off the table).

    Returns {``success_rate``: {condition: rate}, ``overall_success_rate``,
    ``successes``: {condition: count}, ``episodes``: {condition: count},
    ``outcomes``: {condition: [outcome or None, ...]}, ``steps``: {condition:
    [steps, ...]}, ``details``: list of per-episode dicts (outcome, success, steps, grasped, impacts:
    screw impacts heard, cap_state, cap_xyz), ``frames``:
    {condition: [images of episode 0]} when ``record_frames``}.
    """
    max_steps = int(max_steps or round(15.0 * control_rate_hz))
    n_hist = int(round(history_s * audio_rate))
    result: dict[str, Any] = {"success_rate": {}, "successes": {}, "episodes": {}, "outcomes": {},
                              "steps": {}, "details": [], "frames": {}, "seed": seed}
    for cond in conditions:
        if cond not in ("has_screw", "no_screw"):
            raise ValueError(f"unknown condition {cond!r}")
        outcomes, steps, wins = [], [], 0
        for i in range(int(episodes_per_condition)):
            sim = SoundSortingSim((seed, i), cond == "has_screw", image_size=image_size,
                                  control_rate_hz=control_rate_hz, audio_rate=audio_rate)
            obs = sim.reset()
            if reset_fn is not None:
                reset_fn({"condition": cond, "episode": i, "seed": (seed, i), "sim": sim})
            history = np.zeros((n_hist, 1), np.int16)
            frames = [obs["image"]] if record_frames and i == 0 else None
            for _ in range(max_steps):
                action = policy_fn({"state": obs["state"], "image": obs["image"], "audio_block": obs["audio"],
                                    "audio_history": history.copy(), "time_ns": obs["time_ns"],
                                    "step": obs["step"]})
                obs = sim.step(np.asarray(action, dtype=np.float64))
                block = obs["audio"]
                m = min(len(block), n_hist)
                if m:
                    history[:-m] = history[m:]
                    history[-m:] = block[-m:]
                if frames is not None:
                    frames.append(obs["image"])
                if on_frame is not None:
                    on_frame(obs["image"], {"condition": cond, "episode": i, "step": obs["step"],
                                            "time_ns": int(obs["time_ns"])})
                if stop_on_outcome and sim.done():
                    break
            ok = sim.success()
            wins += ok
            outcomes.append(sim.outcome())
            steps.append(sim.k)
            result["details"].append({"condition": cond, "episode": i, "outcome": sim.outcome(),
                                      "success": ok, "steps": sim.k, "grasped": sim.grasp_count > 0,
                                      "impacts": int(sim.n_impacts),
                                      "cap_state": sim.cap_state,
                                      "cap_xyz": [round(float(v), 4) for v in sim.cap]})
            if frames is not None:
                result["frames"][cond] = frames
        n = int(episodes_per_condition)
        result["success_rate"][cond] = wins / n if n else float("nan")
        result["successes"][cond], result["episodes"][cond] = wins, n
        result["outcomes"][cond], result["steps"][cond] = outcomes, steps
    total = sum(result["episodes"].values())
    result["overall_success_rate"] = sum(result["successes"].values()) / total if total else float("nan")
    return result
