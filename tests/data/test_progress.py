"""Progress bars refresh like tqdm on a terminal and at most every LOG_INTERVAL_S seconds into a file or pipe."""
from __future__ import annotations

import io
import os
import subprocess
import sys

from miccheck_data.progress import LOG_INTERVAL_S, progress_bar


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_file_gets_the_log_interval_and_a_terminal_the_default():
    assert progress_bar(range(3), file=io.StringIO()).mininterval == LOG_INTERVAL_S
    assert progress_bar(range(3), file=_Terminal()).mininterval == 0.1
    assert progress_bar(range(3), file=io.StringIO(), mininterval=1.0).mininterval == 1.0


def test_a_fast_loop_into_a_pipe_writes_a_few_updates_not_one_per_step():
    code = ("import time\nfrom miccheck_data.progress import progress_bar\n"
            "for _ in progress_bar(range(2000), desc='steps'):\n    time.sleep(0.0005)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                         env={**os.environ, "TQDM_DISABLE": ""})
    updates = out.stderr.replace("\r", "\n").split("\n")
    assert "2000/2000" in out.stderr
    assert len([u for u in updates if "steps" in u]) <= 4  # start, end, at most a refresh or two
