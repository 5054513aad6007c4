"""What every benchmark records beside its figures: the commands it ran (each timed), the commit and whether
the tree was dirty, and the machine. Result files carry these so each figure can be traced and re-run."""
from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: ``miccheck`` as a subprocess of this interpreter (the user's command, without relying on PATH).
MICCHECK = [sys.executable, "-m", "miccheck_data.cli"]


def run(cmd: list[str], log: list[dict]) -> None:
    """Run a ``miccheck`` command (``MICCHECK + args``) or any other, print it, append it and its seconds to ``log``."""
    shown = " ".join(["miccheck", *cmd[len(MICCHECK):]]) if cmd[:len(MICCHECK)] == MICCHECK else " ".join(cmd)
    print(f"$ {shown}", flush=True)
    t = time.perf_counter()
    subprocess.run(cmd, check=True)
    log.append({"command": shown, "seconds": round(time.perf_counter() - t, 1)})
    print(f"  ({log[-1]['seconds']:.0f} s)", flush=True)


def git_state(root: Path = ROOT) -> dict:
    """``{"commit": HEAD, "commit_dirty": tracked files changed}`` of the checkout at ``root``."""
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True).stdout.strip()
    dirty = bool(subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                                capture_output=True, text=True).stdout.strip())
    return {"commit": commit, "commit_dirty": dirty}


def machine() -> dict:
    """CPU count and model, platform and Python version."""
    cpu = ""
    try:
        cpu = next(line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return {"cpus": os.cpu_count(), "cpu": cpu, "platform": platform.platform(), "python": platform.python_version()}


def stamp(script: str, argv, load_before) -> dict:
    """The fields every result file opens with: the command as run (``python script ARGS``), commit and dirty
    flag, date (UTC), machine, and the load average before (``load_before``) and now."""
    return {"command": " ".join(["python", script, *(argv if argv is not None else sys.argv[1:])]), **git_state(),
            "date": datetime.now(timezone.utc).isoformat(timespec="seconds"), "machine": machine(),
            "load_average_before": load_before, "load_average_after": os.getloadavg()}


def write_result(results: Path, filename: str, result: dict) -> Path:
    """``results/filename`` as indented JSON; prints and returns its path."""
    results.mkdir(parents=True, exist_ok=True)
    path = results / filename
    path.write_text(json.dumps(result, indent=1) + "\n")
    print(f"results: {path}")
    return path
