"""Further data subcommands (synthetic datasets, imports, exports); filled in by later issues."""
from __future__ import annotations


def register(sub) -> None:
    """Add data subcommands that live outside cli.py."""
