"""notebooks/explore.ipynb runs top to bottom, and is the jupytext twin of explore.py."""
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
jupytext = pytest.importorskip("jupytext")

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOK = ROOT / "notebooks" / "explore.ipynb"
SOURCE = ROOT / "notebooks" / "explore.py"


def _code(nb):
    return [c.source.strip() for c in nb.cells if c.cell_type == "code"]


def test_ipynb_is_paired_with_the_py_source():
    """explore.py is the source of truth; explore.ipynb must be regenerated from it
    (``jupytext --sync notebooks/explore.py``) whenever it changes."""
    py = jupytext.read(SOURCE)
    nb = nbformat.read(NOTEBOOK, as_version=4)
    assert _code(nb) == _code(py), "run: .venv/bin/jupytext --sync notebooks/explore.py"
    assert [c.cell_type for c in nb.cells] == [c.cell_type for c in py.cells]


def test_ipynb_is_committed_without_outputs():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    for c in nb.cells:
        if c.cell_type == "code":
            assert not c.outputs and c.execution_count is None, "strip outputs before committing"


def test_notebook_executes(monkeypatch):
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    client = nbclient.NotebookClient(nb, kernel_name="python3", timeout=300,
                                     resources={"metadata": {"path": str(ROOT)}})
    client.execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) >= 5, "the 3D scenes, the graph and the profiles are drawn"
