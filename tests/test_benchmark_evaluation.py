"""The simulated-task ACT benchmarks evaluate a run as its preset says and name how: a results file and an
evaluation folder never mix temporal ensembling with chunk execution (``benchmarks/sim_demos.py``)."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.sim_demos import eval_flags, eval_suffix, one_evaluation, run_evaluation  # noqa: E402
from miccheck_models.act.presets import get_preset  # noqa: E402


def _run(tmp_path: Path, preset: str) -> Path:
    """A run folder as ``miccheck train act --preset PRESET`` leaves it (only what the evaluation reads)."""
    config = get_preset(preset).act_config(camera_names=("front",), state_dim=6, action_dim=6)
    run = tmp_path / preset
    run.mkdir()
    (run / "config.json").write_text(json.dumps({"act": config.to_dict()}))
    return run


def _args(coeff=None) -> argparse.Namespace:
    return argparse.Namespace(temporal_ensemble=coeff)


def test_a_run_is_evaluated_as_its_preset_says_and_named_for_it(tmp_path):
    chunks = run_evaluation(_args(), _run(tmp_path, "sound-sorting"))
    assert chunks == {"temporal_ensemble_coeff": None, "n_action_steps": 40} and eval_suffix(chunks) == ""
    ensembled = run_evaluation(_args(), _run(tmp_path, "material-sorting"))
    assert ensembled == {"temporal_ensemble_coeff": 0.01, "n_action_steps": 1}
    assert eval_suffix(ensembled) == "_te0.01" and eval_flags(_args()) == []


def test_the_flag_overrides_the_preset_and_is_passed_on(tmp_path):
    e = run_evaluation(_args(0.05), _run(tmp_path, "sound-sorting"))
    assert e == {"temporal_ensemble_coeff": 0.05, "n_action_steps": 1} and eval_suffix(e) == "_te0.05"
    assert eval_flags(_args(0.05)) == ["--temporal-ensemble", "0.05"]


def test_arms_that_evaluate_differently_are_not_one_result(tmp_path):
    a = run_evaluation(_args(), _run(tmp_path, "sound-sorting"))
    b = run_evaluation(_args(), _run(tmp_path, "material-sorting"))
    assert one_evaluation({"audio": a, "vision": a}) == a
    with pytest.raises(SystemExit, match="evaluated differently"):
        one_evaluation({"audio": a, "vision": b})
