"""The collision check's inner loops compiled by numba: the projection bound
(``collision._separation``: one call per round of the branch and bound instead of ~40 numpy
calls and a (rows, 4, vertices) temporary per part), and the elementwise parts of placing new
points (``_Path._place``: each part's distance bound from every joint axis, the ball bounds) and
of the pieces' motion bounds (``_Path.delta``: per part and joint, before the pair's own
refinements, which stay in numpy with their einsums). Each is the numpy reference's operations
in the same order, without FMA contraction (numba's default), so the results are the same to
the bit wherever numpy's own sums are the plain left-to-right ones (as here).

The projection bound: the same operations, in the same order, as the numpy reference
(``collision._separation`` with ``_support_local``): per (point, pair) row the centre-to-centre
direction and the second part's three axes (pointing from the first part towards it), each
turned into both parts' frames (``R^T u``, summed j = 0, 1, 2 as numpy's einsum does), the
offsets ``u . t``, the supports (a mesh: the largest or smallest ``u . x`` over its hull's
vertices, each dot product the chain ``fma(u2, x2, fma(u1, x1, fma(u0, x0, 0)))`` in which
OpenBLAS's FMA kernels accumulate a product of inner dimension 3; a box ``|u| . h`` in
OpenBLAS's gemv order; the round shapes by their closed forms) and the widest gap. On this
machine (OpenBLAS, Haswell kernels) the two paths are bit-identical (0 differences in 44,444
rows recorded from the example routes, and, with all three loops, in the verdicts and figures of
168 whole leg checks on five cells); a BLAS that orders a dot product otherwise would make them
differ by rounding (~1e-13 mm), as the compiled and the numpy forward kinematics do, and
tests/robot/test_collision_kernel.py allows 1e-9 mm.

Loaded like ``ik_kernel``, by the shared loader ``planner.model.jit`` (numba imported lazily,
``cache=True``: compiled once after an install, then loaded in well under a second), and the
collision check uses it only in a process that loaded the compiled IK (``ik_kernel.loaded()``:
a long-running one, which has paid for numba's import already), so that a one-off command does
not; ``planner.robot.warm()`` loads both. No fastmath (it would allow reassociation: other
sums, other bounds).

Units: mm. The projection bound's inputs: centres ``c`` (m, nparts, 3), placements ``R`` (m, nparts, 3, 3) and ``t``
(m, nparts, 3), rows ``I`` (points) and ``K`` (pairs) (N,), the pairs' parts ``pa``, ``pb``, and
the parts packed by ``collision._packed_parts``: ``kind`` (nparts,), ``size`` (nparts, 3), hull
vertices ``V`` (nparts, maxv, 3) and counts ``nv`` (nparts,). Output (N,) mm.
"""
from __future__ import annotations

import math

import numpy as np

from planner.model import jit

__all__ = ["BOX", "CAPSULE", "CYLINDER", "MESH", "SPHERE", "axis_distance", "get", "loaded", "motion", "separation",
           "warm"]

#: mm of travel per unit of a prismatic joint's q (collision._PRISMATIC_MM)
_PRISMATIC_MM = 1000.0
#: part kinds of the packed arrays
MESH, BOX, SPHERE, CYLINDER, CAPSULE = 0, 1, 2, 3, 4

_KERNEL = None
#: numba's fused multiply-add (an LLVM intrinsic), set by ``_load`` before the loops compile
_fma = None


def _side(p, Rp, tp, U, ul, base, S, sgn, kind, size, V, nv):  # pragma: no cover - compiled
    # the directions U (4, 3) in part p's frame (R^T u), the offsets u . t, and the support
    # along sgn * u without the offset, each sum in the numpy reference's order
    for d in range(4):
        for i in range(3):
            ul[d, i] = (Rp[0, i] * U[d, 0] + Rp[1, i] * U[d, 1]) + Rp[2, i] * U[d, 2]
        base[d] = (U[d, 0] * tp[0] + U[d, 1] * tp[1]) + U[d, 2] * tp[2]
        k = kind[p]
        if k == MESH:  # a mesh: over its hull's vertices, the dot products as BLAS does them
            n = nv[p]
            if sgn > 0:
                hi = -np.inf
                for v in range(n):
                    x = _fma(ul[d, 2], V[p, v, 2], _fma(ul[d, 1], V[p, v, 1], _fma(ul[d, 0], V[p, v, 0], 0.0)))
                    if x > hi:
                        hi = x
                S[d] = hi
            else:
                lo = np.inf
                for v in range(n):
                    x = _fma(ul[d, 2], V[p, v, 2], _fma(ul[d, 1], V[p, v, 1], _fma(ul[d, 0], V[p, v, 0], 0.0)))
                    if x < lo:
                        lo = x
                S[d] = -lo
        elif k == BOX:  # a box: |u| . half sizes, in BLAS's (gemv) order
            S[d] = _fma(abs(ul[d, 2]), size[p, 2],
                       _fma(abs(ul[d, 0]), size[p, 0], abs(ul[d, 1]) * size[p, 1]))
        elif k == SPHERE:  # a sphere
            S[d] = size[p, 0]
        elif k == CYLINDER:  # a cylinder: radius, half length
            S[d] = size[p, 0] * math.hypot(ul[d, 0], ul[d, 1]) + size[p, 1] * abs(ul[d, 2])
        else:  # a capsule
            S[d] = size[p, 0] + size[p, 1] * abs(ul[d, 2])

def _separation(c, R, t, I, K, pa, pb, kind, size, V, nv, out):  # pragma: no cover - compiled
    U = np.empty((4, 3))
    ul = np.empty((4, 3))
    baseA = np.empty(4)
    baseB = np.empty(4)
    SA = np.empty(4)
    SB = np.empty(4)
    for r in range(I.shape[0]):
        i, a, b = I[r], pa[K[r]], pb[K[r]]
        v0, v1, v2 = c[i, b, 0] - c[i, a, 0], c[i, b, 1] - c[i, a, 1], c[i, b, 2] - c[i, a, 2]
        n = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
        if n > 1e-9:
            U[0, 0], U[0, 1], U[0, 2] = v0 / n, v1 / n, v2 / n
        else:
            U[0, 0], U[0, 1], U[0, 2] = 0.0, 0.0, 1.0
        for d in range(3):  # the second part's axes, pointing from A towards B
            e0, e1, e2 = R[i, b, 0, d], R[i, b, 1, d], R[i, b, 2, d]
            sign = -1.0 if (e0 * v0 + e1 * v1) + e2 * v2 < 0 else 1.0
            U[d + 1, 0], U[d + 1, 1], U[d + 1, 2] = e0 * sign, e1 * sign, e2 * sign
        _side(a, R[i, a], t[i, a], U, ul, baseA, SA, 1.0, kind, size, V, nv)
        _side(b, R[i, b], t[i, b], U, ul, baseB, SB, -1.0, kind, size, V, nv)
        g = -np.inf
        for d in range(4):
            x = (baseB[d] - SB[d]) - (SA[d] + baseA[d])
            if x > g:
                g = x
        out[r] = g


def _axis_distance(c, tq, wax, radius, prismatic, prismatic_mm, pa, pb, rho, ball):  # pragma: no cover - compiled
    # collision._Path._place's elementwise tail: rho[m, n, q] = |wax[m, q] x (c[m, n] - tq[m, q])|
    # + radius[n] (a prismatic joint: prismatic_mm), ball[m, k] = |c[m, pa] - c[m, pb]| - ra - rb
    for m in range(c.shape[0]):
        for n in range(c.shape[1]):
            for q in range(tq.shape[1]):
                if prismatic[q]:
                    rho[m, n, q] = prismatic_mm
                    continue
                r0, r1, r2 = c[m, n, 0] - tq[m, q, 0], c[m, n, 1] - tq[m, q, 1], c[m, n, 2] - tq[m, q, 2]
                a0, a1, a2 = wax[m, q, 0], wax[m, q, 1], wax[m, q, 2]
                x0, x1, x2 = a1 * r2 - a2 * r1, a2 * r0 - a0 * r2, a0 * r1 - a1 * r0
                rho[m, n, q] = math.sqrt((x0 * x0 + x1 * x1) + x2 * x2) + radius[n]
        for k in range(pa.shape[0]):
            a, b = pa[k], pb[k]
            v0, v1, v2 = c[m, a, 0] - c[m, b, 0], c[m, a, 1] - c[m, b, 1], c[m, a, 2] - c[m, b, 2]
            ball[m, k] = (math.sqrt((v0 * v0 + v1 * v1) + v2 * v2) - radius[a]) - radius[b]


def _motion(dq, rho, reach, i0, i1, pa, pb, per):  # pragma: no cover - compiled
    # collision._Path.delta's elementwise head: every part's motion bound d[b, q] on each piece
    # (joint q's turn, the joints after q added), then per[p, k, q] = d[pa[k], q] + d[pb[k], q]
    nparts, nq = reach.shape
    d = np.empty((nparts, nq))
    for p in range(dq.shape[0]):
        for b in range(nparts):
            acc = 0.0
            for q in range(nq - 1, -1, -1):  # the sum of the joints from q on, numpy's cumsum order
                rw = reach[b, q] * dq[p, q]
                acc = rw if q == nq - 1 else acc + rw
                A = acc - rw
                r0, r1 = min(rho[i0[p], b, q], reach[b, q]), min(rho[i1[p], b, q], reach[b, q])
                if abs(r0 - r1) <= A:
                    up = (r0 + r1 + A) / 2
                else:
                    up = min(r0, r1) + A
                d[b, q] = min(up, reach[b, q]) * dq[p, q]
        for k in range(pa.shape[0]):
            for q in range(nq):
                per[p, k, q] = d[pa[k], q] + d[pb[k], q]


def _load():
    """Compile (or load from the cache) the loop (``planner.model.jit``); None without numba."""
    if not jit.compile_globals(
            globals(), ("_side", "_separation", "_axis_distance", "_motion"), inline=("_side",),
            prepare=jit.fma_intrinsic):
        return None
    return {"_KERNEL": _separation}


def _smoke() -> None:
    """A tiny call (one pair of spheres): numba compiles or loads on the first call."""
    one = np.zeros(1, np.int64)
    _KERNEL(np.zeros((1, 2, 3)), np.broadcast_to(np.eye(3), (1, 2, 3, 3)).copy(),
            np.zeros((1, 2, 3)), one, one, one, np.ones(1, np.int64), np.full(2, 2, np.int64),
            np.ones((2, 3)), np.zeros((2, 1, 3)), np.zeros(2, np.int64), np.empty(1))
    axis_distance(np.zeros((1, 2, 3)), np.zeros((1, 1, 3)), np.zeros((1, 1, 3)), np.ones(2), np.zeros(1, np.bool_),
                  one, one)
    motion(np.zeros((1, 1)), np.zeros((2, 2, 1)), np.ones((2, 1)), one, one + 1, one, one)


_K = jit.Kernel(globals(), _load, smoke=_smoke)
#: ``get()``: the compiled loop (compiling or loading it now), or None without numba;
#: ``loaded()``: True once it is compiled or loaded (``warm()`` or ``get()``)
_build = get = _K.get
loaded, warm = _K.loaded, _K.warm


def separation(c: np.ndarray, R: np.ndarray, t: np.ndarray, I: np.ndarray, K: np.ndarray, pa: np.ndarray,
               pb: np.ndarray, kind: np.ndarray, size: np.ndarray, V: np.ndarray, nv: np.ndarray) -> np.ndarray:
    """``collision._separation`` compiled (module doc): (N,) mm. ``get()`` must have returned
    the loop."""
    out = np.empty(len(I))
    _KERNEL(np.ascontiguousarray(c, np.float64), np.ascontiguousarray(R, np.float64),
            np.ascontiguousarray(t, np.float64), np.ascontiguousarray(I, np.int64),
            np.ascontiguousarray(K, np.int64), pa, pb, kind, size, V, nv, out)
    return out


def axis_distance(c, tq, wax, radius, prismatic, pa, pb) -> tuple[np.ndarray, np.ndarray]:
    """``collision._Path._place``'s distance bounds from the joint axes and ball bounds,
    compiled: ``rho`` (m, nparts, nq) mm, ``ball`` (m, npairs) mm (module doc)."""
    m, n, nq = c.shape[0], c.shape[1], tq.shape[1]
    rho, ball = np.empty((m, n, nq)), np.empty((m, len(pa)))
    g = globals()
    g["_axis_distance"](np.ascontiguousarray(c), np.ascontiguousarray(tq), np.ascontiguousarray(wax), radius,
                        prismatic, _PRISMATIC_MM, pa, pb, rho, ball)
    return rho, ball


def motion(dq, rho, reach, i0, i1, pa, pb) -> np.ndarray:
    """``collision._Path.delta``'s per-pair, per-joint motion bounds (p, npairs, nq) mm before
    the pair's own refinements, compiled."""
    per = np.empty((len(dq), len(pa), reach.shape[1]))
    globals()["_motion"](np.ascontiguousarray(dq), np.ascontiguousarray(rho), reach, np.ascontiguousarray(i0, np.int64),
                         np.ascontiguousarray(i1, np.int64), pa, pb, per)
    return per
