"""Layer 4, routing: the route graph, crossing points, realisation and rounding, the route data,
the TCP route planner, and MOVES programs from routes. Uses ``graphs/`` for the graph search."""
from __future__ import annotations

__all__ = ["warm"]


def warm() -> bool:
    """Load (or compile, once after an install) every compiled kernel a route query uses: the
    search (``fastsearch``), the legality re-check of emitted moves (``rules.legality_kernel``)
    and the corner solver when it is a compiled one. For long-running processes (benchmarks,
    batch workers) that answer many queries: each kernel is otherwise loaded only by a call
    large enough to pay numba's ~1 s start-up, so small queries would run the interpreted or
    numpy versions (same answers, slower). True if the search and legality kernels loaded."""
    from planner.routing import fastsearch
    from planner.rules import legality_kernel

    ok = fastsearch.warm()
    ok = legality_kernel.warm() and ok
    try:
        # The compiled corner solver lands with h1's branch (session 5); until then the
        # solver is Clarabel, which needs no warm-up. Only that module's absence is tolerated.
        from planner.routing import chain_socp
    except ImportError:
        chain_socp = None
    if chain_socp is not None:
        chain_socp.warm()
    return ok
