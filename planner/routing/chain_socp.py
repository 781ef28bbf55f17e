"""A compiled interior-point solver for the corner SOCP of ``crossing.shortest_polyline``.

The problem family: corners x_0 .. x_{n-1} (mm), some fixed, the free ones each confined to
``A_j x <= b_j`` (h half-spaces; ``solve_chain`` centres and tightens them as asked), minimise
the polyline length

    minimise  sum_s t_s   subject to  ||x_{k+1} - x_k|| <= t_s,   A_j x_j <= b_j.

A fixed corner cuts the chain: each run of consecutive free corners between fixed ones (or the
chain's ends) is an independent problem, solved on its own (its own iterations and stopping
test). Per run, the standard conic form of CVXOPT's ``coneqp`` / ECOS,

    minimise c^T z  subject to  G z + s = h,  s in K = R+^(m h) x SOC(4)^nt,  z = (x, t),

by a primal-dual interior-point method: Nesterov-Todd scaling, Mehrotra predictor-corrector,
CVXOPT's infeasible start (least-squares primal and dual points shifted into the cone), so the
caller's starting corners are not used and may lie outside their regions. Newton system, in
CVXOPT's scaled form [0 G~^T; G~ -I] with G~ = W^-1 G (W^T W itself is never formed: its
condition number ~ 1 / mu^2 exhausts double precision at mu ~ 1e-8, long before the
tolerance): the slacks are eliminated, then each t_s (it couples only the two corners of its
segment) by a scalar Schur complement written in closed form, which leaves a symmetric
positive definite BLOCK-TRIDIAGONAL system in the corners with 3 x 3 blocks; block Cholesky
(block Thomas) factors it once per iteration in O(m) and solves it twice (predictor,
corrector), with iterative refinement on the scaled system once the gap is small. No dense
matrix of the whole problem exists. 10-18 iterations per run on the router's solves.

Stopping test, the tolerance ``crossing.SOLVER_TOL`` asks Clarabel for: Clarabel's residuals
``||G z + s - h||_inf <= tol max(1, ||h|| + ||z|| + ||s||)`` and ``||G^T y + c||_inf <= tol
max(1, 1 + ||z|| + ||y||)`` (inf-norms), and CVXOPT's gap ``s . y <= tol``, absolute or relative
to the objective. More than ``max_iter`` iterations, a cone point that leaves the interior, a
non-finite number or a pivot that is not positive → a failure status (the caller then uses
Clarabel).

Compiled by numba (``cache=True``, ``nogil=True``, no ``fastmath``: it would reassociate sums
and assume no NaN) in ``chain_socp_kernel``, imported lazily like
``planner.rules.legality_kernel``: the first call in a process loads the cached machine code
(~0.7 s at load; a compile of ~20 s once after an install or a change). The answers do not
depend on whether a process was warmed: the same machine code runs either way. Units: mm
throughout (no scaling inside).
"""
from __future__ import annotations

import numpy as np

from planner.model import jit

__all__ = ["FAILED_CHOLESKY", "FAILED_CONE", "MAX_ITER", "MAX_ITER_REACHED", "SOLVED",
           "kernel_available", "loaded", "solve_chain", "solve_polyline", "warm"]

#: Status codes of ``solve_chain`` (the worst over the runs).
SOLVED, MAX_ITER_REACHED, FAILED_CONE, FAILED_CHOLESKY = 0, 1, 2, 3
STATUS_NAMES = {SOLVED: "Solved", MAX_ITER_REACHED: "max iterations", FAILED_CONE: "cone exit",
                FAILED_CHOLESKY: "Newton system not positive definite"}
#: Iteration cap per run; measured on the router's solves: 10-18 iterations.
MAX_ITER = 60
#: Most rounds of iterative refinement per Newton solve.
REFINE = 8
#: Relative gap below which the Newton solves are refined.
REFINE_BELOW = 1e-3
#: Fraction of the largest step to the cone boundary taken (CVXOPT's and Clarabel's 0.99).
STEP = 0.99

_KERNEL = None
_POLYLINE = None  # the compiled ``_polyline`` (crossing.shortest_polyline's one call)
_PARTS: dict = {}  # the compiled pieces, for the tests of the Newton solve


def _load():
    """Load (from numba's cache) or compile the kernel (``planner.model.jit``); None when numba
    cannot be imported (crossing.py then uses Clarabel)."""
    from planner.routing import chain_socp_kernel as kern

    # error_model="numpy": a division by zero gives inf / NaN (caught by the finiteness test, a
    # failure status) instead of raising out of compiled code, and keeps loops branch-free.
    if not jit.compile_globals(vars(kern), kern.COMPILED, error_model="numpy"):
        return None
    _PARTS.update(g=kern._g, gt=kern._gt, factor=kern._factor, kkt=kern._kkt, run=kern._run)
    # One tiny call loads the cached machine code (or compiles it, once after an install), so
    # the cost lands here and not in the first real query.
    P = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 1.0, 0.0]])
    A1 = np.vstack([np.eye(3), -np.eye(3)])[None].copy()
    b1 = np.ones((1, 6))
    kern._solve(P, np.array([False, True, False]), A1, b1, np.zeros(3), 0.0, np.zeros((1, 3)),
                np.zeros(4, np.int64), MAX_ITER, 1e-10)
    kern._polyline(P, np.array([False, True, False]), A1, b1, 0.0, np.empty((3, 3)), np.empty(4),
                   MAX_ITER, 1e-10)
    return {"_POLYLINE": kern._polyline, "_KERNEL": kern._solve}


_K = jit.Kernel(globals(), _load)
#: ``kernel_available()``: can the compiled solver be used (numba importable; loads it now)?
_build, loaded, warm = _K.get, _K.loaded, _K.warm
kernel_available = warm


def solve_chain(P, free, HA, Hb, tol: float, max_iter: int = MAX_ITER, *, shift=None,
                tighten: float = 0.0):
    """The optimal free corners, or None when numba is unavailable.

    P (n, 3) float64 mm: the corners (only the fixed ones are read); free (n,) bool; HA (nf,
    h, 3), Hb (nf, h): the free corners' half-spaces in corner order; the solver respects
    ``HA[j] x <= Hb[j] - HA[j] . shift - tighten |HA[j] rows|`` (shift (3,) mm: P and X are
    the corners minus it, default 0; tighten mm, default 0); tol: the stopping tolerance.
    Returns (X (nf, 3), status, info) with status one of SOLVED, MAX_ITER_REACHED,
    FAILED_CONE, FAILED_CHOLESKY (the worst over the runs) and info int64 (4,): that status,
    the most iterations of one run, the total iterations, the number of runs.
    """
    kern = _KERNEL if _KERNEL is not None else _build()
    if kern is None:
        return None
    c = np.ascontiguousarray
    P = c(P, dtype=np.float64)
    free = c(free, dtype=np.bool_)
    HA = c(HA, dtype=np.float64)
    Hb = c(Hb, dtype=np.float64)
    X = np.zeros((HA.shape[0], 3))
    info = np.zeros(4, dtype=np.int64)
    sh = np.zeros(3) if shift is None else c(shift, dtype=np.float64)
    status = int(kern(P, free, HA, Hb, sh, float(tighten), X, info, int(max_iter), float(tol)))
    return X, status, info


def solve_polyline(P0, free, HA, Hb, tol: float, tighten: float, max_iter: int = MAX_ITER):
    """``solve_chain`` with the caller's arithmetic around it, in one compiled call, or None
    when numba is unavailable: P0 (n, 3) float64 mm the corners (NOT centred: the kernel
    centres them on their mean), free (n,) bool, HA (nf, h, 3), Hb (nf, h) the free corners'
    half-spaces (tightened by ``tighten`` mm for the solve only). Returns (out (n, 3) mm: P0
    with the free corners moved to the optimum, status, start length mm, length of out mm,
    the largest violation ``HA . out - Hb`` of the untightened half-spaces (mm times |row|;
    -inf when there are none), the corner index where it first occurs). Only ``status ==
    SOLVED`` makes out meaningful."""
    kern = _POLYLINE if _POLYLINE is not None else (_build() and _POLYLINE)
    if kern is None:
        return None
    c = np.ascontiguousarray  # no copy when the array is already right (the router's are)
    P0 = c(P0, dtype=np.float64)
    out = np.empty((len(P0), 3))
    fl = np.empty(4)
    status = int(kern(P0, c(free, dtype=np.bool_), c(HA, dtype=np.float64), c(Hb, dtype=np.float64),
                      float(tighten), out, fl, int(max_iter), float(tol)))
    f0, f1, f2, f3 = fl.tolist()  # (one conversion: the same floats as four float(fl[i]))
    return out, status, f0, f1, f2, int(f3)
