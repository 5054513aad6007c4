"""What every simulated task's rig shares: its episode plans, the session's status arguments, and the
scripted expert as an action source.

* :func:`condition_plans`: rollouts, scene i of each condition (seed ``(seed, i)``, the same scene under every
  condition), all of one condition first; :func:`alternating_plans`: demonstrations, episode i of condition
  ``i mod len(conditions)``, scene ``(seed, i)`` (``paired``: scene ``(seed, i // len(conditions))``);
* :func:`session_status`: ``status`` (False, True or a stream) as ``RecordingSession``'s keyword arguments;
* :func:`write_demonstrations_with`: a task's demonstrations into a dataset folder (``miccheck synth TASK``);
* :class:`ScriptedSource`: a task's scripted expert behind the action-source interface (the rig's microphone
  heard through the session's observation, as a policy hears it); a task's subclass builds the expert for
  each episode in ``begin_episode``.
"""
from __future__ import annotations

import numpy as np

from ..session import EpisodePlan

__all__ = ["ScriptedSource", "alternating_plans", "condition_plans", "other_condition", "session_status", "write_demonstrations_with"]


def condition_plans(*, conditions, known, episodes_per_condition: int, seed: int, max_seconds: float,
                    task: str | None, labels_base: dict, notes: str) -> list[EpisodePlan]:
    """Scene i of each of ``conditions`` (each one of ``known``), labelled ``condition``, ``scene``, ``scene_seed``."""
    plans = []
    for cond in conditions:
        if cond not in known:
            raise ValueError(f"unknown condition {cond!r} ({' or '.join(known)})")
        for i in range(int(episodes_per_condition)):
            labels = {**labels_base, "condition": cond, "scene": str(i), "scene_seed": f"{seed}-{i}"}
            plans.append(EpisodePlan(float(max_seconds), labels, task=task, notes=notes))
    return plans


def alternating_plans(*, conditions, episodes: int, seed: int, max_seconds: float, task: str | None,
                      labels_base: dict, notes: str, paired: bool = False) -> list[EpisodePlan]:
    """Episode i under condition ``conditions[i % len(conditions)]``, scene ``(seed, i)``; with ``paired``,
    scene ``(seed, i // len(conditions))``: each scene (placement and expert variation) demonstrated once
    under every condition, so nothing a camera sees before the informative contact tells the conditions
    apart and a policy cannot learn the condition's action from the look of a scene."""
    n = len(conditions)

    def scene(i: int) -> int:
        return i // n if paired else i

    return [EpisodePlan(float(max_seconds), {**labels_base, "condition": conditions[i % n],
                                             "scene": str(scene(i)), "scene_seed": f"{seed}-{scene(i)}"},
                        task=task, notes=notes)
            for i in range(int(episodes))]


def other_condition(conditions, condition: str) -> str:
    """The other one of two ``conditions`` (a swapped-audio twin's)."""
    return conditions[1 - conditions.index(condition)]


def session_status(status) -> dict:
    """``status`` (False: quiet, True: status lines on stderr, or a stream) as session keyword arguments."""
    stream = None if isinstance(status, bool) else status
    return {"status": bool(status) or stream is not None, "status_stream": stream}


class ScriptedSource:
    """A task's scripted expert as an action source. ``begin_episode`` (the subclass's) sets ``self.expert``,
    a callable ``expert({"state", "audio_block"}) -> action`` with ``done`` and ``pop_events()``; the expert
    hears the last control step's samples of the rig's microphone; the episode ends (``"done"``) when the
    expert is done; its events go into the episode at the time of the step that raised them."""

    def __init__(self, rig):
        self.rig = rig
        self.expert = None
        self._t_ns = 0

    def scene_rng(self) -> np.random.Generator:
        """The expert's variation for the rig's scene i: ``rng([seed, i, 1])``."""
        return np.random.default_rng([self.rig.seed, self.rig.scene, 1])

    def begin_episode(self, plan: EpisodePlan, index: int) -> None:
        raise NotImplementedError

    def next_action(self, observation) -> np.ndarray:
        self._t_ns = int(observation.time_ns)
        step = observation.audio(self.rig.mic_name, 1.0 / self.rig.control_rate_hz)  # the last step's samples
        return self.expert({"state": observation.state, "audio_block": step})

    def episode_done(self) -> str | None:
        return "done" if self.expert is not None and self.expert.done else None

    def pop_events(self) -> list[tuple[int, str, dict]]:
        return [(self._t_ns, kind, data) for kind, data in self.expert.pop_events()] if self.expert else []


def write_demonstrations_with(record_demonstrations, dataset_root, *, name: str, **kwargs) -> dict:
    """``record_demonstrations(dataset, **kwargs)`` (a task's) into the dataset folder ``dataset_root``
    (created, or appended to): what ``miccheck synth TASK`` writes, the same episodes as ``miccheck record
    --sim TASK``. Returns ``root``, ``episodes`` (episode_id, condition, success, outcome, duration_s of each
    saved one) and ``success_rate``."""
    from pathlib import Path

    from miccheck_data import Dataset

    root = Path(dataset_root)
    ds = Dataset.open(root) if Dataset.is_dataset(root) else Dataset.create(root, name=name)
    results = record_demonstrations(ds, **kwargs)
    eps = [{"episode_id": r.episode_id, "condition": r.labels.get("condition"), "success": bool(r.success),
            "outcome": r.labels.get("outcome"), "duration_s": round(float(r.duration_s), 3)}
           for r in results if r.saved]
    return {"root": str(root), "episodes": eps,
            "success_rate": float(np.mean([e["success"] for e in eps])) if eps else float("nan")}
