"""The simulated devices of :class:`~recorders.sim.sound_sorting.rig.SoundSortingRig`: its clock, follower,
camera and microphone, with the interfaces of the hardware ones (``recorders.devices``), fed by the rig
as it steps the simulator.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from miccheck_data.writer import AudioSpec, CameraSpec

from ...audio import TimedBlock, dbfs
from ...camera import Frame
from .world import JOINT_NAMES

if TYPE_CHECKING:
    from .rig import SoundSortingRig

__all__ = ["SimCamera", "SimClock", "SimFollower", "SimMicrophone"]

NS = 1_000_000_000


class SimClock:
    """The simulation's time; ``sleep_until`` steps the simulation there."""

    stepped = True

    def __init__(self, rig: "SoundSortingRig"):
        self.rig = rig

    def now_ns(self) -> int:
        return self.rig.now_ns()

    def sleep_until(self, t_ns: int) -> None:
        self.rig.advance_to(t_ns)


class SimFollower:
    """The simulated arm as a follower: joints in deg (gripper %), :data:`JOINT_NAMES` order; no bus."""

    joint_names = JOINT_NAMES
    bus = None

    def __init__(self, rig: "SoundSortingRig"):
        self.rig = rig
        self.target: np.ndarray | None = None

    def read_joints(self) -> np.ndarray:
        return self.rig.sim.q.astype(np.float32)

    def write_joints(self, goal) -> np.ndarray:
        g = np.asarray(goal, dtype=np.float64).reshape(-1)
        if g.shape != (len(JOINT_NAMES),) or not np.all(np.isfinite(g)):
            raise ValueError(f"goal must be {len(JOINT_NAMES)} finite joint targets, got {goal!r}")
        self.target = g
        return g.astype(np.float32)


class SimCamera:
    """Frames the rig renders at the camera's own times (``publish``); the camera interface of the session."""

    def __init__(self, name: str, width: int, height: int, fps: float, source: str = "SoundSortingSim"):
        self.name, self.width, self.height, self.fps = name, int(width), int(height), float(fps)
        self.source = source  # the simulator the stream metadata names as the device
        self.delivered = self.dropped = 0
        self.last_frame_ns: int | None = None
        self.error: str | None = None
        self._latest: Frame | None = None
        self._queue: list[Frame] = []

    @property
    def period_ns(self) -> int:
        return int(NS / self.fps)

    @property
    def spec(self) -> CameraSpec:
        return CameraSpec(width=self.width, height=self.height, fps=self.fps, device=self.device_info())

    def device_info(self) -> dict:
        return {"source": self.source}

    def publish(self, rgb: np.ndarray, time_ns: int) -> None:
        self._latest = Frame(self.delivered, int(time_ns), rgb, None)
        self._queue.append(self._latest)
        self.delivered += 1
        self.last_frame_ns = int(time_ns)

    def latest(self) -> Frame | None:
        return self._latest

    def drain(self) -> list[Frame]:
        out, self._queue = self._queue, []
        return out

    def start(self) -> "SimCamera":
        return self

    def stop(self) -> None:
        pass


class SimMicrophone:
    """The simulated pin mic: samples pushed per step, delivered in fixed blocks with exact host times."""

    latency_ns = 0

    def __init__(self, name: str, sample_rate: int, blocksize: int, history_s: float = 2.0,
                 source: str = "SoundSortingSim"):
        self.name, self.sample_rate, self.blocksize, self.channels = name, int(sample_rate), int(blocksize), 1
        self.source = source  # the simulator the stream metadata names as the device
        self.history_n = int(round(history_s * sample_rate))
        self.level_dbfs = -np.inf
        self.last_arrival_ns: int | None = None
        self.finalized_until_ns: int | None = None
        self._ready: list[TimedBlock] = []
        self.reset(None, None)

    @property
    def spec(self) -> AudioSpec:
        return AudioSpec(self.sample_rate, 1, self.device_info())

    def device_info(self) -> dict:
        return {"source": self.source, "blocksize": self.blocksize}

    def reset(self, sim, now_ns: int | None) -> None:
        """A new episode: no pending samples, silence in the history (the stream restarts at sample 0)."""
        self.sim = sim
        self._pending = np.zeros((0, 1), np.int16)
        self._first = 0  # episode sample index of the first pending sample
        self._history = np.zeros((self.history_n, 1), np.int16)
        if now_ns is not None:
            self.last_arrival_ns = now_ns  # the stream (re)starts now: not a stall

    def push(self, pcm: np.ndarray, now_ns: int) -> None:
        """The samples of one step (int16 (n, 1)); whole blocks become ready."""
        m = min(len(pcm), self.history_n)
        if m:
            self._history = np.concatenate([self._history[m:], pcm[-m:]])
        self._pending = np.concatenate([self._pending, pcm])
        b = self.blocksize
        while len(self._pending) >= b:
            block, self._pending = self._pending[:b], self._pending[b:]
            t = self.sim.sample_time_ns(self._first)
            self._ready.append(TimedBlock(block, t, self._first, 0, now_ns))
            self._first += b
            self.finalized_until_ns = self.sim.sample_time_ns(self._first)
            self.last_arrival_ns = now_ns
            self.level_dbfs = dbfs(block)

    def read_blocks(self, now_ns: int | None = None) -> list[TimedBlock]:
        out, self._ready = self._ready, []
        return out

    def latest_samples(self, seconds: float) -> np.ndarray:
        """The newest ``seconds`` (int16 (n, 1), n = round(seconds * rate)), oldest first, zeros before the start."""
        n = int(round(seconds * self.sample_rate))
        if n <= self.history_n:
            return self._history[self.history_n - n:].copy()
        return np.concatenate([np.zeros((n - self.history_n, 1), np.int16), self._history])

    def start(self) -> "SimMicrophone":
        return self

    def stop(self) -> None:
        pass
