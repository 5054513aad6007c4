"""Progress bars that stay quiet in logs: a terminal gets tqdm's usual refresh (10 per second), a file or
pipe one line every ``LOG_INTERVAL_S`` (a 12000-step training would otherwise write a line per step)."""
from __future__ import annotations

import sys

LOG_INTERVAL_S = 5.0


def _is_terminal(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # no isatty, or a closed stream
        return False


def progress_bar(iterable=None, **kwargs):
    """``tqdm.auto.tqdm(iterable, **kwargs)``, refreshed at most every ``LOG_INTERVAL_S`` seconds unless it
    writes to a terminal (an explicit ``mininterval`` wins)."""
    from tqdm.auto import tqdm

    if not _is_terminal(kwargs.get("file") or sys.stderr):
        kwargs.setdefault("mininterval", LOG_INTERVAL_S)
    return tqdm(iterable, **kwargs)
