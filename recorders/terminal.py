"""Terminal I/O of a recording: non-blocking key reads and one live status line.

Both are thin adapters over a stream; the session's logic only sees key names
(:meth:`KeyReader.poll`) and hands text to :class:`StatusLine`.
"""
from __future__ import annotations

import math
import os
import select
import sys
import time

__all__ = ["KeyReader", "StatusLine", "fmt_db"]


class KeyReader:
    """Non-blocking single-key reads from a terminal (termios cbreak + select).

    Disabled (``poll()`` returns nothing) when the stream is not a TTY.
    Keys come back as names: letters, ``enter``, ``space``, ``esc``, ``left``, ``right``.
    """

    _SEQ = {"\x1b[C": "right", "\x1b[D": "left", "\x1b[A": "up", "\x1b[B": "down"}

    def __init__(self, stream=None, enabled: bool | None = None):
        self.stream = stream if stream is not None else sys.stdin
        try:
            self.fd = self.stream.fileno()
            tty = os.isatty(self.fd)
        except (AttributeError, OSError, ValueError):
            self.fd, tty = None, False
        self.enabled = tty if enabled is None else (enabled and tty)
        self._old = None

    def __enter__(self) -> "KeyReader":
        if self.enabled:
            import termios
            import tty

            self._old = termios.tcgetattr(self.fd)
            tty.setcbreak(self.fd)
        return self

    def __exit__(self, *exc) -> None:
        if self._old is not None:
            import termios

            termios.tcsetattr(self.fd, termios.TCSADRAIN, self._old)
            self._old = None

    def poll(self) -> list[str]:
        if not self.enabled:
            return []
        data = b""
        while select.select([self.fd], [], [], 0)[0]:
            chunk = os.read(self.fd, 64)
            if not chunk:
                break
            data += chunk
        return self.parse(data.decode("utf-8", "replace"))

    @classmethod
    def parse(cls, text: str) -> list[str]:
        keys, i = [], 0
        while i < len(text):
            if text[i] == "\x1b":
                seq = text[i:i + 3]
                if seq in cls._SEQ:
                    keys.append(cls._SEQ[seq])
                    i += 3
                    continue
                keys.append("esc")
            elif text[i] in "\r\n":
                keys.append("enter")
            elif text[i] == " ":
                keys.append("space")
            else:
                keys.append(text[i].lower())
            i += 1
        return keys


class StatusLine:
    """One live status line on a terminal (rewritten in place), or plain lines every ``interval_s``."""

    def __init__(self, stream=None, *, interval_s: float | None = None, enabled: bool = True):
        self.stream = stream if stream is not None else sys.stderr
        try:
            self.tty = self.stream.isatty()
        except (AttributeError, ValueError):
            self.tty = False
        self.interval_s = interval_s if interval_s is not None else (0.2 if self.tty else 1.0)
        self.enabled = enabled
        self._last = 0.0
        self._shown = False

    def update(self, text: str, *, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if not force and now - self._last < self.interval_s:
            return
        self._last = now
        if self.tty:
            self.stream.write("\r" + text + "\x1b[K")
            self._shown = True
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def message(self, text: str) -> None:
        """A line that stays (ends the live line first)."""
        if not self.enabled:
            return
        if self.tty and self._shown:
            self.stream.write("\r\x1b[K")
            self._shown = False
        self.stream.write(text + "\n")
        self.stream.flush()


def fmt_db(x: float) -> str:
    return " -inf" if not math.isfinite(x) else f"{x:5.1f}"
