"""The route graph's geometry in compiled code (numba, ``planner.model.jit``).

One call (``graph`` -> ``_graph``) does, pair by pair and point by point, what the numpy build
(``planner.routing.router._geometry``: ``_nudge_many``, ``_intersection_points``,
``_in_shrunk_pairs`` + ``_memberships``, then ``graphs.arrays.point_arrays``' index and
scipy's COO -> CSR) does with batched arrays, without its temporaries and its per-step
overhead (~1 ms of a 16-box build):

* ``_nudge_rows``: exit/entry points clamped into their box shrunk by the inset;
* ``_crossing_points``: per intersecting pair, the middle of the centre-to-centre segment's part
  in both shrunk boxes, or where that fails the mean of the end points of the boxes' edges
  clipped to each other (``_clipped``), and whether the point is in both (1e-9 mm slack);
* ``_memberships``: per node, the sorted workspace numbers of its own boxes and of every box
  intersecting its anchor box whose shrunk box holds it (1e-9 mm slack);
* ``_index``: the membership index both ways and the pruning masks of ``point_arrays``;
* ``_reach_csr``: the workspace graph's CSR arrays (links, both directions of every pair).

Positions must be bit-identical to the numpy build's (a last-bit difference can change a
route), so the arithmetic repeats numpy's, operation by operation, in numpy's order — including
the order in which ``np.einsum`` sums its three products: ``"kij,kj->ki"`` (contiguous
reduction) adds them as (p0 + p2) + p1 (its two-lane SIMD loop), ``"kj,kji->ki"`` as
(p0 + p1) + p2 — and the fused multiply-adds of BLAS's 3x3 ``np.matmul`` (``_fma``, an LLVM
intrinsic; numba contracts nothing else without fastmath). tests/routing/test_build_kernel.py
compares the graphs bit for bit, so a numpy or BLAS that sums otherwise fails there, not
silently in routes.

numba is loaded when asked (``warm``, from ``planner.routing.warm``) or when a set is large
enough to pay its start-up (``MIN_BOXES_TO_LOAD``): a one-off ``wspc route`` on a small cell
keeps the numpy build.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from planner.model import jit

__all__ = ["MIN_BOXES_TO_LOAD", "Geometry", "crossing_points", "graph", "loaded", "reach_csr",
           "warm", "worth_it"]

_KERNEL = None
#: LLVM's fused multiply-add, set by ``_load`` before the loops compile (``jit.fma_intrinsic``)
_fma = None

#: Boxes from which a fresh process loads numba for the build: its start-up (~0.5–1 s) is more
#: than the numpy build costs below this (0.24–0.39 s at 10,000 boxes).
MIN_BOXES_TO_LOAD = 50_000


def _local_row(x0, x1, x2, o, R, i, out):
    """out = (x - o[i]) R[i] (world -> box i's frame), summed as einsum "kj,kji->ki"."""
    w0, w1, w2 = x0 - o[i, 0], x1 - o[i, 1], x2 - o[i, 2]
    for c in range(3):
        out[c] = (w0 * R[i, 0, c] + w1 * R[i, 1, c]) + w2 * R[i, 2, c]


def _world_row(u0, u1, u2, o, R, i, out):
    """out = o[i] + R[i] u (box i's frame -> world), summed as einsum "kij,kj->ki"."""
    for c in range(3):
        out[c] = o[i, c] + ((R[i, c, 0] * u0 + R[i, c, 2] * u2) + R[i, c, 1] * u1)


def _shrunk(d, i, inset, lo, hi):
    """lo, hi (3,): box i's bounds shrunk by inset, in its frame (as ``np.minimum(inset, d/2)``)."""
    for c in range(3):
        h = d[i, c] / 2.0
        lo[c] = inset if inset <= h else h
        hi[c] = d[i, c] - lo[c]


def _nudge_rows(o, R, d, idx, world, inset, out):
    """out[k]: world[k] (3,) clamped into box idx[k] shrunk by inset, world mm."""
    u = np.empty(3)
    lo = np.empty(3)
    hi = np.empty(3)
    for k in range(idx.shape[0]):
        i = idx[k]
        _local_row(world[k, 0], world[k, 1], world[k, 2], o, R, i, u)
        _shrunk(d, i, inset, lo, hi)
        for c in range(3):
            u[c] = min(max(u[c], lo[c]), hi[c])
        _world_row(u[0], u[1], u[2], o, R, i, out[k])
    return True


def _slab(u, du, lo, hi):
    """(t_in, t_out) of the line u + t du inside [lo, hi] (3,), as ``router._slab``."""
    t_in, t_out = -np.inf, np.inf
    for c in range(3):
        if du[c] == 0.0:
            if u[c] >= lo[c] and u[c] <= hi[c]:
                a, b = -np.inf, np.inf
            else:
                a, b = np.inf, -np.inf
        else:
            t1, t2 = (lo[c] - u[c]) / du[c], (hi[c] - u[c]) / du[c]
            a, b = min(t1, t2), max(t1, t2)
        t_in, t_out = max(t_in, a), min(t_out, b)
    return t_in, t_out


def _inside(x, o, R, i, lo, hi, u):
    """Is world point x (3,) in box i's [lo, hi] (its frame) within 1e-9 mm?"""
    _local_row(x[0], x[1], x[2], o, R, i, u)
    for c in range(3):
        if not (u[c] >= lo[c] - 1e-9 and u[c] <= hi[c] + 1e-9):
            return False
    return True


def _clipped(o, R, a, lo_a, hi_a, b, lo_b, hi_b, out, M, ob, loc, ext, s01, w, u0, du):
    """Box a's shrunk box [lo_a, hi_a] has its 12 edges clipped to b's by the slab test:
    out (3,) = the sum of the kept edges' end points (world mm); returns their number. As
    ``router._clipped_edges`` for one pair, numpy's order (M = R_a^T R_b as BLAS's fused
    multiply-adds, the edge sums in edge order); M (3, 3) and the (3,) ob ... du are scratch
    (allocated once per call of the loop: an allocation per pair cost more than the work)."""
    for i in range(3):
        for j in range(3):
            M[i, j] = _fma(R[a, 2, i], R[b, 2, j],
                           _fma(R[a, 1, i], R[b, 1, j], R[a, 0, i] * R[b, 0, j]))
    _local_row(o[b, 0], o[b, 1], o[b, 2], o, R, a, ob)  # b's corner in a's frame
    for c in range(3):
        ext[c] = hi_a[c] - lo_a[c]
        loc[c] = 0.0
        s01[c] = 0.0  # per axis, the sum over its kept edges of (s0 + s1) * its extent
    count = 0
    for e in range(12):
        ax = e // 4
        f, g = float((e % 4) // 2), float(e % 2)  # ``_EDGE_START``: (0, f, g), (f, 0, g), (f, g, 0)
        w[0] = lo_a[0] + (0.0 if ax == 0 else f) * ext[0]   # the edge's start, a's frame
        w[1] = lo_a[1] + (f if ax == 0 else (0.0 if ax == 1 else g)) * ext[1]
        w[2] = lo_a[2] + (0.0 if ax == 2 else g) * ext[2]
        for i in range(3):
            u0[i] = ((w[0] - ob[0]) * M[0, i] + (w[1] - ob[1]) * M[1, i]) \
                + (w[2] - ob[2]) * M[2, i]
            du[i] = M[ax, i] * ext[ax]
        t_in, t_out = _slab(u0, du, lo_b, hi_b)
        s0, s1 = max(t_in, 0.0), min(t_out, 1.0)
        if s0 <= s1:
            for c in range(3):
                loc[c] += 2.0 * w[c]
            s01[ax] += (s0 + s1) * ext[ax]
            count += 2
    for c in range(3):
        loc[c] += s01[c]
    for c in range(3):
        out[c] = count * o[a, c] + ((R[a, c, 0] * loc[0] + R[a, c, 2] * loc[2])
                                    + R[a, c, 1] * loc[1])
    return count


def _crossing_points(o, R, d, pa, pb, inset, x, ok):
    """Per pair k of positions (pa[k], pb[k]): x[k] = the middle of the part of the segment
    between the shrunk boxes' centres inside both, ok[k] = there is one and x[k] is in both
    shrunk boxes (1e-9 mm); where that fails, the vertices' mean (``_clipped``). As
    ``router._intersection_points``, number for number."""
    lo_a, hi_a, lo_b, hi_b = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    ca, cb, v, u, du = np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    sa, sb, M = np.empty(3), np.empty(3), np.empty((3, 3))
    g1, g2, g3, g4, g5 = np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    for k in range(pa.shape[0]):
        a, b = pa[k], pb[k]
        _shrunk(d, a, inset, lo_a, hi_a)
        _shrunk(d, b, inset, lo_b, hi_b)
        _world_row((lo_a[0] + hi_a[0]) / 2, (lo_a[1] + hi_a[1]) / 2, (lo_a[2] + hi_a[2]) / 2,
                   o, R, a, ca)
        _world_row((lo_b[0] + hi_b[0]) / 2, (lo_b[1] + hi_b[1]) / 2, (lo_b[2] + hi_b[2]) / 2,
                   o, R, b, cb)
        for c in range(3):
            v[c] = cb[c] - ca[c]
        _local_row(ca[0], ca[1], ca[2], o, R, a, u)
        for c in range(3):  # v R_a: a direction, no origin
            du[c] = (v[0] * R[a, 0, c] + v[1] * R[a, 1, c]) + v[2] * R[a, 2, c]
        ta0, ta1 = _slab(u, du, lo_a, hi_a)
        _local_row(ca[0], ca[1], ca[2], o, R, b, u)
        for c in range(3):
            du[c] = (v[0] * R[b, 0, c] + v[1] * R[b, 1, c]) + v[2] * R[b, 2, c]
        tb0, tb1 = _slab(u, du, lo_b, hi_b)
        s0 = max(max(ta0, tb0), 0.0)
        s1 = min(min(ta1, tb1), 1.0)
        found = s0 <= s1
        t = (s0 + s1) / 2 if found else 0.0
        for c in range(3):
            x[k, c] = ca[c] + t * v[c]
        ok[k] = found and _inside(x[k], o, R, a, lo_a, hi_a, u) and \
            _inside(x[k], o, R, b, lo_b, hi_b, u)
        if not ok[k]:  # the mean of the intersection's vertices (``_intersection_points``)
            n = _clipped(o, R, a, lo_a, hi_a, b, lo_b, hi_b, sa, M, u, du, g1, g2, g3, g4, g5)
            n += _clipped(o, R, b, lo_b, hi_b, a, lo_a, hi_a, sb, M, u, du, g1, g2, g3, g4, g5)
            for c in range(3):
                x[k, c] = (sa[c] + sb[c]) / max(n, 1)
            ok[k] = n > 0 and _inside(x[k], o, R, a, lo_a, hi_a, u) and \
                _inside(x[k], o, R, b, lo_b, hi_b, u)
    return True


def _sort_run(a, lo, hi):
    """Sort a[lo:hi] (a few int64) in place: an insertion sort."""
    for p in range(lo + 1, hi):
        w = a[p]
        q = p - 1
        while q >= lo and a[q] > w:
            a[q + 1] = a[q]
            q -= 1
        a[q + 1] = w


def _memberships(o, R, d, nums, pa, pb, P, anchor, own, n_own, inset, counts, flat):
    """Per node j (P (n, 3) mm): the sorted distinct workspace numbers of its own boxes
    (own[j, :n_own[j]], numbers) and of every box c intersecting its anchor box (positions
    pa, pb: the active pairs) whose shrunk box holds P[j] (1e-9 mm), as ``_in_shrunk_pairs``
    + ``_memberships``. counts (n,) and flat (>= sum of the bounds) are written; returns
    the number of entries of flat used."""
    m = o.shape[0]
    deg = np.zeros(m + 1, dtype=np.int64)
    for k in range(pa.shape[0]):
        deg[pa[k] + 1] += 1
        deg[pb[k] + 1] += 1
    for i in range(m):
        deg[i + 1] += deg[i]
    fill = deg[:m].copy()
    nbr = np.empty(max(deg[m], 1), dtype=np.int64)
    for k in range(pa.shape[0]):
        nbr[fill[pa[k]]] = pb[k]
        fill[pa[k]] += 1
        nbr[fill[pb[k]]] = pa[k]
        fill[pb[k]] += 1
    lo, hi, u = np.empty(3), np.empty(3), np.empty(3)
    used = 0
    for j in range(P.shape[0]):
        start = used
        for q in range(n_own[j]):
            flat[used] = own[j, q]
            used += 1
        a = anchor[j]
        for e in range(deg[a], deg[a + 1]):
            g = nbr[e]
            _shrunk(d, g, inset, lo, hi)
            if _inside(P[j], o, R, g, lo, hi, u):
                flat[used] = nums[g]
                used += 1
        # Sort this node's numbers (a few) and drop repeats.
        _sort_run(flat, start, used)
        end = start
        for p in range(start, used):
            if p == start or flat[p] != flat[end - 1]:
                flat[end] = flat[p]
                end += 1
        counts[j] = end - start
        used = end
    return used


def _reach_csr(src, dst, m, indptr, indices, data):
    """The CSR arrays of the (m, m) matrix with a 1 per (src[k], dst[k]), repeats summed,
    columns sorted per row: what scipy's COO -> CSR conversion gives. indptr (m + 1,),
    indices and data (>= k,) are written; returns the number of stored entries."""
    k = src.shape[0]
    start = np.zeros(m + 1, dtype=np.int64)
    for e in range(k):
        start[src[e] + 1] += 1
    for i in range(m):
        start[i + 1] += start[i]
    fill = start[:m].copy()
    col = np.empty(max(k, 1), dtype=np.int64)
    for e in range(k):  # counting sort by row
        col[fill[src[e]]] = dst[e]
        fill[src[e]] += 1
    nnz = 0
    indptr[0] = 0
    for i in range(m):
        a, b = start[i], start[i + 1]
        _sort_run(col, a, b)  # the row's columns (a few)
        for p in range(a, b):
            if p > a and col[p] == col[p - 1]:
                data[nnz - 1] += 1
            else:
                indices[nnz] = col[p]
                data[nnz] = 1
                nnz += 1
        indptr[i + 1] = nnz
    return nnz


def _index(counts, flat, sorted_nums, n_links):
    """``graphs.arrays.point_arrays``' membership index and pruning masks from the node-major
    memberships (counts (n,), flat (M,) numbers; sorted_nums (m,) every number, ascending;
    nodes 2k / 2k + 1 (k < n_links) are exits / entries): (nw_ptr, nw_slot, nw_pos, ws_keys,
    ws_ptr, ws_nodes, leave, arrive), the same arrays as its stable argsort gives."""
    n, M, m = counts.shape[0], flat.shape[0], sorted_nums.shape[0]
    nw_ptr = np.zeros(n + 1, dtype=np.int64)
    for j in range(n):
        nw_ptr[j + 1] = nw_ptr[j] + counts[j]
    rank = np.empty(M, dtype=np.int64)
    per = np.zeros(m, dtype=np.int64)
    for e in range(M):
        rank[e] = np.searchsorted(sorted_nums, flat[e])
        per[rank[e]] += 1
    slot_of = np.full(m, -1, dtype=np.int64)
    W = 0
    for r in range(m):
        if per[r] > 0:
            slot_of[r] = W
            W += 1
    ws_keys = np.empty(W, dtype=np.int64)
    ws_ptr = np.zeros(W + 1, dtype=np.int64)
    for r in range(m):
        s = slot_of[r]
        if s >= 0:
            ws_keys[s] = sorted_nums[r]
            ws_ptr[s + 1] = ws_ptr[s] + per[r]
    fill = ws_ptr[:W].copy()
    nw_slot = np.empty(M, dtype=np.int64)
    nw_pos = np.empty(M, dtype=np.int64)
    ws_nodes = np.empty(M, dtype=np.int64)
    for j in range(n):  # node-major order: each workspace's members come out in node order
        for e in range(nw_ptr[j], nw_ptr[j + 1]):
            s = slot_of[rank[e]]
            nw_slot[e] = s
            nw_pos[e] = fill[s]
            ws_nodes[fill[s]] = j
            fill[s] += 1
    leave = np.ones(n, dtype=np.bool_)
    arrive = np.ones(n, dtype=np.bool_)
    for k in range(n_links):  # a sealed exit / entry: only its box (``point_graph`` Notes)
        if counts[2 * k] == 1:
            leave[2 * k] = False
        if counts[2 * k + 1] == 1:
            arrive[2 * k + 1] = False
    return nw_ptr, nw_slot, nw_pos, ws_keys, ws_ptr, ws_nodes, leave, arrive


def _graph(o, R, d, nums, sorted_nums, ls, ld, ex, en, pa, pb, inset):
    """The whole geometry of a route graph in one call (``graph``'s docstring)."""
    L, K, m = ls.shape[0], pa.shape[0], o.shape[0]
    # Exits and entries, nudged into their boxes, then the crossing points that exist.
    P = np.empty((2 * L + K, 3))
    _nudge_rows(o, R, d, ls, ex, inset, P[0:2 * L:2])
    _nudge_rows(o, R, d, ld, en, inset, P[1:2 * L:2])
    x = np.empty((K, 3))
    ok = np.empty(K, dtype=np.bool_)
    _crossing_points(o, R, d, pa, pb, inset, x, ok)
    n = 2 * L
    for k in range(K):
        if ok[k]:
            P[n] = x[k]
            n += 1
    P = P[:n]
    own = np.empty((n, 2), dtype=np.int64)
    n_own = np.empty(n, dtype=np.int64)
    anchor = np.empty(n, dtype=np.int64)
    for k in range(L):
        own[2 * k, 0], anchor[2 * k] = nums[ls[k]], ls[k]
        own[2 * k + 1, 0], anchor[2 * k + 1] = nums[ld[k]], ld[k]
        n_own[2 * k] = n_own[2 * k + 1] = 1
    j = 2 * L
    for k in range(K):
        if ok[k]:
            own[j, 0], own[j, 1], n_own[j], anchor[j] = nums[pa[k]], nums[pb[k]], 2, pa[k]
            j += 1
    deg = np.zeros(m, dtype=np.int64)
    for k in range(K):
        deg[pa[k]] += 1
        deg[pb[k]] += 1
    bound = 0
    for j in range(n):
        bound += n_own[j] + deg[anchor[j]]
    counts = np.empty(n, dtype=np.int64)
    flat = np.empty(max(bound, 1), dtype=np.int64)
    flat = flat[:_memberships(o, R, d, nums, pa, pb, P, anchor, own, n_own, inset, counts,
                              flat)]
    # The workspace graph: links and both directions of every intersecting pair.
    src = np.concatenate((ls, pa, pb))
    dst = np.concatenate((ld, pb, pa))
    indptr = np.empty(m + 1, dtype=np.int64)
    indices = np.empty(max(src.shape[0], 1), dtype=np.int64)
    data = np.empty(max(src.shape[0], 1), dtype=np.float64)
    nnz = _reach_csr(src, dst, m, indptr, indices, data)
    return (P, ok, counts, flat, _index(counts, flat, sorted_nums, L),
            (data[:nnz], indices[:nnz], indptr))



def _load():
    """Load (numba's cache) or compile the kernels; None when numba cannot be imported."""
    if not jit.compile_globals(
            globals(), ("_local_row", "_world_row", "_shrunk", "_slab", "_inside", "_nudge_rows",
                        "_clipped", "_crossing_points", "_sort_run", "_memberships", "_reach_csr",
                        "_index", "_graph"),
            prepare=jit.fma_intrinsic):
        return None
    # Tiny calls load the cached machine code (or compile it once after an install).
    o, R, d = np.zeros((2, 3)), np.stack([np.eye(3)] * 2), np.ones((2, 3))
    one, zero = np.ones(1, np.int64), np.zeros(1, np.int64)
    crossing_points(o, R, d, zero, one, 0.01)
    reach_csr(zero, one, 2)
    graph(o, R, d, np.arange(2), zero, one, o[:1], o[:1], zero, one, 0.01)
    return {"_KERNEL": _graph}


_K = jit.Kernel(globals(), _load, min_work=MIN_BOXES_TO_LOAD)
#: ``worth_it(m)``: build a set of m boxes with the kernels?
_build, loaded, warm, worth_it = _K.get, _K.loaded, _K.warm, _K.worth_it


def _f64(a):
    return _writable(np.ascontiguousarray(a, dtype=np.float64))


def _i64(a):
    return _writable(np.ascontiguousarray(a, dtype=np.int64))


def _writable(a: np.ndarray) -> np.ndarray:
    # numba compiles a read-only array as another signature (seconds, in the first call):
    # the set's cached arrays are flagged read-only, so those are copied (small).
    return a if a.flags.writeable else a.copy()


def crossing_points(o, R, d, pa, pb, inset: float) -> tuple[np.ndarray, np.ndarray]:
    """(x (k, 3) world mm, ok (k,) bool) for the pairs of positions pa, pb (k,) of boxes
    o (m, 3), R (m, 3, 3), d (m, 3): a point in each pair's intersection of the boxes shrunk
    by inset mm, as ``router._intersection_points`` (ok False: the shrunk boxes do not meet)."""
    k = len(pa)
    x, ok = np.empty((k, 3)), np.empty(k, dtype=np.bool_)
    _crossing_points(_f64(o), _f64(R), _f64(d), _i64(pa), _i64(pb), float(inset), x, ok)
    return x, ok


def reach_csr(src, dst, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(data float64, indices, indptr) of the (m, m) matrix with a 1 per pair of positions
    (src[k], dst[k]) (int (k,)), repeats summed, as ``scipy.sparse.csr_matrix((ones, (src,
    dst)))`` stores it (its index dtype: int32 while it fits)."""
    src, dst = _i64(src), _i64(dst)
    k = len(src)
    indptr = np.empty(m + 1, dtype=np.int64)
    indices, data = np.empty(max(k, 1), dtype=np.int64), np.empty(max(k, 1), dtype=np.float64)
    nnz = _reach_csr(src, dst, m, indptr, indices, data)
    idx = np.int32 if max(m, k) < 2**31 - 1 else np.int64
    return data[:nnz], indices[:nnz].astype(idx), indptr.astype(idx)


class Geometry(NamedTuple):
    """A route graph's geometry (``graph``); n nodes: exits/entries 2k / 2k + 1 (link k),
    then one crossing per pair with ``crossing_ok``."""

    P: np.ndarray            # (n, 3) float mm, node positions
    crossing_ok: np.ndarray  # (K,) bool: the pair has a crossing point (node)
    counts: np.ndarray       # (n,) int64, memberships per node
    flat_ws: np.ndarray      # (M,) int64, the numbers node by node, sorted per node
    index: tuple             # (nw_ptr, nw_slot, nw_pos, ws_keys, ws_ptr, ws_nodes, leave, arrive)
    reach: tuple             # (data, indices, indptr) of the workspace graph's CSR matrix


def graph(o, R, d, nums, ls, ld, ex, en, pa, pb, inset: float) -> Geometry:
    """Everything numeric of a route graph in one compiled call: the nudged exits/entries of
    the links ls -> ld (positions (L,); ex, en (L, 3) world mm), the crossing points of the
    pairs pa, pb (positions (K,)), every node's memberships (shrunk boxes, 1e-9 mm), the
    membership index of ``graphs.arrays.point_arrays`` and the workspace graph's CSR arrays.
    o (m, 3), R (m, 3, 3), d (m, 3) mm, nums (m,) the numbers of the positions."""
    nums = _i64(nums)
    P, ok, counts, flat, index, (data, indices, indptr) = _graph(
        _f64(o), _f64(R), _f64(d), nums, np.sort(nums), _i64(ls), _i64(ld),
        _f64(ex).reshape(-1, 3), _f64(en).reshape(-1, 3), _i64(pa), _i64(pb), float(inset))
    m = len(nums)
    idx = np.int32 if max(m, len(indices)) < 2**31 - 1 else np.int64
    return Geometry(P, ok, counts, flat, index, (data, indices.astype(idx), indptr.astype(idx)))
