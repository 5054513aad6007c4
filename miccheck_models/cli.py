"""Model subcommands of ``miccheck`` (train, eval, classify, demo)."""
from __future__ import annotations


def register(sub) -> None:
    """Add the model subcommands to the ``miccheck`` parser."""
