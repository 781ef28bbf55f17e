"""The warm-started IK along a straight leg, compiled by numba: ``kinematics.ik_along_segment``'s
per-sample loop without the Python around each Pinocchio call.

Same algorithm, step for step, as the interpreted loop (``kinematics._interpreted_samples``,
Pinocchio): per sample, Newton from the linear extrapolation of the last two samples on the SE(3)
log error, the damped least-squares step ``J^T (J J^T + lambda^2 I)^-1 err`` with J the LOCAL
tool-frame Jacobian, joint limits by projection, then the joint-step and manipulability checks.
Here the forward kinematics and the Jacobian are computed from the serial-chain arrays of
``kinematics._chain`` (equal to Pinocchio to rounding), ``log6`` by its closed form (Pinocchio's
formula and Taylor branch), the 6x6 solve by Cholesky and the determinant by LU with partial
pivoting. The iterates differ from Pinocchio's only by rounding, so the joint paths agree to
~1e-10 deg and the verdicts are the same (tests/robot/test_kinematics.py, against the frozen
reference). A sample whose warm Newton fails is handed back (``NEED_PY``): the caller's
interpreted path runs the exact Jlog6 fallback for that one sample and resumes here.

Units: metres and radians (Pinocchio's; this is inside the adapter). numba is imported lazily
and the kernel compiled with ``cache=True`` (once after an install, then loaded in ~1 s), so a
one-off command does not pay for it: the compiled loop is used once ``warm()`` was called (a
long-running process: the benchmarks do; the batch workers' warm-up does not yet), the
interpreted one otherwise. ``joint_transforms_many`` (the collision check's batched FK) uses
``_fk_many`` here the same way. No fastmath. The two runtimes agree to rounding, not bit for
bit: a process that warmed the kernel and one that did not give the same verdicts and joint
paths equal to ~1e-11 deg.
"""
from __future__ import annotations

import numpy as np

from planner.model import jit

__all__ = ["DONE", "JUMP", "NEED_PY", "SINGULAR", "UNREACHABLE", "loaded", "run", "warm"]

#: Status of a run: all samples done; sample i unreachable, a joint jump at i, a singularity at
#: i; sample i needs the interpreted path (the exact fallback).
DONE, UNREACHABLE, JUMP, SINGULAR, NEED_PY = 0, 1, 2, 3, 4

_KERNEL = None
_FK_MANY = None
#: the module's functions compiled by ``_load``, callees first (numba resolves each callee
#: among this module's globals when it compiles the caller)
_COMPILED = ("_fk", "_log6", "_jacobian", "_absdet", "_gram", "_yoshikawa", "_cholesky_solve", "_samples",
             "_fk_many")


def _fk(Q, parents, Rpl, tpl, axis, prism, iq, fj, Rf, tf, oR, ot, Rt, tt, M, R0, t0):  # pragma: no cover
    """Placements of every joint into oR (nj, 3, 3), ot (nj, 3) and of the tool frame into Rt,
    tt at Q (rad / m), relative to the frame where the root (joint 0) is at R0, t0; Pinocchio's
    composition oMi = oMparent * placement * motion. ``M`` (3, 3) scratch."""
    nj = parents.shape[0]
    for a in range(3):
        for b in range(3):
            oR[0, a, b] = R0[a, b]
        ot[0, a] = t0[a]
    for j in range(1, nj):
        p = parents[j]
        th = Q[iq[j]]
        ux, uy, uz = axis[j, 0], axis[j, 1], axis[j, 2]
        if prism[j]:  # placement, then a translation th along the axis
            for a in range(3):
                for b in range(3):
                    M[a, b] = Rpl[j, a, b]
            l0 = tpl[j, 0] + (Rpl[j, 0, 0] * ux + Rpl[j, 0, 1] * uy + Rpl[j, 0, 2] * uz) * th
            l1 = tpl[j, 1] + (Rpl[j, 1, 0] * ux + Rpl[j, 1, 1] * uy + Rpl[j, 1, 2] * uz) * th
            l2 = tpl[j, 2] + (Rpl[j, 2, 0] * ux + Rpl[j, 2, 1] * uy + Rpl[j, 2, 2] * uz) * th
        else:  # placement, then a rotation th about the axis (Rodrigues)
            s, c = np.sin(th), np.cos(th)
            v = 1.0 - c
            r00, r01, r02 = c + ux * ux * v, ux * uy * v - uz * s, ux * uz * v + uy * s
            r10, r11, r12 = uy * ux * v + uz * s, c + uy * uy * v, uy * uz * v - ux * s
            r20, r21, r22 = uz * ux * v - uy * s, uz * uy * v + ux * s, c + uz * uz * v
            for a in range(3):
                pa0, pa1, pa2 = Rpl[j, a, 0], Rpl[j, a, 1], Rpl[j, a, 2]
                M[a, 0] = pa0 * r00 + pa1 * r10 + pa2 * r20
                M[a, 1] = pa0 * r01 + pa1 * r11 + pa2 * r21
                M[a, 2] = pa0 * r02 + pa1 * r12 + pa2 * r22
            l0, l1, l2 = tpl[j, 0], tpl[j, 1], tpl[j, 2]
        for a in range(3):
            o0, o1, o2 = oR[p, a, 0], oR[p, a, 1], oR[p, a, 2]
            for b in range(3):
                oR[j, a, b] = o0 * M[0, b] + o1 * M[1, b] + o2 * M[2, b]
            ot[j, a] = o0 * l0 + o1 * l1 + o2 * l2 + ot[p, a]
    for a in range(3):
        o0, o1, o2 = oR[fj, a, 0], oR[fj, a, 1], oR[fj, a, 2]
        for b in range(3):
            Rt[a, b] = o0 * Rf[0, b] + o1 * Rf[1, b] + o2 * Rf[2, b]
        tt[a] = o0 * tf[0] + o1 * tf[1] + o2 * tf[2] + ot[fj, a]


def _log6(Rt, tt, Rd, pd, err):  # pragma: no cover
    """err (6,) = log6(oMf^-1 oMdes) as (v, w), Pinocchio's closed form and Taylor branches.
    False near a half turn of error (the caller's Pinocchio path handles it)."""
    # R = Rt^T Rd, p = Rt^T (pd - tt)
    d0, d1, d2 = pd[0] - tt[0], pd[1] - tt[1], pd[2] - tt[2]
    px = Rt[0, 0] * d0 + Rt[1, 0] * d1 + Rt[2, 0] * d2
    py = Rt[0, 1] * d0 + Rt[1, 1] * d1 + Rt[2, 1] * d2
    pz = Rt[0, 2] * d0 + Rt[1, 2] * d1 + Rt[2, 2] * d2
    R00 = Rt[0, 0] * Rd[0, 0] + Rt[1, 0] * Rd[1, 0] + Rt[2, 0] * Rd[2, 0]
    R11 = Rt[0, 1] * Rd[0, 1] + Rt[1, 1] * Rd[1, 1] + Rt[2, 1] * Rd[2, 1]
    R22 = Rt[0, 2] * Rd[0, 2] + Rt[1, 2] * Rd[1, 2] + Rt[2, 2] * Rd[2, 2]
    R21 = Rt[0, 2] * Rd[0, 1] + Rt[1, 2] * Rd[1, 1] + Rt[2, 2] * Rd[2, 1]
    R12 = Rt[0, 1] * Rd[0, 2] + Rt[1, 1] * Rd[1, 2] + Rt[2, 1] * Rd[2, 2]
    R02 = Rt[0, 0] * Rd[0, 2] + Rt[1, 0] * Rd[1, 2] + Rt[2, 0] * Rd[2, 2]
    R20 = Rt[0, 2] * Rd[0, 0] + Rt[1, 2] * Rd[1, 0] + Rt[2, 2] * Rd[2, 0]
    R10 = Rt[0, 1] * Rd[0, 0] + Rt[1, 1] * Rd[1, 0] + Rt[2, 1] * Rd[2, 0]
    R01 = Rt[0, 0] * Rd[0, 1] + Rt[1, 0] * Rd[1, 1] + Rt[2, 0] * Rd[2, 1]
    t = np.arccos(min(max((R00 + R11 + R22 - 1.0) / 2.0, -1.0), 1.0))
    if t < 1e-4:  # theta / (2 sin theta), by its series
        f = 0.5 + t * t / 12.0
    elif t < np.pi - 1e-2:
        f = t / (2.0 * np.sin(t))
    else:
        return False
    wx, wy, wz = f * (R21 - R12), f * (R02 - R20), f * (R10 - R01)
    t = np.sqrt(wx * wx + wy * wy + wz * wz)
    t2 = t * t
    if t < 1e-4:
        alpha = 1.0 - t2 / 12.0 - t2 * t2 / 720.0
        beta = 1.0 / 12.0 + t2 / 720.0
    else:
        st, ct = np.sin(t), np.cos(t)
        alpha = t * st / (2.0 * (1.0 - ct))
        beta = 1.0 / t2 - st / (2.0 * t * (1.0 - ct))
    wp = beta * (wx * px + wy * py + wz * pz)
    err[0] = alpha * px - 0.5 * (wy * pz - wz * py) + wp * wx
    err[1] = alpha * py - 0.5 * (wz * px - wx * pz) + wp * wy
    err[2] = alpha * pz - 0.5 * (wx * py - wy * px) + wp * wz
    err[3] = wx
    err[4] = wy
    err[5] = wz
    return True


def _jacobian(oR, ot, axis, prism, iq, support, Rt, tt, J):  # pragma: no cover
    """J (6, nq): the LOCAL Jacobian of the tool frame (linear, angular) at the placements
    oR, ot, Rt, tt; ``support`` the joints that move the tool frame."""
    J[:, :] = 0.0
    for j in support:
        wx = oR[j, 0, 0] * axis[j, 0] + oR[j, 0, 1] * axis[j, 1] + oR[j, 0, 2] * axis[j, 2]
        wy = oR[j, 1, 0] * axis[j, 0] + oR[j, 1, 1] * axis[j, 1] + oR[j, 1, 2] * axis[j, 2]
        wz = oR[j, 2, 0] * axis[j, 0] + oR[j, 2, 1] * axis[j, 1] + oR[j, 2, 2] * axis[j, 2]
        if prism[j]:
            vx, vy, vz = wx, wy, wz
            wx = wy = wz = 0.0
        else:
            dx, dy, dz = tt[0] - ot[j, 0], tt[1] - ot[j, 1], tt[2] - ot[j, 2]
            vx, vy, vz = wy * dz - wz * dy, wz * dx - wx * dz, wx * dy - wy * dx
        c = iq[j]
        for a in range(3):
            J[a, c] = Rt[0, a] * vx + Rt[1, a] * vy + Rt[2, a] * vz
            J[3 + a, c] = Rt[0, a] * wx + Rt[1, a] * wy + Rt[2, a] * wz


def _absdet(A):  # pragma: no cover
    """|det A| of a square A by LU with partial pivoting (A is overwritten)."""
    n = A.shape[0]
    det = 1.0
    for c in range(n):
        piv = c
        for r in range(c + 1, n):
            if abs(A[r, c]) > abs(A[piv, c]):
                piv = r
        if A[piv, c] == 0.0:
            return 0.0
        if piv != c:
            for b in range(n):
                tmp = A[c, b]
                A[c, b] = A[piv, b]
                A[piv, b] = tmp
        det *= A[c, c]
        for r in range(c + 1, n):
            f = A[r, c] / A[c, c]
            for b in range(c + 1, n):
                A[r, b] -= f * A[c, b]
    return abs(det)


def _gram(J, nq, S):  # pragma: no cover
    """S (6, 6) = J J^T of J (6, nq), each entry summed over the joints in order (the
    manipulability and the damped step use the same products)."""
    for a in range(6):
        for b in range(6):
            x = 0.0
            for c in range(nq):
                x += J[a, c] * J[b, c]
            S[a, b] = x


def _yoshikawa(J, S):  # pragma: no cover
    """sqrt(det(J J^T)) of J (6, nq): |det J| when square. ``S`` (6, 6) scratch."""
    nq = J.shape[1]
    if nq == 6:
        for a in range(6):
            for b in range(6):
                S[a, b] = J[a, b]
        return _absdet(S)
    _gram(J, nq, S)
    return np.sqrt(max(_absdet(S), 0.0))


def _cholesky_solve(A, b, x, L, y):  # pragma: no cover
    """x = A^-1 b for A (6, 6) symmetric positive definite; False when it is not. L, y scratch."""
    n = A.shape[0]
    for i in range(n):
        for j in range(i + 1):
            s = A[i, j]
            for m in range(j):
                s -= L[i, m] * L[j, m]
            if i == j:
                if s <= 0.0:
                    return False
                L[i, i] = np.sqrt(s)
            else:
                L[i, j] = s / L[j, j]
    for i in range(n):
        s = b[i]
        for m in range(i):
            s -= L[i, m] * y[m]
        y[i] = s / L[i, i]
    for i in range(n - 1, -1, -1):
        s = y[i]
        for m in range(i + 1, n):
            s -= L[m, i] * x[m]
        x[i] = s / L[i, i]
    return True


def _samples(i0, out, Rm, pm, parents, Rpl, tpl, axis, prism, iq, support, fj, Rf, tf,
             lo, hi, jumps, tol_p, tol_r, damping, max_iter, w_min, min_w):  # pragma: no cover
    """Samples i0.. of the leg into out[i + 1] (out[0] the start), model units. Returns
    ``(status, i, min_w, w_i)``: the sample it stopped at and its manipulability."""
    k = Rm.shape[0]
    nq = out.shape[1]
    nj = parents.shape[0]
    oR = np.empty((nj, 3, 3))
    ot = np.empty((nj, 3))
    Rt = np.empty((3, 3))
    tt = np.empty(3)
    M = np.empty((3, 3))
    err = np.empty(6)
    J = np.zeros((6, nq))
    A = np.empty((6, 6))
    L = np.zeros((6, 6))
    x = np.empty(6)
    y = np.empty(6)
    q = np.empty(nq)
    I3 = np.eye(3)
    z3 = np.zeros(3)
    for i in range(i0, k):
        # the prediction: the previous sample, or the linear extrapolation of the last two
        for c in range(nq):
            q[c] = out[i, c] if i < 2 else min(max(2.0 * out[i, c] - out[i - 1, c], lo[c]), hi[c])
        ok = False
        have_j = False
        for it in range(max_iter + 1):
            _fk(q, parents, Rpl, tpl, axis, prism, iq, fj, Rf, tf, oR, ot, Rt, tt, M, I3, z3)
            if not _log6(Rt, tt, Rm[i], pm[i], err):
                return NEED_PY, i, min_w, 0.0
            if (np.sqrt(err[0] * err[0] + err[1] * err[1] + err[2] * err[2]) < tol_p
                    and np.sqrt(err[3] * err[3] + err[4] * err[4] + err[5] * err[5]) < tol_r):
                if not have_j:
                    _jacobian(oR, ot, axis, prism, iq, support, Rt, tt, J)
                ok = True
                break
            if it == max_iter:
                break
            _jacobian(oR, ot, axis, prism, iq, support, Rt, tt, J)
            have_j = True
            _gram(J, nq, A)
            for a in range(6):
                A[a, a] += damping
            if not _cholesky_solve(A, err, x, L, y):
                return NEED_PY, i, min_w, 0.0
            for c in range(nq):
                d = 0.0
                for a in range(6):
                    d += J[a, c] * x[a]
                q[c] = min(max(q[c] + d, lo[c]), hi[c])
        if not ok:
            if i >= 2:  # the exact (Jlog6) Newton from the previous sample: interpreted
                return NEED_PY, i, min_w, 0.0
            return UNREACHABLE, i, min_w, 0.0
        w = _yoshikawa(J, A)
        min_w = min(min_w, w)
        jump = False
        for c in range(nq):
            out[i + 1, c] = q[c]
            if abs(q[c] - out[i, c]) > jumps[c]:
                jump = True
        if jump:
            return JUMP, i, min_w, w
        if w < w_min:
            return SINGULAR, i, min_w, w
    return DONE, k, min_w, 0.0


def _fk_many(Q, parents, Rpl, tpl, axis, prism, iq, R0, t0, R, t):  # pragma: no cover
    """Joint placements for many configurations: Q (k, nq) rad / m -> R (k, nj, 3, 3), t
    (k, nj, 3) m, the root at R0, t0 (the robot's base in the world)."""
    Rt = np.empty((3, 3))
    tt = np.empty(3)
    M = np.empty((3, 3))
    for c in range(Q.shape[0]):
        _fk(Q[c], parents, Rpl, tpl, axis, prism, iq, 0, R0, t0, R[c], t[c], Rt, tt, M, R0, t0)


def _load():
    """Compile (or load from the cache) the kernel (``planner.model.jit``); None without numba."""
    if not jit.compile_globals(globals(), _COMPILED):
        return None
    # the switch set last: ``loaded()`` (tests switch the compiled loop off by it)
    return {"_FK_MANY": _fk_many, "_KERNEL": _samples}


def _smoke() -> None:
    """Tiny calls (one revolute joint): numba compiles or loads on the first call."""
    fk_many(np.zeros((1, 1)), np.zeros(2, np.int64), np.stack([np.eye(3)] * 2), np.zeros((2, 3)),
            np.array([[0.0, 0, 1], [0.0, 0, 1]]), np.zeros(2, np.bool_), np.zeros(2, np.int64),
            np.eye(3), np.zeros(3))
    out = np.zeros((2, 1))
    run(0, out, np.eye(3)[None], np.zeros((1, 3)), np.zeros(2, np.int64), np.stack([np.eye(3)] * 2),
        np.zeros((2, 3)), np.array([[0.0, 0, 1], [0.0, 0, 1]]), np.zeros(2, np.bool_),
        np.zeros(2, np.int64), np.array([1], np.int64), 1, np.eye(3), np.zeros(3), np.full(1, -1.0),
        np.full(1, 1.0), np.full(1, 1.0), 1e-6, 1e-5, 1e-6, 1, 1e-3, np.inf)


_K = jit.Kernel(globals(), _load, smoke=_smoke)
#: ``loaded()``: True once ``warm()`` has loaded the compiled loop (then ``ik_along_segment``
#: uses it); ``warm()``: for long-running processes that answer many queries
_build, loaded, warm = _K.get, _K.loaded, _K.warm


def fk_many(Q, parents, Rpl, tpl, axis, prism, iq, R0, t0):
    """The compiled ``_fk_many`` (``warm()`` first): ``(R (k, nj, 3, 3), t (k, nj, 3) m)``."""
    k, nj = Q.shape[0], parents.shape[0]
    R = np.empty((k, nj, 3, 3))
    t = np.empty((k, nj, 3))
    _FK_MANY(np.ascontiguousarray(Q, dtype=np.float64), parents, Rpl, tpl, axis, prism, iq, R0, t0, R, t)
    return R, t


def run(i0, out, Rm, pm, parents, Rpl, tpl, axis, prism, iq, support, fj, Rf, tf, lo, hi, jumps,
        tol_p, tol_r, damping, max_iter, w_min, min_w):
    """The compiled ``_samples`` (``warm()`` first). Arrays float64 / int64 / bool, C order."""
    return _KERNEL(int(i0), out, Rm, pm, parents, Rpl, tpl, axis, prism, iq, support, int(fj), Rf, tf,
                   lo, hi, jumps, float(tol_p), float(tol_r), float(damping), int(max_iter),
                   float(w_min), float(min_w))
