"""A small real tmpfs for disk-full tests: ``with small_tmpfs(tmp_path, "3m") as mnt: ...``.

Mounting needs root (CI runs as root); elsewhere the test is skipped with the reason.
"""
from __future__ import annotations

import os
import subprocess
import uuid
from contextlib import contextmanager

import pytest


@contextmanager
def small_tmpfs(parent, size: str = "3m"):
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs to fill needs root")
    mnt = parent / f"tmpfs-{uuid.uuid4().hex[:6]}"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(mnt)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip() or r.returncode}")
    try:
        yield mnt
    finally:
        if subprocess.run(["umount", str(mnt)], capture_output=True).returncode != 0:
            subprocess.run(["umount", "-l", str(mnt)], capture_output=True)
