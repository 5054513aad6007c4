"""docs/results.md is generated from benchmarks/results/*.json and is never out of date."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_results_doc_matches_the_result_files():
    r = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "results_table.py"), "--check"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_every_result_file_names_its_command_seeds_commit_and_machine():
    import json

    for p in sorted((ROOT / "benchmarks" / "results").glob("*.json")):
        r = json.loads(p.read_text())
        for key in ("command", "commit", "date", "machine", "load_average_before"):
            assert key in r, f"{p.name}: no {key!r}"
        for cond in r.get("conditions", {}).values():
            lo, hi = cond["ci95"]
            assert lo <= cond["success_rate"] <= hi, f"{p.name}: interval does not hold its rate"
        for name, fig in r.get("figures", {}).items():
            if "ci95" in fig:
                lo, hi = fig["ci95"]
                assert lo <= fig["accuracy"] <= hi, f"{p.name}: {name}: interval does not hold its accuracy"
                assert fig["correct"] == round(fig["accuracy"] * fig["n"]), f"{p.name}: {name}: counts"


def test_the_ablation_tables_hold_only_what_the_presets_report():
    import json

    sys.path.insert(0, str(ROOT))
    from benchmarks.results_ablation import reported

    def result(name, task="material-sorting"):
        return json.loads((ROOT / "benchmarks" / "results" / f"act_{task}_{name}.json").read_text())

    assert reported(result("demos0_paired_ok_audio1s5tok_scene6000_te0.01_audio"))   # the preset, test scenes
    assert not reported(result("demos0_paired_ok_audio1s5tok_scene4000_te0.01_audio"))  # validation scenes
    assert not reported(result("demos0_paired_ok_audio2s10tok_scene6000_te0.01_audio"))  # another window
    assert not reported(result("demos0_paired_ok_audio1s5tok_scene4000_te-0.1_audio"))  # another evaluation
    # test scenes, but not the preset's evaluation (unplugging's is -0.1), unless asked for by name
    other = result("demos0_paired_ok_scene6000_te0.01_audio", "unplugging")
    assert not reported(other) and reported(other, 0.01)
