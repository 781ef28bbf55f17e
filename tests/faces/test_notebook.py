"""notebooks/explore.ipynb: the jupytext twin of explore.py, committed WITH its outputs, and those
outputs are what a fresh execution gives (in kind: same cells, no errors, the same pictures)."""
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
jupytext = pytest.importorskip("jupytext")

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOK = ROOT / "notebooks" / "explore.ipynb"
SOURCE = ROOT / "notebooks" / "explore.py"
REFRESH = "run: .venv/bin/python notebooks/execute.py (syncs explore.ipynb from explore.py and executes it)"


def _code(nb):
    return [c.source.strip() for c in nb.cells if c.cell_type == "code"]


def _kinds(nb) -> list[list[tuple]]:
    """Per code cell, what its outputs are: (output type, stream name or the MIME types)."""
    out = []
    for c in nb.cells:
        if c.cell_type != "code":
            continue
        kinds = []
        for o in c.outputs:
            if o.output_type == "stream":
                kinds.append(("stream", o.name))
            elif o.output_type in ("display_data", "execute_result"):
                kinds.append((o.output_type, tuple(sorted(o.data))))
            else:
                kinds.append((o.output_type, o.get("ename", "")))
        # consecutive writes to one stream may be split differently from run to run
        merged = [k for i, k in enumerate(kinds) if i == 0 or k[0] != "stream" or k != kinds[i - 1]]
        out.append(merged)
    return out


def _images(nb) -> int:
    return sum("image/png" in o.get("data", {}) for c in nb.cells if c.cell_type == "code"
               for o in c.outputs)


@pytest.fixture(scope="module")
def committed():
    return nbformat.read(NOTEBOOK, as_version=4)


@pytest.fixture(scope="module")
def fresh(committed):
    """The committed notebook's code executed now, outputs cleared first (Agg backend)."""
    import os

    os.environ.setdefault("MPLBACKEND", "Agg")
    nb = nbformat.from_dict(committed)
    for c in nb.cells:
        if c.cell_type == "code":
            c.outputs, c.execution_count = [], None
    client = nbclient.NotebookClient(nb, kernel_name="python3", timeout=600,
                                     resources={"metadata": {"path": str(ROOT / "notebooks")}})
    client.execute()
    return nb


def test_ipynb_is_paired_with_the_py_source(committed):
    """explore.py is the source of truth; explore.ipynb is regenerated from it."""
    py = jupytext.read(SOURCE)
    assert _code(committed) == _code(py), REFRESH
    assert [c.cell_type for c in committed.cells] == [c.cell_type for c in py.cells], REFRESH


def test_ipynb_is_committed_with_outputs_and_no_errors(committed):
    codes = [c for c in committed.cells if c.cell_type == "code"]
    assert codes and all(c.execution_count is not None for c in codes), REFRESH
    # executed top to bottom in one go
    assert [c.execution_count for c in codes] == list(range(1, len(codes) + 1)), REFRESH
    assert all(c.outputs for c in codes), "every code cell shows something; " + REFRESH
    assert not [o for c in codes for o in c.outputs if o.output_type == "error"]
    assert _images(committed) >= 6, "the 3D scenes, the graph and the profiles are drawn"


def test_fresh_execution_matches_the_committed_outputs(committed, fresh):
    assert not [o for c in fresh.cells if c.cell_type == "code" for o in c.outputs
                if o.output_type == "error"]
    assert _kinds(fresh) == _kinds(committed), "the notebook's outputs changed; " + REFRESH
    assert _images(fresh) == _images(committed)
    # printed text that does not depend on timing is the same (the numbers of the tour)
    first_committed = "".join(o.text for o in committed.cells[1].outputs if o.output_type == "stream")
    first_fresh = "".join(o.text for o in fresh.cells[1].outputs if o.output_type == "stream")
    assert first_fresh == first_committed
