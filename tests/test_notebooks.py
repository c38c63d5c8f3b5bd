"""The notebooks run top to bottom with SMOKE on (a CPU, minutes) and are stored
without outputs."""

import os
import pathlib

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((pathlib.Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))


def test_the_notebooks_exist_and_are_stored_without_outputs():
  assert {p.stem for p in NOTEBOOKS} >= {"quickstart", "srl_comparison", "motions"}
  for path in NOTEBOOKS:
    cells = [c for c in nbformat.read(path, as_version=4).cells if c.cell_type == "code"]
    dirty = [i for i, c in enumerate(cells) if c.outputs or c.execution_count is not None]
    assert not dirty, f"{path.name}: code cells {dirty} hold outputs; clear them before committing"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs_with_smoke(path, tmp_path, monkeypatch):
  monkeypatch.setenv("PVP_JAX_SMOKE", "1")
  monkeypatch.setenv("PVP_JAX_NOTEBOOK_DIR", str(tmp_path))
  notebook = nbformat.read(path, as_version=4)
  NotebookClient(notebook, timeout=900, kernel_name="python3",
                 resources={"metadata": {"path": str(path.parent)}}).execute()
  errors = [o for c in notebook.cells for o in c.get("outputs", []) if o.output_type == "error"]
  assert not errors
