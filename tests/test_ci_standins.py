"""Under CI, a stand-in test that skips fails the run (``tests/_ci_standins.py``); elsewhere it skips."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent

SAMPLE = '''
import pytest

@pytest.mark.pulseaudio
def test_needs_pulse():
    pytest.skip("PulseAudio stand-in unavailable: not installed")

@pytest.mark.standin
def test_needs_pty():
    pytest.skip("cannot open a pseudo-terminal")

def test_plain_skip():
    pytest.skip("nothing to do with stand-ins")

def test_passes():
    pass
'''


@pytest.mark.parametrize("ci", ["", "true"])
def test_standin_skip_fails_only_under_ci(ci, tmp_path):
    (tmp_path / "conftest.py").write_text("from _ci_standins import pytest_runtest_makereport  # noqa: F401\n")
    (tmp_path / "test_sample.py").write_text(SAMPLE)
    env = {**os.environ, "CI": ci, "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])}
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-rfs", "-p", "no:cacheprovider", "-W", "ignore",
                        str(tmp_path)], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    summary = r.stdout.strip().splitlines()[-1]
    if ci:
        assert r.returncode == 1 and "2 failed, 1 passed, 1 skipped" in summary, r.stdout
        assert "CI is set, but this 'pulseaudio' test skipped: PulseAudio stand-in unavailable" in r.stdout
    else:
        assert r.returncode == 0 and "1 passed, 3 skipped" in summary, r.stdout


def test_ci_script_parses():
    """`.ci/run` is what CI runs: a syntax error there (an edit gone wrong) fails here first."""
    script = TESTS.parent / ".ci" / "run"
    r = subprocess.run(["bash", "-n", str(script)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
