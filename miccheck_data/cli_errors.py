"""How the ``miccheck`` command reports a failure: one line on stderr, exit status 2.

    miccheck: error: <what>: <problem>

``<what>`` is a file, a repo, an argument or the command. ``validate`` alone uses exit 1 (for "problems
found"); 130 is an interrupt. ``MicCheckError`` carries its own ``<file>: <field>: <problem>``; the few
failures the standard library reports well enough (an ``OSError`` that names its file, a full disk) are
given the same shape here. Anything else is a bug, reported as ``<command>: unexpected <Type>: <message>``
with a hint that ``MICCHECK_DEBUG=1`` prints the traceback.
"""
from __future__ import annotations

import argparse
import errno
import os
import sys
import traceback

from .errors import MicCheckError

__all__ = ["ArgumentParser", "command_name", "describe_failure", "missing_module", "report_failure", "EXIT_ERROR",
           "DEBUG_ENV"]

EXIT_ERROR = 2
# What to install when an import fails: the optional extra, or the distribution of a core dependency.
INSTALL_HINTS = {
    "sounddevice": "pip install 'miccheck[record]'; it also needs the libportaudio2 system library",
    "scservo_sdk": "pip install feetech-servo-sdk",
    "serial": "pip install pyserial",
    "cv2": "pip install opencv-python-headless",
}
DEBUG_ENV = "MICCHECK_DEBUG"


class ArgumentParser(argparse.ArgumentParser):
    """``argparse`` with the one-line error (``miccheck: error: <command>: <message>``), exit 2.

    Subparsers made by ``add_subparsers().add_parser`` inherit this class."""

    def error(self, message: str):  # noqa: D401 - argparse's hook
        prog = self.prog.split(None, 1)
        what = prog[1] if len(prog) > 1 else "arguments"
        self.exit(EXIT_ERROR, f"miccheck: error: {what}: {message} (see `{self.prog} --help`)\n")

    def parse_args(self, args=None, namespace=None):
        """As argparse's, but unknown arguments are reported against the subcommand they were given to."""
        parsed, extras = self.parse_known_args(args, namespace)
        if extras:
            what = command_name(parsed)
            self.exit(EXIT_ERROR, f"miccheck: error: {what}: unrecognized arguments: {' '.join(extras)} "
                                  f"(see `miccheck {what} --help`)\n")
        return parsed


def command_name(args: argparse.Namespace) -> str:
    """``"train melcnn"`` for the parsed arguments of ``miccheck train melcnn ...``."""
    parts = [getattr(args, "command", None)]
    for key in ("what", "model"):  # the nested subcommand dests used by the packages
        value = getattr(args, key, None)
        if isinstance(value, str) and parts[0] in ("synth", "export", "import", "train", "eval"):
            parts.append(value)
            break
    return " ".join(p for p in parts if p) or "miccheck"


def missing_module(exc: ImportError) -> str:
    """``"sounddevice is not installed (pip install ...)"`` for a failed import: what to install."""
    if not exc.name:
        return str(exc)
    top = exc.name.split(".")[0]
    return f"{top} is not installed ({INSTALL_HINTS.get(top, f'pip install {top}')})"


def describe_failure(exc: BaseException, command: str) -> tuple[str, bool]:
    """``(message, anticipated)``: the text after ``miccheck: error: `` and whether it is a known failure."""
    if isinstance(exc, MicCheckError):
        return str(exc), True
    if isinstance(exc, ModuleNotFoundError) and exc.name:
        return f"{command}: {missing_module(exc)}", True
    if isinstance(exc, BrokenPipeError):
        return f"{command}: its output was closed (broken pipe)", True
    if isinstance(exc, OSError):
        if exc.errno == errno.ENOSPC:
            where = exc.filename or command
            return f"{where}: disk full ({exc.strerror or 'no space left on device'})", True
        if exc.filename is not None and exc.strerror:
            return f"{exc.filename}: {exc.strerror}", True
    if isinstance(exc, MemoryError):
        return f"{command}: out of memory", True
    message = " ".join(str(exc).split())[:500]
    return f"{command}: unexpected {type(exc).__name__}: {message} (set {DEBUG_ENV}=1 for the traceback)", False


def report_failure(exc: BaseException, command: str) -> int:
    """Print the one line for ``exc`` (after the traceback when ``MICCHECK_DEBUG`` is set); exit 2."""
    from .hub.network import scrub

    message, anticipated = describe_failure(exc, command)
    if os.environ.get(DEBUG_ENV, "") not in ("", "0"):
        traceback.print_exception(exc)
    # The Hub token never reaches the terminal, whatever an unanticipated error carries.
    print(f"miccheck: error: {scrub(message, shapes=not anticipated)}", file=sys.stderr)
    return EXIT_ERROR
