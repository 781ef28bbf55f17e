"""The route-graph build of session 3 (main at 8bc2976), frozen as a benchmark-only baseline.

Crossing points by alternating projections (vectorised over the pairs that have not yet
converged, up to 300 steps), memberships by a k-d tree on the points (one ball per box), the
per-node tuples rebuilt inside ``point_arrays``. ``benchmarks/routes.py`` times it against
``planner.routing.router._build_route_graph`` on the same fresh sets, interleaved, in one run.
Only names were adapted (``_old_*``); the arithmetic is the session-3 code.
"""
from __future__ import annotations

import itertools

import numpy as np
import scipy.sparse as sp

from graphs import arrays as garrays
from planner.model.workspace import WorkspaceSet
from planner.routing.router import RouteGraph, _nudge_many
from planner.rules import legality

__all__ = ["build_route_graph"]


def _old_intersection_points(wset: WorkspaceSet, pairs, inset: float, iters: int = 300):
    """A point in each pair's intersection of shrunk boxes, by alternating projections
    (vectorised over pairs; converges for convex sets with a common point). Returns
    (points (k, 3), ok (k,))."""
    if not pairs:
        return np.zeros((0, 3)), np.zeros(0, dtype=bool)
    ia = np.array([wset.position_of(a) for a, _ in pairs])
    ib = np.array([wset.position_of(b) for _, b in pairs])
    o, R, d = wset.origins, wset.rotations, wset.dims
    oa, Ra, da, ob, Rb, db = o[ia], R[ia], d[ia], o[ib], R[ib], d[ib]
    lo_a, hi_a = np.minimum(inset, da / 2), da - np.minimum(inset, da / 2)
    lo_b, hi_b = np.minimum(inset, db / 2), db - np.minimum(inset, db / 2)

    def proj(x, o_, R_, lo, hi):
        # (x - o) @ R per pair, clipped, back: matmul on (k, 1, 3) @ (k, 3, 3) (faster than einsum)
        u = np.matmul((x - o_)[:, None, :], R_)[:, 0]
        return o_ + np.matmul(R_, np.clip(u, lo, hi)[:, :, None])[:, :, 0]

    ca = oa + np.matmul(Ra, (da / 2)[:, :, None])[:, :, 0]
    cb = ob + np.matmul(Rb, (db / 2)[:, :, None])[:, :, 0]
    x = (ca + cb) / 2.0
    # Iterate only the pairs not yet converged (most take a few steps; thin or slanted
    # intersections take hundreds): the same fixed point, far fewer operations.
    todo = np.arange(len(pairs))
    for _ in range(iters):
        if not len(todo):
            break
        xt = x[todo]
        x_new = proj(proj(xt, oa[todo], Ra[todo], lo_a[todo], hi_a[todo]),
                     ob[todo], Rb[todo], lo_b[todo], hi_b[todo])
        moving = np.max(np.abs(x_new - xt), axis=1) >= 1e-10
        x[todo] = x_new
        todo = todo[moving]
    # x is in shrunk b exactly; accept if (almost) in shrunk a too.
    u = np.einsum("kj,kji->ki", x - oa, Ra)
    viol = np.maximum(lo_a - u, u - hi_a).max(axis=1)
    return x, viol <= 1e-7


def _old_in_shrunk_pairs(wset: WorkspaceSet, pts: np.ndarray, inset: float,
                     active: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(point index (h,), box position (h,)) of every point in an active box shrunk by inset
    (1e-9 mm slack for float noise). Sparse: a dense points x boxes matrix is ~500 MB at
    10,000 boxes."""
    none = (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))
    idx = np.flatnonzero(active)
    if not len(pts) or not len(idx):
        return none
    # Candidates by a KD-tree on the points: a point of a box is within the box's
    # half-diagonal of its centre, so one ball per box (its own radius) finds every point it
    # may hold (O(m log n), no points x boxes matrix); the exact test below decides.
    from scipy.spatial import cKDTree

    d_act = wset.dims[idx]
    centres = wset.origins[idx] + np.einsum("kij,kj->ki", wset.rotations[idx], d_act / 2)
    radius = np.linalg.norm(d_act, axis=1) / 2 + 1e-6
    hits = cKDTree(pts).query_ball_point(centres, radius)
    counts = np.fromiter(map(len, hits), dtype=np.int64, count=len(idx))
    if not counts.sum():
        return none
    g = np.repeat(idx, counts)
    pi = np.fromiter(itertools.chain.from_iterable(hits), dtype=np.int64, count=int(counts.sum()))
    u = np.matmul((pts[pi] - wset.origins[g])[:, None, :], wset.rotations[g])[:, 0]
    d = wset.dims[g]
    lo_i = np.minimum(inset, d / 2)
    ok = np.all((u >= lo_i - 1e-9) & (u <= d - lo_i + 1e-9), axis=1)
    return pi[ok], g[ok]


def _old_memberships(n: int, own_rows, own_ws, rows, ws) -> list[tuple[int, ...]]:
    """Per node, the sorted tuple of its workspace numbers (own + containing), vectorised."""
    r = np.concatenate([np.asarray(own_rows, dtype=np.int64), rows])
    w = np.concatenate([np.asarray(own_ws, dtype=np.int64), ws])
    order = np.lexsort((w, r))
    r, w = r[order], w[order]
    keep = np.r_[True, (r[1:] != r[:-1]) | (w[1:] != w[:-1])] if len(r) else np.zeros(0, bool)
    r, w = r[keep], w[keep]
    bounds = np.searchsorted(r, np.arange(n + 1)).tolist()
    wl = w.tolist()
    return [tuple(wl[a:b]) for a, b in itertools.pairwise(bounds)]


def build_route_graph(wset: WorkspaceSet, active: np.ndarray, inset: float) -> RouteGraph:
    nums = np.array(wset.numbers)
    src_p, dst_p, ex_w, en_w = legality._all_link_arrays(wset)
    on = active[src_p] & active[dst_p] if len(src_p) else np.zeros(0, dtype=bool)
    ls, ld = src_p[on], dst_p[on]
    names, kinds = [], []
    for a, b in zip(nums[ls].tolist(), nums[ld].tolist()):
        names += [f"ex:{a}>{b}", f"en:{b}<{a}"]
        kinds += ["exit", "entry"]
    # Each node's own workspaces (its box; both boxes of a crossing), as (row, number) pairs.
    own_r = [np.arange(2 * len(ls), dtype=np.int64)]
    own_w = [np.stack([nums[ls], nums[ld]], axis=1).reshape(-1)]
    pts = [np.stack([_nudge_many(wset, ls, ex_w[on], inset),
                     _nudge_many(wset, ld, en_w[on], inset)], axis=1).reshape(-1, 3)]
    act = set(nums[active].tolist())
    pairs = [(a, b) for a, b in wset.intersecting_pairs if a in act and b in act]
    xs, ok = _old_intersection_points(wset, pairs, inset)
    good = [ab for ab, g in zip(pairs, ok.tolist()) if g]
    names += [f"x:{a}&{b}" for a, b in good]
    kinds += ["crossing"] * len(good)
    first = 2 * len(ls)
    own_r.append(np.repeat(np.arange(first, first + len(good), dtype=np.int64), 2))
    own_w.append(np.asarray(good, dtype=np.int64).reshape(-1))
    pts.append(xs[ok].reshape(-1, 3))
    P = np.concatenate(pts).reshape(-1, 3)
    rows, cols = _old_in_shrunk_pairs(wset, P, inset, active)
    node_ws = _old_memberships(len(names), np.concatenate(own_r), np.concatenate(own_w), rows,
                               nums[cols])
    k = np.arange(len(ls))
    transfers = list(zip((2 * k).tolist(), (2 * k + 1).tolist(),
                         zip(nums[ls].tolist(), nums[ld].tolist())))
    A = garrays.point_arrays(names, P, node_ws, kinds, transfers)
    # The workspace graph (links + intersections both ways) as a sparse matrix over positions.
    pa = np.array([wset.position_of(a) for a, _ in pairs], dtype=np.int64).reshape(-1)
    pb = np.array([wset.position_of(b) for _, b in pairs], dtype=np.int64).reshape(-1)
    src, dst = np.concatenate([ls, pa, pb]), np.concatenate([ld, pb, pa])
    m = len(wset)
    W = sp.csr_matrix((np.ones(len(src), dtype=np.int8), (src, dst)), shape=(m, m))
    return RouteGraph(wset, active, inset, A, link_src=nums[ls], link_dst=nums[ld],
                      link_exit=ex_w[on], link_entry=en_w[on],
                      link_r_src=wset.tolerances[ls], link_r_dst=wset.tolerances[ld],
                      reach=W, transfers=transfers)


