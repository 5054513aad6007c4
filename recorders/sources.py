"""What the control loop reads: observations, and action sources that turn them into commands.

An action source is any object with ``next_action(observation)`` returning a
joint vector (float32, the follower's joint units) or None ("hold: send
nothing this cycle"). A human on a leader arm is one (:class:`LeaderArmSource`);
a policy rollout will be another, plugged in without ``recorders`` importing
any model code. Sources that talk to a servo bus expose it as ``.bus`` so the
session can account for its faults.

Episode hooks (:class:`EpisodeHooks`): an action source, or any object passed to
``RecordingSession(hooks=[...])`` (a simulated rig), may take part in each
episode through four optional methods; each is looked up by name, and a missing
one means "nothing to do". Hooks are called in the order ``hooks`` then the
action source.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Protocol, runtime_checkable

import numpy as np

from .camera import Frame

__all__ = ["ActionSource", "EpisodeHooks", "HoldPosition", "LeaderArmSource", "Observation", "ScriptedActions"]


@dataclass
class Observation:
    """What the robot senses at one control tick.

    ``state``: follower joints (None when the read failed this tick).
    ``frames``: the latest frame of each camera (RGB + capture time).
    ``audio(name, seconds)``: the most recent samples of a microphone, int16 (n, channels), oldest
    first (a device returns what it has captured so far, so fewer at the start; the simulated rig
    returns exactly ``round(seconds * rate)``, zero-padded before the episode start).
    """

    time_ns: int
    state: np.ndarray | None
    frames: dict[str, Frame] = field(default_factory=dict)
    audio_fn: Callable[[str | None, float], np.ndarray] | None = None
    elapsed_s: float = 0.0

    def audio(self, name: str | None = None, seconds: float = 1.0) -> np.ndarray:
        if self.audio_fn is None:
            return np.zeros((0, 1), dtype=np.int16)
        return self.audio_fn(name, seconds)


@runtime_checkable
class ActionSource(Protocol):
    def next_action(self, observation: Observation) -> np.ndarray | None:
        """The joint command for this tick, or None to send nothing."""


class EpisodeHooks(Protocol):
    """Optional per-episode methods the session calls (all optional, see the module docstring).

    * ``begin_episode(plan, index)``: before the episode's writer opens and its start time is
      read (a rig resets its world to the scene ``plan.labels`` names; a source resets itself).
    * ``episode_done() -> str | None``: checked before every control tick; a string ends the
      episode now, saved, with that ``end_reason`` (e.g. ``"outcome"`` when a simulated cap
      lands, ``"done"`` when a script is finished).
    * ``pop_events() -> list[(time_ns, kind, data)]``: after every tick; logged as episode events.
    * ``end_episode(end_reason) -> dict | None``: after the last tick, before saving:
      ``{"success": bool | None, "labels": {key: value}}``; ``success`` (when not None) is
      stored as the episode's success attribute unless a key marked it, ``labels`` are merged
      into the episode's labels (e.g. ``outcome``).
    """


class LeaderArmSource:
    """Teleoperation: the action is the leader arm's present joint positions.

    Bus errors propagate (the session counts them as faults of ``.bus``).
    """

    def __init__(self, leader):
        self.leader = leader
        self.bus = leader.bus

    def next_action(self, observation: Observation) -> np.ndarray | None:
        return self.leader.read_joints()


class ScriptedActions:
    """Actions from a function of (seconds since the episode started, observation)."""

    def __init__(self, fn: Callable[[float, Observation], np.ndarray | None]):
        self.fn = fn

    def next_action(self, observation: Observation) -> np.ndarray | None:
        return self.fn(observation.elapsed_s, observation)


class HoldPosition:
    """Send nothing: the follower holds its goal (recording without teleoperation)."""

    def next_action(self, observation: Observation) -> np.ndarray | None:
        return None
