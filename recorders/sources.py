"""What the control loop reads: observations, and action sources that turn them into commands.

An action source is any object with ``next_action(observation)`` returning a
joint vector (float32, the follower's joint units) or None ("hold: send
nothing this cycle"). A human on a leader arm is one (:class:`LeaderArmSource`);
a policy rollout will be another, plugged in without ``recorders`` importing
any model code. Sources that talk to a servo bus expose it as ``.bus`` so the
session can account for its faults.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Protocol, runtime_checkable

import numpy as np

from .camera import Frame

__all__ = ["ActionSource", "HoldPosition", "LeaderArmSource", "Observation", "ScriptedActions"]


@dataclass
class Observation:
    """What the robot senses at one control tick.

    ``state``: follower joints (None when the read failed this tick).
    ``frames``: the latest frame of each camera (RGB + capture time).
    ``audio(name, seconds)``: the most recent samples of a microphone, int16 (n, channels).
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
