"""The compiled pieces of ``chain_socp`` (see its module doc for the method). Plain Python
functions at module level, compiled in place by the shared loader (``planner.model.jit``,
``COMPILED`` callees first) when the solver is first used, so that importing the routing layer
does not import numba and numba's cache (``cache=True``) can reuse the machine code across
processes (closures made inside a function would be compiled afresh each time).
"""
from __future__ import annotations

import numpy as np

from planner.routing.chain_socp import REFINE, REFINE_BELOW, STEP

#: what ``chain_socp._load`` compiles, callees first (numba resolves each callee among this
#: module's globals when it compiles the caller)
COMPILED = ("_gt", "_g", "_chol3", "_cholsolve3", "_factor", "_winv", "_kkt", "_kkt_ref",
            "_soc_step", "_max_step", "_shift_in", "_nt_scaling", "_lin_cone", "_run", "_solve",
            "_npsum", "_polyline")


def _gt(A, yl, yc, off, out_x, out_t):  # pragma: no cover - compiled
    """G^T y: out_x (m, 3) for the corners, out_t (nt,) for the t's. Cone rows of G are
    -(t_s, x_v - x_u) (v = u + 1; a fixed end contributes to h instead)."""
    m, h = A.shape[0], A.shape[1]
    nt = yc.shape[0]
    for j in range(m):
        for c in range(3):
            acc = 0.0
            for i in range(h):
                acc += A[j, i, c] * yl[j, i]
            out_x[j, c] = acc
    for k in range(nt):
        u = k + off
        out_t[k] = -yc[k, 0]
        if u + 1 < m:
            for c in range(3):
                out_x[u + 1, c] -= yc[k, 1 + c]
        if u >= 0:
            for c in range(3):
                out_x[u, c] += yc[k, 1 + c]

def _g(A, x, t, off, out_l, out_c):  # pragma: no cover - compiled
    """G z: out_l (m, h) = A_j x_j, out_c (nt, 4) = -(t_s, x_v - x_u) (free ends only)."""
    m, h = A.shape[0], A.shape[1]
    nt = out_c.shape[0]
    for j in range(m):
        for i in range(h):
            out_l[j, i] = A[j, i, 0] * x[j, 0] + A[j, i, 1] * x[j, 1] + A[j, i, 2] * x[j, 2]
    for k in range(nt):
        u = k + off
        out_c[k, 0] = -t[k]
        for c in range(3):
            dv = x[u + 1, c] if u + 1 < m else 0.0
            du = x[u, c] if u >= 0 else 0.0
            out_c[k, 1 + c] = du - dv

def _chol3(D, L, j):  # pragma: no cover - compiled
    """Lower Cholesky factor of the symmetric 3 x 3 D[j] into L[j], its diagonal stored as
    reciprocals (the solves then multiply); False if not positive definite. Indices, not
    views: a view per block would cost two reference-count updates."""
    a = D[j, 0, 0]
    if not a > 0.0:
        return False
    i00 = 1.0 / np.sqrt(a)
    l10 = D[j, 1, 0] * i00
    l20 = D[j, 2, 0] * i00
    a = D[j, 1, 1] - l10 * l10
    if not a > 0.0:
        return False
    i11 = 1.0 / np.sqrt(a)
    l21 = (D[j, 2, 1] - l20 * l10) * i11
    a = D[j, 2, 2] - l20 * l20 - l21 * l21
    if not a > 0.0:
        return False
    L[j, 0, 0], L[j, 1, 0], L[j, 2, 0] = i00, l10, l20
    L[j, 1, 1], L[j, 2, 1] = i11, l21
    L[j, 2, 2] = 1.0 / np.sqrt(a)
    return True

def _cholsolve3(L, j, r0, r1, r2):  # pragma: no cover - compiled
    """(L L^T)^-1 r for the factor L[j] of ``_chol3`` and a 3-vector r; a tuple."""
    y0 = r0 * L[j, 0, 0]
    y1 = (r1 - L[j, 1, 0] * y0) * L[j, 1, 1]
    y2 = (r2 - L[j, 2, 0] * y0 - L[j, 2, 1] * y1) * L[j, 2, 2]
    o2 = y2 * L[j, 2, 2]
    o1 = (y1 - L[j, 2, 1] * o2) * L[j, 1, 1]
    o0 = (y0 - L[j, 1, 0] * o1 - L[j, 2, 0] * o2) * L[j, 0, 0]
    return o0, o1, o2

def _factor(A, Hl, wbar, eta, off, D, B, L, C, v6):  # pragma: no cover - compiled
    """The reduced Newton matrix G^T H G with the t's eliminated, block-tridiagonal: D (m,
    3, 3) diagonal blocks, B (m, 3, 3) the block between corners j and j + 1; factored
    by block Cholesky into L (m, 3, 3) (factors of the Schur complements D'_j) and C
    (m, 3, 3) = D'_j^-1 B_j. False when a pivot block is not positive definite."""
    m, h = A.shape[0], A.shape[1]
    nt = wbar.shape[0]
    for j in range(m):
        for p in range(3):
            for q in range(3):
                acc = 0.0
                for i in range(h):
                    acc += Hl[j, i] * A[j, i, p] * A[j, i, q]
                D[j, p, q] = acc
                B[j, p, q] = 0.0
    for k in range(nt):
        # The t-eliminated cone block Gamma - beta beta^T / alpha of H = eta^-2 (2 v v^T - J)
        # in closed form, eta^-2 ((I - w w^T) + w w^T / (w0^2 + |w1|^2)) with w = w1 / |w1|:
        # the subtraction would cancel all digits of the small eigenvalue near the optimum
        # (w0 ~ 1e4 there), and the matrix would stop being positive definite.
        u = k + off
        w1n = np.sqrt(wbar[k, 1] ** 2 + wbar[k, 2] ** 2 + wbar[k, 3] ** 2)
        ie2 = 1.0 / (eta[k] * eta[k])
        small = 1.0 / (wbar[k, 0] ** 2 + w1n * w1n)
        for p in range(3):
            wp = wbar[k, 1 + p] / w1n if w1n > 0.0 else 0.0
            for q in range(3):
                wq = wbar[k, 1 + q] / w1n if w1n > 0.0 else 0.0
                s = ie2 * ((1.0 if p == q else 0.0) - wp * wq + small * wp * wq)
                if u >= 0:
                    D[u, p, q] += s
                if u + 1 < m:
                    D[u + 1, p, q] += s
                if u >= 0 and u + 1 < m:
                    B[u, p, q] = -s
    for j in range(m):
        if j > 0:  # D'_j = D_j - B_{j-1}^T D'_{j-1}^-1 B_{j-1}
            for p in range(3):
                for q in range(3):
                    acc = 0.0
                    for r in range(3):
                        acc += B[j - 1, r, p] * C[j - 1, r, q]
                    D[j, p, q] -= acc
        if not _chol3(D, L, j):
            return False
        if j + 1 < m:
            for q in range(3):
                o0, o1, o2 = _cholsolve3(L, j, B[j, 0, q], B[j, 1, q], B[j, 2, q])
                C[j, 0, q] = o0
                C[j, 1, q] = o1
                C[j, 2, q] = o2
    return True

def _winv(iwl, wbar, eta, vl, vc, outl, outc):  # pragma: no cover - compiled
    """out = W^-1 v: iwl v on the half-spaces (iwl = sqrt(z / s)), eta^-1 J Wbar J v per cone (W^-1 is
    never formed, and neither is W^T W, whose condition number ~ 1 / mu^2 would exhaust
    double precision long before the tolerance)."""
    m, h = vl.shape[0], vl.shape[1]
    for j in range(m):
        for i in range(h):
            outl[j, i] = iwl[j, i] * vl[j, i]
    for k in range(vc.shape[0]):
        w0 = wbar[k, 0]
        dot = wbar[k, 1] * vc[k, 1] + wbar[k, 2] * vc[k, 2] + wbar[k, 3] * vc[k, 3]
        ie = 1.0 / eta[k]
        outc[k, 0] = ie * (w0 * vc[k, 0] - dot)
        f = vc[k, 0] - dot / (1.0 + w0)
        for c in range(1, 4):
            outc[k, c] = ie * (vc[k, c] - f * wbar[k, c])

def _kkt(A, iwl, wbar, eta, L, C, off, bxx, bxt, bzl, bzc, dx, dt, dzl, dzc, wl, wc, rt,
         v6):  # pragma: no cover - compiled
    """Solve the scaled Newton system [0 G~^T; G~ -I] [dz; dy~] = [bx; bz~], G~ = W^-1 G,
    with the factored reduced matrix: (G~^T G~) dz = bx + G~^T bz~ (the t's eliminated
    first), then dy~ = G~ dz - bz~. bz~ is given scaled; dy~ comes out scaled."""
    m = A.shape[0]
    nt = wbar.shape[0]
    _winv(iwl, wbar, eta, bzl, bzc, wl, wc)
    _gt(A, wl, wc, off, dx, rt)  # dx holds the right-hand side r_x for now
    for j in range(m):
        for c in range(3):
            dx[j, c] += bxx[j, c]
    for k in range(nt):
        rt[k] += bxt[k]
        u = k + off
        # t-row of G~^T G~: alpha = |W^-1 e0|^2, beta = (W^-1 e0)^T W^-1 [0; I].
        w1n2 = wbar[k, 1] ** 2 + wbar[k, 2] ** 2 + wbar[k, 3] ** 2
        f = rt[k] * (-2.0 * wbar[k, 0]) / (wbar[k, 0] ** 2 + w1n2)  # beta_c = f' w_c
        for c in range(3):
            if u + 1 < m:
                dx[u + 1, c] -= f * wbar[k, 1 + c]
            if u >= 0:
                dx[u, c] += f * wbar[k, 1 + c]
    for j in range(1, m):
        for p in range(3):
            acc = 0.0
            for r in range(3):
                acc += C[j - 1, r, p] * dx[j - 1, r]
            dx[j, p] -= acc
    for j in range(m - 1, -1, -1):
        o0, o1, o2 = _cholsolve3(L, j, dx[j, 0], dx[j, 1], dx[j, 2])
        if j + 1 < m:
            n0, n1, n2 = dx[j + 1, 0], dx[j + 1, 1], dx[j + 1, 2]
            o0 -= C[j, 0, 0] * n0 + C[j, 0, 1] * n1 + C[j, 0, 2] * n2
            o1 -= C[j, 1, 0] * n0 + C[j, 1, 1] * n1 + C[j, 1, 2] * n2
            o2 -= C[j, 2, 0] * n0 + C[j, 2, 1] * n1 + C[j, 2, 2] * n2
        dx[j, 0] = o0
        dx[j, 1] = o1
        dx[j, 2] = o2
    for k in range(nt):
        u = k + off
        w1n2 = wbar[k, 1] ** 2 + wbar[k, 2] ** 2 + wbar[k, 3] ** 2
        ie2 = 1.0 / (eta[k] * eta[k])
        alpha = ie2 * (wbar[k, 0] ** 2 + w1n2)
        acc = rt[k]
        for c in range(3):
            dv = dx[u + 1, c] if u + 1 < m else 0.0
            du = dx[u, c] if u >= 0 else 0.0
            acc -= ie2 * (-2.0 * wbar[k, 0] * wbar[k, 1 + c]) * (dv - du)
        dt[k] = acc / alpha
    _g(A, dx, dt, off, wl, wc)
    _winv(iwl, wbar, eta, wl, wc, dzl, dzc)
    m_, h = dzl.shape[0], dzl.shape[1]
    for j in range(m_):
        for i in range(h):
            dzl[j, i] -= bzl[j, i]
    for k in range(nt):
        for p in range(4):
            dzc[k, p] -= bzc[k, p]

def _kkt_ref(A, iwl, wbar, eta, L, C, off, bxx, bxt, bzl, bzc, dx, dt, dzl, dzc,
             wl, wc, rt, v6, ex, et, ezl, ezc, cx, ctt, czl, czc, rounds):  # pragma: no cover
    """``_kkt`` plus iterative refinement on the scaled system [0 G~^T; G~ -I] (the
    reduced matrix is ill-conditioned near the optimum, ~ 1 / mu, and a solve alone can
    leave 1e-3 of the right-hand side). At most REFINE rounds; stops at rounding level,
    and a round that does not shrink the residual is undone."""
    m, h = A.shape[0], A.shape[1]
    nt = wbar.shape[0]
    _kkt(A, iwl, wbar, eta, L, C, off, bxx, bxt, bzl, bzc, dx, dt, dzl, dzc, wl, wc, rt, v6)
    if rounds == 0:
        return
    bn = 0.0
    for j in range(m):
        for c in range(3):
            bn = max(bn, abs(bxx[j, c]))
        for i in range(h):
            bn = max(bn, abs(bzl[j, i]))
    for k in range(nt):
        bn = max(bn, abs(bxt[k]))
        for p in range(4):
            bn = max(bn, abs(bzc[k, p]))
    prev = np.inf
    for rnd in range(rounds + 1):
        # e = b - K d with K = [0 G~^T; G~ -I].
        _winv(iwl, wbar, eta, dzl, dzc, wl, wc)
        _gt(A, wl, wc, off, ex, et)
        en = 0.0
        for j in range(m):
            for c in range(3):
                ex[j, c] = bxx[j, c] - ex[j, c]
                en = max(en, abs(ex[j, c]))
        for k in range(nt):
            et[k] = bxt[k] - et[k]
            en = max(en, abs(et[k]))
        _g(A, dx, dt, off, wl, wc)
        _winv(iwl, wbar, eta, wl, wc, ezl, ezc)
        for j in range(m):
            for i in range(h):
                ezl[j, i] = bzl[j, i] - (ezl[j, i] - dzl[j, i])
                en = max(en, abs(ezl[j, i]))
        for k in range(nt):
            for p in range(4):
                ezc[k, p] = bzc[k, p] - (ezc[k, p] - dzc[k, p])
                en = max(en, abs(ezc[k, p]))
        if rnd > 0 and not en < prev:  # the last round did not help: undo it
            for j in range(m):
                for c in range(3):
                    dx[j, c] -= cx[j, c]
                for i in range(h):
                    dzl[j, i] -= czl[j, i]
            for k in range(nt):
                dt[k] -= ctt[k]
                for p in range(4):
                    dzc[k, p] -= czc[k, p]
            break
        if en <= 1e-11 * (1.0 + bn) or rnd == rounds:
            break
        prev = en
        _kkt(A, iwl, wbar, eta, L, C, off, ex, et, ezl, ezc, cx, ctt, czl, czc, wl, wc, rt,
             v6)
        for j in range(m):
            for c in range(3):
                dx[j, c] += cx[j, c]
            for i in range(h):
                dzl[j, i] += czl[j, i]
        for k in range(nt):
            dt[k] += ctt[k]
            for p in range(4):
                dzc[k, p] += czc[k, p]

def _soc_step(u0, u1, u2, u3, d0, d1, d2, d3):  # pragma: no cover - compiled
    """Largest a >= 0 with u + a d in SOC(4) (u interior); inf when unbounded."""
    nu = np.sqrt(u1 * u1 + u2 * u2 + u3 * u3)
    c = (u0 - nu) * (u0 + nu)
    a = d0 * d0 - (d1 * d1 + d2 * d2 + d3 * d3)
    b = u0 * d0 - (u1 * d1 + u2 * d2 + u3 * d3)
    disc = b * b - a * c
    if disc < 0.0 or (a > 0.0 and b >= 0.0):
        return np.inf
    den = -b + np.sqrt(disc)
    if den > 0.0:
        return c / den
    return np.inf

def _max_step(sl, sc, dsl, dsc):  # pragma: no cover - compiled
    """Largest step keeping (sl, sc) + a (dsl, dsc) in the cone."""
    # min over ds < 0 of s / -ds, kept as a fraction (num, den): no division per row.
    num = 1.0
    den = 0.0
    m, h = sl.shape[0], sl.shape[1]
    for j in range(m):
        for i in range(h):
            d = -dsl[j, i]
            if d > 0.0 and sl[j, i] * den < num * d:
                num = sl[j, i]
                den = d
    amax = num / den if den > 0.0 else np.inf
    for k in range(sc.shape[0]):
        amax = min(amax, _soc_step(sc[k, 0], sc[k, 1], sc[k, 2], sc[k, 3],
                                   dsc[k, 0], dsc[k, 1], dsc[k, 2], dsc[k, 3]))
    return amax

def _shift_in(sl, sc):  # pragma: no cover - compiled
    """CVXOPT's start: s += (1 + a) e when a = -min eigenvalue is not clearly negative."""
    m, h = sl.shape[0], sl.shape[1]
    a = -np.inf
    nrm = 0.0
    for j in range(m):
        for i in range(h):
            a = max(a, -sl[j, i])
            nrm += sl[j, i] * sl[j, i]
    for k in range(sc.shape[0]):
        a = max(a, np.sqrt(sc[k, 1] ** 2 + sc[k, 2] ** 2 + sc[k, 3] ** 2) - sc[k, 0])
        for p in range(4):
            nrm += sc[k, p] * sc[k, p]
    if a >= -1e-8 * max(np.sqrt(nrm), 1.0):
        for j in range(m):
            for i in range(h):
                sl[j, i] += 1.0 + a
        for k in range(sc.shape[0]):
            sc[k, 0] += 1.0 + a

def _nt_scaling(sl, sc, zl, zc, iwl, lam_l, ilam_l, wbar, eta, lam_c, ljl):
    # pragma: no cover - compiled
    """Nesterov-Todd scaling of (s, z): W z = W^-1 s = lambda. False when a point is not
    in the interior."""
    m, h = sl.shape[0], sl.shape[1]
    for j in range(m):
        for i in range(h):
            if not (sl[j, i] > 0.0 and zl[j, i] > 0.0):
                return False
            # lambda = sqrt(s z), W^-1 = sqrt(z / s) = z / lambda: one root, one division.
            lam_l[j, i] = np.sqrt(sl[j, i] * zl[j, i])
            ilam_l[j, i] = 1.0 / lam_l[j, i]
            iwl[j, i] = zl[j, i] * ilam_l[j, i]
    for k in range(sc.shape[0]):
        s0, z0 = sc[k, 0], zc[k, 0]
        sn1 = np.sqrt(sc[k, 1] ** 2 + sc[k, 2] ** 2 + sc[k, 3] ** 2)
        zn1 = np.sqrt(zc[k, 1] ** 2 + zc[k, 2] ** 2 + zc[k, 3] ** 2)
        sres = (s0 - sn1) * (s0 + sn1)
        zres = (z0 - zn1) * (z0 + zn1)
        if not (sres > 0.0 and zres > 0.0 and s0 > 0.0 and z0 > 0.0):
            return False
        sn = np.sqrt(sres)
        zn = np.sqrt(zres)
        dot = (sc[k, 0] * zc[k, 0] + sc[k, 1] * zc[k, 1] + sc[k, 2] * zc[k, 2]
               + sc[k, 3] * zc[k, 3]) / (sn * zn)
        gam = np.sqrt((1.0 + dot) / 2.0)
        for c in range(1, 4):
            wbar[k, c] = (sc[k, c] / sn - zc[k, c] / zn) / (2.0 * gam)
        # w0 from |w1| (w0^2 - |w1|^2 = 1 exactly: W is then exactly a cone automorphism).
        wbar[k, 0] = np.sqrt(1.0 + wbar[k, 1] ** 2 + wbar[k, 2] ** 2 + wbar[k, 3] ** 2)
        eta[k] = np.sqrt(sn / zn)
        # lambda = sqrt(sn zn) (gamma, ((gamma + z0') s1' + (gamma + s0') z1') /
        # (s0' + z0' + 2 gamma)) in the normalised s' = s / sn, z' = z / zn.
        rt_ = np.sqrt(sn * zn)
        ljl[k] = sn * zn
        lam_c[k, 0] = rt_ * gam
        den = s0 / sn + z0 / zn + 2.0 * gam
        for c in range(1, 4):
            lam_c[k, c] = rt_ * ((gam + z0 / zn) * sc[k, c] / sn
                                 + (gam + s0 / sn) * zc[k, c] / zn) / den
    return True


def _lin_cone(m, h, nt):  # pragma: no cover - compiled
    """Uninitialised scratch for one vector of the cone program: its linear part (m, h) (a row
    of h faces per corner) and its cone part (nt, 4) (one second-order cone per segment)."""
    return np.empty((m, h)), np.empty((nt, 4))


def _run(A, b, pl, pr, has_l, has_r, X, max_iter, tol):  # pragma: no cover - compiled
    """One run of m free corners (A (m, h, 3), b (m, h)) between the fixed corners pl, pr
    (when has_l / has_r). Writes X (m, 3); returns (status, iterations)."""
    m, h = A.shape[0], A.shape[1]
    off = -1 if has_l else 0
    nt = m - 1 + int(has_l) + int(has_r)
    hc = np.zeros((nt, 4))
    if has_l:  # segment 0: x_0 - pl
        for c in range(3):
            hc[0, 1 + c] -= pl[c]
    if has_r:  # last segment: pr - x_{m-1}
        for c in range(3):
            hc[nt - 1, 1 + c] += pr[c]
    hn = 0.0
    for j in range(m):
        for i in range(h):
            hn = max(hn, abs(b[j, i]))
    for k in range(nt):
        for p in range(4):
            hn = max(hn, abs(hc[k, p]))
    x = np.zeros((m, 3))
    t = np.zeros(nt)
    sl, sc = _lin_cone(m, h, nt)
    zl, zc = _lin_cone(m, h, nt)
    dx = np.empty((m, 3))
    dt = np.empty(nt)
    dsl, dsc = _lin_cone(m, h, nt)
    dzl, dzc = _lin_cone(m, h, nt)
    rxx = np.empty((m, 3))
    rxt = np.empty(nt)
    rzl, rzc = _lin_cone(m, h, nt)
    qzl, qzc = _lin_cone(m, h, nt)
    bzl, bzc = _lin_cone(m, h, nt)
    ul, uc = _lin_cone(m, h, nt)
    wl, wc = _lin_cone(m, h, nt)
    rt = np.empty(nt)
    Hl = np.ones((m, h))
    iwl = np.ones((m, h))
    lam_l = np.empty((m, h))
    ilam_l = np.empty((m, h))
    wbar = np.zeros((nt, 4))
    eta = np.ones(nt)
    for k in range(nt):
        wbar[k, 0] = 1.0
    lam_c = np.empty((nt, 4))
    ljl = np.empty(nt)  # lambda^T J lambda = sqrt(s^T J s z^T J z) per cone
    D = np.empty((m, 3, 3))
    B = np.empty((m, 3, 3))
    L = np.empty((m, 3, 3))
    C = np.empty((m, 3, 3))
    v6 = np.empty(6)
    ex = np.empty((m, 3))
    et = np.empty(nt)
    ezl = np.empty((m, h))
    ezc = np.empty((nt, 4))
    cx = np.empty((m, 3))
    ctt = np.empty(nt)
    czl = np.empty((m, h))
    czc = np.empty((nt, 4))
    zx = np.zeros((m, 3))
    zt = np.zeros(nt)
    ct = -np.ones(nt)

    # Start (CVXOPT): with W = I, the least-squares primal point (x, s = h - G x) and the
    # least-norm dual point (G^T y = -c), each shifted into the cone's interior.
    if not _factor(A, Hl, wbar, eta, off, D, B, L, C, v6):
        return 3, 0
    _kkt(A, iwl, wbar, eta, L, C, off, zx, zt, b, hc, x, t, sl, sc, wl, wc, rt, v6)
    for j in range(m):
        for i in range(h):
            sl[j, i] = -sl[j, i]
    for k in range(nt):
        for p in range(4):
            sc[k, p] = -sc[k, p]
    bzl[:, :] = 0.0
    bzc[:, :] = 0.0
    _kkt(A, iwl, wbar, eta, L, C, off, zx, ct, bzl, bzc, dx, dt, zl, zc, wl, wc, rt, v6)
    _shift_in(sl, sc)
    _shift_in(zl, zc)

    deg = m * h + nt
    for it in range(max_iter + 1):
        # Residuals: dual rx = G^T y + c, primal rz = G z + s - h.
        _gt(A, zl, zc, off, rxx, rxt)
        dres = 0.0
        for j in range(m):
            for c in range(3):
                dres = max(dres, abs(rxx[j, c]))
        for k in range(nt):
            rxt[k] += 1.0
            dres = max(dres, abs(rxt[k]))
        _g(A, x, t, off, rzl, rzc)
        pres = 0.0
        gap = 0.0
        pobj = 0.0
        dobj = 0.0
        for j in range(m):
            for i in range(h):
                rzl[j, i] += sl[j, i] - b[j, i]
                pres = max(pres, abs(rzl[j, i]))
                gap += sl[j, i] * zl[j, i]
                dobj -= b[j, i] * zl[j, i]
        for k in range(nt):
            pobj += t[k]
            for p in range(4):
                rzc[k, p] += sc[k, p] - hc[k, p]
                pres = max(pres, abs(rzc[k, p]))
                gap += sc[k, p] * zc[k, p]
                dobj -= hc[k, p] * zc[k, p]
        if not (np.isfinite(pres) and np.isfinite(dres) and np.isfinite(gap)):
            return 2, it
        # Stopping test: Clarabel's residuals relative to the data and the iterates' size
        # (inf-norms); CVXOPT's gap s . y, absolute or relative to the objective (|pobj -
        # dobj| carries the dual residual times |x| ~ 1e2 mm, which the normal equations
        # cannot push below ~1e-8 when mu ~ 1e-12).
        nx_ = 0.0
        for j in range(m):
            for c in range(3):
                nx_ = max(nx_, abs(x[j, c]))
        nz_ = 0.0
        ns_ = 0.0
        for j in range(m):
            for i in range(h):
                nz_ = max(nz_, abs(zl[j, i]))
                ns_ = max(ns_, abs(sl[j, i]))
        for k in range(nt):
            nx_ = max(nx_, abs(t[k]))
            for p in range(4):
                nz_ = max(nz_, abs(zc[k, p]))
                ns_ = max(ns_, abs(sc[k, p]))
        gap_abs = gap
        if (pres <= tol * max(1.0, hn + nx_ + ns_) and dres <= tol * max(1.0, 1.0 + nx_ + nz_)
                and (gap_abs <= tol
                     or gap_abs <= tol * max(1.0, min(abs(pobj), abs(dobj))))):
            for j in range(m):
                for c in range(3):
                    X[j, c] = x[j, c]
            return 0, it
        if it == max_iter:
            break
        if not _nt_scaling(sl, sc, zl, zc, iwl, lam_l, ilam_l, wbar, eta, lam_c, ljl):
            return 2, it
        for j in range(m):
            for i in range(h):
                Hl[j, i] = iwl[j, i] * iwl[j, i]
        if not _factor(A, Hl, wbar, eta, off, D, B, L, C, v6):
            return 3, it
        mu = gap / deg
        # Refinement only once the gap is small: before, the Newton system is well
        # conditioned and a direction a little off costs nothing; after, it matters.
        rounds = REFINE if gap <= REFINE_BELOW * max(1.0, abs(pobj)) else 0
        for j in range(m):
            for c in range(3):
                rxx[j, c] = -rxx[j, c]
        for k in range(nt):
            rxt[k] = -rxt[k]
        _winv(iwl, wbar, eta, rzl, rzc, qzl, qzc)  # W^-1 rz
        # Predictor (affine): lambda o (ds~ + dz~) = -lambda o lambda, i.e. ds~ = -lambda
        # - dz~ and bz~ = W^-1 (-rz + s) = -W^-1 rz + lambda.
        for j in range(m):
            for i in range(h):
                bzl[j, i] = -qzl[j, i] + lam_l[j, i]
        for k in range(nt):
            for p in range(4):
                bzc[k, p] = -qzc[k, p] + lam_c[k, p]
        _kkt_ref(A, iwl, wbar, eta, L, C, off, rxx, rxt, bzl, bzc, dx, dt, dzl, dzc,
                 wl, wc, rt, v6, ex, et, ezl, ezc, cx, ctt, czl, czc, rounds)
        for j in range(m):
            for i in range(h):
                dsl[j, i] = -lam_l[j, i] - dzl[j, i]
        for k in range(nt):
            for p in range(4):
                dsc[k, p] = -lam_c[k, p] - dzc[k, p]
        # Step lengths in the scaled space (W maps the cone onto itself).
        a = min(1.0, _max_step(lam_l, lam_c, dsl, dsc), _max_step(lam_l, lam_c, dzl, dzc))
        gap_a = 0.0
        for j in range(m):
            for i in range(h):
                gap_a += (lam_l[j, i] + a * dsl[j, i]) * (lam_l[j, i] + a * dzl[j, i])
        for k in range(nt):
            for p in range(4):
                gap_a += (lam_c[k, p] + a * dsc[k, p]) * (lam_c[k, p] + a * dzc[k, p])
        sigma = min(1.0, max(0.0, gap_a / gap)) ** 3
        # Corrector: r = -lambda o lambda - ds~a o dz~a + sigma mu e; u = lambda \ r;
        # then ds~ = u - dz~ and bz~ = -W^-1 rz - u.
        for j in range(m):
            for i in range(h):
                r = (-lam_l[j, i] * lam_l[j, i] - dsl[j, i] * dzl[j, i] + sigma * mu)
                ul[j, i] = r * ilam_l[j, i]
        for k in range(nt):
            l0 = lam_c[k, 0]
            ddot = 0.0
            ldot = 0.0
            for p in range(4):
                ddot += dsc[k, p] * dzc[k, p]
                ldot += lam_c[k, p] * lam_c[k, p]
            r0 = -ldot - ddot + sigma * mu
            for c in range(1, 4):  # uc[k, 1:] holds r1 until u1 replaces it
                uc[k, c] = (-2.0 * l0 * lam_c[k, c]
                            - (dsc[k, 0] * dzc[k, c] + dzc[k, 0] * dsc[k, c]))
            # u = lambda \ r: u0 = (l0 r0 - l1.r1) / (lambda^T J lambda), u1 = (r1 - u0 l1) / l0.
            l1r1 = lam_c[k, 1] * uc[k, 1] + lam_c[k, 2] * uc[k, 2] + lam_c[k, 3] * uc[k, 3]
            u0 = (l0 * r0 - l1r1) / ljl[k]
            uc[k, 0] = u0
            for c in range(1, 4):
                uc[k, c] = (uc[k, c] - u0 * lam_c[k, c]) / l0
        for j in range(m):
            for i in range(h):
                bzl[j, i] = -qzl[j, i] - ul[j, i]
        for k in range(nt):
            for p in range(4):
                bzc[k, p] = -qzc[k, p] - uc[k, p]
        _kkt_ref(A, iwl, wbar, eta, L, C, off, rxx, rxt, bzl, bzc, dx, dt, dzl, dzc,
                 wl, wc, rt, v6, ex, et, ezl, ezc, cx, ctt, czl, czc, rounds)
        for j in range(m):
            for i in range(h):
                dsl[j, i] = ul[j, i] - dzl[j, i]
        for k in range(nt):
            for p in range(4):
                dsc[k, p] = uc[k, p] - dzc[k, p]
        # The update in the unscaled space, additive: ds from the primal equation
        # (ds = -rz - G dz, so the primal residual shrinks by exactly 1 - a; W (lambda +
        # a ds~) would carry W's rounding, ~ 1 / mu, into it), dy = W^-1 dy~.
        _g(A, dx, dt, off, dsl, dsc)
        for j in range(m):
            for i in range(h):
                dsl[j, i] = -rzl[j, i] - dsl[j, i]
        for k in range(nt):
            for p in range(4):
                dsc[k, p] = -rzc[k, p] - dsc[k, p]
        _winv(iwl, wbar, eta, dzl, dzc, wl, wc)
        a = min(1.0, STEP * min(_max_step(sl, sc, dsl, dsc), _max_step(zl, zc, wl, wc)))
        for j in range(m):
            for c in range(3):
                x[j, c] += a * dx[j, c]
            for i in range(h):
                sl[j, i] += a * dsl[j, i]
                zl[j, i] += a * wl[j, i]
        for k in range(nt):
            t[k] += a * dt[k]
            for p in range(4):
                sc[k, p] += a * dsc[k, p]
                zc[k, p] += a * wc[k, p]
    return 1, max_iter

def _solve(P, free, HA, Hb, shift, tighten, X, info, max_iter, tol):  # pragma: no cover
    """Every run of free corners, with the half-spaces HA x <= Hb - HA . shift - tighten |HA|
    (P centred by shift); info = (worst status, most iterations of a run, total iterations,
    runs)."""
    n = P.shape[0]
    bt = np.empty((HA.shape[0], HA.shape[1]))
    for j in range(HA.shape[0]):
        for i in range(HA.shape[1]):
            a0, a1, a2 = HA[j, i, 0], HA[j, i, 1], HA[j, i, 2]
            bt[j, i] = (Hb[j, i] - (a0 * shift[0] + a1 * shift[1] + a2 * shift[2])
                        - tighten * np.sqrt(a0 * a0 + a1 * a1 + a2 * a2))
    info[0] = 0
    info[1] = 0
    info[2] = 0
    info[3] = 0
    j0 = 0
    k = 0
    empty = np.zeros(3)
    while k < n:
        if not free[k]:
            k += 1
            continue
        k1 = k
        while k1 + 1 < n and free[k1 + 1]:
            k1 += 1
        m = k1 - k + 1
        has_l = k > 0
        has_r = k1 < n - 1
        pl = P[k - 1] if has_l else empty
        pr = P[k1 + 1] if has_r else empty
        st, its = _run(HA[j0:j0 + m], bt[j0:j0 + m], pl, pr, has_l, has_r,
                       X[j0:j0 + m], max_iter, tol)
        info[0] = max(info[0], st)
        info[1] = max(info[1], its)
        info[2] += its
        info[3] += 1
        j0 += m
        k = k1 + 1
    return info[0]

def _npsum(a):  # pragma: no cover - compiled
    """sum(a) in numpy's order (its pairwise sum: sequential below 8 terms, 8 interleaved
    partial sums up to 128; above, a chain no router makes, the 8 partial sums run over all
    of a), so a length differs from ``crossing._length``'s by at most what einsum's squared
    norms do: an ulp or two (3e-16 relative on the router's solves)."""
    n = a.shape[0]
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[0], a[1], a[2], a[3]
    r4, r5, r6, r7 = a[4], a[5], a[6], a[7]
    i = 8
    while i < n - (n % 8):
        r0 += a[i]
        r1 += a[i + 1]
        r2 += a[i + 2]
        r3 += a[i + 3]
        r4 += a[i + 4]
        r5 += a[i + 5]
        r6 += a[i + 6]
        r7 += a[i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[i]
        i += 1
    return res

def _polyline(P0, free, HA, Hb, tighten, out, fl, max_iter, tol):  # pragma: no cover
    """``crossing.shortest_polyline``'s arithmetic around ``_solve`` in one call (each numpy
    call it replaces cost about as much as a solver iteration): the centring shift (P0's
    mean, summed in corner order like numpy's ``mean(axis=0)``), the solve, out (n, 3) = P0
    with the free corners replaced by the optimum (the fixed ones copied, not shifted and
    back), and fl (4,) = (length of P0, length of out, the largest violation
    ``HA[j] . out_j - Hb[j]`` of the UNtightened half-spaces, -inf when there are none, the
    corner index of its first occurrence). Returns the status of ``_solve``."""
    n = P0.shape[0]
    nf = HA.shape[0]
    shift = np.zeros(3)
    for k in range(n):
        for c in range(3):
            shift[c] += P0[k, c]
    for c in range(3):
        shift[c] /= n
    P = np.empty((n, 3))
    for k in range(n):
        for c in range(3):
            P[k, c] = P0[k, c] - shift[c]
    X = np.zeros((nf, 3))
    info = np.zeros(4, dtype=np.int64)
    st = _solve(P, free, HA, Hb, shift, tighten, X, info, max_iter, tol)
    j = 0
    worst = -np.inf
    kw = -1
    for k in range(n):
        if free[k]:
            for c in range(3):
                out[k, c] = X[j, c] + shift[c]
            for i in range(HA.shape[1]):
                v = (HA[j, i, 0] * out[k, 0] + HA[j, i, 1] * out[k, 1]
                     + HA[j, i, 2] * out[k, 2]) - Hb[j, i]
                if v > worst:
                    worst = v
                    kw = k
            j += 1
        else:
            for c in range(3):
                out[k, c] = P0[k, c]
    s0 = np.empty(max(n - 1, 0))
    s1 = np.empty(max(n - 1, 0))
    for k in range(n - 1):
        a0 = P0[k + 1, 0] - P0[k, 0]
        a1 = P0[k + 1, 1] - P0[k, 1]
        a2 = P0[k + 1, 2] - P0[k, 2]
        s0[k] = np.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
        a0 = out[k + 1, 0] - out[k, 0]
        a1 = out[k + 1, 1] - out[k, 1]
        a2 = out[k + 1, 2] - out[k, 2]
        s1[k] = np.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    l0 = _npsum(s0)
    l1 = _npsum(s1)
    fl[0] = l0
    fl[1] = l1
    fl[2] = worst
    fl[3] = kw
    return st
