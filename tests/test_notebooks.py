"""Every notebook in notebooks/ runs top to bottom, so none of them rots."""

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))
#: notebooks that train and compare lip-sync models on a corpus take minutes, and the retargeting
#: one 37 s on a slow 2-core machine (whose suite it pushed past five minutes; its steps have tests of
#: their own): they run with `pytest -m slow` (and `make notebooks`), not in the default suite
SLOW = {"01-retarget-capture.ipynb", "02-train-and-synthesize.ipynb", "03-compare-with-baselines.ipynb"}


def test_there_are_notebooks():
    assert NOTEBOOKS


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebooks_use_only_the_top_level_api(path):
    """A notebook is what a user writes: it imports crossmap and dam, never their submodules."""
    import re

    nb = nbformat.read(path, as_version=4)
    code = "\n".join(c.source for c in nb.cells if c.cell_type == "code")
    deep = re.findall(r"^\s*(?:from|import) ((?:crossmap|dam)\.[\w.]+)", code, re.M)
    assert not deep, deep


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_committed_notebooks_carry_their_outputs(path):
    """A reader on a notebook viewer sees the figures: commit notebooks executed (make notebooks)."""
    nb = nbformat.read(path, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code and all(c.execution_count for c in code), f"{path.name}: run `make notebooks` and commit"
    assert any("image/png" in o.get("data", {}) for c in code for o in c.outputs)


@pytest.mark.parametrize("path", [pytest.param(p, marks=[pytest.mark.slow] if p.name in SLOW else [])
                                  for p in NOTEBOOKS], ids=lambda p: p.name)
def test_notebook_executes(path, tmp_path, monkeypatch):
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(path, as_version=4)
    NotebookClient(nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.output_type == "error"]
    assert not errors
