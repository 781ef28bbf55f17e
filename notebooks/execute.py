"""Refresh notebooks/explore.ipynb: sync it from explore.py (jupytext) and execute it in place,
so it is committed with its outputs. Run from the repo root: ``.venv/bin/python notebooks/execute.py``.
tests/faces/test_notebook.py checks that the committed outputs match a fresh execution."""
from __future__ import annotations

import os
import sys
from pathlib import Path

import jupytext
import nbclient
import nbformat

HERE = Path(__file__).resolve().parent


def main() -> int:
    os.environ.setdefault("MPLBACKEND", "Agg")
    nb = jupytext.read(HERE / "explore.py")
    nbclient.NotebookClient(nb, kernel_name="python3", timeout=600,
                            resources={"metadata": {"path": str(HERE)}}).execute()
    nbformat.write(nb, HERE / "explore.ipynb")
    images = sum("image/png" in o.get("data", {}) for c in nb.cells if c.cell_type == "code"
                 for o in c.outputs)
    print(f"wrote {HERE / 'explore.ipynb'}: {len(nb.cells)} cells, {images} pictures")
    return 0


if __name__ == "__main__":
    sys.exit(main())
