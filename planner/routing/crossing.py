"""Shortest polyline through fixed corners and free corners confined to convex polytopes.

For a chosen corner sequence x_0 .. x_n, some corners fixed (start, exit/entry points, goal),
others free (crossing points that must lie in the intersection of two workspaces, each box
shrunk by an inset), the shortest polyline is the second-order cone program

    minimise    sum_k t_k
    subject to  || x_{k+1} - x_k || <= t_k        (one 4-dimensional cone per segment)
                A_k x_k <= b_k                      (free corner k: 6 half-spaces per box)

solved with Clarabel (interior point, sparse CSC data; cones ``NonnegativeConeT`` for the
half-spaces first, then one ``SecondOrderConeT(4)`` per segment that has a free end). These are
tiny problems — a few dozen variables — and solve in about a millisecond; interior point needs
no warm start. This is the convex step of "Fast path planning through large collections of
safe boxes" (Marcucci et al.) and of Drake's graph of convex sets, for a fixed box sequence.

If the solver fails or returns something not better than the starting corners (the graph's
representative points, feasible by construction), the starting corners are returned and the
result says so — a route is never made longer or infeasible by this step.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

__all__ = ["box_halfspaces", "shortest_polyline", "PolylineResult"]

#: How far (mm) the solver's half-spaces are moved inwards: far above Clarabel's feasibility
#: noise (~1e-10 mm at ``tol_feas = 1e-10``), far below the router's inset (0.01 mm) and the
#: program's resolution (0.001 mm), so the optimum it costs is below anything that is written.
TIGHTEN_MM = 1e-6
#: Clarabel's feasibility and gap tolerances.
SOLVER_TOL = 1e-10


def box_halfspaces(o, R, d, inset: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The box ``{o + R u : inset <= u <= d - inset}`` as ``A x <= b``.

    o (3,), R (3, 3) columns = local axes, d (3,) mm, inset mm. Returns A (6, 3), b (6,).
    """
    o, R, d = (np.asarray(x, dtype=float) for x in (o, R, d))
    Rt = R.T
    c = Rt @ o
    A = np.vstack([Rt, -Rt])
    b = np.concatenate([d - inset + c, -(inset + c)])
    return A, b


@dataclass(frozen=True)
class PolylineResult:
    """points (n, 3) mm; length mm; refined: the solver's optimum was used; status: the
    solver's status, or why the starting corners were kept."""

    points: np.ndarray
    length: float
    refined: bool
    status: str


def _csc(A: np.ndarray) -> sp.csc_matrix:
    """Dense (r, c) -> CSC straight from its non-zeros, column by column (scipy's dense
    constructor goes through COO and costs several times more on these small matrices)."""
    c, r = np.nonzero(A.T)
    ptr = np.searchsorted(c, np.arange(A.shape[1] + 1)).astype(np.int32)
    return sp.csc_matrix((A.T[c, r], r.astype(np.int32), ptr), shape=A.shape, copy=False)


def _length(p: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0


def shortest_polyline(points, free, halfspaces, *, max_iter: int = 100,
                      start_feasible: bool = True) -> PolylineResult:
    """Move the free corners of a polyline so that it is as short as possible.

    Parameters
    ----------
    points : (n, 3) float, mm
        Starting corners: fixed corners where they must be, free corners at feasible points.
    free : (n,) bool
        Which corners may move.
    halfspaces : sequence of n items
        For a free corner, ``(A (h, 3), b (h,))`` with ``A x <= b`` its region (stack the
        half-spaces of every box it must lie in); ignored for fixed corners.
    start_feasible : bool
        True: the starting free corners are feasible, and a solver result longer than them is
        refused (they are returned instead). False (the router's local repair, whose starting
        corners may be a hair outside a changed region): the solver's optimum is returned
        whenever it is feasible; nothing is compared with the start.

    Returns
    -------
    PolylineResult
    """
    P0 = np.asarray(points, dtype=float).reshape(-1, 3)
    free = np.asarray(free, dtype=bool).reshape(-1)
    n = len(P0)
    if free.shape != (n,):
        raise ValueError(f"free must have shape ({n},), got {free.shape}")
    start_len = _length(P0)
    if not free.any() or n < 2:
        return PolylineResult(P0.copy(), start_len, False, "no free corner")
    try:
        import clarabel
    except ImportError:  # pragma: no cover - clarabel is a dependency
        return PolylineResult(P0.copy(), start_len, False, "fallback: clarabel not installed")

    shift = P0.mean(axis=0)  # centre the data: better conditioned for the solver
    P = P0 - shift
    var = -np.ones(n, dtype=int)
    var[free] = np.arange(int(free.sum()))
    nx_ = 3 * int(free.sum())
    segs = [k for k in range(n - 1) if free[k] or free[k + 1]]
    nt = len(segs)
    nvar = nx_ + nt

    # The constraint matrix, dense then CSC in one C call (a few hundred rows: cheaper than
    # assembling COO triplets in Python). Rows: the half-spaces of each free corner, then per
    # segment s = b - A z = (t, x_{k+1} - x_k) for its second-order cone.
    fk = np.flatnonzero(free)
    As = [np.asarray(halfspaces[k][0], dtype=float) for k in fk]
    bs = [np.asarray(halfspaces[k][1], dtype=float) for k in fk]
    h_rows = [len(Ak) for Ak in As]
    n_half = int(sum(h_rows))
    r = n_half + 4 * nt
    A = np.zeros((r, nvar))
    b = np.zeros(r)
    row = 0
    for j, (Ak, bk) in enumerate(zip(As, bs)):
        h = len(Ak)
        A[row:row + h, 3 * j:3 * j + 3] = Ak
        # Tightened by TIGHTEN_MM of distance (rows of A need not be unit normals).
        b[row:row + h] = bk - Ak @ shift - TIGHTEN_MM * np.linalg.norm(Ak, axis=1)
        row += h
    eye = np.eye(3)
    for i, k in enumerate(segs):
        A[row, nx_ + i] = -1.0
        const = np.zeros(3)
        if free[k + 1]:
            A[row + 1:row + 4, 3 * var[k + 1]:3 * var[k + 1] + 3] = -eye
        else:
            const += P[k + 1]
        if free[k]:
            A[row + 1:row + 4, 3 * var[k]:3 * var[k] + 3] += eye
        else:
            const -= P[k]
        b[row + 1:row + 4] = const
        row += 4
    A = _csc(A)
    q = np.concatenate([np.zeros(nx_), np.ones(nt)])
    Pm = sp.csc_matrix((np.zeros(0), np.zeros(0, dtype=np.int32), np.zeros(nvar + 1, dtype=np.int32)),
                       shape=(nvar, nvar), copy=False)
    cones = ([clarabel.NonnegativeConeT(n_half)] if n_half else []) + \
        [clarabel.SecondOrderConeT(4) for _ in segs]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.max_iter = max_iter
    settings.tol_feas = SOLVER_TOL
    settings.tol_gap_abs = SOLVER_TOL
    settings.tol_gap_rel = SOLVER_TOL
    try:
        sol = clarabel.DefaultSolver(Pm, q, A, b, cones, settings).solve()
    except Exception as exc:  # a solver crash must not lose the (feasible) graph route
        return PolylineResult(P0.copy(), start_len, False, f"fallback: solver error {exc}")
    status = str(sol.status)
    if status not in ("Solved", "AlmostSolved"):
        return PolylineResult(P0.copy(), start_len, False, f"fallback: solver status {status}")
    x = np.asarray(sol.x, dtype=float)[:nx_].reshape(-1, 3)
    out = P.copy()
    out[free] = x
    out += shift
    for k in np.flatnonzero(free):
        # The solver saw every half-space tightened by TIGHTEN_MM, so its noise (~1e-10 mm)
        # cannot take a corner out of the true region. A solved corner is never moved back
        # towards its starting point (that pull-back once undid the whole optimisation when the
        # starting points lay on the faces); a corner still outside is a solver failure.
        Ak, bk = np.asarray(halfspaces[k][0], dtype=float), np.asarray(halfspaces[k][1], dtype=float)
        if np.max(Ak @ out[k] - bk) > 0.0:
            return PolylineResult(P0.copy(), start_len, False,
                                  f"fallback: solver point {k} infeasible ({status})")
    length = _length(out)
    if start_feasible and length > start_len:
        if length <= start_len * (1.0 + 1e-7) + 4.0 * TIGHTEN_MM * int(free.sum()):
            # A hair above (interior point, the tightened faces): the start was already optimal.
            return PolylineResult(P0.copy(), start_len, True, f"{status} (starting corners optimal)")
        return PolylineResult(P0.copy(), start_len, False,
                              f"fallback: solver result not shorter ({status})")
    return PolylineResult(out, length, True, status)
