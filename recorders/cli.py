"""Recording subcommands of ``miccheck`` (devices, calibrate, record)."""
from __future__ import annotations


def register(sub) -> None:
    """Add the recording subcommands to the ``miccheck`` parser."""
