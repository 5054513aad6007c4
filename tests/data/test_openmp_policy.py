"""The OpenMP wait policy is the entry point's choice: importing miccheck_data changes no environment
variable; set_openmp_wait_policy() sets it before torch loads and never overrides the user's; the
`miccheck` command picks passive waiting, except `train act` (libgomp's default spin, as the benchmark)."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest


def _run(code: str, env_policy: str | None = None) -> list[str]:
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    if env_policy is not None:
        env["OMP_WAIT_POLICY"] = env_policy
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True,
                         timeout=120)
    return out.stdout.split()


def test_importing_the_packages_changes_no_environment_variable():
    code = ("import os; before = dict(os.environ)\n"
            "import miccheck_data, miccheck_data.cli, miccheck_models.cli, miccheck_models.act.presets\n"
            "miccheck_data.cli.build_parser()\n"
            "print(dict(os.environ) == before)")
    assert _run(code) == ["True"]


@pytest.mark.parametrize("before, env_policy, policy, expected", [
    ("", None, "PASSIVE", ["True", "PASSIVE"]),
    ("", None, None, ["True", "None"]),                    # libgomp's own default
    ("", "ACTIVE", "PASSIVE", ["False", "ACTIVE"]),        # the user's setting is never touched
    ("", "PASSIVE", "PASSIVE", ["True", "PASSIVE"]),
    ("import torch", None, "PASSIVE", ["False", "None"]),  # too late: torch has read it
])
def test_set_openmp_wait_policy(before, env_policy, policy, expected):
    code = (f"import os\n{before}\nfrom miccheck_data.openmp import set_openmp_wait_policy\n"
            f"print(set_openmp_wait_policy({policy!r}), os.environ.get('OMP_WAIT_POLICY'))")
    assert _run(code, env_policy) == expected


def test_a_second_choice_in_the_same_process_is_not_mistaken_for_the_users():
    code = ("import os\nfrom miccheck_data.openmp import set_openmp_wait_policy\n"
            "set_openmp_wait_policy('PASSIVE')\nprint(set_openmp_wait_policy(None), os.environ.get('OMP_WAIT_POLICY'))")
    assert _run(code) == ["True", "None"]


@pytest.mark.parametrize("argv, expected", [
    (["info", "x"], "PASSIVE"),
    (["train", "act", "--dataset", "d", "--out", "o"], "None"),
])
def test_the_cli_chooses_per_subcommand_before_torch_loads(argv, expected):
    # The handlers are replaced by probes that report what the real handler would run under.
    code = ("import os, sys\nimport miccheck_data.cli as cli, miccheck_models.cli as models\n"
            "def probe(args, **kw):\n"
            "    print(os.environ.get('OMP_WAIT_POLICY'), 'torch' in sys.modules)\n    return 0\n"
            "cli.cmd_info = models.cmd_train_act = probe\n"
            f"sys.exit(cli.main({argv!r}))")
    assert _run(code) == [expected, "False"]
