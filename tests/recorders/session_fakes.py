"""Fake devices on a FakeClock for session tests: a follower on a fake bus, a camera, a microphone, keys.

Each produces exactly what its real counterpart would have captured by the
clock's current time, computed on demand (no thread, no sleep).
"""
from __future__ import annotations

import numpy as np

from miccheck_data.writer import AudioSpec, CameraSpec
from recorders.audio import TimedBlock
from recorders.camera import Frame
from recorders.so101.bus import BusError, BusStats

NS = 1_000_000_000


class FakeBus:
    def __init__(self, port="/dev/fake0"):
        self.port = port
        self.stats = BusStats()


class FakeFollower:
    """``read_joints`` costs ``read_s`` of clock time; ``fail`` (a function of the clock's ns) makes it raise."""

    joint_names = ("a", "b")

    def __init__(self, clock, *, read_s: float = 0.001, fail=None, retried_fault=None):
        self.clock, self.read_s, self.fail, self.retried_fault = clock, read_s, fail, retried_fault
        self.bus = FakeBus()
        self.q = np.zeros(2, np.float32)
        self.sent: list[np.ndarray] = []

    def read_joints(self):
        self.clock.advance(self.read_s)
        st = self.bus.stats
        st.transactions += 1
        now = self.clock.now_ns()
        if self.retried_fault is not None and self.retried_fault(now):
            st.faults["timeout"] += 1  # a failed attempt, retried with success
        if self.fail is not None and self.fail(now):
            st.faults["timeout"] += 1
            st.failures += 1
            raise BusError("no reply", port=self.bus.port, servo_id=1, register="Present_Position")
        return self.q.copy()

    def write_joints(self, goal):
        if self.fail is not None and self.fail(self.clock.now_ns()):
            self.bus.stats.failures += 1
            raise BusError("no reply", port=self.bus.port, servo_id=1, register="Goal_Position")
        goal = np.asarray(goal, np.float32)
        if goal.shape != (2,) or not np.all(np.isfinite(goal)):
            raise ValueError(f"bad goal {goal!r}")
        self.q = goal.copy()
        self.sent.append(goal)
        return goal


class FakeCamera:
    """Frames at ``fps`` from ``start()``, delivered when the clock has passed them."""

    def __init__(self, clock, *, fps: float = 30.0, size=(8, 6)):
        self.clock, self.fps = clock, float(fps)
        self.width, self.height = size
        self.dropped = self.delivered = 0
        self.last_frame_ns = None
        self.error = None
        self._t0 = None
        self._latest = None

    @property
    def period_ns(self) -> int:
        return int(NS / self.fps)

    @property
    def spec(self):
        return CameraSpec(self.width, self.height, self.fps)

    def start(self):
        self._t0 = self.clock.now_ns()

    def stop(self):
        pass

    def _capture(self) -> list[Frame]:
        out = []
        while self._t0 is not None and self._frame_ns(self.delivered) <= self.clock.now_ns():
            t = self._frame_ns(self.delivered)
            rgb = np.full((self.height, self.width, 3), self.delivered % 256, np.uint8)
            self._latest = Frame(self.delivered, t, rgb, None)
            out.append(self._latest)
            self.delivered += 1
            self.last_frame_ns = t
        return out

    def _frame_ns(self, j: int) -> int:
        return self._t0 + int(round(j * NS / self.fps))

    def latest(self):
        self._pending = getattr(self, "_pending", []) + self._capture()
        return self._latest

    def drain(self):
        out = getattr(self, "_pending", []) + self._capture()
        self._pending = []
        return out


class FakeMic:
    """Blocks of ``block`` samples (a ramp) at ``rate``; a block is final once the clock passed its end."""

    def __init__(self, clock, *, rate: int = 48_000, block: int = 480):
        self.clock, self.sample_rate, self.block = clock, rate, block
        self.channels = 1
        self.level_dbfs = -60.0
        self.latency_ns = 0
        self.last_arrival_ns = None
        self.finalized_until_ns = None
        self._t0 = None
        self._n = 0

    @property
    def spec(self):
        return AudioSpec(self.sample_rate, 1)

    def start(self):
        self._t0 = self.clock.now_ns()

    def stop(self):
        pass

    def _t(self, i: int) -> int:
        return self._t0 + i * NS // self.sample_rate

    def read_blocks(self, now_ns):
        out = []
        while self._t0 is not None and self._t(self._n + self.block) <= now_ns:
            pcm = (np.arange(self._n, self._n + self.block) % 1000).astype(np.int16)[:, None]
            out.append(TimedBlock(pcm, self._t(self._n), self._n, 0, self._t(self._n + self.block)))
            self._n += self.block
            self.last_arrival_ns = self.finalized_until_ns = self._t(self._n)
        return out

    def latest_samples(self, seconds):
        n = min(self._n, int(seconds * self.sample_rate))
        return (np.arange(self._n - n, self._n) % 1000).astype(np.int16)[:, None]


class FakeKeys:
    """Keys pressed at given clock times: ``[(t_ns, key), ...]``."""

    enabled = True

    def __init__(self, clock, presses):
        self.clock, self.presses = clock, sorted(presses)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        pass

    def poll(self):
        now = self.clock.now_ns()
        out = [k for t, k in self.presses if t <= now]
        self.presses = [(t, k) for t, k in self.presses if t > now]
        return out
