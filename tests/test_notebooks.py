"""The notebooks run top to bottom at small sizes (MICCHECK_NB_SMALL=1) and are committed without outputs.

Each runs with nbclient in a fresh temporary working directory, writing into the folder given as
MICCHECK_NB_OUT, on a kernel spec written for this
test's own interpreter (so a CI venv made by `make test` runs them with the project installed).
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

NOTEBOOKS = Path(__file__).resolve().parent.parent / "notebooks"
NAMES = ["01_explore_dataset", "02_melcnn", "03_act_sound_sorting"]


def test_notebooks_are_committed_without_outputs():
    import nbformat

    for name in NAMES:
        nb = nbformat.read(NOTEBOOKS / f"{name}.ipynb", as_version=4)
        nbformat.validate(nb)
        for cell in nb.cells:
            if cell.cell_type == "code":
                assert cell.outputs == [] and cell.execution_count is None, name
        assert "MICCHECK_NB_SMALL" in "".join(c.source for c in nb.cells), name


@pytest.fixture
def kernel(tmp_path, monkeypatch):
    """A kernel spec for this interpreter, found through JUPYTER_PATH."""
    spec = tmp_path / "jupyter" / "kernels" / "miccheck-test"
    spec.mkdir(parents=True)
    (spec / "kernel.json").write_text(json.dumps({
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "MicCheck test", "language": "python"}))
    monkeypatch.setenv("JUPYTER_PATH", str(tmp_path / "jupyter"))
    monkeypatch.setenv("MICCHECK_NB_SMALL", "1")
    monkeypatch.setenv("HF_DATASETS_CACHE", str(tmp_path / "hf-cache"))
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setenv("OMP_NUM_THREADS", "2")
    return "miccheck-test"


@pytest.mark.parametrize("name", NAMES)
def test_notebook_runs(name, kernel, tmp_path, monkeypatch):
    import nbformat
    from nbclient import NotebookClient

    work, cwd = tmp_path / "work", tmp_path / "cwd"
    work.mkdir()
    cwd.mkdir()
    monkeypatch.setenv("MICCHECK_NB_OUT", str(work))
    nb = nbformat.read(NOTEBOOKS / f"{name}.ipynb", as_version=4)
    client = NotebookClient(nb, kernel_name=kernel, timeout=300, resources={"metadata": {"path": str(cwd)}})
    client.execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "error"]
    assert not errors
    images = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs
              if o.output_type in ("display_data", "execute_result") and "image/png" in o.get("data", {})]
    assert images, "every notebook shows at least one picture"
    assert (work / "data").is_dir()  # it wrote into the folder it was given ...
    assert list(cwd.iterdir()) == []  # ... and nothing into its working directory
