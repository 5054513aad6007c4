"""Servo-bus accounting: failed attempts become fault events, per-episode totals, a dead-bus verdict.

Pure logic (sans-IO): :class:`BusMonitor` is told the time and what each bus
operation raised; it never reads a clock itself.
"""
from __future__ import annotations

import collections

__all__ = ["BusMonitor", "bus_errors"]

NS = 1_000_000_000


def bus_errors():
    try:
        from .so101.bus import BusError

        return (BusError,)
    except Exception:  # scservo_sdk missing: no Feetech bus can exist either
        return ()


class BusMonitor:
    """Turn one bus's statistics into fault events, per-episode totals and a dead-bus verdict (pure logic).

    Call :meth:`record` after every operation on the bus with the exception it
    raised (or None); it returns ``(kind, data)`` events to log.
    """

    def __init__(self, name: str, bus, *, dead_after_s: float = 1.0):
        self.name = name
        self.bus = bus
        self.dead_after_ns = int(dead_after_s * NS)
        self._snap = collections.Counter(bus.stats.faults)
        self._base = self._stats()
        self.last_ok_ns: int | None = None
        self.since_ns: int | None = None
        self.consecutive_failures = 0
        self.failed_ops = 0
        self.fault_events = 0
        self.last_error: str | None = None

    def _stats(self) -> dict:
        return self.bus.stats.as_dict()

    @property
    def port(self) -> str:
        return str(getattr(self.bus, "port", "?"))

    def begin(self, now_ns: int) -> None:
        """Start per-episode totals."""
        self._base = self._stats()
        self._snap = collections.Counter(self.bus.stats.faults)
        self.failed_ops = 0
        self.fault_events = 0
        self.since_ns = now_ns
        if self.last_ok_ns is None:
            self.last_ok_ns = now_ns

    def record(self, now_ns: int, exc: BaseException | None) -> list[tuple[str, dict]]:
        faults = collections.Counter(self.bus.stats.faults)
        new = faults - self._snap
        self._snap = faults
        events = []
        for kind, n in sorted(new.items()):
            for _ in range(n):
                events.append(("fault", {"bus": self.name, "port": self.port, "fault": kind,
                                         "outcome": "failed" if exc is not None else "retried"}))
        if exc is None:
            self.last_ok_ns = now_ns
            self.consecutive_failures = 0
        else:
            self.consecutive_failures += 1
            self.failed_ops += 1
            self.last_error = str(exc)
            data = {"bus": self.name, "port": self.port, "fault": "operation_failed", "outcome": "failed",
                    "error": str(exc), "error_type": type(exc).__name__}
            for attr in ("servo_id", "register", "attempts"):
                if getattr(exc, attr, None) is not None:
                    data[attr] = getattr(exc, attr)
            events.append(("fault", data))
        self.fault_events += len(events)
        return events

    def is_dead(self, now_ns: int) -> bool:
        ref = self.last_ok_ns if self.last_ok_ns is not None else self.since_ns
        return self.consecutive_failures >= 2 and ref is not None and now_ns - ref > self.dead_after_ns

    def totals(self) -> dict:
        """What happened on this bus since :meth:`begin`."""
        now, base = self._stats(), self._base
        out: dict = {}
        for key, value in now.items():  # whatever counters this bus version keeps
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                out[key] = value - base.get(key, 0)
            elif isinstance(value, dict):
                d = collections.Counter(value)
                d.subtract(collections.Counter(base.get(key, {})))
                out[key] = {k: v for k, v in d.items() if v}
        out["port"] = self.port
        out["fault_events"] = self.fault_events
        return out
