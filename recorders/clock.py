"""The time a recording session runs on: an injected clock, so episode logic never reads or sleeps itself.

A :class:`Clock` has ``now_ns()`` (monotonic nanoseconds) and ``sleep_until(t_ns)``
(return once ``now_ns() >= t_ns``), and says whether it is ``stepped``:

* :class:`RealClock` (``stepped = False``): ``time.monotonic_ns`` and ``time.sleep``;
  devices deliver on their own threads, the stream pump runs in its own thread.
* a stepped clock (``stepped = True``) only moves when someone advances it:
  :class:`FakeClock` for tests (``sleep_until`` jumps there at once), or a simulated
  rig's clock (``sleep_until`` steps the simulation). The session then services the
  stream pump inline after every control tick, with no thread: a simulated episode
  runs as fast as the computer allows and is deterministic.
"""
from __future__ import annotations

import time
from typing import Protocol, runtime_checkable

__all__ = ["Clock", "FakeClock", "RealClock"]


@runtime_checkable
class Clock(Protocol):
    stepped: bool

    def now_ns(self) -> int:
        """Monotonic time, ns."""

    def sleep_until(self, t_ns: int) -> None:
        """Return once ``now_ns() >= t_ns`` (at once when it already is)."""


class RealClock:
    """The host's monotonic clock; ``sleep_until`` sleeps."""

    stepped = False

    def now_ns(self) -> int:
        return time.monotonic_ns()

    def sleep_until(self, t_ns: int) -> None:
        dt = t_ns - time.monotonic_ns()
        if dt > 0:
            time.sleep(dt / 1e9)


class FakeClock:
    """A clock for tests: time moves only by :meth:`advance` or :meth:`sleep_until` (instantly)."""

    stepped = True

    def __init__(self, start_ns: int = 1_000_000_000):
        self.t = int(start_ns)
        self.sleeps = 0

    def now_ns(self) -> int:
        return self.t

    def advance(self, seconds: float) -> None:
        self.t += int(round(seconds * 1e9))

    def sleep_until(self, t_ns: int) -> None:
        self.sleeps += 1
        self.t = max(self.t, int(t_ns))
