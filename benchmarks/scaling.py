"""Route search time against set size (16, 64, 256, 1,000 workspaces), with the baseline
(plain Dijkstra on the unpruned graph), and a log-log plot ``benchmarks/out/scaling.png``.
``build_s3_ms`` is the session-3 build on the same fresh sets (``baselines/build_s3.py``)."""
from __future__ import annotations

from pathlib import Path

from planner.plot.figures import save_figure

from .routes import measure

SIZES = (16, 64, 256, 1000)
PNG = Path(__file__).resolve().parent / "out" / "scaling.png"


def _plot(table: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = [int(k) for k in table]
    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    ax.loglog(n, [table[k]["search_ms"] for k in table], "o-", label="A*, CSR arrays, compiled (ours)")
    ax.loglog(n, [table[k]["baseline_search_ms"] for k in table], "s--",
              label="nx.dijkstra_path, full graph (baseline)")
    ax.loglog(n, [table[k]["build_ms"] for k in table], "^:", label="graph build (ours)")
    ax.set_xlabel("workspaces")
    ax.set_ylabel("median time per query, ms")
    ax.set_title("Route search scaling (random sets)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    try:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        save_figure(fig, path, dpi=100)  # atomic, like every file we write
    finally:
        plt.close(fig)


def run(quick: bool) -> dict:
    from planner.routing import fastsearch

    fastsearch.warm()  # a long-running process; the compiled search
    table = {}
    for n in SIZES:
        r = measure(n, 20 if quick else 100, seed=23, build_repeat=1)
        table[str(n)] = {k: (round(v, 3) if isinstance(v, float) else v) for k, v in r.items()
                         if k in ("nodes", "edges", "baseline_edges", "build_ms", "build_s3_ms",
                                  "search_ms", "baseline_search_ms", "disagreements")}
    _plot(table, PNG)
    return {"route_search_scaling": table, "scaling_png": str(PNG.name)}
