"""miccheck_data's OpenMP wait policy: passive by default, the user's choice wins, and
allow_openmp_spinning() restores libgomp's default only before torch loads."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

PROBE = """
import os, sys
{before}
import miccheck_data
print(os.environ.get("OMP_WAIT_POLICY"), miccheck_data.allow_openmp_spinning(), os.environ.get("OMP_WAIT_POLICY"))
"""


def _run(before: str = "", env_policy: str | None = None) -> list[str]:
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    if env_policy is not None:
        env["OMP_WAIT_POLICY"] = env_policy
    out = subprocess.run([sys.executable, "-c", PROBE.format(before=before)], env=env, capture_output=True,
                         text=True, check=True, timeout=120)
    return out.stdout.split()


@pytest.mark.parametrize("before, env_policy, expected", [
    ("", None, ["PASSIVE", "True", "None"]),             # default passive, then libgomp's own default
    ("", "ACTIVE", ["ACTIVE", "False", "ACTIVE"]),       # the user's setting is never touched
    ("import torch", None, ["PASSIVE", "False", "PASSIVE"]),  # too late: torch has read it
])
def test_wait_policy(before, env_policy, expected):
    assert _run(before, env_policy) == expected
