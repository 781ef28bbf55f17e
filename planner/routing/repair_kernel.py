"""Compiled candidate tests of the router's local repair (``router._repair``, issue 17).

The repair tries many tiny candidates per round: box insertions at bends (a containment test
and fastpathplanning's dual test, a 6-row non-negative least squares, per candidate) and
window moves (a lower bound per window, in two frames). In numpy each candidate costs a few
array calls of microseconds; here all candidates of one round are one compiled call on plain
arrays: the corners, the boxes' half-space tables (``router._box_tables``) and the set's
origins, rotations and dims. The Python structure of the repair (names, segments, vetoes)
stays in ``router``; the numpy versions there (``_split_gain`` with scipy's ``nnls``,
``_frames_along``, ``_window_bound``) are the reference these kernels are tested against
(tests/routing/test_repair_kernel.py) and the path used when numba cannot be imported.

Plain module-level functions compiled in place by ``planner.model.jit.compile_globals``
(``COMPILED``, callees first; ``cache=True``, no fastmath) on the first repair of a process,
which follows a corner solve that has loaded numba already. Units: mm.
"""
from __future__ import annotations

import math

import numpy as np

from planner.model import jit

__all__ = ["COMPILED", "dual_bound", "insertion_gains", "loaded", "nnls_rnorm",
           "pair_regions", "warm", "window_bounds", "windows"]

#: what ``_load`` compiles, callees first
COMPILED = ("_lsq", "_nnls", "_active_faces", "_split_gain", "_bend_lengths", "_gains",
            "_frame_along", "_bound_one", "_bounds", "_dual_value", "_dual_bound", "_windows",
            "_pair_regions")

#: Relative size below which a column of the least-squares subproblem counts as dependent on
#: the columns before it (the dual test's columns of one normal differ by ~1e-3 relative).
_RANK_TOL = 1e-10
#: The dual test's weight of the stationarity rows (``router._split_gain``'s W).
_W = 1e3

#: True once the kernels are loaded (``jit.Kernel``'s switch: many entry points, so no one)
_KERNEL = None
_FAILED = False


def _lsq(A, b, cols, k, z, Q):  # pragma: no cover - compiled
    """Least squares min |A[:, cols[:k]] z - b| by Householder QR (Q (m, k + 1) scratch):
    writes z[:k]; False (z unset) when a column is (numerically) dependent on those before
    it or k > m."""
    m = A.shape[0]
    if k > m:
        return False
    for c in range(k):
        for i in range(m):
            Q[i, c] = A[i, cols[c]]
    for i in range(m):
        Q[i, k] = b[i]
    for c in range(k):
        full = 0.0
        for i in range(m):
            full += Q[i, c] * Q[i, c]
        nrm = 0.0
        for i in range(c, m):
            nrm += Q[i, c] * Q[i, c]
        nrm = math.sqrt(nrm)
        if nrm <= _RANK_TOL * math.sqrt(full) or nrm == 0.0:
            return False
        alpha = -nrm if Q[c, c] >= 0.0 else nrm
        # v = Q[c:, c] - alpha e_0, applied as I - 2 v v^T / |v|^2 to the later columns
        v0 = Q[c, c] - alpha
        vv = v0 * v0
        for i in range(c + 1, m):
            vv += Q[i, c] * Q[i, c]
        for cc in range(c + 1, k + 1):
            s = v0 * Q[c, cc]
            for i in range(c + 1, m):
                s += Q[i, c] * Q[i, cc]
            f = 2.0 * s / vv
            Q[c, cc] -= f * v0
            for i in range(c + 1, m):
                Q[i, cc] -= f * Q[i, c]
        Q[c, c] = alpha
    for c in range(k - 1, -1, -1):
        s = Q[c, k]
        for cc in range(c + 1, k):
            s -= Q[c, cc] * z[cc]
        z[c] = s / Q[c, c]
    return True


def _nnls(A, b, maxiter):  # pragma: no cover - compiled
    """Lawson–Hanson non-negative least squares min |A x - b|, x >= 0 (A (m, n), b (m,)):
    the residual norm |A x - b| (from the QR factors, like scipy's), or NaN after more than ``maxiter`` inner steps (scipy's
    ``nnls`` raises there). A column that cannot enter (dependent on the passive ones, or
    entering at a non-positive value: rounding, since it enters positive in exact
    arithmetic) is skipped until the solution moves."""
    m, n = A.shape
    x = np.zeros(n)
    passive = np.zeros(n, dtype=np.bool_)
    skip = np.zeros(n, dtype=np.bool_)
    order = np.zeros(n, dtype=np.int64)
    z = np.zeros(n)
    Q = np.empty((m, n + 1))
    r = np.empty(m)
    norm1 = 0.0
    for j in range(n):
        s = 0.0
        for i in range(m):
            s += abs(A[i, j])
        norm1 = max(norm1, s)
    bn = 0.0
    for i in range(m):
        bn += b[i] * b[i]
    tol = 10.0 * max(m, n) * 2.220446049250313e-16 * norm1 * max(1.0, math.sqrt(bn))
    rnorm = math.sqrt(bn)
    k = 0
    it = 0
    while True:
        for i in range(m):
            s = b[i]
            for j in range(n):
                s -= A[i, j] * x[j]
            r[i] = s
        best, jb = tol, -1
        for j in range(n):
            if passive[j] or skip[j]:
                continue
            w = 0.0
            for i in range(m):
                w += A[i, j] * r[i]
            if w > best:
                best, jb = w, j
        if jb < 0:
            break
        order[k] = jb
        if not _lsq(A, b, order, k + 1, z, Q) or z[k] <= 0.0:
            skip[jb] = True
            continue
        passive[jb] = True
        k += 1
        skip[:] = False
        while True:
            neg = False
            for c in range(k):
                if z[c] <= 0.0:
                    neg = True
            if not neg:
                for c in range(k):
                    x[order[c]] = z[c]
                # the residual as Lawson–Hanson (and scipy) report it: the part of Q^T b
                # beyond the passive columns (0 when they span the rows)
                s = 0.0
                for i in range(k, m):
                    s += Q[i, k] * Q[i, k]
                rnorm = math.sqrt(s)
                break
            it += 1
            if it > maxiter:
                return np.nan
            alpha, cmin = np.inf, -1
            for c in range(k):
                if z[c] <= 0.0:
                    xc = x[order[c]]
                    a = xc / (xc - z[c])
                    if a < alpha:
                        alpha, cmin = a, c
            for c in range(k):
                j = order[c]
                x[j] += alpha * (z[c] - x[j])
            x[order[cmin]] = 0.0
            kk = 0
            for c in range(k):
                j = order[c]
                if x[j] <= 0.0:
                    x[j] = 0.0
                    passive[j] = False
                else:
                    order[kk] = j
                    kk += 1
            k = kk
            if not _lsq(A, b, order, k, z, Q):  # pragma: no cover - a subset stays independent
                return np.nan
    return rnorm


def _active_faces(HA, Hb, b0, b1, x, atol, rows, at):  # pragma: no cover - compiled
    """The faces of box b0 then box b1 (positions in HA (m, 6, 3), Hb (m, 6)) active at x (3,)
    mm (within atol): their normals written to rows[at:]; returns how many."""
    k = 0
    for half in range(2):
        box = b0 if half == 0 else b1
        for f in range(6):
            s = 0.0
            for c in range(3):
                s += HA[box, f, c] * x[c]
            if s - Hb[box, f] > -atol:
                rows[at + k] = HA[box, f]
                k += 1
    return k


def _split_gain(x, p_prev, p_next, HA, Hb, ia, ic, ib, atol):  # pragma: no cover - compiled
    """``router._split_gain`` for the insertion of box ic between boxes ia and ib (positions
    in the half-space tables HA (m, 6, 3), Hb (m, 6)): the dual test's residual (> 1: the
    split shortens), NaN when the least squares did not converge."""
    l1 = np.empty(3)
    l2 = np.empty(3)
    n1 = 0.0
    n2 = 0.0
    for c in range(3):
        l1[c] = x[c] - p_prev[c]
        l2[c] = x[c] - p_next[c]
        n1 += l1[c] * l1[c]
        n2 += l2[c] * l2[c]
    n1, n2 = math.sqrt(n1), math.sqrt(n2)
    for c in range(3):
        l1[c] /= n1
        l2[c] /= n2
    # Active faces: of a ∩ c (N, the rows of a then c) and of c ∩ b (M, c then b).
    rows = np.empty((24, 3))
    nN = _active_faces(HA, Hb, ia, ic, x, atol, rows, 0)
    nM = _active_faces(HA, Hb, ic, ib, x, atol, rows, nN)
    rhs = np.empty(6)
    for c in range(3):
        rhs[c] = -_W * (l1[c] + l2[c])
        rhs[3 + c] = -l2[c]
    if nN + nM == 0:
        s = 0.0
        for i in range(6):
            s += rhs[i] * rhs[i]
        return math.sqrt(s)
    K = np.zeros((6, nN + nM))
    for t in range(nN + nM):
        for c in range(3):
            K[c, t] = _W * rows[t, c]
            if t >= nN:
                K[3 + c, t] = rows[t, c]
    return _nnls(K, rhs, 3 * (nN + nM))


def _bend_lengths(P, k):  # pragma: no cover - compiled
    """|P[k] - P[k-1]|, |P[k+1] - P[k]|, |P[k+1] - P[k-1]| (mm): the bend test's three lengths
    (the same sums in the same order wherever a bend is tested)."""
    d0 = 0.0
    d1 = 0.0
    d2 = 0.0
    for c in range(3):
        u = P[k, c] - P[k - 1, c]
        v = P[k + 1, c] - P[k, c]
        w = P[k + 1, c] - P[k - 1, c]
        d0 += u * u
        d1 += v * v
        d2 += w * w
    return math.sqrt(d0), math.sqrt(d1), math.sqrt(d2)


def _gains(P, ks, ia, ib, ptr, cand, HA, Hb, kink, merge, hold_tol, atol, out):  # pragma: no cover
    """For corner ks[j] between boxes ia[j], ib[j] and each candidate box cand[t], t in
    ptr[j] .. ptr[j + 1]: out[t] = the dual test's residual when the corner is a bend (at
    least ``merge`` mm from both neighbours and longer to go through than the straight line
    between them by more than ``kink`` mm) and the box holds it (its shrunk half-spaces
    within ``hold_tol``); -1 otherwise."""
    for j in range(ks.shape[0]):
        k = ks[j]
        x = P[k]
        d0, d1, d2 = _bend_lengths(P, k)
        bend = min(d0, d1) >= merge and d0 + d1 - d2 > kink
        for t in range(ptr[j], ptr[j + 1]):
            out[t] = -1.0
            if not bend:
                continue
            i = cand[t]
            worst = -np.inf
            for f in range(6):
                s = 0.0
                for c in range(3):
                    s += HA[i, f, c] * x[c]
                worst = max(worst, s - Hb[i, f])
            if worst <= hold_tol:
                out[t] = _split_gain(x, P[k - 1], P[k + 1], HA, Hb, ia[j], i, ib[j], atol)


def _frame_along(d, t, E):  # pragma: no cover - compiled
    """``router._frames_along`` of one row: E (3, 3) rows e_1 along d, e_2 along t's part
    perpendicular to d (a fallback perpendicular when there is none), e_3 = e_1 x e_2."""
    n = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    if n <= 1e-9:
        e1 = np.array([1.0, 0.0, 0.0])
    else:
        m = max(n, 1e-300)
        e1 = np.array([d[0] / m, d[1] / m, d[2] / m])
    s = t[0] * e1[0] + t[1] * e1[1] + t[2] * e1[2]
    v = np.array([t[0] - s * e1[0], t[1] - s * e1[1], t[2] - s * e1[2]])
    n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if n <= 1e-9:
        # e1 x (the world axis least aligned with e1), or that axis
        a = 0
        for c in range(1, 3):
            if abs(e1[c]) < abs(e1[a]):
                a = c
        ax = np.zeros(3)
        ax[a] = 1.0
        v = np.array([e1[1] * ax[2] - e1[2] * ax[1], e1[2] * ax[0] - e1[0] * ax[2],
                      e1[0] * ax[1] - e1[1] * ax[0]])
        n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
        if n <= 1e-9:
            v = ax
            n = 1.0
    m = max(n, 1e-300)
    e2 = np.array([v[0] / m, v[1] / m, v[2] / m])
    for c in range(3):
        E[0, c] = e1[c]
        E[1, c] = e2[c]
    E[2, 0] = e1[1] * e2[2] - e1[2] * e2[1]
    E[2, 1] = e1[2] * e2[0] - e1[0] * e2[2]
    E[2, 2] = e1[0] * e2[1] - e1[1] * e2[0]


def _bound_one(p, r, regions, mid, toward, origins, rotations, dims, E):  # pragma: no cover
    """``router._window_bound`` of one window p -> r (3,) mm through the regions (2, 2)
    (positions), in the two frames of ``router._window_moves``: the axes of box ``mid``, and
    along r - p towards ``toward`` (3,) mm. E (3, 3) scratch. Returns mm."""
    dd = np.empty(3)
    tt = np.empty(3)
    for c in range(3):
        dd[c] = r[c] - p[c]
        tt[c] = toward[c] - p[c]
    best = math.sqrt(dd[0] * dd[0] + dd[1] * dd[1] + dd[2] * dd[2])
    for f in range(2):
        if f == 0:
            for i in range(3):
                for c in range(3):
                    E[i, c] = rotations[mid, c, i]
        else:
            _frame_along(dd, tt, E)
        tv2 = 0.0
        for i in range(3):
            ep = 0.0
            er = 0.0
            for c in range(3):
                ep += E[i, c] * p[c]
                er += E[i, c] * r[c]
            top = max(ep, er)
            bot = min(ep, er)
            for g in range(2):
                lo = -np.inf
                hi = np.inf
                for h in range(2):
                    b = regions[g, h]
                    cc = 0.0
                    neg = 0.0
                    pos = 0.0
                    for c in range(3):
                        cc += E[i, c] * origins[b, c]
                    for c in range(3):
                        e = 0.0
                        for s in range(3):
                            e += E[i, s] * rotations[b, s, c]
                        e *= dims[b, c]
                        neg += min(e, 0.0)
                        pos += max(e, 0.0)
                    lo = max(lo, cc + neg)
                    hi = min(hi, cc + pos)
                top = max(top, lo)
                bot = min(bot, hi)
            tv = max(2.0 * (top - bot) - abs(er - ep), 0.0)
            tv2 += tv * tv
        best = max(best, math.sqrt(tv2))
    return best


def _bounds(p, r, regions, mid, toward, origins, rotations, dims, out):  # pragma: no cover
    """``_bound_one`` of each window j: out[j] mm."""
    E = np.empty((3, 3))
    for j in range(p.shape[0]):
        out[j] = _bound_one(p[j], r[j], regions[j], mid[j], toward[j], origins, rotations,
                            dims, E)


#: Iterations of the heuristic in ``_dual_bound`` (it stops earlier once the bound proves the
#: window cannot gain, or the heuristic's own polyline shows that it does; ~8 on average).
DUAL_ITERS = 50


def _dual_value(p, r, m, U, F, lo, hi):  # pragma: no cover - compiled
    """The dual bound u_m·r - u_0·p + sum_j min over region j of (u_{j-1} - u_j)·y of
    ``_dual_bound`` for the unit-ball vectors U (m + 1, 3); regions j < m boxes in the frames
    F (m, 3, 3) (rows the box axes) between lo, hi (m, 3) (frame coordinates, mm)."""
    D = 0.0
    for c in range(3):
        D += U[m, c] * r[c] - U[0, c] * p[c]
    for j in range(m):
        for i in range(3):
            gf = 0.0
            for c in range(3):
                gf += F[j, i, c] * (U[j, c] - U[j + 1, c])
            D += min(gf * lo[j, i], gf * hi[j, i])
    return D


def _dual_bound(p, r, m, labs, x0, HA, Hb, here, tol, iters):  # pragma: no cover - compiled
    """A lower bound (mm) on the window p -> x_1 .. x_m -> r (m = 1 or 2; x_j in the shrunk
    intersection of boxes labs[j - 1], labs[j] (positions in HA, Hb)) when each region's two
    boxes have the same axes (the region is then a box in their frame); -inf otherwise, or
    when a region is empty.

    Proof. With x_0 = p, x_{m+1} = r and any u_0 .. u_m with |u_k| <= 1, Cauchy–Schwarz gives
    |x_{k+1} - x_k| >= u_k·(x_{k+1} - x_k), so for every feasible x the length is
        >= sum_k u_k·(x_{k+1} - x_k) = u_m·r - u_0·p + sum_j (u_{j-1} - u_j)·x_j
        >= u_m·r - u_0·p + sum_j min over region j of (u_{j-1} - u_j)·y,
    and the last minimum over a box is closed form (per frame axis the lower or upper face).
    This holds for ANY such u: the u only decide how tight it is. They are taken from a
    heuristic polyline (block-coordinate reweighted least squares: x_j <- the box's clip of
    the mean of its neighbours weighted by 1 / distance, never longer), u_k its unit segment
    directions; a zero-length segment's u_k (any unit-ball vector is valid) is the best of 0,
    its neighbours' u and their normalised mean. At the optimum, when no segment is of zero
    length, these u make it exact: the optimality condition says x_j minimises
    (u_{j-1} - u_j)·y over region j (that vector is the length's gradient in x_j), so every
    inequality above is an equality.
    x0 (m, 3) mm: the heuristic's start (overwritten)."""
    F = np.empty((2, 3, 3))
    lo = np.empty((2, 3))
    hi = np.empty((2, 3))
    for j in range(m):
        a, b = labs[j], labs[j + 1]
        for f in range(6):
            for c in range(3):
                if HA[a, f, c] != HA[b, f, c]:
                    return -np.inf
        for i in range(3):
            for c in range(3):
                F[j, i, c] = HA[a, i, c]
            hi[j, i] = min(Hb[a, i], Hb[b, i])
            lo[j, i] = -min(Hb[a, 3 + i], Hb[b, 3 + i])
            if lo[j, i] > hi[j, i]:
                return -np.inf
    U = np.zeros((3, 3))
    L = np.empty(3)
    z = np.empty(3)
    best = -np.inf
    for _ in range(iters):
        for j in range(m):
            da = 0.0
            db = 0.0
            for c in range(3):
                ac = p[c] if j == 0 else x0[j - 1, c]
                bc = r[c] if j == m - 1 else x0[j + 1, c]
                da += (x0[j, c] - ac) ** 2
                db += (x0[j, c] - bc) ** 2
            wa = 1.0 / max(math.sqrt(da), 1e-9)
            wb = 1.0 / max(math.sqrt(db), 1e-9)
            for c in range(3):
                ac = p[c] if j == 0 else x0[j - 1, c]
                bc = r[c] if j == m - 1 else x0[j + 1, c]
                z[c] = (wa * ac + wb * bc) / (wa + wb)
            # the box's clip in its frame (F's rows orthonormal), back to world coordinates
            for c in range(3):
                x0[j, c] = 0.0
            for i in range(3):
                t = 0.0
                for c in range(3):
                    t += F[j, i, c] * z[c]
                t = min(max(t, lo[j, i]), hi[j, i])
                for c in range(3):
                    x0[j, c] += F[j, i, c] * t
        f = 0.0
        for k in range(m + 1):
            s = 0.0
            for c in range(3):
                ac = p[c] if k == 0 else x0[k - 1, c]
                bc = r[c] if k == m else x0[k, c]
                U[k, c] = bc - ac
                s += U[k, c] ** 2
            L[k] = math.sqrt(s)
            f += L[k]
            for c in range(3):
                U[k, c] = U[k, c] / L[k] if L[k] > 1e-9 else 0.0
        for k in range(m + 1):
            if L[k] > 1e-9:
                continue
            keep = U[k].copy()
            top = _dual_value(p, r, m, U, F, lo, hi)
            for o in range(3):
                s = 0.0
                for c in range(3):
                    if o == 0:
                        z[c] = U[k - 1, c] if k > 0 else 0.0
                    elif o == 1:
                        z[c] = U[k + 1, c] if k < m else 0.0
                    else:
                        z[c] = (U[k - 1, c] if k > 0 else 0.0) + (U[k + 1, c] if k < m else 0.0)
                    s += z[c] * z[c]
                if o == 2:
                    s = math.sqrt(s)
                    if s <= 1e-9:
                        continue
                    for c in range(3):
                        z[c] /= s
                for c in range(3):
                    U[k, c] = z[c]
                v = _dual_value(p, r, m, U, F, lo, hi)
                if v > top:
                    top = v
                    for c in range(3):
                        keep[c] = z[c]
            for c in range(3):
                U[k, c] = keep[c]
        best = max(best, _dual_value(p, r, m, U, F, lo, hi))
        if best >= here - tol or f < here - tol:
            break
    return best


def _windows(P, free, lab, pid, dptr, dc, dac, dcb, drop, node_pos, origins, rotations,
             dims, HA, Hb, kink, tol, o_i0, o_i1, o_ids, o_lab, o_here,
             o_bound):  # pragma: no cover
    """``router._window_candidates`` (without the vetoes) and their bounds, in its order.

    P (n, 3) mm corners, free (n,) bool; lab (n - 1,) the inside segments' box positions (-1:
    not inside); pid (n,) the corners' node ids (-1: not a graph node); per corner k the
    detours of its two boxes dc[dptr[k]:dptr[k + 1]] (box positions) through the nodes dac,
    dcb (``router._detour_arrays``); drop[k] the node of lab[k - 1] ∩ lab[k + 1] (-1: none);
    node_pos (N, 3) mm the graph's node positions. Writes per candidate: corners o_i0 ..
    o_i1 - 1 replaced by the nodes o_ids (2: a detour; 1: a drop, o_ids[., 1] = -1) and
    the segments relabelled o_lab (3 box positions, or 2 and -1); o_here the current window's
    length, o_bound its lower bound: ``_bound_one``'s, and where that is below o_here - tol
    (mm) the better of it and ``_dual_bound``'s (HA, Hb the shrunk boxes' half-space tables).
    Returns the number of candidates."""
    n = P.shape[0]
    bends = np.zeros(n, dtype=np.bool_)
    for k in range(1, n - 1):
        d0, d1, d2 = _bend_lengths(P, k)
        bends[k] = d0 + d1 - d2 > kink
    q = 0
    for k in range(n):
        if not free[k]:
            continue
        a, b = lab[k - 1], lab[k]
        if a < 0 or b < 0 or a == b:
            continue
        if bends[k]:
            for t in range(dptr[k], dptr[k + 1]):
                hit = False
                for i in range(n):
                    if pid[i] >= 0 and i != k and pid[i] != pid[k] and \
                            (pid[i] == dac[t] or pid[i] == dcb[t]):
                        hit = True
                if hit:
                    continue
                o_i0[q], o_i1[q] = k, k + 1
                o_ids[q, 0], o_ids[q, 1] = dac[t], dcb[t]
                o_lab[q, 0], o_lab[q, 1], o_lab[q, 2] = a, dc[t], b
                q += 1
        if k + 1 >= n - 1 or not free[k + 1] or lab[k + 1] < 0 or not (bends[k] or bends[k + 1]):
            continue
        c = lab[k + 1]
        if c == a or c == b or drop[k] < 0:
            continue
        hit = False
        for i in range(n):
            if pid[i] == drop[k] and pid[i] != pid[k] and pid[i] != pid[k + 1]:
                hit = True
        if hit:
            continue
        o_i0[q], o_i1[q] = k, k + 2
        o_ids[q, 0], o_ids[q, 1] = drop[k], -1
        o_lab[q, 0], o_lab[q, 1], o_lab[q, 2] = a, c, -1
        q += 1
    cum = np.zeros(n)
    for k in range(1, n):
        s = 0.0
        for c in range(3):
            u = P[k, c] - P[k - 1, c]
            s += u * u
        cum[k] = cum[k - 1] + math.sqrt(s)
    E = np.empty((3, 3))
    reg = np.empty((2, 2), dtype=np.int64)
    toward = np.empty(3)
    x0 = np.empty((2, 3))
    for j in range(q):
        i0, i1 = o_i0[j], o_i1[j]
        o_here[j] = cum[i1] - cum[i0 - 1]
        nl = 3 if o_ids[j, 1] >= 0 else 2
        reg[0, 0], reg[0, 1] = o_lab[j, 0], o_lab[j, 1]
        reg[1, 0], reg[1, 1] = o_lab[j, nl - 2], o_lab[j, nl - 1]
        last = o_ids[j, nl - 2]
        for c in range(3):
            toward[c] = (node_pos[o_ids[j, 0], c] + node_pos[last, c]) / 2
        o_bound[j] = _bound_one(P[i0 - 1], P[i1], reg, o_lab[j, nl // 2], toward, origins,
                                rotations, dims, E)
        if o_bound[j] < o_here[j] - tol:
            for t in range(nl - 1):
                for c in range(3):
                    x0[t, c] = node_pos[o_ids[j, t], c]
            o_bound[j] = max(o_bound[j], _dual_bound(P[i0 - 1], P[i1], nl - 1, o_lab[j], x0,
                                                     HA, Hb, o_here[j], tol, DUAL_ITERS))
    return q


def _pair_regions(HA, Hb, idx):  # pragma: no cover - compiled
    """``router._pair_regions``: the half-spaces of each pair of shrunk boxes idx (nf, 2)
    (positions in HA (m, 6, 3), Hb (m, 6)) stacked, (nf, 12, 3), (nf, 12); or, when every
    pair's two boxes have the same face normals, the tighter of each two faces, (nf, 6, 3),
    (nf, 6)."""
    nf = idx.shape[0]
    same = nf > 0
    for j in range(nf):
        if not same:
            break
        for f in range(6):
            for c in range(3):
                if HA[idx[j, 0], f, c] != HA[idx[j, 1], f, c]:
                    same = False
    if same:
        A = np.empty((nf, 6, 3))
        b = np.empty((nf, 6))
        for j in range(nf):
            i0, i1 = idx[j, 0], idx[j, 1]
            for f in range(6):
                for c in range(3):
                    A[j, f, c] = HA[i0, f, c]
                b[j, f] = min(Hb[i0, f], Hb[i1, f])
        return A, b
    A = np.empty((nf, 12, 3))
    b = np.empty((nf, 12))
    for j in range(nf):
        for h in range(2):
            i = idx[j, h]
            for f in range(6):
                for c in range(3):
                    A[j, 6 * h + f, c] = HA[i, f, c]
                b[j, 6 * h + f] = Hb[i, f]
    return A, b


def _load():
    """Compile (or load from numba's cache) the kernels once; None without numba."""
    if not jit.compile_globals(globals(), COMPILED, error_model="numpy"):
        return None
    # Tiny calls load the cached machine code (or compile it, once after an install).
    HA = np.ascontiguousarray(np.concatenate([np.eye(3), -np.eye(3)])[None].repeat(3, 0))
    Hb = np.ones((3, 6))
    P = np.array([[-2.0, 0.0, 0.0], [0.5, 0.5, 0.0], [2.0, 0.0, 0.0]])
    ks = np.array([1], dtype=np.int64)
    z = np.zeros(1, dtype=np.int64)
    _gains(P, ks, z, z, np.array([0, 1], dtype=np.int64), np.array([1], dtype=np.int64),
           HA, Hb, 1e-6, 1e-4, 1e-9, 1e-5, np.empty(1))
    rot, dims = np.eye(3)[None].repeat(3, 0), np.ones((3, 3))
    _bounds(P[:1], P[2:], np.zeros((1, 2, 2), dtype=np.int64), z, P[1:2], np.zeros((3, 3)),
            rot, dims, np.empty(1))
    _pair_regions(HA, Hb, np.zeros((1, 2), dtype=np.int64))
    _dual_bound(P[0], P[2], 1, np.array([0, 1], dtype=np.int64), P[1:].copy(), HA, Hb, 10.0,
                1e-5, DUAL_ITERS)
    i = np.array([0, 1, 2], dtype=np.int64)
    m = np.empty(4, dtype=np.int64)
    _windows(P, np.array([False, True, False]), i[:2], i, np.zeros(4, dtype=np.int64),
             z[:0], z[:0], z[:0], np.full(3, -1, dtype=np.int64), P, np.zeros((3, 3)), rot,
             dims, HA, Hb, 1e-6, 1e-5, m, m.copy(), np.empty((4, 2), dtype=np.int64),
             np.empty((4, 3), dtype=np.int64), np.empty(4), np.empty(4))
    return {"_KERNEL": True}


#: ``_build()``: True once loaded (loading now), None without numba (or once that is known)
_K = jit.Kernel(globals(), _load, sticky=True)
_build, loaded, warm = _K.get, _K.loaded, _K.warm


def nnls_rnorm(A, b) -> float | None:
    """The compiled Lawson–Hanson NNLS's residual norm |A x - b| (x >= 0; A (m, n), b (m,));
    NaN if it did not converge in 3 n steps; None without numba. For the tests."""
    if not _build():
        return None
    A = np.ascontiguousarray(A, dtype=np.float64)
    return float(_nnls(A, np.ascontiguousarray(b, dtype=np.float64), 3 * A.shape[1]))


def insertion_gains(P, ks, ia, ib, ptr, cand, HA, Hb, *, kink: float, merge: float,
                    hold_tol: float = 1e-9, atol: float = 1e-5):
    """The insertion tests of ``router._insertions`` for all corners at once, or None without
    numba. P (n, 3) mm corners; ks (q,) int64 the free corners between two inside segments,
    ia, ib (q,) int64 their boxes' positions, cand[ptr[j]:ptr[j + 1]] the candidate boxes'
    positions of corner j; HA, Hb the half-space tables; kink, merge mm (``_gains``).
    Returns (len(cand),) float: the dual test's residual where the corner is a bend and the
    box holds it (> 1: inserting it shortens), -1 elsewhere, NaN where the least squares did
    not converge (the caller uses scipy's there)."""
    if not _build():
        return None
    out = np.empty(len(cand))
    # (the router's arrays are already C-ordered float64: no copy; another layout or dtype
    # would make numba compile a new specialisation in the middle of a query)
    _gains(np.ascontiguousarray(P, dtype=np.float64), ks, ia, ib, ptr, cand, HA, Hb, float(kink), float(merge), float(hold_tol),
           float(atol), out)
    return out


def window_bounds(p, r, regions, mid, toward, wset):
    """``router._window_bound`` of the windows p -> r (q, 3) mm through the regions (q, 2, 2)
    (positions), in the frames of box mid (q,) and along r - p towards ``toward`` (q, 3) mm:
    (q,) mm, or None without numba. ``wset``: the WorkspaceSet (origins, rotations, dims).
    (The tests' entry to ``_bound_one``; the router's calls go through ``windows``.)"""
    if not _build():
        return None
    out = np.empty(len(p))
    _bounds(p, r, regions, mid, toward, wset.origins, wset.rotations, wset.dims, out)
    return out


def windows(P, free, lab, pid, dptr, dc, dac, dcb, drop, node_pos, wset, HA, Hb,
            kink: float, tol: float, i0, i1, ids, labs, here, bound) -> int:
    """The window candidates of ``router._window_candidates`` (without the vetoes) and their
    bounds (``_windows``: the arguments and outputs are documented there; the outputs must
    have room for len(dc) + len(P) candidates); ``wset``: the WorkspaceSet (origins,
    rotations, dims); HA, Hb: ``router._box_tables``. Returns the number of candidates; -1
    without numba."""
    if not _build():
        return -1
    c = np.ascontiguousarray
    return int(_windows(c(P, dtype=np.float64), c(free, dtype=np.bool_), lab, pid, dptr, dc,
                        dac, dcb, drop, node_pos, wset.origins, wset.rotations, wset.dims,
                        HA, Hb, float(kink), float(tol), i0, i1, ids, labs, here, bound))


def dual_bound(p, r, labs, x0, HA, Hb, *, here: float = np.nan, tol: float = 1e-5,
               iters: int = DUAL_ITERS) -> float | None:
    """``_dual_bound`` of the window p -> len(x0) corners -> r (mm) through the regions of
    the box positions labs (len(x0) + 1,), the heuristic started at x0 (m, 3) mm (not
    changed); -inf where it does not apply; None without numba. ``here`` mm: the current
    window's length, the target (NaN: none, every iteration is run). (The tests' entry.)"""
    if not _build():
        return None
    x = np.array(x0, dtype=np.float64).reshape(-1, 3)
    return float(_dual_bound(np.asarray(p, dtype=np.float64), np.asarray(r, dtype=np.float64),
                             len(x), np.asarray(labs, dtype=np.int64), x, HA, Hb, float(here),
                             float(tol), int(iters)))


def pair_regions(HA, Hb, idx):
    """``_pair_regions`` (the regions of box pairs idx (nf, 2) int64), or None without numba."""
    if not _build():
        return None
    return _pair_regions(HA, Hb, np.ascontiguousarray(idx, dtype=np.int64))
