"""The recorder's own errors (a recording could not continue)."""
from __future__ import annotations

__all__ = ["BusDeadError", "RecorderError"]


class RecorderError(RuntimeError):
    """A recording could not continue."""


class BusDeadError(RecorderError):
    """A servo bus stopped answering."""
