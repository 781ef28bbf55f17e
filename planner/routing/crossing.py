"""Shortest polyline through fixed corners and free corners confined to convex polytopes.

For a chosen corner sequence x_0 .. x_n, some corners fixed (start, exit/entry points, goal),
others free (crossing points that must lie in the intersection of two workspaces, each box
shrunk by an inset), the shortest polyline is the second-order cone program

    minimise    sum_k t_k
    subject to  || x_{k+1} - x_k || <= t_k        (one 4-dimensional cone per segment)
                A_k x_k <= b_k                      (free corner k: 6 half-spaces per box)

solved by the compiled primal-dual interior point of ``chain_socp`` (numba; Nesterov-Todd
scaling, Mehrotra predictor-corrector, a block-tridiagonal Newton system in the corners: each
run of free corners between fixed ones is its own problem, 10-20 iterations) or, when numba is
missing or that kernel gives up, by Clarabel (interior point, sparse CSC data; cones
``NonnegativeConeT`` for the half-spaces first, then one ``SecondOrderConeT(4)`` per segment
that has a free end) — the status then says so. Both stop at ``SOLVER_TOL``; their optima
agree to ~1e-11 relative (tests/routing/test_chain_socp.py). Clarabel stays the independent
reference of the tests (``solver="clarabel"``). This is the convex step of "Fast path planning
through large collections of safe boxes" (Marcucci et al.) and of Drake's graph of convex sets,
for a fixed box sequence.

If the solver fails or returns something not better than the starting corners (the graph's
representative points, feasible by construction), the starting corners are returned and the
result says so — a route is never made longer or infeasible by this step.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from planner.routing import chain_socp

__all__ = ["PolylineResult", "box_halfspaces", "shortest_polyline", "shortest_polyline_and_start"]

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


_ZEROS: dict = {}


def _zero_csc(n: int) -> sp.csc_matrix:
    """The (n, n) zero matrix (the objective has no quadratic part), built once per size: the
    solver only reads it, and scipy's constructor costs as much as a small solve's set-up."""
    hit = _ZEROS.get(n)
    if hit is None:
        hit = sp.csc_matrix((np.zeros(0), np.zeros(0, dtype=np.int32),
                             np.zeros(n + 1, dtype=np.int32)), shape=(n, n), copy=False)
        _ZEROS[n] = hit
    return hit


_CONES: dict = {}
_SETTINGS: dict = {}


def _cones(clarabel, n_half: int, nt: int) -> list:
    """Clarabel's cone list (half-spaces, then one 4-D second-order cone per segment), built
    once per (n_half, nt): the solver only reads it."""
    hit = _CONES.get((n_half, nt))
    if hit is None:
        hit = ([clarabel.NonnegativeConeT(n_half)] if n_half else []) + \
            [clarabel.SecondOrderConeT(4)] * nt
        _CONES[(n_half, nt)] = hit
    return hit


def _settings(clarabel, max_iter: int):
    """Clarabel's settings, built once per ``max_iter`` (the solver copies what it reads)."""
    hit = _SETTINGS.get(max_iter)
    if hit is None:
        hit = clarabel.DefaultSettings()
        hit.verbose = False
        hit.max_iter = max_iter
        hit.tol_feas = SOLVER_TOL
        hit.tol_gap_abs = SOLVER_TOL
        hit.tol_gap_rel = SOLVER_TOL
        # No iterative refinement of the KKT solves: ~15 % of the solve on these small, well
        # scaled problems, and the optima moved by < 1.1e-11 relative on 121 router solves
        # (peer problems 8-256 boxes, random oriented sets), same statuses; the tolerances
        # still decide.
        hit.iterative_refinement_enable = False
        _SETTINGS[max_iter] = hit
    return hit


def _stacked(halfspaces, fk: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The free corners' half-spaces as (nf, h, 3), (nf, h) arrays. ``halfspaces`` is either
    that pair already (the router's form) or one ``(A, b)`` per corner; corners with fewer
    rows are padded with ``0 x <= 1`` (always true, dropped from the sparse matrix)."""
    if isinstance(halfspaces, tuple) and len(halfspaces) == 2 and np.ndim(halfspaces[0]) == 3:
        HA = np.asarray(halfspaces[0], dtype=float)
        Hb = np.asarray(halfspaces[1], dtype=float)
        if HA.shape[0] != len(fk) or HA.shape[2] != 3 or Hb.shape != HA.shape[:2]:
            raise ValueError(f"stacked half-spaces must be ({len(fk)}, h, 3) and ({len(fk)}, h), "
                             f"got {HA.shape} and {Hb.shape}")
        return HA, Hb
    As = [np.asarray(halfspaces[k][0], dtype=float).reshape(-1, 3) for k in fk]
    bs = [np.asarray(halfspaces[k][1], dtype=float).reshape(-1) for k in fk]
    h = max(len(a) for a in As)
    HA = np.zeros((len(fk), h, 3))
    Hb = np.ones((len(fk), h))
    for j, (a, bb) in enumerate(zip(As, bs)):
        HA[j, :len(a)] = a
        Hb[j, :len(a)] = bb
    return HA, Hb


def _length(p: np.ndarray) -> float:
    if len(p) < 2:
        return 0.0
    d = p[1:] - p[:-1]
    return float(np.sqrt(np.einsum("ij,ij->i", d, d)).sum())  # (einsum: a third of norm's cost)


def _clarabel_corners(P, free, fk, HA, bt, max_iter: int):
    """The free corners' optimum by Clarabel, (nf, 3) and its status; (None, why) when it
    fails. P (n, 3) centred mm, HA (nf, h, 3), bt (nf, h) the tightened half-spaces."""
    try:
        import clarabel
    except ImportError:  # pragma: no cover - clarabel is a dependency
        return None, "fallback: clarabel not installed"
    n = len(P)
    nf = len(fk)
    h = HA.shape[1]
    nx_ = 3 * nf
    segs = np.flatnonzero(free[:-1] | free[1:])
    nt = len(segs)
    nvar = nx_ + nt

    # The constraint matrix straight in CSC form: its pattern is known in closed form. Rows:
    # the half-spaces of each free corner (h per corner), then per segment s the four rows of
    # b - A z = (t_s, x_{k+1} - x_k) for its cone. Column 3j + c (free corner j = corner k,
    # coordinate c) holds, in row order: its h half-space coefficients, +-1 in the cone of the
    # segment ending at k (if any) and in the cone of the segment starting at k (if any);
    # column t_s holds -1 in its cone's first row. Exact zeros (padding rows) are left out, so
    # the matrix is the one the dense construction gave (same pattern, same answers).
    n_half = nf * h
    seg_of = -np.ones(n, dtype=np.int64)  # segment index starting at corner k
    seg_of[segs] = np.arange(nt)
    b = np.empty(n_half + 4 * nt)
    b[:n_half] = bt.reshape(-1)
    nxt, cur = free[segs + 1], free[segs]
    b[n_half:] = 0.0
    bc = b[n_half:].reshape(nt, 4)
    bc[:, 1:] = np.where(nxt[:, None], 0.0, P[segs + 1]) - np.where(cur[:, None], 0.0, P[segs])
    # Per free corner and coordinate: h + 2 candidate entries (rows, values, present?).
    prev_seg = np.where(fk > 0, seg_of[np.maximum(fk - 1, 0)], -1)
    next_seg = np.where(fk < n - 1, seg_of[np.minimum(fk, n - 1)], -1)
    cand_r = np.empty((nf, 3, h + 2), dtype=np.int32)
    cand_v = np.empty((nf, 3, h + 2))
    cand_r[:, :, :h] = (h * np.arange(nf, dtype=np.int32))[:, None, None] + \
        np.arange(h, dtype=np.int32)[None, None, :]
    cand_v[:, :, :h] = np.swapaxes(HA, 1, 2)
    xyz = np.arange(1, 4, dtype=np.int32)[None, :]
    cand_r[:, :, h] = n_half + 4 * prev_seg[:, None] + xyz
    cand_v[:, :, h] = -1.0
    cand_r[:, :, h + 1] = n_half + 4 * next_seg[:, None] + xyz
    cand_v[:, :, h + 1] = 1.0
    keep = cand_v != 0.0
    keep[:, :, h] &= (prev_seg >= 0)[:, None]
    keep[:, :, h + 1] &= (next_seg >= 0)[:, None]
    counts = keep.sum(axis=2).reshape(-1)
    ptr = np.zeros(nvar + 1, dtype=np.int32)
    np.cumsum(counts, out=ptr[1:nx_ + 1])
    ptr[nx_ + 1:] = ptr[nx_] + np.arange(1, nt + 1, dtype=np.int32)
    rows = np.concatenate([cand_r[keep], (n_half + 4 * np.arange(nt)).astype(np.int32)])
    vals = np.concatenate([cand_v[keep], -np.ones(nt)])
    A = sp.csc_matrix((vals, rows, ptr), shape=(n_half + 4 * nt, nvar), copy=False)
    q = np.concatenate([np.zeros(nx_), np.ones(nt)])
    Pm = _zero_csc(nvar)
    cones = _cones(clarabel, n_half, nt)
    settings = _settings(clarabel, max_iter)
    try:
        sol = clarabel.DefaultSolver(Pm, q, A, b, cones, settings).solve()
    except Exception as exc:  # noqa: BLE001 - a solver crash must not lose the (feasible) graph route
        return None, f"fallback: solver error {exc}"
    status = str(sol.status)
    if status not in ("Solved", "AlmostSolved"):
        return None, f"fallback: solver status {status}"
    return np.asarray(sol.x, dtype=float)[:nx_].reshape(-1, 3), status


def shortest_polyline(points, free, halfspaces, *, max_iter: int = 100,
                      start_feasible: bool = True, solver: str = "auto") -> PolylineResult:
    """Move the free corners of a polyline so that it is as short as possible.

    Parameters
    ----------
    points : (n, 3) float, mm
        Starting corners: fixed corners where they must be, free corners at feasible points.
    free : (n,) bool
        Which corners may move.
    halfspaces : sequence of n items, or a pair of arrays
        For a free corner, ``(A (h, 3), b (h,))`` with ``A x <= b`` its region (stack the
        half-spaces of every box it must lie in); ignored for fixed corners. Or, for the free
        corners only, in order: ``(A (nf, h, 3), b (nf, h))``.
    start_feasible : bool
        True: the starting free corners are feasible, and a solver result longer than them is
        refused (they are returned instead). False (the router's local repair, whose starting
        corners may be a hair outside a changed region): the solver's optimum is returned
        whenever it is feasible; nothing is compared with the start.
    solver : "auto", "compiled" or "clarabel"
        "auto": the compiled interior point (``chain_socp``) when numba is importable, Clarabel
        when it is not or when the kernel gives up (the status then says so). "compiled" /
        "clarabel": that one only (tests, benchmarks). ``max_iter`` is Clarabel's cap.

    Returns
    -------
    PolylineResult
    """
    if solver == "auto" and type(halfspaces) is tuple:
        got = _compiled_fast(points, free, halfspaces, start_feasible)
        if got is not None:
            return got[0]
    P0 = np.asarray(points, dtype=float).reshape(-1, 3)
    free = np.asarray(free, dtype=bool).reshape(-1)
    n = len(P0)
    if free.shape != (n,):
        raise ValueError(f"free must have shape ({n},), got {free.shape}")
    if not free.any() or n < 2:
        return PolylineResult(P0.copy(), _length(P0), False, "no free corner")
    if solver not in ("auto", "compiled", "clarabel"):
        raise ValueError(f"solver must be 'auto', 'compiled' or 'clarabel', got {solver!r}")
    fk = np.flatnonzero(free)
    HA, Hb = _stacked(halfspaces, fk)
    status = ""
    if solver != "clarabel":
        # One compiled call: the centring, the solve (half-spaces tightened by TIGHTEN_MM), the
        # corners put back, the lengths and the feasibility check against the UNtightened
        # half-spaces; the same decisions as the Clarabel branch below.
        got = chain_socp.solve_polyline(P0, free, HA, Hb, SOLVER_TOL, TIGHTEN_MM)
        if got is not None and got[1] == chain_socp.SOLVED:
            out, _, start_len, length, worst, k = got
            if not worst > 0.0:
                return _judged(P0, out, length, start_len, len(fk), start_feasible, "Solved")
            if solver == "compiled":
                return PolylineResult(P0.copy(), start_len, False,
                                      f"fallback: solver point {k} infeasible (Solved)")
            # A corner outside its region (never seen): Clarabel answers, and says so.
            status = f" (compiled solver: point {k} infeasible; Clarabel used)"
        else:
            why = "numba not available" if got is None else chain_socp.STATUS_NAMES[got[1]]
            if solver == "compiled":
                return PolylineResult(P0.copy(), _length(P0), False,
                                      f"fallback: compiled solver {why}")
            # The kernel gave up (or numba is missing): Clarabel answers, and says so.
            status = f" (compiled solver: {why}; Clarabel used)"
    start_len = _length(P0)
    shift = P0.mean(axis=0)  # centre the data: better conditioned for the solver
    P = P0 - shift
    # The half-spaces, centred, are tightened by TIGHTEN_MM of distance (rows of A need not be
    # unit normals): Hb - HA . shift - TIGHTEN_MM |A row|.
    bt = Hb - HA @ shift - TIGHTEN_MM * np.sqrt(np.einsum("fhc,fhc->fh", HA, HA))
    x, st = _clarabel_corners(P, free, fk, HA, bt, max_iter)
    if x is None:
        return PolylineResult(P0.copy(), start_len, False, st + status)
    status = st + status
    out = P0.copy()  # the fixed corners exactly as given (not shifted and back)
    out[free] = x + shift
    # The solver saw every half-space tightened by TIGHTEN_MM, so its noise (~1e-10 mm)
    # cannot take a corner out of the true region. A solved corner is never moved back
    # towards its starting point (that pull-back once undid the whole optimisation when
    # the starting points lay on the faces); a corner still outside is a solver failure.
    viol = np.einsum("fhc,fc->fh", HA, out[fk]) - Hb
    if viol.size and viol.max() > 0.0:
        k = int(fk[int(np.argmax(viol.max(axis=1)))])
        return PolylineResult(P0.copy(), start_len, False,
                              f"fallback: solver point {k} infeasible ({status})")
    return _judged(P0, out, _length(out), start_len, len(fk), start_feasible, status)


def _compiled_fast(P0, free, halfspaces, start_feasible: bool):
    """``shortest_polyline(P0, free, (HA, Hb))`` with ``solver="auto"`` when the arguments are
    already the router's arrays (P0 (n, 3) float64, n >= 2, free (n,) bool, HA (nf, h, 3), Hb
    (nf, h) float64, nf = free corners >= 1) and the compiled solver answers with a feasible
    optimum: (the same result, the length of P0 mm as the kernel sums it), without the
    general path's conversions and checks (~15 us a solve, several solves a query). None
    otherwise: the general path then decides everything (it solves again; the kernel is
    deterministic, so the answer is the one it would give)."""
    if len(halfspaces) != 2:
        return None
    HA, Hb = halfspaces
    f64 = _F64
    if not (type(P0) is np.ndarray and type(free) is np.ndarray and type(HA) is np.ndarray
            and type(Hb) is np.ndarray and P0.dtype == f64 and free.dtype == _BOOL
            and HA.dtype == f64 and Hb.dtype == f64 and P0.ndim == 2 and HA.ndim == 3
            and Hb.ndim == 2):
        return None
    n = P0.shape[0]
    nf = HA.shape[0]
    if (n < 2 or P0.shape[1] != 3 or free.shape != (n,) or HA.shape[2] != 3
            or Hb.shape != HA.shape[:2] or nf < 1 or int(np.count_nonzero(free)) != nf):
        return None
    got = chain_socp.solve_polyline(P0, free, HA, Hb, SOLVER_TOL, TIGHTEN_MM)
    if got is None or got[1] != chain_socp.SOLVED or got[4] > 0.0:
        return None
    out, _, start_len, length, _, _ = got
    return _judged(P0, out, length, start_len, nf, start_feasible, "Solved"), start_len


def shortest_polyline_and_start(points, free, halfspaces) -> tuple[PolylineResult, float | None]:
    """``shortest_polyline(points, free, halfspaces)`` (solver "auto", feasible start) and,
    when the compiled solver answered through the router's fast path, the length mm of
    ``points`` it summed (as ``np.linalg.norm(np.diff(points, axis=0), axis=1).sum()`` does
    up to 129 corners: the same float, tests/routing/test_chain_socp.py); else None."""
    if type(halfspaces) is tuple:
        got = _compiled_fast(points, free, halfspaces, True)
        if got is not None:
            return got
    return shortest_polyline(points, free, halfspaces), None


_F64 = np.dtype(np.float64)
_BOOL = np.dtype(np.bool_)


def _judged(P0, out, length: float, start_len: float, nf: int, start_feasible: bool,
            status: str) -> PolylineResult:
    """The result for a feasible optimum ``out`` (n, 3) mm of length mm: with
    ``start_feasible``, one longer than the starting corners P0 (start_len mm) is refused."""
    if start_feasible and length > start_len:
        if length <= start_len * (1.0 + 1e-7) + 4.0 * TIGHTEN_MM * nf:
            # A hair above (interior point, the tightened faces): the start was already optimal.
            return PolylineResult(P0.copy(), start_len, True, f"{status} (starting corners optimal)")
        return PolylineResult(P0.copy(), start_len, False,
                              f"fallback: solver result not shorter ({status})")
    return _result(out, length, True, status)


_new = object.__new__


def _result(points: np.ndarray, length: float, refined: bool, status: str) -> PolylineResult:
    """``PolylineResult(points, length, refined, status)`` without the frozen dataclass's
    ``__init__`` (one ``object.__setattr__`` per field, as ``route.make_move`` explains): the
    same instance, made on every solve's usual path."""
    r = _new(PolylineResult)
    r.__dict__.update(points=points, length=length, refined=refined, status=status)
    return r
