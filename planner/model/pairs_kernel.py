"""The intersecting pairs of a set's boxes in compiled code (numba, ``planner.model.jit``).

``WorkspaceSet.intersecting_positions`` = the pairs whose world bounding boxes overlap (closed)
and that ``geometry.boxes_intersect`` (the separating-axis test) says intersect. Here, one
kernel runs both tests pair by pair, without the ~1 kB of numpy temporaries per pair:

* the bounding boxes are ``geometry.boxes_aabb``'s (computed here with the same sums in the
  same order) and overlap as in ``geometry.aabb_overlap_pairs`` (its exact test, closed);
  the candidates come from a sweep along x (sets up to ``SWEEP_MAX``; larger ones: its k-d
  tree) — a superset of the overlapping pairs either way, so the same pairs;
* the separating-axis test is ``boxes_intersect``'s, in box A's frame, but it decides a pair
  only when every axis is far from every threshold of that test: a margin beyond twice its
  rounding band, an axis norm outside [0.4e-9, 2.1e-9] (its "not an axis" and "near the
  threshold" limits are 1e-9, 0.5e-9 and 2e-9). Its rounding differs from numpy's by ~1e-16 of
  the coordinates, far inside those bands, so a decided pair gets ``boxes_intersect``'s answer;
  every other pair (touching faces, parallel-edge axes at the threshold) is answered by
  ``boxes_intersect`` itself. The pairs are therefore the numpy path's, exactly
  (tests/routing/test_build_kernel.py compares them on random, touching and peer sets).

numba is loaded only when asked (``warm``) or when a set is large enough to pay its start-up
(``MIN_BOXES_TO_LOAD``), so a one-off CLI call on a small cell keeps the numpy path.
"""
from __future__ import annotations

import math

import numpy as np

from planner.model import jit

__all__ = ["MIN_BOXES_TO_LOAD", "SWEEP_MAX", "loaded", "pair_verdicts", "set_pairs", "warm",
           "worth_it"]

_KERNEL = None

#: Sets of at most this many boxes take their candidates from the kernel's sweep along x
#: (1.2 ms with the exact tests at 1,000 random boxes, against 2.1 ms for the k-d tree alone);
#: larger ones from the k-d tree (the sweep meets ~m^(5/3) pairs: 45 ms at 10,000, the tree 30).
SWEEP_MAX = 2_000

#: Boxes from which a fresh process loads numba for the pairs (its start-up, ~0.5–1 s, is more
#: than the numpy pairs cost below this: ~0.1 s at 10,000 sparse boxes).
MIN_BOXES_TO_LOAD = 50_000


def _sat_verdict(oa, Ra, da, ob, Rb, db, eps, w, C, t, L):
    """0: separated, 1: intersecting, 2: too close to a threshold of ``boxes_intersect`` to
    decide here. One pair: o (3,), R (3, 3), d (3,) mm; eps mm. w, t, L (3,), C (3, 3):
    scratch (allocated once per call of the loops: an allocation per pair cost more than the
    test)."""
    ha0, ha1, ha2 = da[0] / 2.0, da[1] / 2.0, da[2] / 2.0
    hb0, hb1, hb2 = db[0] / 2.0, db[1] / 2.0, db[2] / 2.0
    for i in range(3):
        w[i] = (ob[i] + (Rb[i, 0] * hb0 + Rb[i, 1] * hb1 + Rb[i, 2] * hb2)
                - oa[i] - (Ra[i, 0] * ha0 + Ra[i, 1] * ha1 + Ra[i, 2] * ha2))
    # C column j: B's axis j in A's frame; t: the centre offset in A's frame
    for i in range(3):
        t[i] = Ra[0, i] * w[0] + Ra[1, i] * w[1] + Ra[2, i] * w[2]
        for j in range(3):
            C[i, j] = Ra[0, i] * Rb[0, j] + Ra[1, i] * Rb[1, j] + Ra[2, i] * Rb[2, j]
    scale = (abs(t[0]) + abs(t[1]) + abs(t[2]) + ha0 + ha1 + ha2 + hb0 + hb1 + hb2
             + abs(eps) + 1.0)
    unsure = False
    for a in range(15):
        if a < 3:
            L[0] = 1.0 if a == 0 else 0.0
            L[1] = 1.0 if a == 1 else 0.0
            L[2] = 1.0 if a == 2 else 0.0
        elif a < 6:
            L[0], L[1], L[2] = C[0, a - 3], C[1, a - 3], C[2, a - 3]
        else:
            j = (a - 6) % 3
            i = (a - 6) // 3
            c0, c1, c2 = C[0, j], C[1, j], C[2, j]
            if i == 0:
                L[0], L[1], L[2] = 0.0, -c2, c1
            elif i == 1:
                L[0], L[1], L[2] = c2, 0.0, -c0
            else:
                L[0], L[1], L[2] = -c1, c0, 0.0
        norm = math.sqrt(L[0] * L[0] + L[1] * L[1] + L[2] * L[2])
        if norm < 0.4e-9:
            continue  # not an axis for numpy either (parallel edges)
        if norm <= 2.1e-9:
            unsure = True  # numpy's validity / near-threshold limits: let numpy decide
            continue
        l0, l1, l2 = L[0] / norm, L[1] / norm, L[2] / norm
        ra = abs(l0) * ha0 + abs(l1) * ha1 + abs(l2) * ha2
        rb = (abs(l0 * C[0, 0] + l1 * C[1, 0] + l2 * C[2, 0]) * hb0
              + abs(l0 * C[0, 1] + l1 * C[1, 1] + l2 * C[2, 1]) * hb1
              + abs(l0 * C[0, 2] + l1 * C[1, 2] + l2 * C[2, 2]) * hb2)
        margin = abs(l0 * t[0] + l1 * t[1] + l2 * t[2]) - (ra + rb + 2.0 * eps)
        band = 2e-9 * scale * (1.0 + 1e-6 / norm)  # twice numpy's band
        if margin > band:
            return 0  # numpy's "clearly separated" holds on this axis too
        if margin >= -band:
            unsure = True
    return 2 if unsure else 1


def _verdicts(o, R, d, ia, ib, eps, out):
    """out[k] = ``_sat_verdict`` of pair (ia[k], ib[k]) (positions)."""
    w, C, t, L = np.empty(3), np.empty((3, 3)), np.empty(3), np.empty(3)
    for k in range(ia.shape[0]):
        a, b = ia[k], ib[k]
        out[k] = _sat_verdict(o[a], R[a], d[a], o[b], R[b], d[b], eps, w, C, t, L)
    return True


def _grown(a, n):
    """a copy of a (k,) with room for at least n entries (doubling)."""
    out = np.empty(max(n, 2 * a.shape[0]), dtype=a.dtype)
    out[:a.shape[0]] = a
    return out


def _set_pairs(o, R, d, nums, eps):
    """Every pair of boxes whose bounding boxes overlap (closed, ``geometry.boxes_aabb`` and the
    test of ``aabb_overlap_pairs``, the same sums in the same order) and whose verdict is not
    0: (pa, pb, verdict), positions with nums[pa] < nums[pb], sorted by (nums[pa], nums[pb]).
    Candidates by a sweep along x: after sorting by the boxes' low x, box i meets only the
    boxes that follow it until one starts beyond its high x (+ 2 eps)."""
    m = o.shape[0]
    lo = np.empty((m, 3))
    hi = np.empty((m, 3))
    for i in range(m):
        for r in range(3):
            s0, s1, s2 = R[i, r, 0] * d[i, 0], R[i, r, 1] * d[i, 1], R[i, r, 2] * d[i, 2]
            lo[i, r] = o[i, r] + ((min(s0, 0.0) + min(s1, 0.0)) + min(s2, 0.0))
            hi[i, r] = o[i, r] + ((max(s0, 0.0) + max(s1, 0.0)) + max(s2, 0.0))
    pa = np.empty(4 * m + 16, dtype=np.int64)
    pb = np.empty(4 * m + 16, dtype=np.int64)
    verdict = np.empty(4 * m + 16, dtype=np.int8)
    n = 0
    w, C, t, L = np.empty(3), np.empty((3, 3)), np.empty(3), np.empty(3)
    by_x = np.argsort(lo[:, 0])
    # The bounds in sweep order, contiguous (the inner loop reads them in order).
    slo, shi = np.empty((m, 3)), np.empty((m, 3))
    for p in range(m):
        slo[p], shi[p] = lo[by_x[p]], hi[by_x[p]]
    for p in range(m):
        i = by_x[p]
        for q in range(p + 1, m):
            if slo[q, 0] > shi[p, 0] + 2.0 * eps:
                break
            if (slo[q, 1] <= shi[p, 1] + 2.0 * eps and slo[p, 1] <= shi[q, 1] + 2.0 * eps
                    and slo[q, 2] <= shi[p, 2] + 2.0 * eps and slo[p, 2] <= shi[q, 2] + 2.0 * eps
                    and slo[p, 0] <= shi[q, 0] + 2.0 * eps):
                j = by_x[q]
                v = _sat_verdict(o[i], R[i], d[i], o[j], R[j], d[j], eps, w, C, t, L)
                if v != 0:
                    if n == pa.shape[0]:
                        pa, pb, verdict = _grown(pa, n + 1), _grown(pb, n + 1), \
                            _grown(verdict, n + 1)
                    if nums[i] < nums[j]:
                        pa[n], pb[n] = i, j
                    else:
                        pa[n], pb[n] = j, i
                    verdict[n] = v
                    n += 1
    # Sort by (number, number): ranks of the numbers make one unique int key per pair.
    rank = np.empty(m, dtype=np.int64)
    rank[np.argsort(nums)] = np.arange(m)
    key = np.empty(n, dtype=np.int64)
    for k in range(n):
        key[k] = rank[pa[k]] * m + rank[pb[k]]
    order = np.argsort(key)
    return pa[:n][order], pb[:n][order], verdict[:n][order]


def _load():
    """Load (numba's cache) or compile the kernels; None when numba cannot be imported."""
    if not jit.compile_globals(globals(), ("_sat_verdict", "_verdicts", "_grown", "_set_pairs")):
        return None
    # Tiny calls load the cached machine code (or compile it once after an install).
    o, R, d = np.zeros((2, 3)), np.stack([np.eye(3)] * 2), np.ones((2, 3))
    set_pairs(o, R, d, np.arange(2))
    pair_verdicts(o, R, d, np.zeros(1, np.int64), np.ones(1, np.int64))
    return {"_KERNEL": _set_pairs}


_K = jit.Kernel(globals(), _load, min_work=MIN_BOXES_TO_LOAD)
#: ``worth_it(m)``: use the kernel for a set of m boxes?
_build, loaded, warm, worth_it = _K.get, _K.loaded, _K.warm, _K.worth_it


def _contiguous(*arrays):
    # Writable too: numba compiles a read-only array as another signature (seconds).
    out = tuple(np.ascontiguousarray(a, dtype=np.float64) for a in arrays)
    return tuple(a if a.flags.writeable else a.copy() for a in out)


def pair_verdicts(o, R, d, ia, ib, eps: float = 0.0) -> np.ndarray:
    """int8 (k,): 0 separated, 1 intersecting, 2 undecided (ask ``boxes_intersect``) for the
    pairs of positions ia, ib (k,) of boxes o (m, 3), R (m, 3, 3), d (m, 3) mm."""
    o, R, d = _contiguous(o, R, d)
    out = np.empty(len(ia), dtype=np.int8)
    ia, ib = (np.array(a, dtype=np.int64) for a in (ia, ib))  # a copy: writable, contiguous
    _verdicts(o, R, d, ia, ib, float(eps), out)
    return out


def set_pairs(o, R, d, nums, eps: float = 0.0):
    """(pa, pb, verdict) of every pair of boxes o (m, 3), R (m, 3, 3), d (m, 3) mm whose
    bounding boxes overlap and which is not clearly separated: positions int64 with
    nums[pa] < nums[pb] (nums (m,) distinct numbers), sorted by (nums[pa], nums[pb]);
    verdict int8, 1 intersecting, 2 undecided (ask ``boxes_intersect``)."""
    o, R, d = _contiguous(o, R, d)
    return _set_pairs(o, R, d, np.array(nums, dtype=np.int64), float(eps))
