"""Layer 4, routing: the route graph, crossing points, realisation and rounding, the route data,
the TCP route planner, and MOVES programs from routes. Uses ``graphs/`` for the graph search."""
from __future__ import annotations

__all__ = ["warm"]


def warm() -> bool:
    """Load (or compile, once after an install) every compiled kernel a route query uses: the
    search (``fastsearch``), the graph build (``model.pairs_kernel``, ``build_kernel``), the
    emitted route's poses and moves (``emit_kernel``), the legality re-check of emitted moves
    (``rules.legality_kernel``), the corner solver (``chain_socp``, which loads on the first
    solve anyway) and the local repair's candidate tests (``repair_kernel``, loaded on the
    first repair anyway), the alternatives' lower bounds and path lengths (``bound_kernel``).
    For long-running processes (benchmarks, batch workers) that answer
    many queries: the build, search, emit and legality kernels are otherwise loaded only by a
    call large enough to pay numba's
    start-up, so small queries would run the interpreted or numpy versions (same answers,
    slower). Also imports what the local repair needs (scipy.optimize). True if all
    the kernels loaded."""
    import scipy.optimize  # noqa: F401 - the repair's dual test (nnls): ~0.2 s to import once

    from planner.model import pairs_kernel
    from planner.routing import (bound_kernel, build_kernel, chain_socp, emit_kernel, fastsearch,
                                 repair_kernel)
    from planner.rules import legality_kernel

    ok = fastsearch.warm()
    ok = emit_kernel.warm() and ok
    ok = legality_kernel.warm() and ok
    ok = repair_kernel.warm() and ok
    ok = bound_kernel.warm() and ok  # the alternatives' lower bounds and path lengths
    # The graph build's geometry (a fresh set's intersecting pairs, crossing points, memberships).
    ok = pairs_kernel.warm() and build_kernel.warm() and ok
    return chain_socp.warm() and ok
