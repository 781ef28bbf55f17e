"""The corner solve (``crossing.shortest_polyline``): compiled interior point vs Clarabel.

The solves are the router's own: every ``shortest_polyline`` call that ``plan_route`` makes on
the peer problems (``benchmarks.peer_problems``, 16 / 64 / 256 boxes, k = 3) is recorded with
its arguments, then replayed through ``solver="compiled"`` (``chain_socp``, numba, loaded
first by ``warm()`` as a long-running process would) and ``solver="clarabel"`` (the baseline:
the same SOCP built as sparse CSC data for Clarabel), interleaved, best of R rounds, in the
same process. Keys: ``corner_solve_us`` / ``corner_solve_clarabel_us`` (mean per solve, the
whole ``shortest_polyline`` call), their ratio, the kernel's iterations (median, max over the
runs of free corners), the largest relative length difference between the two, and how many
solves the compiled path handed over to Clarabel (``corner_solve_fallbacks``).
"""
from __future__ import annotations

import statistics

import numpy as np

from planner.routing import chain_socp, crossing
from planner.routing import router as routing

from . import peer_problems as pp
from .harness import best_time


def record(sizes=(16, 64, 256), seeds=(0, 1), k: int = 3) -> list:
    """(points, free, halfspaces, kwargs) of every corner solve plan_route makes."""
    calls = []
    orig = routing.shortest_polyline

    def keep(points, free, halfspaces, kw):
        hs = halfspaces
        if isinstance(hs, tuple) and len(hs) == 2 and np.ndim(hs[0]) == 3:
            hs = (np.array(hs[0]), np.array(hs[1]))
        calls.append((np.array(points, float), np.array(free, bool), hs, dict(kw)))

    def rec(points, free, halfspaces, **kw):
        keep(points, free, halfspaces, kw)
        return orig(points, free, halfspaces, **kw)

    orig_start = routing.shortest_polyline_and_start

    def rec_start(points, free, halfspaces):
        # The first solve of each path comes through this entry point (session 6): the same
        # solve, which also hands back the start length it summed.
        keep(points, free, halfspaces, {})
        return orig_start(points, free, halfspaces)

    opts = routing.RouteOptions(k=k, max_workspaces=None, orientation="keep")
    routing.shortest_polyline = rec
    routing.shortest_polyline_and_start = rec_start
    try:
        for n in sizes:
            for s in seeds:
                p = pp.make_problem(n, s)
                routing.plan_route(p.wset, p.pose(p.start), p.pose(p.goal), opts)
    finally:
        routing.shortest_polyline = orig
        routing.shortest_polyline_and_start = orig_start
    return calls


def run(quick: bool) -> dict:
    chain_socp.warm()
    calls = record(seeds=(0,) if quick else (0, 1, 2))
    rounds = 3 if quick else 5

    def replay(solver):
        return [crossing.shortest_polyline(P, f, hs, solver=solver, **kw) for P, f, hs, kw in calls]

    t_c, t_k = float("inf"), float("inf")
    for _ in range(rounds):  # interleaved: the shared machine's load hits both alike
        t_k = min(t_k, best_time(lambda: replay("compiled"), repeat=1))
        t_c = min(t_c, best_time(lambda: replay("clarabel"), repeat=1))
    got, ref = replay("auto"), replay("clarabel")
    rel = max(abs(a.length - b.length) / b.length for a, b in zip(got, ref))
    its = []
    for P, f, hs, kw in calls:
        fk = np.flatnonzero(f)
        HA, Hb = crossing._stacked(hs, fk)
        shift = P.mean(axis=0)
        its.append(int(chain_socp.solve_chain(P - shift, f, HA, Hb, crossing.SOLVER_TOL, shift=shift,
                                              tighten=crossing.TIGHTEN_MM)[2][1]))
    n = len(calls)
    return {
        "corner_solve_count": n,
        "corner_solve_us": round(t_k / n * 1e6, 1),
        "corner_solve_clarabel_us": round(t_c / n * 1e6, 1),
        "corner_solve_ratio": round(t_k / t_c, 3),
        "corner_solve_iterations_median": statistics.median(its),
        "corner_solve_iterations_max": max(its),
        "corner_solve_max_rel_length_diff": float(f"{rel:.2e}"),
        "corner_solve_fallbacks": sum("Clarabel used" in r.status for r in got),
    }
