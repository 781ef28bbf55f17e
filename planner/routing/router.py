"""Routes: the shortest legal TCP polyline from a start pose to a goal pose.

Model (DESIGN "Shortest routes"). Inside one cuboid a straight move is legal (convexity), so a
route is a polyline whose corners are the start, exit/entry points, crossing points in
intersections of workspaces, and the goal; between corners the move is either inside one
workspace, or an exit -> linked entry transfer (rule 13.2).

1. **Point graph** (``graphs.arrays.point_arrays``; the same graph as networkx,
   ``graphs.build.point_graph``, is built lazily as ``RouteGraph.G``): nodes = every exit and
   entry point of the active links, one representative point per intersecting pair of active
   workspaces, plus the query's start and goal; every two nodes in a common workspace are
   joined, each exit to its linked entry (minus the edges no shortest route needs:
   ``point_graph`` Notes; a veto of an inside edge switches the query to the unpruned masks, so
   vetoed searches stay exact). Stored as memberships, the clique edges are never built.
   Weights are straight lengths, mm. A query whose goal workspaces cannot be reached from its
   start workspaces in the workspace graph fails at once (``RouteGraph.reach``). The graph
   without start/goal is built once per (set, active, inset) and cached; a query's start,
   goal, moved points and vetoes live in its ``QueryGraph``.
2. **Search**: A* with the straight distance to the goal as heuristic (admissible: every edge
   weight is a straight length) (``graphs.astar``, compiled or interpreted by
   ``planner.routing.fastsearch``); with ``k > 1`` alternatives by branching on the route's
   pivots (its transfers and crossing points, ``graphs.search.alternative_paths``),
   deduplicated by workspace sequence — Yen's k shortest simple paths drown in detour
   variants on large graphs (minutes at 1,000 workspaces). A branch is searched only when its
   lower bound reaches the top of the queue, and with every node's exact length to the goal
   (one backward Dijkstra per query) as the A* heuristic. Then the corridor alternatives: the
   first route with one of its workspaces avoided, one search each (``_corridor_groups``,
   ``graphs.search.detour_paths``); the k with the smallest lower bounds are solved too.
3. **Refine**: the crossing points of each candidate are free corners (and any exit/entry
   point it only passes through: ``_free_waypoints``); ``planner.routing.crossing``
   solves the little SOCP for the shortest polyline through them (a compiled interior point,
   ``chain_socp``; Clarabel as its fallback). The shortest
   refined candidate wins; a solver failure falls back to the representative points
   (``Route.refined`` False, and ``notes`` says why).
4. **Emit, verify**: corners are rounded to 3 decimals (what the program writes); collinear
   crossing corners are dropped (one straight "crossing" move through the intersection) —
   both in one compiled call (``planner.routing.emit_kernel``); every move of the rounded
   route is then re-checked with ``legality.straight_verdicts``, the controller checker's own
   test, in one call — a refused move is an internal error, never emitted.
5. **Veto** (``leg_check(move) -> reason | None``): a move the hook refuses hides its graph
   edge(s) and the search runs again, at most ``max_reroutes`` times; then ``NoRoute``.

Robustness decisions:

* Exit/entry corners are nudged into their box by ``inset_mm`` (default 0.01 mm) — each local
  coordinate clamped to [inset, d - inset] — and free corners are confined to the boxes shrunk
  by the same inset. Rounding to 0.001 mm moves a point by at most 0.00087 mm, so the rounded
  corners are still strictly inside, and the nudged exit/entry (moved by <= inset*sqrt(3)) is
  still within the tolerance radius R (checked: inset*sqrt(3) + 0.001 < min R, else E504).
* A point's memberships (which workspaces a corner may move in) use the shrunk boxes; the
  start and goal use the closed boxes (they are the user's, not rounded by us — the goal is
  rounded to 3 decimals first, as the program writes it, and must then be inside).
* Intersecting pairs whose shrunk intersection is empty (boxes that merely touch) get no
  crossing point: a move through a zero-width contact would not survive rounding.
* A start "at" an exit point (rule 11 half-sphere) may transfer directly; a goal "at" an entry
  point may be reached by a transfer directly.
* Orientation: ``"interpolate"`` (default) slerps from the start's orientation to the goal's by
  arc length along the route (scipy ``Slerp``; the set's Euler convention); ``"keep"`` holds
  the start's orientation on every corner, the goal's orientation is not used.

The 16-workspace limit is the controller's (rule 1): ``RouteOptions.max_workspaces`` (default
16) refuses larger sets with E201; ``None`` relaxes it for design studies and benchmarks.
"""
from __future__ import annotations

import bisect
import math
import threading
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Callable, Literal, Sequence

import networkx as nx
import numpy as np
import scipy.sparse as sp
# With the module, not inside ``_reaches``: imported there (~50 ms), it landed in a process's
# first query.
from scipy.sparse.csgraph import breadth_first_order, connected_components

from graphs import arrays as garrays
from graphs import build as gbuild
from graphs import search as gsearch

from planner.model import geometry as geo
from planner.rules import legality, legality_kernel
from planner.routing import bound_kernel, build_kernel, emit_kernel, fastsearch, repair_kernel
from planner.routing.crossing import shortest_polyline, shortest_polyline_and_start
from planner.model.errors import Code, WspcError
from planner.routing.query import (LazyRows, QueryGraph, _crossing_mask, _members, _pos_tuples,
                                    inside_shrunk_many)
from planner.routing.route import Move, NoRoute, Route, make_move, make_route
from planner.model.workspace import WorkspaceSet

__all__ = ["RouteOptions", "RouteGraph", "plan_route", "plan_routes", "route_graph",
           "NoRoute", "Move", "Route", "RouteInternalError", "workspace_route_graph"]

from planner.model.conventions import DECIMALS, ROUND_ERR_MM as _ROUND_ERR  # noqa: E402


class RouteInternalError(RuntimeError):
    """The router produced a move that the legality check refuses: a bug, never emitted."""


@dataclass(frozen=True)
class RouteOptions:
    """Options of the router.

    k : how many of the best graph routes (distinct workspace sequences) are refined by the
        conic solver; the shortest refined one wins. 1 = Dijkstra only (fastest).
    inset_mm : mm, how far exit/entry corners are nudged into their box and free corners kept
        from the box faces, so that rounding to 0.001 mm keeps them inside. Must exceed the
        rounding error (0.00087 mm) and keep nudged points inside the tolerance radius.
    orientation : "interpolate" (slerp start -> goal orientation by arc length) or "keep"
        (the start's orientation everywhere; the goal's orientation is ignored).
    max_reroutes : how many times a vetoed leg may hide an edge and the search run again.
    active : numbers of the active workspaces (rule 3), or None for all.
    max_workspaces : refuse sets larger than this (rule 1: 16); None: no limit (studies).
    refine : False skips the conic refinement (representative crossing points only).
    max_candidates : cap on the shortest-path searches spent finding k alternatives.
    """

    k: int = 3
    inset_mm: float = 0.01
    orientation: Literal["keep", "interpolate"] = "interpolate"
    max_reroutes: int = 20
    active: tuple[int, ...] | None = None
    max_workspaces: int | None = 16
    refine: bool = True
    max_candidates: int = 40


# ---------------------------------------------------------------------------------------------
# The prepared graph (no start/goal), cached per (set, active, inset)
# ---------------------------------------------------------------------------------------------

@dataclass(eq=False)
class RouteGraph:
    """The point graph of one workspace set without a query, and what is needed to use it.

    ``A`` is the graph the search runs on (arrays, ``graphs.arrays``); ``G``, the same graph
    in networkx form (export, ``wspc graph``, tests), is built on first use only.
    """

    wset: WorkspaceSet
    active: np.ndarray          # bool (m,)
    inset: float
    A: garrays.PointArrays
    #: Active links as arrays (src, dst numbers; exit, entry world points; their radii R), so a
    #: query tests "start at an exit / goal at an entry" without a Python loop over links.
    link_src: np.ndarray = field(default=None, repr=False)
    link_dst: np.ndarray = field(default=None, repr=False)
    link_exit: np.ndarray = field(default=None, repr=False)
    link_entry: np.ndarray = field(default=None, repr=False)
    link_r_src: np.ndarray = field(default=None, repr=False)
    link_r_dst: np.ndarray = field(default=None, repr=False)
    #: The workspace graph (links + intersections) as a sparse (m, m) matrix over positions in
    #: the set: a query whose goal workspaces are unreachable from its start workspaces there
    #: has no route in the point graph either (every point-graph edge stays in one workspace or
    #: follows a link), so it fails at once instead of exhausting the point graph. float64
    #: data: what scipy's graph searches take without converting a copy first.
    reach: "sp.csr_matrix" = field(default=None, repr=False)
    #: (src node id, dst node id, (src, dst) numbers) of every active link's transfer
    transfers: list = field(default_factory=list, repr=False)
    #: (K, 2) int64: positions in the set of the two boxes of each crossing point (the smaller
    #: number first), crossing point k being the node ``A.n_nodes - K + k``; what the repair's
    #: crossing partners are read from (``_partner_table``). None: from the node names.
    crossing_boxes: np.ndarray | None = field(default=None, repr=False)
    _lazy: dict = field(default_factory=dict, repr=False)

    @property
    def active_numbers(self) -> tuple[int, ...]:
        return tuple(n for n, a in zip(self.wset.numbers, self.active) if a)

    def _once(self, key, make):
        # A hit (most calls) is read without the lock (a dict lookup is atomic under the
        # GIL); only a miss takes it, so that one value wins.
        hit = self._lazy.get(key)
        if hit is not None:
            return hit
        with _CACHE_LOCK:
            hit = self._lazy.get(key)
        if hit is None:
            hit = make()
            with _CACHE_LOCK:
                hit = self._lazy.setdefault(key, hit)
        return hit

    @property
    def G(self) -> nx.DiGraph:
        """The pruned point graph as ``graphs.build.point_graph`` builds it (lazy, cached)."""
        def make():
            A = self.A
            G = gbuild.point_graph(dict(zip(A.names, A.pos)), dict(zip(A.names, A.node_ws)),
                                   [(A.names[u], A.names[v], {"workspaces": ws})
                                    for u, v, ws in self.transfers],
                                   dict(zip(A.names, A.kinds)))
            G.graph["inset_mm"] = self.inset
            return G
        return self._once("G", make)

    def lists(self, A: garrays.PointArrays) -> dict:
        """``A``'s arrays as Python lists, for the interpreted search (cached)."""
        return self._once(("lists", A.pruned), lambda: fastsearch.as_lists(A))


def _nudge(wset: WorkspaceSet, number: int, local, inset: float) -> np.ndarray:
    """A point of the box, clamped into the box shrunk by inset (world coordinates)."""
    i = wset.position_of(number)
    d = wset.dims[i]
    lo = np.minimum(inset, d / 2.0)
    u = np.clip(np.asarray(local, dtype=float), lo, d - lo)
    return wset.to_world(number, u)


def _nudge_many(wset: WorkspaceSet, idx: np.ndarray, world: np.ndarray, inset: float) -> np.ndarray:
    """Points (k, 3) of boxes ``idx`` (positions), each clamped into its box shrunk by inset."""
    if not len(idx):
        return np.zeros((0, 3))
    o, R, d = wset.origins[idx], wset.rotations[idx], wset.dims[idx]
    u = np.einsum("kj,kji->ki", world - o, R)
    lo = np.minimum(inset, d / 2.0)
    return o + np.einsum("kij,kj->ki", R, np.clip(u, lo, d - lo))


# The 12 edges of the unit cube: start corner (12, 3) in {0, 1}, grouped by the axis they run
# along (4 per axis, in axis order: ``_EDGE_AXIS``).
_EDGE_AXIS = np.repeat(np.arange(3), 4)
_EDGE_START = np.array([[0, a, b] for a in (0, 1) for b in (0, 1)]
                       + [[a, 0, b] for a in (0, 1) for b in (0, 1)]
                       + [[a, b, 0] for a in (0, 1) for b in (0, 1)], dtype=float)


def _slab(u0, du, lo, hi):
    """Parameter interval (t_in, t_out) of the segments u0 + t du (..., 3) inside the box
    [lo, hi] (..., 3) of their frame, over all t (clip to [0, 1] yourself). Empty: t_in > t_out."""
    # A tiny non-zero du overflows to +-inf: the right limit (nearly parallel: the slab's
    # parameters are huge), so neither that nor the 0/0 of flat axes (masked below) is an error.
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t1, t2 = (lo - u0) / du, (hi - u0) / du
    flat = du == 0.0  # parallel to the slab: all of the line or none of it
    inside = (u0 >= lo) & (u0 <= hi)
    t_in = np.where(flat, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2)).max(axis=-1)
    t_out = np.where(flat, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2)).min(axis=-1)
    return t_in, t_out


def _centre_segment_points(o_a, R_a, lo_a, hi_a, o_b, R_b, lo_b, hi_b):
    """The middle of the part of the segment between the two shrunk boxes' centres that lies
    in both, per pair. Returns (points (k, 3) world mm, found (k,))."""
    ca = o_a + np.einsum("kij,kj->ki", R_a, (lo_a + hi_a) / 2)
    cb = o_b + np.einsum("kij,kj->ki", R_b, (lo_b + hi_b) / 2)
    v = cb - ca
    ta0, ta1 = _slab(np.einsum("kj,kji->ki", ca - o_a, R_a), np.einsum("kj,kji->ki", v, R_a),
                     lo_a, hi_a)
    tb0, tb1 = _slab(np.einsum("kj,kji->ki", ca - o_b, R_b), np.einsum("kj,kji->ki", v, R_b),
                     lo_b, hi_b)
    s0 = np.maximum(np.maximum(ta0, tb0), 0.0)
    s1 = np.minimum(np.minimum(ta1, tb1), 1.0)
    found = s0 <= s1
    t = np.where(found, (np.where(found, s0, 0.0) + np.where(found, s1, 0.0)) / 2, 0.0)
    return ca + t[:, None] * v, found


def _clipped_edges(o_a, R_a, lo_a, hi_a, o_b, R_b, lo_b, hi_b):
    """Each pair's box a (the shrunk box [lo_a, hi_a] of its frame) has its 12 edges clipped to
    shrunk box b by the slab test. Returns (sum of the clipped edges' end points (k, 3) world
    mm, their number (k,)). Shapes: o (k, 3), R (k, 3, 3), lo/hi (k, 3)."""
    # In a's frame the edges are axis-aligned; b is its corner there and M = R_a^T R_b.
    M = np.matmul(np.swapaxes(R_a, 1, 2), R_b)
    ob = np.einsum("kj,kji->ki", o_b - o_a, R_a)
    ext = hi_a - lo_a
    start = lo_a[:, None, :] + _EDGE_START[None] * ext[:, None, :]       # (k, 12, 3), a's frame
    u0 = np.einsum("kej,kji->kei", start - ob[:, None, :], M)            # the same, b's frame
    du = M[:, _EDGE_AXIS, :] * ext[:, _EDGE_AXIS][:, :, None]            # edge vectors, b's frame
    t_in, t_out = _slab(u0, du, lo_b[:, None, :], hi_b[:, None, :])
    s0, s1 = np.maximum(t_in, 0.0), np.minimum(t_out, 1.0)
    ok = s0 <= s1                                                        # (k, 12)
    # Both end points of a kept edge: 2 * start + (s0 + s1) * its extent along its axis.
    loc = np.where(ok[:, :, None], 2.0 * start, 0.0).sum(axis=1)
    loc += ((np.where(ok, s0, 0.0) + np.where(ok, s1, 0.0))
            * ext[:, _EDGE_AXIS]).reshape(-1, 3, 4).sum(axis=2)
    count = 2 * ok.sum(axis=1)
    return count[:, None] * o_a + np.einsum("kij,kj->ki", R_a, loc), count


def _intersection_points(wset: WorkspaceSet, ia: np.ndarray, ib: np.ndarray, inset: float):
    """A point in each pair's intersection of shrunk boxes (positions ``ia``, ``ib`` (k,)).
    Returns (points (k, 3) world mm, ok (k,)).

    Closed form, no iteration. First the middle of the centre-to-centre segment's part in
    both boxes (most pairs of a random set: one slab test per box). Where that part is
    empty, the mean of the intersection's vertices: every vertex of the intersection of two
    boxes lies on an edge of one of them (three of the twelve face planes meet there, two from
    the same box), so the end points of the 24 edges clipped to the other box include every
    vertex, and all lie in the intersection; their mean is in it too (it is convex). No kept
    edge: the shrunk intersection is empty (boxes that merely touch). ok also requires the
    point to be in both shrunk boxes within 1e-9 mm (float noise), the memberships' slack."""
    k = len(ia)
    if not k:
        return np.zeros((0, 3)), np.zeros(0, dtype=bool)
    o, R, d = wset.origins, wset.rotations, wset.dims
    lo_all = np.minimum(inset, d / 2.0)
    hi_all = d - lo_all
    args_a = (o[ia], R[ia], lo_all[ia], hi_all[ia])
    args_b = (o[ib], R[ib], lo_all[ib], hi_all[ib])

    def inside_both(x, sel):
        ok = np.ones(len(x), dtype=bool)
        for oo, RR, lo, hi in (args_a, args_b):
            u = np.einsum("kj,kji->ki", x - oo[sel], RR[sel])
            ok &= np.all((u >= lo[sel] - 1e-9) & (u <= hi[sel] + 1e-9), axis=1)
        return ok

    everything = slice(None)
    x, found = _centre_segment_points(*args_a, *args_b)
    ok = found & inside_both(x, everything)
    rest = np.flatnonzero(~ok)  # and any the float noise put a hair outside
    if len(rest):
        ra = tuple(a[rest] for a in args_a)
        rb = tuple(a[rest] for a in args_b)
        sum_a, n_a = _clipped_edges(*ra, *rb)
        sum_b, n_b = _clipped_edges(*rb, *ra)
        n = n_a + n_b
        x[rest] = (sum_a + sum_b) / np.maximum(n, 1)[:, None]
        ok[rest] = (n > 0) & inside_both(x[rest], rest)
    return x, ok


def _in_shrunk_pairs(wset: WorkspaceSet, pts: np.ndarray, anchor: np.ndarray, inset: float,
                     pa: np.ndarray, pb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(point index (h,), box position (h,)) of every point in an active box shrunk by inset
    (1e-9 mm slack for float noise), besides the point's own boxes.

    pts (n, 3) mm; anchor (n,): the position of one box each point lies in (shrunk); pa, pb
    (P,): positions of the intersecting pairs of active boxes. The candidates of a point are
    the boxes intersecting its anchor box: a point inside both its anchor and box c is in
    their intersection, so (anchor, c) is an intersecting pair (and c is active). No spatial
    search, no points x boxes matrix (~500 MB at 10,000 boxes); the exact test decides."""
    none = (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))
    if not len(pts) or not len(pa):
        return none
    m = len(wset)
    src, dst = np.concatenate([pa, pb]), np.concatenate([pb, pa])
    order = np.argsort(src, kind="stable")
    dst = dst[order]
    ptr = np.r_[0, np.cumsum(np.bincount(src, minlength=m))]
    cnt = (ptr[1:] - ptr[:-1])[anchor]
    total = int(cnt.sum())
    if not total:
        return none
    pi = np.repeat(np.arange(len(pts), dtype=np.int64), cnt)
    offs = np.arange(total, dtype=np.int64) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    g = dst[np.repeat(ptr[:-1][anchor], cnt) + offs]
    u = np.einsum("kj,kji->ki", pts[pi] - wset.origins[g], wset.rotations[g])
    d = wset.dims[g]
    lo_i = np.minimum(inset, d / 2)
    ok = np.all((u >= lo_i - 1e-9) & (u <= d - lo_i + 1e-9), axis=1)
    return pi[ok], g[ok]


def _memberships(n: int, own_rows, own_ws, rows, ws):
    """Per node, its workspace numbers (own + containing), sorted, vectorised: (counts (n,)
    int64, the numbers node by node (sum counts,) int64)."""
    r = np.concatenate([np.asarray(own_rows, dtype=np.int64), rows])
    w = np.concatenate([np.asarray(own_ws, dtype=np.int64), ws])
    order = np.lexsort((w, r))
    r, w = r[order], w[order]
    keep = np.r_[True, (r[1:] != r[:-1]) | (w[1:] != w[:-1])] if len(r) else np.zeros(0, bool)
    r, w = r[keep], w[keep]
    return np.bincount(r, minlength=n).astype(np.int64), w


def _build_route_graph(wset: WorkspaceSet, active: np.ndarray, inset: float) -> RouteGraph:
    nums = np.array(wset.numbers)
    src_p, dst_p, ex_w, en_w = legality._all_link_arrays(wset)
    on = active[src_p] & active[dst_p] if len(src_p) else np.zeros(0, dtype=bool)
    ls, ld = src_p[on], dst_p[on]
    # One crossing point per intersecting pair of active boxes whose shrunk boxes meet.
    pa, pb = wset.intersecting_positions
    both = active[pa] & active[pb]
    pa, pb = pa[both], pb[both]
    # The compiled geometry once loaded (or for a set that pays numba's start-up); the numpy
    # one is its reference and gives the same graph, bit for bit (test_build_kernel.py).
    if build_kernel.worth_it(len(wset)):
        g = build_kernel.graph(wset.origins, wset.rotations, wset.dims, nums, ls, ld, ex_w[on],
                               en_w[on], pa, pb, inset)
        m = len(wset)
        W = sp.csr_matrix(g.reach, shape=(m, m), copy=False)  # fresh arrays: no copy
    else:
        g, W = _geometry(wset, nums, ls, ld, ex_w[on], en_w[on], pa, pb, inset)
    ok = g.crossing_ok
    names = [nm for a, b in zip(nums[ls].tolist(), nums[ld].tolist())
             for nm in (f"ex:{a}>{b}", f"en:{b}<{a}")]
    names += [f"x:{a}&{b}" for a, b in zip(nums[pa[ok]].tolist(), nums[pb[ok]].tolist())]
    kinds = ["exit", "entry"] * len(ls) + ["crossing"] * (len(names) - 2 * len(ls))
    bounds = np.cumsum(g.counts).tolist()
    wl = g.flat_ws.tolist()
    node_ws = [tuple(wl[a:b]) for a, b in zip([0] + bounds[:-1], bounds)]
    k = np.arange(len(ls))
    transfers = list(zip((2 * k).tolist(), (2 * k + 1).tolist(),
                         zip(nums[ls].tolist(), nums[ld].tolist())))
    A = garrays.point_arrays(names, g.P, node_ws, kinds, transfers, flat=(g.counts, g.flat_ws),
                             index=g.index)
    return RouteGraph(wset, active, inset, A, link_src=nums[ls], link_dst=nums[ld],
                      link_exit=ex_w[on], link_entry=en_w[on],
                      link_r_src=wset.tolerances[ls], link_r_dst=wset.tolerances[ld],
                      reach=W, transfers=transfers,
                      crossing_boxes=np.stack([pa[ok], pb[ok]], axis=1).astype(np.int64))


def _geometry(wset: WorkspaceSet, nums, ls, ld, ex, en, pa, pb, inset: float):
    """``build_kernel.graph`` by numpy (its reference; ``index`` None: ``point_arrays``
    derives it) and the workspace graph's sparse matrix. ls, ld (L,), pa, pb (K,): positions
    of the active links and intersecting pairs; ex, en (L, 3) world mm."""
    own_r = [np.arange(2 * len(ls), dtype=np.int64)]
    own_w = [np.stack([nums[ls], nums[ld]], axis=1).reshape(-1)]
    pts = [np.stack([_nudge_many(wset, ls, ex, inset),
                     _nudge_many(wset, ld, en, inset)], axis=1).reshape(-1, 3)]
    xs, ok = _intersection_points(wset, pa, pb, inset)
    ga, gb = nums[pa[ok]], nums[pb[ok]]
    first = 2 * len(ls)
    own_r.append(np.repeat(np.arange(first, first + len(ga), dtype=np.int64), 2))
    own_w.append(np.stack([ga, gb], axis=1).reshape(-1))
    pts.append(xs[ok].reshape(-1, 3))
    P = np.concatenate(pts).reshape(-1, 3)
    anchor = np.concatenate([np.stack([ls, ld], axis=1).reshape(-1), pa[ok]])
    rows, cols = _in_shrunk_pairs(wset, P, anchor, inset, pa, pb)
    counts, flat_ws = _memberships(len(P), np.concatenate(own_r), np.concatenate(own_w),
                                   rows, nums[cols])
    # The workspace graph (links + intersections both ways) as a sparse matrix over positions.
    src, dst, m = np.concatenate([ls, pa, pb]), np.concatenate([ld, pb, pa]), len(wset)
    # float64: scipy's graph searches convert any other dtype first (a copy per search: ~50
    # us of a 16-box query's reachability test, more than the search itself).
    W = sp.csr_matrix((np.ones(len(src)), (src, dst)), shape=(m, m))
    return build_kernel.Geometry(P, ok, counts, flat_ws, None, None), W


_CACHE: dict = {}
_CACHE_LOCK = threading.Lock()


def route_graph(wset: WorkspaceSet, options: RouteOptions = RouteOptions()) -> RouteGraph:
    """The prepared point graph (cached: the same set object and options give the same graph)."""
    active = legality.active_mask(wset, options.active)
    key = (id(wset), active.tobytes(), options.inset_mm)
    with _CACHE_LOCK:
        hit = _CACHE.get(key)
        if hit is not None and hit.wset is wset:
            return hit
    rg = _build_route_graph(wset, active, options.inset_mm)
    # Prepared here, not in ``_build_route_graph``: this is the one graph queries use (the
    # cached one), while a graph made by ``_build_route_graph`` alone (the build's tests and
    # benchmarks, the lazy reference of test_prepare.py) keeps every table lazy.
    _prepare(rg)
    with _CACHE_LOCK:
        if len(_CACHE) >= 8:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = rg
    return rg


def _prepare(rg: RouteGraph) -> None:
    """Make every whole-graph table a query reads, by the very functions the query calls on
    first use (so the same tables, bit for bit), plus the workspace graph's strongly connected
    components (``_reaches``) and the crossing partners' table (``_partner_table``).

    Why: ``make bench-peers`` times one query per fresh graph, and a one-off ``wspc route`` is
    a first query too; made lazily, these tables cost a first query at 1,000 boxes ~60 % more
    than a later one (k=3: 11.0 against 6.9 ms CPU; prepared 7.9 against 7.3, for ~2.6 ms more
    build: what the first query paid). Each stays lazy as well: a graph made another way still
    answers, the same."""
    A = rg.A
    # A compiled path's tables only when that path will run (a graph below numba's threshold,
    # or without numba, is searched and emitted by the interpreted code, which never reads
    # them); loaded later, the kernel makes them on first use.
    if fastsearch.compiled_for(A):
        fastsearch._packed(A)  # the compiled search's static arrays
    fastsearch._reverse_transfers(A)  # (either search's)
    fastsearch._ones(A)
    if emit_kernel.loaded():
        _packed_boxes(rg)  # start/goal containment (``_containing_all``)
    if bound_kernel.loaded():
        _bound_tables(rg)  # the alternatives' lower bounds
    if legality_kernel.loaded():
        legality._cache(rg.wset)  # the re-check of emitted moves
    _members(A)
    _pos_tuples(A)
    _crossing_mask(A)  # the pivots and lower bounds of the alternatives
    A.edge_flags()  # (edge labels)
    _positions(rg)
    _box_tables(rg)
    _box_lists(rg)
    _box_columns(rg)
    _reach_components(rg)
    _partner_table(rg)


def workspace_route_graph(wset: WorkspaceSet, active=None) -> nx.DiGraph:
    """The workspace graph of a set (``graphs.build.workspace_graph``), for display/export."""
    mask = legality.active_mask(wset, active)
    act = {n for n, a in zip(wset.numbers, mask) if a}
    nodes = {w.number: {"name": w.name, "centre": tuple(round(float(c), 3) for c in wset.centre(w.number))}
             for w in wset if w.number in act}
    links = [(k.src, k.dst, {"length": round(k.length, 3)}) for k in wset.links
             if k.src in act and k.dst in act]
    adj = [(a, b) for a, b in wset.intersecting_pairs if a in act and b in act]
    return gbuild.workspace_graph(nodes, links, adj)


# ---------------------------------------------------------------------------------------------
# Queries
# ---------------------------------------------------------------------------------------------

def _as_pose(p, what: str) -> np.ndarray:
    try:
        a = np.asarray(p, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise WspcError(Code.BAD_LOCATION, f"{what}: expected 6 numbers x, y, z, yaw, pitch, roll") from None
    if a.shape != (6,):
        raise WspcError(Code.BAD_LOCATION, f"{what}: expected 6 numbers x, y, z, yaw, pitch, roll, got {a.size}")
    if not np.isfinite(a).all():
        raise WspcError(Code.LOCATION_NOT_FINITE, f"{what}: the pose holds NaN or infinity")
    return a


def _check_options(wset: WorkspaceSet, o: RouteOptions) -> None:
    if not isinstance(o.k, int) or o.k < 1:
        raise WspcError(Code.BAD_ROUTE_OPTION, f"k must be an integer >= 1, got {o.k!r}")
    if o.orientation not in ("keep", "interpolate"):
        raise WspcError(Code.BAD_ROUTE_OPTION, f"orientation must be 'keep' or 'interpolate', got {o.orientation!r}")
    if not isinstance(o.max_reroutes, int) or o.max_reroutes < 0:
        raise WspcError(Code.BAD_ROUTE_OPTION, f"max_reroutes must be an integer >= 0, got {o.max_reroutes!r}")
    if not (isinstance(o.inset_mm, (int, float)) and math.isfinite(o.inset_mm)
            and o.inset_mm > _ROUND_ERR):
        raise WspcError(Code.BAD_ROUTE_OPTION, f"inset_mm must be a number > {_ROUND_ERR:.5f} mm (the rounding "
                             f"error), got {o.inset_mm!r}")
    if o.max_workspaces is not None and len(wset) > o.max_workspaces:
        raise WspcError(Code.TOO_MANY_WORKSPACES, f"the set has {len(wset)} workspaces, more than {o.max_workspaces} "
                             "(rule 1); relax RouteOptions.max_workspaces for design studies")
    if o.active is not None:
        unknown = sorted({int(a) for a in o.active} - set(wset.numbers))
        if unknown:
            raise WspcError(Code.UNKNOWN_WORKSPACE, f"active workspaces {unknown} do not exist "
                                 f"(the set has {list(wset.numbers)})")
    tol = wset.tolerances if o.active is None else \
        wset.tolerances[legality.active_mask(wset, o.active)]
    if len(tol):
        rmin = float(tol.min())
        if o.inset_mm * math.sqrt(3.0) + 2 * _ROUND_ERR >= rmin:
            raise WspcError(Code.BAD_ROUTE_OPTION, f"inset_mm {o.inset_mm} is too large for the smallest tolerance "
                                 f"radius {rmin} mm (needs inset*sqrt(3) + rounding < R)")


def _unpack(cell_or_set):
    if isinstance(cell_or_set, WorkspaceSet):
        return cell_or_set, "ROBOT", cell_or_set.source
    wset = getattr(cell_or_set, "workspaces", None)
    if not isinstance(wset, WorkspaceSet):
        raise TypeError(f"expected a Cell or a WorkspaceSet, got {type(cell_or_set).__name__}")
    return wset, getattr(cell_or_set, "robot_name", "ROBOT"), getattr(cell_or_set, "source", None)


def _containing(wset: WorkspaceSet, p, active: np.ndarray, rg: RouteGraph | None = None
                ) -> tuple[int, ...]:
    """Numbers of the active workspaces holding point p (``wset.contains``). With ``rg``, only
    the boxes whose bounding ball (cached on ``rg``) holds p are tested on sets of
    ``_BALLS_FROM`` boxes or more: the same answer, 0.09 ms instead of 0.9 at 10,000 boxes
    (below a few hundred the one test of every box is as fast)."""
    p3 = np.asarray(p, dtype=float)[None, :3]
    if rg is None or len(wset) < _BALLS_FROM:
        idx = np.flatnonzero(wset.contains(p3)[0] & active)
    else:
        cx, cy, cz, r2, eps = rg._once("bounding_balls", lambda: _bounding_balls(wset))
        x, y, z = p3[0].tolist()
        # By columns: numpy's sum over an axis of length 3 is ten times slower.
        cand = np.flatnonzero((((cx - x) ** 2 + (cy - y) ** 2 + (cz - z) ** 2) <= r2) & active)
        hit = geo.points_in_boxes(p3, wset.origins[cand], wset.rotations[cand],
                                  wset.dims[cand], eps[cand])[0]
        idx = cand[hit]
    numbers = wset.numbers
    return tuple(int(numbers[i]) for i in idx.tolist())


def _containing_all(wset: WorkspaceSet, pts, active: np.ndarray, rg: RouteGraph
                    ) -> list[tuple[int, ...]]:
    """``_containing`` of each pose of ``pts`` (a few (6,) or (3,) arrays), in one compiled
    call (``emit_kernel.containing``, the same test as ``wset.contains`` on the set's packed
    boxes, cached on ``rg``) once the kernel is loaded; else below ``_BALLS_FROM`` boxes one
    ``wset.contains`` call for all of them (its rows are the same numbers as one call per
    point), and one ball-filtered test per point above."""
    numbers = wset.numbers
    if emit_kernel.loaded():
        idx, cnt = emit_kernel.containing(np.array([p[:3] for p in pts], dtype=float),
                                          _packed_boxes(rg), active)
        return [tuple(numbers[j] for j in row[:c]) for row, c in zip(idx.tolist(), cnt)]
    if len(wset) >= _BALLS_FROM:
        return [_containing(wset, p, active, rg) for p in pts]
    rows, cols = np.nonzero(wset.contains(np.array([p[:3] for p in pts], dtype=float)) & active)
    out: list[list[int]] = [[] for _ in pts]
    for i, j in zip(rows.tolist(), cols.tolist()):
        out[i].append(int(numbers[j]))
    return [tuple(o) for o in out]


_BALLS_FROM = 256


def _packed_boxes(rg: RouteGraph) -> np.ndarray:
    """The set's boxes packed for ``emit_kernel.containing``: the legality re-check's own
    packed array (``legality_kernel.pack_boxes``, kept on the set), whose rows the containment
    test reads but the tolerances, so one packing serves both (~80 us of a 16-box build)."""
    return legality._cache(rg.wset).boxes


def _bounding_balls(wset: WorkspaceSet):
    """(centre x, y, z (m,) mm each, squared radii (m,) mm², surface_eps (m,) mm): a ball
    around each box grown by its ``surface_eps`` (radius: half-diagonal + 2 eps > the grown
    half-diagonal, + 1e-6 mm so that rounding never drops a box that holds the point)."""
    d = wset.dims
    eps = wset.surface_eps
    c = wset.origins + np.einsum("mij,mj->mi", wset.rotations, d / 2.0)
    r = np.linalg.norm(d, axis=1) / 2.0 + 2.0 * eps + 1e-6
    return (*(np.ascontiguousarray(c[:, i]) for i in range(3)), r * r, eps)


def _attach(rg: RouteGraph, start: np.ndarray, goal: np.ndarray, start_ws, goal_ws) -> QueryGraph:
    """This query's view of the prepared graph: "start"/"goal" and their edges live in the
    query object; the cached graph is not touched (no lock, safe across threads and
    across robot-check callbacks)."""
    A = rg.A
    s_tr, g_tr, direct = {}, {}, []
    if len(rg.link_src):
        # Rule 11: closer than R and inside the point's own workspace (the half-sphere).
        at_exit = (np.linalg.norm(rg.link_exit - start[:3], axis=1) < rg.link_r_src) & \
            _is_one_of(rg.link_src, start_ws)
        at_entry = (np.linalg.norm(rg.link_entry - goal[:3], axis=1) < rg.link_r_dst) & \
            _is_one_of(rg.link_dst, goal_ws)
        for i in np.flatnonzero(at_exit | at_entry).tolist():
            src, dst, a, b = int(rg.link_src[i]), int(rg.link_dst[i]), at_exit[i], at_entry[i]
            if a:
                s_tr.setdefault(A.index[f"en:{dst}<{src}"], (src, dst))
            if b:
                g_tr.setdefault(A.index[f"ex:{src}>{dst}"], (src, dst))
            if a and b:
                direct.append((src, dst))
    common = sorted(set(start_ws) & set(goal_ws))
    edge = ("inside", tuple(common)) if common else ("transfer", direct[0]) if direct else None
    return QueryGraph(rg, start[:3], goal[:3], start_ws, goal_ws, s_tr, g_tr, edge)


def _is_one_of(a: np.ndarray, values) -> np.ndarray:
    """``np.isin(a, values)`` for the few workspace numbers of a point (one comparison per
    value: ``np.isin`` sorts, ten times slower on these sizes)."""
    out = np.zeros(a.shape, dtype=bool)
    for v in values:
        out |= a == v
    return out


@contextmanager
def _query(rg: RouteGraph, start: np.ndarray, goal: np.ndarray, start_ws, goal_ws):
    """The query's graph as one plain networkx graph (a copy: tests and baselines only)."""
    yield _attach(rg, start, goal, start_ws, goal_ws).materialise()


def _reach_components(rg: RouteGraph) -> list:
    """Per position in the set, the label of its strongly connected component of the workspace
    graph ``rg.reach`` (int list (m,)); once per graph (``_prepare``: ~0.2 ms at 1,000 boxes)."""
    return rg._once("reach_components", lambda: connected_components(
        rg.reach, directed=True, connection="strong", return_labels=True)[1].tolist())


def _reaches(rg: RouteGraph, start_ws, goal_ws) -> bool:
    """Can any goal workspace be reached from any start workspace (the workspace graph
    ``rg.reach``)? A start and a goal workspace in one strongly connected component
    (``_reach_components``) answer at once: the common case, intersections joining both ways.
    Otherwise each start workspace's reachable set, by a breadth-first search of the workspace
    graph, is cached on the graph (it costs more than the rest of a small query)."""
    pos = rg.wset.position_of
    goals = {pos(w) for w in goal_ws}
    comp = _reach_components(rg)
    if not {comp[g] for g in goals}.isdisjoint([comp[pos(w)] for w in start_ws]):
        return True
    for w in start_ws:
        i = pos(w)
        seen = rg._once(("reach_from", i), lambda: frozenset(breadth_first_order(
            rg.reach, i, directed=True, return_predecessors=False).tolist()))
        if not goals.isdisjoint(seen):
            return True
    return False


def _pivots(G: nx.DiGraph, path: list) -> list:
    """What identifies a route for the k-alternatives: its transfers and crossing points.
    On a ``QueryGraph`` from the edges' memoised kinds (``path_kind_ws``: the path's label
    read them already) and the crossing mask, without a look-up per node."""
    out = []
    fast = isinstance(G, QueryGraph)
    if fast and len(path) > 1:
        try:
            kws = G.path_kind_ws(path)
        except KeyError:  # not a path of the graph: the edge by edge test below says so
            pass
        else:
            cross = G.crossing_mask()[G.ids_of(path)].tolist()
            for k, kw in enumerate(kws):
                if kw[0] == "transfer":
                    out.append((path[k], path[k + 1]))
                elif cross[k + 1]:
                    out.append(path[k + 1])
            return out
    for u, v in zip(path, path[1:]):
        if (G.is_transfer(u, v) if fast else G.edges[u, v]["kind"] == "transfer"):
            out.append((u, v))
        elif (G.kind(G.id(v)) if fast else G.nodes[v]["kind"]) == "crossing":
            out.append(v)
    return out


def _corridor_groups(q: QueryGraph, path: list) -> list:
    """The k-alternatives' corridor branches (``graphs.search.detour_paths``): per workspace
    of the route's sequence that holds neither the start nor the goal, every node in it (a
    frozenset of names, shared by the graph's queries: read only), so that the branch's route
    avoids that workspace altogether.

    Why: the pivot branches (``_pivots``) hide one corner at a time, so their routes mostly
    keep the corridor and move one corner; the representative points can rank another
    corridor several per cent longer in the graph than ours when its solved length is shorter
    (peer problem 256 boxes seed 3: 952 mm against 923 in the graph, 849.5 against 861.7+
    solved), and then no pivot branch among the k reaches it."""
    ends = set(q.start_ws) | set(q.goal_ws)
    A = q.A
    # Each workspace's member names as a frozenset (what ``detour_paths`` hides: it takes
    # them as they are), made once per graph: the same for every query.
    sets = A._cache.get("member_name_sets")
    if sets is None:
        sets = A._cache.setdefault("member_name_sets", {})
    names = A.names
    out, done = [], set()
    for w in _label(q, path)[1]:
        if w in ends or w in done:
            continue
        done.add(w)
        group = sets.get(w)
        if group is None:  # (graph nodes: never start/goal)
            group = sets.setdefault(w, frozenset([names[i] for i in A.members(w).tolist()]))
        out.append(group)
    return out


def _rule11_groups(q: QueryGraph, path: list) -> list:
    """The corridor branches of a route that starts with the start's own transfer (rule 11:
    start at an exit, ``start -> entry``) or ends with one to the goal (``exit -> goal``): that
    entry (exit) point alone, so that the branch's route avoids the link altogether.

    Why: the pivot branch hides only the transfer edge, and its route then takes the same link
    the ordinary way (start -> exit -> entry): the same workspace sequence, dropped as a
    duplicate and not branched further, so no route through an intersection of those boxes (or
    other boxes) is solved. Those are often longer in the graph (representative points) and
    shorter solved: tests/routing/test_exhaustive_links.py seed 14, 219.63 mm by the link
    against 171.76 mm through workspace 6. The corridor groups cannot reach it either: the
    start's and goal's workspaces are never avoided."""
    out = []
    if len(path) > 2:  # (a direct start -> goal transfer has no point to hide)
        if q.is_transfer(path[0], path[1]):
            out.append(frozenset((path[1],)))
        if q.is_transfer(path[-2], path[-1]):
            out.append(frozenset((path[-2],)))
    return out


def _label(G: nx.DiGraph, path: list) -> tuple[list, tuple[int, ...]]:
    """Choose one workspace per inside edge (fewest changes, greedy with look-ahead) and the
    workspace sequence. Returns (segments, sequence); a segment is (kind, ws tuple, u, v).
    On a ``QueryGraph`` memoised per path until a point moves (the alternatives' key, their
    lower bound and their solve label the same path)."""
    if isinstance(G, QueryGraph):
        hit = _label_memo(G, path)
        return list(hit[0]), hit[1]
    return _label_edges(G, path)


def _label_memo(q: QueryGraph, path: list) -> tuple:
    """``_label_edges(q, path)`` memoised on the query (``_label``); the segments are shared:
    a caller that changes them copies them first (``_label`` does)."""
    key = ("label", tuple(path))
    hit = q.memo.get(key)
    if hit is None:
        hit = q.memo[key] = _label_edges(q, path)
    return hit


def _label_seq(q: QueryGraph, path: list) -> tuple[int, ...]:
    """``_label(q, path)[1]``, the workspace sequence, without copying the segments: the
    alternatives' key (``plan_routes``), asked of every path they rank."""
    return _label_memo(q, path)[1]


def _label_edges(G, path: list) -> tuple[list, tuple[int, ...]]:
    if isinstance(G, QueryGraph):  # (kind, workspaces) without building attribute dicts
        kws = G.path_kind_ws(path)
    else:
        kws = [(d["kind"], d["workspaces"])
               for d in (G.edges[u, v] for u, v in zip(path, path[1:]))]
    # The sequence (``_sequence``) is built in the same pass: each segment's workspaces,
    # repeats dropped.
    segs, seq, prev, last = [], [], None, len(kws) - 1
    for i, (kind, cands) in enumerate(kws):
        if kind == "transfer":
            src, dst = cands
            segs.append(("transfer", (src, dst), path[i], path[i + 1]))
            if not seq or seq[-1] != src:
                seq.append(src)
            if seq[-1] != dst:
                seq.append(dst)
            prev = dst
            continue
        if prev in cands:
            lab = prev
        else:
            # The first candidate the next edge also allows (a transfer: its source), else
            # the first candidate.
            lab = cands[0]
            if i < last:
                kn, wn = kws[i + 1]
                for w in cands:
                    if (w == wn[0]) if kn == "transfer" else (w in wn):
                        lab = w
                        break
        segs.append(("inside", (lab,), path[i], path[i + 1]))
        if not seq or seq[-1] != lab:
            seq.append(lab)
        prev = lab
    return segs, (tuple(seq) if segs else _sequence(G, path, segs))


def _sequence(G, path: list, segs: list) -> tuple[int, ...]:
    """The workspace sequence of labelled segments."""
    seq: list[int] = []
    for kind, ws, _, _ in segs:
        for w in ws:
            if not seq or seq[-1] != w:
                seq.append(w)
    if not segs:
        sw = G.nodes[path[0]]["workspaces"]
        seq = [sw[0]] if sw else []
    return tuple(seq)


def _orientations(options: RouteOptions, conv: str, start: np.ndarray, goal: np.ndarray,
                  P: np.ndarray) -> np.ndarray:
    """(n, 3) yaw, pitch, roll per corner."""
    n = len(P)
    out = np.repeat(start[None, 3:], n, axis=0)
    if options.orientation == "keep" or n < 2:
        return out
    out[-1] = goal[3:]
    R0 = geo.rotation_from_euler(start[3:], conv)
    R1 = geo.rotation_from_euler(goal[3:], conv)
    if np.allclose(R0, R1, atol=1e-12):
        out[:] = start[3:]
        out[-1] = goal[3:]
        return out
    from scipy.spatial.transform import Rotation, Slerp

    seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = cum / cum[-1] if cum[-1] > 0 else np.linspace(0.0, 1.0, n)
    slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([R0, R1])))
    if n > 2:
        mid = geo.euler_from_rotation(slerp(s[1:-1]).as_matrix(), conv)
        ref = start[3:][None] + s[1:-1, None] * (goal[3:] - start[3:])[None]
        out[1:-1] = _closest_euler(mid, ref, conv)
    return out


def _wrap(a):
    return (np.asarray(a) + 180.0) % 360.0 - 180.0


def _closest_euler(ypr: np.ndarray, ref: np.ndarray, conv: str) -> np.ndarray:
    """Of the two Euler triples of each rotation, (y, p, r) and (y+180, 180-p, r+180), and
    their 360-degree shifts, the one nearest ``ref`` (readability only: the same rotations)."""
    alt = np.stack([ypr[:, 0] + 180.0, 180.0 - ypr[:, 1], ypr[:, 2] + 180.0], axis=1)
    same = np.all(np.abs(geo.rotation_from_euler(alt, conv) - geo.rotation_from_euler(ypr, conv))
                  < 1e-9, axis=(1, 2))
    best = ypr.copy()
    for cand in (ypr, alt):
        c = ref + _wrap(cand - ref)
        better = np.abs(c - ref).sum(axis=1) < np.abs(best - ref).sum(axis=1) - 1e-9
        if cand is alt:
            better &= same
        best = np.where(better[:, None], c, best)
    return best


def _fmt_pose(p) -> tuple[float, ...]:
    return tuple(float(x) + 0.0 for x in np.round(np.asarray(p, dtype=float), DECIMALS))


# ---------------------------------------------------------------------------------------------
# Corner solves and the local repair of a solved box sequence (issue 17)
# ---------------------------------------------------------------------------------------------

def _box_tables(rg: RouteGraph):
    """Every box of the set shrunk by the router's inset (at most half its thinnest side) as
    half-spaces, by position: ``HA`` (m, 6, 3) unit outward normals, ``Hb`` (m, 6) mm, so
    ``HA[i] @ x <= Hb[i]`` is "x inside box i shrunk". Built once per graph (cached)."""
    def make():
        w = rg.wset
        d = w.dims
        ins = np.minimum(rg.inset, d.min(axis=1) / 2)[:, None]
        Rt = np.transpose(w.rotations, (0, 2, 1))
        c = np.einsum("mij,mj->mi", Rt, w.origins)
        return (np.ascontiguousarray(np.concatenate([Rt, -Rt], axis=1)),
                np.concatenate([d - ins + c, -(ins + c)], axis=1))
    return rg._once("box_halfspaces", make)


def _regions(rg: RouteGraph, segs: list, free: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The free corners' regions, stacked for ``shortest_polyline`` (``_pair_regions``: (nf,
    12, 3), (nf, 12), or 6 rows when every pair shares its axes). A free corner between
    segments labelled a and b lies in a ∩ b (both shrunk; a twice when a = b)."""
    fl = free.tolist()
    if fl and fl[0]:  # (never from the router: corner 0 is the start or a window's end)
        pos = rg.wset.position_of
        idx = np.array([(pos(segs[k - 1][1][-1]), pos(segs[k][1][0]))
                        for k, f in enumerate(fl) if f], dtype=np.int64).reshape(-1, 2)
        return _pair_regions(rg, idx)
    # (one pass over plain bools and consecutive segments, one flat list of positions: a
    # corner k >= 1 lies between segments k - 1 and k; the last corner is never free)
    pos = _position_index(rg)
    idx = np.array([pos[w] for s0, s1, f in zip(segs, segs[1:], fl[1:]) if f
                    for w in (s0[1][-1], s1[1][0])], dtype=np.int64).reshape(-1, 2)
    return _pair_regions(rg, idx)


def _position_index(rg: RouteGraph) -> dict:
    """{workspace number: its position in the set} (``wset.position_of`` as a plain dict,
    looked up without a method call in the repair's loops), once per graph."""
    return rg._once("position_index",
                    lambda: {w: i for i, w in enumerate(rg.wset.numbers)})


def _pair_regions(rg: RouteGraph, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The intersections of the shrunk boxes of each pair of positions ``idx`` (nf, 2) as
    stacked half-spaces for ``shortest_polyline``: (nf, 12, 3), (nf, 12); or (nf, 6, 3),
    (nf, 6) when every pair's two boxes have the same axes (axis-aligned sets): the
    intersection is then a box, the tighter of each two parallel faces — the same region with
    half the rows, so a smaller conic program (the solver's cost grows with its rows)."""
    HA, Hb = _box_tables(rg)
    out = repair_kernel.pair_regions(HA, Hb, idx)  # the same arrays in one compiled call
    if out is not None:
        return out
    A2, b2 = HA[idx], Hb[idx]                                   # (nf, 2, 6, 3), (nf, 2, 6)
    if len(idx) and np.array_equal(A2[:, 0], A2[:, 1]):
        return A2[:, 0], b2.min(axis=1)
    return A2.reshape(len(idx), 12, 3), b2.reshape(len(idx), 12)


#: Rounds of the local repair (each: structural changes, then one corner solve).
MAX_REPAIRS = 16
#: mm: a free corner is a bend when going through it is longer than the straight line between
#: its neighbours by more than this; two corners closer than _MERGE_MM are one point.
_KINK_MM = 1e-6
_MERGE_MM = 1e-4
#: The first-order test of a box insertion must exceed 1 by this (the re-solve then decides).
_GAIN_TOL = 1e-6


def _crossing_name(G, a: int, b: int):
    """The graph's crossing point of workspaces a and b, or None (no such node)."""
    name = f"x:{min(a, b)}&{max(a, b)}"
    return name if name in G.nodes else None


def _split_gain(x, p_prev, p_next, A13, b13, A23, b23, atol: float = 1e-5) -> float:
    """fastpathplanning's dual test of a box insertion (``polygonal.dual_box_insertion``),
    for polytopes rather than axis-aligned boxes.

    x (3,) mm is the solved corner between p_prev and p_next; inserting box c splits it into
    x1 ∈ a ∩ c and x2 ∈ c ∩ b (half-spaces A13 x <= b13, A23 x <= b23). x1 = x2 = x is optimal
    for the split problem iff there are multipliers mu, nu >= 0 of the active faces and a
    subgradient g of |x1 - x2| (|g| <= 1) with l1 + g + N'mu = 0 and l2 - g + M'nu = 0
    (l1, l2 the unit vectors from p_prev, p_next to x). Returns min |g| over the multipliers
    (the equality penalised, non-negative least squares): > 1 means the split shortens the
    route; infeasible multipliers give a large value (x is then not a KKT point at all)."""
    from scipy.optimize import nnls

    l1 = x - p_prev
    l2 = x - p_next
    l1 = l1 / np.linalg.norm(l1)
    l2 = l2 / np.linalg.norm(l2)
    N = A13[A13 @ x - b13 > -atol]
    M = A23[A23 @ x - b23 > -atol]
    W = 1e3
    K = np.zeros((6, len(N) + len(M)))
    K[:3, :len(N)] = W * N.T
    K[:3, len(N):] = W * M.T
    K[3:, len(N):] = M.T
    if K.shape[1] == 0:
        return float(np.linalg.norm(np.concatenate((W * (l1 + l2), l2))))
    _, rnorm = nnls(K, np.concatenate((-W * (l1 + l2), -l2)))  # (np.r_ costs 20 us a call)
    return float(rnorm)


def _insertions(rg: RouteGraph, G, path, segs, P, free, vetoed) -> list:
    """[(corner k, box c, name a∩c, name c∩b)]: at each bend k between boxes a and b, the
    box c holding the corner whose insertion the first-order test says shortens the most
    (boxes that do not hold it: ``_window_moves``). The bend, containment and dual tests of
    every corner and candidate are one compiled call (``repair_kernel.insertion_gains``); the
    names (``_via``) are looked up only for the candidates that pass. Without numba,
    ``_insertions_numpy``."""
    kl = [k for k, f in enumerate(free.tolist())
          if f and segs[k - 1][0] == "inside" and segs[k][0] == "inside"]
    if not kl or not repair_kernel.warm():
        return _insertions_numpy(rg, G, path, segs, P, free, vetoed) if kl else []
    HA, Hb = _box_tables(rg)
    nums, pos = rg.wset.numbers, _position_index(rg)
    ab = [(segs[k - 1][1][0], segs[k][1][0]) for k in kl]
    # A box holding x (in a ∩ b) meets a and b: only their common neighbours are tested.
    memo = rg._once("common_neighbours", dict)  # (``_common_neighbours``' memo, read once)
    flat_l, ptr_l = [], [0]  # (one Python pass: a few array calls fewer, ~10 us a call)
    for p in ab:
        near = memo.get(p)
        flat_l.extend(near if near is not None else _common_neighbours(rg, *p))
        ptr_l.append(len(flat_l))
    flat = np.array(flat_l, dtype=np.int64)
    ptr = np.array(ptr_l, dtype=np.int64)
    ia = np.array([pos[a] for a, _ in ab], dtype=np.int64)
    ib = np.array([pos[b] for _, b in ab], dtype=np.int64)
    gains = repair_kernel.insertion_gains(P, np.array(kl, dtype=np.int64), ia, ib, ptr, flat,
                                          HA, Hb, kink=_KINK_MM, merge=_MERGE_MM)
    hits = np.flatnonzero(~(gains <= 1.0 + _GAIN_TOL)).tolist()  # (NaN: scipy's below)
    if not hits:
        return []
    out, used, best, j, j_best = [], set(path), None, 0, -1
    gl, fl, pl = gains.tolist(), flat_l, ptr_l
    # Per graph, keyed by the boxes (a, b): {c: (name a∩c, name c∩b)} of their detours (the
    # query graph's crossing points are the graph's: ``_detours``); another graph: ``_via``.
    by_box = rg._once("detour_names", dict) if isinstance(G, QueryGraph) else None

    def close(j, best):
        if best is not None:
            out.append((kl[j],) + best[1:])
            used.update(best[2:4])

    for t in hits:
        while pl[j + 1] <= t:  # t's corner (candidates come by corner, in order)
            j += 1
        if j != j_best:  # the last corner is done
            close(j_best, best)
            best, j_best = None, j
        k = kl[j]
        a, b = ab[j]
        c = nums[fl[t]]
        if by_box is None:
            # (the corner itself is replaced: its name may be reused)
            names = _via(G, a, c, b, used - {path[k]}, (segs[k - 1][2], segs[k][3]), vetoed)
        else:
            # ``_via`` from the graph's detours of (a, b): the same two names when both exist
            # and differ (None: not a detour), then the query's part — not on the path but
            # for the corner itself, no edge vetoed — without a copy of ``used`` per box.
            dm = by_box.get((a, b))
            if dm is None:
                dm = by_box[(a, b)] = {d[0]: d[1:] for d in _detours(rg, a, b)}
            names = dm.get(c)
            if names is not None:
                n_ac, n_cb, pk = names[0], names[1], path[k]
                if (n_ac in used and n_ac != pk) or (n_cb in used and n_cb != pk) or (
                        vetoed and {(segs[k - 1][2], n_ac), (n_ac, n_cb),
                                    (n_cb, segs[k][3])} & vetoed):
                    names = None
        if names is None:
            continue
        gain = gl[t]
        if gain != gain:
            i = fl[t]
            A13, b13 = HA[[ia[j], i]].reshape(-1, 3), Hb[[ia[j], i]].reshape(-1)
            A23, b23 = HA[[i, ib[j]]].reshape(-1, 3), Hb[[i, ib[j]]].reshape(-1)
            gain = _split_gain(P[k], P[k - 1], P[k + 1], A13, b13, A23, b23)
        if gain > 1.0 + _GAIN_TOL and (best is None or gain > best[0]):
            best = (gain, c) + names
    close(j_best, best)
    return out


def _insertions_numpy(rg: RouteGraph, G, path, segs, P, free, vetoed) -> list:
    """``_insertions`` in numpy and scipy (the reference, and the path without numba): the
    bend and containment tests on every corner and candidate at once, the dual test only on
    the few boxes that hold one and whose crossing points ``_via`` allows."""
    ks = np.array([k for k in np.flatnonzero(free).tolist()
                   if segs[k - 1][0] == "inside" and segs[k][0] == "inside"], dtype=np.int64)
    if not len(ks):
        return []
    x, p0, p1 = P[ks], P[ks - 1], P[ks + 1]
    d0, d1 = np.linalg.norm(x - p0, axis=1), np.linalg.norm(p1 - x, axis=1)
    bend = (np.minimum(d0, d1) >= _MERGE_MM) & \
        (d0 + d1 - np.linalg.norm(p1 - p0, axis=1) > _KINK_MM)
    ks, x = ks[bend], x[bend]
    if not len(ks):
        return []
    HA, Hb = _box_tables(rg)
    nums, pos = rg.wset.numbers, rg.wset.position_of
    # A box holding x (in a ∩ b) meets a and b: only their common neighbours are tested.
    near = [_common_neighbours(rg, segs[k - 1][1][0], segs[k][1][0]) for k in ks.tolist()]
    flat = np.fromiter((i for n in near for i in n), dtype=np.int64)
    owner = np.repeat(np.arange(len(ks)), [len(n) for n in near])
    holds = (np.einsum("mij,mj->mi", HA[flat], x[owner]) - Hb[flat]).max(axis=1) <= 1e-9
    out = []
    used = set(path)
    fl, hl, end = flat.tolist(), holds.tolist(), 0
    for j, k in enumerate(ks.tolist()):
        start, end = end, end + len(near[j])  # corner j's block of ``flat``
        inside = [fl[t] for t in range(start, end) if hl[t]]
        if not inside:
            continue
        a, b = segs[k - 1][1][0], segs[k][1][0]
        taken = used - {path[k]}  # the corner itself is replaced: its name may be reused
        ia, ib = pos(a), pos(b)
        best = None
        for i in inside:
            c = nums[i]
            names = _via(G, a, c, b, taken, (segs[k - 1][2], segs[k][3]), vetoed)
            if names is None:
                continue
            A13, b13 = HA[[ia, i]].reshape(-1, 3), Hb[[ia, i]].reshape(-1)
            A23, b23 = HA[[i, ib]].reshape(-1, 3), Hb[[i, ib]].reshape(-1)
            gain = _split_gain(x[j], P[k - 1], P[k + 1], A13, b13, A23, b23)
            if gain > 1.0 + _GAIN_TOL and (best is None or gain > best[0]):
                best = (gain, c) + names
        if best is not None:
            out.append((k,) + best[1:])
            used.update(best[2:4])
    return out


def _via(G, a, c, b, used, ends, vetoed):
    """The crossing points (names a∩c, c∩b) through which a path from ``ends[0]`` to
    ``ends[1]`` could go through box c instead of meeting a and b directly: None when either
    does not exist, they are one point, one is already on the path (``used``) or an edge of
    the detour is vetoed."""
    n_ac, n_cb = _crossing_name(G, a, c), _crossing_name(G, c, b)
    if n_ac is None or n_cb is None or n_ac == n_cb or n_ac in used or n_cb in used:
        return None
    if {(ends[0], n_ac), (n_ac, n_cb), (n_cb, ends[1])} & vetoed:
        return None
    return n_ac, n_cb


def _partner_table(rg: RouteGraph):
    """(ptr (m + 1,), partner (2 K,), node (2 K,)) int64: the boxes (positions) that have a
    crossing point with box i are partner[ptr[i]:ptr[i + 1]] (ascending), that crossing
    point being node[...] — by numpy from ``rg.crossing_boxes`` (once per graph,
    ``_prepare``), or None for a graph without them (``_partner_ids`` then reads the graph's
    node names box by box)."""
    def make():
        cb = rg.crossing_boxes
        if cb is None:
            return None
        m, K = len(rg.wset), len(cb)
        node = np.arange(rg.A.n_nodes - K, rg.A.n_nodes, dtype=np.int64)
        src = np.concatenate([cb[:, 0], cb[:, 1]])
        order = np.argsort(src * m + np.concatenate([cb[:, 1], cb[:, 0]]), kind="stable")
        ptr = np.zeros(m + 1, dtype=np.int64)
        np.cumsum(np.bincount(src, minlength=m), out=ptr[1:])
        return (ptr, np.concatenate([cb[:, 1], cb[:, 0]])[order],
                np.concatenate([node, node])[order])
    return rg._once("partner_table", make)


def _partner_ids(rg: RouteGraph, i: int) -> dict:
    """{position c: node id of the crossing point of boxes i and c} for every box c that has
    one with box i (position i; not every intersecting pair has one: active, shrunk
    intersection non-empty). Memoised per graph and box: the repair asks for the same boxes in
    every round and query (a deterministic value, so two threads filling one entry agree)."""
    memo = rg._once("partner_ids", dict)
    hit = memo.get(i)
    if hit is None:
        t = _partner_table(rg)
        if t is not None:
            ptr, partner, node = t
            lo, hi = int(ptr[i]), int(ptr[i + 1])
            hit = dict(zip(partner[lo:hi].tolist(), node[lo:hi].tolist()))
        else:  # from the workspace graph's row and the crossing points' names
            W, nums, index = rg.reach, rg.wset.numbers, rg.A.index
            a, hit = nums[i], {}
            for j in W.indices[W.indptr[i]:W.indptr[i + 1]].tolist():
                v = index.get(f"x:{min(a, nums[j])}&{max(a, nums[j])}")
                if v is not None:
                    hit[j] = v
        memo[i] = hit
    return hit


def _crossing_partners(rg: RouteGraph, a: int) -> frozenset:
    """Positions of the workspaces that have a crossing point with workspace a (a graph
    node "x:..."; ``_partner_ids``). Memoised per graph and box."""
    memo = rg._once("crossing_partners", dict)
    hit = memo.get(a)
    if hit is None:
        hit = memo[a] = frozenset(_partner_ids(rg, rg.wset.position_of(a)))
    return hit


def _common_neighbours(rg: RouteGraph, a: int, b: int) -> tuple:
    """Positions (sorted) of the workspaces other than a and b that have a crossing point
    with both a and b: the only boxes a detour a -> c -> b can use (``_via``)."""
    memo = rg._once("common_neighbours", dict)  # per graph: the same pairs every round
    hit = memo.get((a, b))
    if hit is None:
        pos = rg.wset.position_of
        ib = pos(b)
        # (a's partners never hold a itself: no box has a crossing point with itself)
        pa, pb = _partner_ids(rg, pos(a)), _partner_ids(rg, ib)
        hit = memo[(a, b)] = tuple(sorted([c for c in pa if c in pb and c != ib]))
    return hit


def _detour_ids(rg: RouteGraph, a: int, b: int) -> list:
    """[(position c, node id a∩c, node id c∩b)] for the common neighbours c of workspaces a
    and b (``_common_neighbours``, in that order) whose two crossing points differ."""
    pos = rg.wset.position_of
    ib = pos(b)
    pa, pb = _partner_ids(rg, pos(a)), _partner_ids(rg, ib)
    return sorted([(c, u, pb[c]) for c, u in pa.items() if c in pb and c != ib and u != pb[c]])


def _detours(rg: RouteGraph, a: int, b: int) -> tuple:
    """[(c, name a∩c, name c∩b)] for the common neighbours c of a and b (``_common_neighbours``,
    in that order) whose two crossing points exist and differ: ``_via`` without the query's
    part (used names, vetoes). Memoised per graph (the graph's crossing points are every
    query's: a query moves points, it adds none)."""
    memo = rg._once("detours", dict)
    hit = memo.get((a, b))
    if hit is None:
        nums, names = rg.wset.numbers, rg.A.names
        hit = memo[(a, b)] = tuple((nums[c], names[u], names[v])
                                   for c, u, v in _detour_ids(rg, a, b))
    return hit


#: mm: a window move must shorten its window by more than this (the re-solve then decides).
_WINDOW_TOL = 1e-5


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` of (k, 3) arrays with the same products in the same order (the same
    floats), without its axis handling (most of its cost on a few rows)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def _frames_along(d: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Orthonormal frames (k, 3, 3), rows e_1 along d (k, 3), e_2 along t's part
    perpendicular to d (any perpendicular when there is none), e_3 = e_1 x e_2."""
    def unit(v, alt):
        # v's rows made unit; rows shorter than 1e-9 replaced by alt() (made only then)
        n = np.linalg.norm(v, axis=1, keepdims=True)
        out = v / np.maximum(n, 1e-300)
        bad = n[:, 0] <= 1e-9
        if bad.any():
            out[bad] = np.broadcast_to(alt(), v.shape)[bad]
        return out

    e1 = unit(d, lambda: np.array([1.0, 0.0, 0.0]))

    def perpendicular():
        # A fallback perpendicular: e1 x (the world axis least aligned with e1).
        ax = np.eye(3)[np.argmin(np.abs(e1), axis=1)]
        return unit(_cross(e1, ax), lambda: ax)

    e2 = unit(t - (t * e1).sum(1, keepdims=True) * e1, perpendicular)
    return np.stack([e1, e2, _cross(e1, e2)], axis=1)


def _window_bound(rg: RouteGraph, p: np.ndarray, r: np.ndarray, regions: np.ndarray,
                  E: np.ndarray) -> np.ndarray:
    """A lower bound (mm, (q,)) on the length of any polyline from p to r (q, 3) that meets
    two regions, each the intersection of two boxes (positions ``regions`` (q, 2, 2)).

    Along a unit direction e the polyline's coordinate e·x starts at e·p, ends at e·r and
    reaches at least max_j min(e·R_j) and at most min_j max(e·R_j) (R_j's support, bounded by
    its boxes'), so it varies by TV(e) >= 2 (M - m) - |e·(r - p)| with M, m the highest and
    lowest of those values. For orthonormal e_1..e_3 the length is >= sqrt(sum TV(e_i)^2)
    (|x'| = |(|e_i·x'|)_i|, and the norm of an integral is at most the integral of the norm).
    E (q, f, 3, 3): per window f orthonormal frames (rows e_1..e_3); the best is taken."""
    w = rg.wset
    ob = w.origins[regions]                                        # (q, 2, 2, 3)
    Rb, db = w.rotations[regions], w.dims[regions]                 # (q, 2, 2, 3, 3), (q, 2, 2, 3)
    # (stacked matrix products rather than einsum: several times cheaper on these shapes)
    Eb = E[:, :, None, None]                                       # (q, f, 1, 1, 3, 3)
    c = (Eb @ ob[:, None, :, :, :, None])[..., 0]                  # e_i · o  (q, f, 2, 2, 3)
    M = (Eb @ Rb[:, None]) * db[:, None, :, :, None, :]
    lo = (c + np.minimum(M, 0.0).sum(-1)).max(axis=3)              # (q, f, 2, 3): per region
    hi = (c + np.maximum(M, 0.0).sum(-1)).min(axis=3)
    ep = (E @ p[:, None, :, None])[..., 0]                         # (q, f, 3)
    er = (E @ r[:, None, :, None])[..., 0]
    top = np.maximum(np.maximum(ep, er), lo.max(axis=2))
    bot = np.minimum(np.minimum(ep, er), hi.min(axis=2))
    tv = np.maximum(2.0 * (top - bot) - np.abs(er - ep), 0.0)      # (q, f, 3)
    return np.maximum(np.sqrt((tv ** 2).sum(-1)).max(axis=1), np.linalg.norm(r - p, axis=1))


#: Iterations of ``_window_dual_bound``'s heuristic (the kernel's).
_DUAL_ITERS = repair_kernel.DUAL_ITERS


def _window_dual_bound(rg: RouteGraph, p: np.ndarray, r: np.ndarray, labels: list,
                       x0: np.ndarray, here: float = np.nan, iters: int = _DUAL_ITERS) -> float:
    """A lower bound (mm) on the window p -> x_1 .. x_m -> r (3,) mm, x_j in the shrunk
    intersection of boxes labels[j - 1], labels[j] (numbers; m = len(x0)), when each such
    pair of boxes has the same axes; -inf otherwise or when a region is empty. The numpy
    reference of ``repair_kernel._dual_bound`` (whose docstring has the proof): for any
    |u_k| <= 1 the length is >= u_m·r - u_0·p + sum_j min over region j of (u_{j-1} - u_j)·y;
    the u are the unit segments of a heuristic polyline (x0 (m, 3) mm its start), refined
    until the bound reaches here - _WINDOW_TOL or the polyline is shorter than that (here mm,
    the current window's length; NaN: every iteration)."""
    HA, Hb = _box_tables(rg)
    pos = rg.wset.position_of
    ids = [pos(c) for c in labels]
    m = len(x0)
    F, lo, hi = [], [], []
    for j in range(m):
        a, b = ids[j], ids[j + 1]
        if not np.array_equal(HA[a], HA[b]):
            return -np.inf
        F.append(HA[a, :3])
        hi.append(np.minimum(Hb[a, :3], Hb[b, :3]))
        lo.append(-np.minimum(Hb[a, 3:], Hb[b, 3:]))
        if np.any(lo[-1] > hi[-1]):
            return -np.inf

    def value(U):
        D = U[m] @ r - U[0] @ p
        for j in range(m):
            gf = F[j] @ (U[j] - U[j + 1])
            D += np.minimum(gf * lo[j], gf * hi[j]).sum()
        return float(D)

    x = np.array(x0, dtype=float)
    best = -np.inf
    for _ in range(iters):
        for j in range(m):  # x_j <- clip of the 1/distance-weighted mean of its neighbours
            a = p if j == 0 else x[j - 1]
            b = r if j == m - 1 else x[j + 1]
            wa = 1.0 / max(float(np.linalg.norm(x[j] - a)), 1e-9)
            wb = 1.0 / max(float(np.linalg.norm(x[j] - b)), 1e-9)
            x[j] = F[j].T @ np.clip(F[j] @ ((wa * a + wb * b) / (wa + wb)), lo[j], hi[j])
        seg = np.diff(np.vstack([p, x, r]), axis=0)
        L = np.linalg.norm(seg, axis=1)
        U = np.where(L[:, None] > 1e-9, seg / np.maximum(L, 1e-300)[:, None], 0.0)
        for k in np.flatnonzero(L <= 1e-9).tolist():
            # a zero-length segment: any unit-ball u_k is valid; the best of a few
            nb = [U[k - 1] if k > 0 else np.zeros(3), U[k + 1] if k < m else np.zeros(3)]
            opts = [U[k].copy(), nb[0].copy(), nb[1].copy()]
            s = nb[0] + nb[1]
            if np.linalg.norm(s) > 1e-9:
                opts.append(s / np.linalg.norm(s))
            vals = []
            for o in opts:
                U[k] = o
                vals.append(value(U))
            U[k] = opts[int(np.argmax(vals))]
        best = max(best, value(U))
        if best >= here - _WINDOW_TOL or L.sum() < here - _WINDOW_TOL:
            break
    return best


def _window_candidates(rg: RouteGraph, G, chain, vetoed) -> list:
    """The window moves of a solved chain: [(i0, i1, names, labels)] — corners i0 .. i1-1
    (free, between inside segments) replaced by the crossing points ``names`` and the
    segments from corner i0-1 to corner i1 relabelled ``labels`` (one more than names):
    insert a box c at a bend (a, b -> a, c, b; the corner need not lie in c, unlike the dual
    test), drop a box met between two boxes that meet (a, b, c -> a, c). (Swapping a box for
    a common neighbour of its neighbours, a, b, c -> a, b', c, cost a third of the windows
    solved and found nothing that an insertion and a drop did not, on the peer problems.)"""
    path, segs, _, P, free = chain
    lab = [s[1][0] if s[0] == "inside" else None for s in segs]
    on_path = set(path)
    out = []
    # A window can only be shortened if it bends: a straight one is as short as can be. So
    # only windows holding a bend (a corner off the line of its neighbours) are candidates.
    bends = np.zeros(len(P), dtype=bool)
    if len(P) > 2:
        d0 = np.linalg.norm(P[1:-1] - P[:-2], axis=1)
        d1 = np.linalg.norm(P[2:] - P[1:-1], axis=1)
        bends[1:-1] = d0 + d1 - np.linalg.norm(P[2:] - P[:-2], axis=1) > _KINK_MM

    for k in np.flatnonzero(free).tolist():
        a, b = lab[k - 1], lab[k]
        if a is None or b is None or a == b:
            continue
        u, v = segs[k - 1][2], segs[k][3]
        taken = on_path - {path[k]}
        for c, n_ac, n_cb in (_detours(rg, a, b) if bends[k] else ()):
            # (``_via`` with the graph's part memoised)
            if n_ac in taken or n_cb in taken or \
                    (vetoed and {(u, n_ac), (n_ac, n_cb), (n_cb, v)} & vetoed):
                continue
            out.append((k, k + 1, [n_ac, n_cb], [a, c, b]))
        if k + 1 >= len(path) - 1 or not free[k + 1] or lab[k + 1] is None \
                or not (bends[k] or bends[k + 1]):
            continue
        c = lab[k + 1]
        if c in (a, b):
            continue  # a box met twice: _restructure's
        v = segs[k + 1][3]
        taken = on_path - {path[k], path[k + 1]}
        name = _crossing_name(G, a, c)
        if name is not None and name not in taken and not {(u, name), (name, v)} & vetoed:
            out.append((k, k + 2, [name], [a, c]))
    return out


def _splice(chain, i0: int, i1: int, names: list, labels: list, X: np.ndarray):
    """``chain`` with corners i0 .. i1-1 replaced by ``names`` at X (len(names), 3) and the
    segments between corner i0-1 and corner i1 relabelled ``labels``."""
    path, segs, orig, P, free = chain
    nodes = [path[i0 - 1]] + list(names) + [path[i1]]
    old = [e for o in orig[i0 - 1:i1] for e in o]  # a veto of a new move hides these
    new_segs = [("inside", (w,), nodes[t], nodes[t + 1]) for t, w in enumerate(labels)]
    return (path[:i0] + list(names) + path[i1:], segs[:i0 - 1] + new_segs + segs[i1:],
            orig[:i0 - 1] + [list(old) for _ in labels] + orig[i1:],
            np.vstack([P[:i0], X, P[i1:]]), np.concatenate((free[:i0], np.ones(len(names), bool), free[i1:])))


def _detour_arrays(rg: RouteGraph, a: int, b: int) -> np.ndarray:
    """``_detours(rg, a, b)`` as one (3, k) int64 array for ``repair_kernel``: rows box
    positions, node ids of the crossing points a∩c, node ids of c∩b, in that order (one
    array: a round's blocks are joined by one concatenate). Memoised per graph."""
    memo = rg._once("detour_arrays", dict)
    hit = memo.get((a, b))
    if hit is None:
        d = _detour_ids(rg, a, b)
        hit = memo[(a, b)] = np.array(d, dtype=np.int64).reshape(-1, 3).T.copy()
    return hit


def _window_candidates_compiled(rg: RouteGraph, chain, vetoed):
    """The candidates of ``_window_candidates`` whose window may be shortened (its bound, as
    in ``_window_moves``, below its length by more than _WINDOW_TOL), in its order, by one
    ``repair_kernel`` call: [(i0, i1, names, labels, window length mm)]; None without numba."""
    if not repair_kernel.warm():
        return None
    path, segs, _, P, free = chain
    w, A = rg.wset, rg.A
    pos, nums, index, names = _position_index(rg), w.numbers, A.index, A.names
    n = len(P)
    labl = [pos[s[1][0]] if s[0] == "inside" else -1 for s in segs]
    pid = np.array([index.get(nm, -1) for nm in path], dtype=np.int64)
    count, dropl, blocks = [0] * (n + 1), [-1] * n, []
    # Per graph, keyed by box positions (the labels' form here): the detour blocks
    # (``_detour_arrays``) and the node id of a ∩ c for a drop (-1: none). Deterministic
    # values, so two threads filling one entry agree.
    pairs = rg._once("window_detours", dict)
    drops = rg._once("window_drops", dict)
    fl = free.tolist()
    for k in range(1, n - 1):
        if not fl[k]:
            continue
        ia, ib = labl[k - 1], labl[k]
        if ia < 0 or ib < 0 or ia == ib:
            continue
        blk = pairs.get((ia, ib))
        if blk is None:
            blk = pairs[(ia, ib)] = _detour_arrays(rg, nums[ia], nums[ib])
        if blk.shape[1]:
            blocks.append(blk)
            count[k + 1] = blk.shape[1]
        ic = labl[k + 1] if k + 1 < n - 1 else -1
        if ic >= 0:
            d = drops.get((ia, ic))
            if d is None:
                a, c = nums[ia], nums[ic]
                d = drops[(ia, ic)] = index.get(f"x:{min(a, c)}&{max(a, c)}", -1)
            dropl[k] = d
    lab = np.array(labl, dtype=np.int64)
    dptr = np.array(count, dtype=np.int64).cumsum()
    drop = np.array(dropl, dtype=np.int64)
    D = np.concatenate(blocks, axis=1) if blocks else np.zeros((3, 0), dtype=np.int64)
    dc, dac, dcb = D  # (rows of a C-ordered array: contiguous, the kernel's one signature)
    m = D.shape[1] + n
    i0, i1 = np.empty(m, dtype=np.int64), np.empty(m, dtype=np.int64)
    ids, labs = np.empty((m, 2), dtype=np.int64), np.empty((m, 3), dtype=np.int64)
    here, bound = np.empty(m), np.empty(m)
    HA, Hb = _box_tables(rg)
    q = repair_kernel.windows(P, free, lab, pid, dptr, dc, dac, dcb, drop, A.pos, w, HA, Hb,
                              _KINK_MM, _WINDOW_TOL, i0, i1, ids, labs, here, bound)
    if q == 0:
        return []
    out = []
    for j in np.flatnonzero(bound[:q] < here[:q] - _WINDOW_TOL).tolist():
        k0, k1 = int(i0[j]), int(i1[j])
        nn = 2 if k1 == k0 + 1 else 1
        cand_names = [names[t] for t in ids[j, :nn].tolist()]
        cand_labels = [nums[t] for t in labs[j, :nn + 1].tolist()]
        if vetoed:
            u, v = segs[k0 - 1][2], segs[k1 - 1][3]
            hops = [u] + cand_names + [v]
            if any((hops[t], hops[t + 1]) in vetoed for t in range(len(hops) - 1)):
                continue
        out.append((k0, k1, cand_names, cand_labels, float(here[j])))
    return out


def _window_moves(rg: RouteGraph, G, chain, length: float, vetoed):
    """One round of window moves (``_window_candidates``), or None: every candidate's window
    — its free corners between the two current corners around it, held fixed — is solved
    exactly, all in one conic solve (the windows are independent blocks of one polyline);
    the best non-overlapping ones that shorten their window are spliced in (the result is
    feasible and shorter by the sum of their gains) and the whole chain is re-solved.
    Candidates whose window cannot be shorter (``_window_bound``, in the frames of the boxes
    and along the window) are not solved. The candidates and their bounds are one compiled
    call (``_window_candidates_compiled``); without numba, numpy. Returns (chain, length) or
    None."""
    path, segs, orig, P, free = chain
    pos = _position_index(rg)
    A_pos, index = rg.A.pos, rg.A.index
    kept = _window_candidates_compiled(rg, chain, vetoed)
    if kept is None:
        kept = _window_candidates_numpy(rg, G, chain, vetoed)
    if not kept:
        return None
    pts, fr, reg, spans = [], [], [], []
    for k0, k1, names, labels, _ in kept:
        n0 = len(pts)
        pts.append(P[k0 - 1])
        fr.append(False)
        for t, nm in enumerate(names):
            pts.append(A_pos[index[nm]])
            fr.append(True)
            reg.append([pos[labels[t]], pos[labels[t + 1]]])
        pts.append(P[k1])
        fr.append(False)
        spans.append((n0, len(pts)))
    reg = np.array(reg, dtype=np.int64)
    res = shortest_polyline(np.array(pts), np.array(fr), _pair_regions(rg, reg),
                            start_feasible=False)
    if not res.refined:
        return None
    gains = []
    # (segment lengths once; a window's are its own rows, the gaps between windows unused)
    L = np.linalg.norm(np.diff(res.points, axis=0), axis=1)
    for j, (s0, s1) in enumerate(spans):
        g = kept[j][4] - float(L[s0:s1 - 1].sum())
        if g > _WINDOW_TOL:
            gains.append((g, j, res.points[s0 + 1:s1 - 1]))
    if not gains:
        return None
    chosen, names_used = [], set()
    for g, j, X in sorted(gains, key=lambda t: (-t[0], t[1])):
        a0, a1 = kept[j][0] - 1, kept[j][1]
        names = kept[j][2]
        if names_used.intersection(names) or any(not (a1 <= b0 or b1 <= a0)
                                                 for b0, b1, *_ in chosen):
            continue
        chosen.append((a0, a1, j, X))
        names_used.update(names)
    new = chain
    for _, _, j, X in sorted(chosen, key=lambda t: -t[0]):
        k0, k1, names, labels, _ = kept[j]
        new = _splice(new, k0, k1, names, labels, X)
    path, segs, orig, P, free = new
    res = shortest_polyline(P, free, _regions(rg, segs, free), start_feasible=False)
    if not res.refined or res.length > length - _WINDOW_TOL:
        return None
    return (path, segs, orig, res.points, free), res.length


def _window_candidates_numpy(rg: RouteGraph, G, chain, vetoed) -> list:
    """``_window_candidates_compiled`` in numpy (the reference, and the path without numba):
    ``_window_candidates`` filtered by ``_window_bound`` (with ``_frames_along``)."""
    cands = _window_candidates(rg, G, chain, vetoed)
    if not cands:
        return []
    path, segs, orig, P, free = chain
    pos = rg.wset.position_of
    seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
    cum = np.concatenate(([0.0], np.cumsum(seg)))
    i0 = np.array([c[0] for c in cands])
    i1 = np.array([c[1] for c in cands])
    here = cum[i1] - cum[i0 - 1]
    p, r = P[i0 - 1], P[i1]
    regions = np.array([[[pos(c[3][t]), pos(c[3][t + 1])] for t in (0, len(c[3]) - 2)]
                        for c in cands], dtype=np.int64)                      # (q, 2, 2)
    # Frames: the middle box's axes, and one along p -> r with its second axis towards the
    # new corners' representative points (a region off the line shows up there).
    # (The graph's own positions: only a direction and a solver start, so a point the query
    # moved need not be looked up.)
    A_pos, index = rg.A.pos, rg.A.index
    ends = np.array([[index[c[2][0]], index[c[2][-1]]] for c in cands], dtype=np.int64)
    mid = rg.wset.rotations[[pos(c[3][len(c[3]) // 2]) for c in cands]]
    toward = (A_pos[ends[:, 0]] + A_pos[ends[:, 1]]) / 2
    # Both frames in one bound (the best of the two counts): the same candidates pass as
    # when the frame along the window was tried only on those the boxes' frames let through.
    F = np.concatenate([np.swapaxes(mid, 1, 2)[:, None],
                        _frames_along(r - p, toward - p)[:, None]], axis=1)   # (q, 2, 3, 3)
    bound = _window_bound(rg, p, r, regions, F)
    keep = []
    for j in np.flatnonzero(bound < here - _WINDOW_TOL).tolist():
        # the tighter bound of boxes sharing their axes, only where the first one fails
        x0 = A_pos[[index[nm] for nm in cands[j][2]]]
        if _window_dual_bound(rg, p[j], r[j], cands[j][3], x0, float(here[j])) \
                < here[j] - _WINDOW_TOL:
            keep.append(j)
    return [tuple(cands[j]) + (float(here[j]),) for j in keep]


def _restructure(G, chain, vetoed):
    """One structural step of the repair, or None: (b) a box met twice is visited once (the
    stretch between is straight inside that convex box: never longer); (c) two free corners
    at one point drop the box between them (it is met in a single point). The corners kept
    are where they were; the caller re-solves."""
    path, segs, orig, P, free = chain
    lab = [s[1][0] if s[0] == "inside" else None for s in segs]
    last = {w: j for j, w in enumerate(lab)}  # each box's last segment
    # (a box met twice shows as fewer distinct labels than segments: the scan only then)
    if len(last) < len(lab) - lab.count(None) + (None in last):
        for i, w in enumerate(lab):
            if w is None:
                continue
            j = last[w]
            if j <= i or (segs[i][2], segs[j][3]) in vetoed:
                continue
            return (path[:i + 1] + path[j + 1:],
                    segs[:i] + [("inside", (w,), segs[i][2], segs[j][3])] + segs[j + 1:],
                    orig[:i] + [[e for o in orig[i:j + 1] for e in o]] + orig[j + 1:],
                    np.vstack([P[:i + 1], P[j + 1:]]),
                    np.concatenate((free[:i + 1], free[j + 1:])))
    fl, Pl, dist = free.tolist(), None, math.dist
    for k in range(1, len(path) - 2):
        if not (fl[k] and fl[k + 1] and lab[k - 1] is not None and lab[k + 1] is not None):
            continue
        # (the gap in plain floats, only for these pairs: the same products and sum as the
        # norm of np.diff's row, a few array calls fewer)
        if Pl is None:
            Pl = P.tolist()
        x, y = Pl[k], Pl[k + 1]
        # (math.dist first, one C call: it may differ from the sum below in the last bit, so
        # it only drops gaps far above the threshold; the sum decides)
        if not dist(x, y) < 2.0 * _MERGE_MM:
            continue
        dx, dy, dz = y[0] - x[0], y[1] - x[1], y[2] - x[2]
        if not math.sqrt(dx * dx + dy * dy + dz * dz) < _MERGE_MM:
            continue
        a, c = lab[k - 1], lab[k + 1]
        mid = (P[k] + P[k + 1]) / 2
        u, v = segs[k - 1][2], segs[k + 1][3]
        if a == c:  # the corner itself disappears: one straight stretch in a
            if (u, v) in vetoed:
                continue
            return (path[:k] + path[k + 2:],
                    segs[:k - 1] + [("inside", (a,), u, v)] + segs[k + 2:],
                    orig[:k - 1] + [orig[k - 1] + orig[k] + orig[k + 1]] + orig[k + 2:],
                    np.vstack([P[:k], P[k + 2:]]), np.concatenate((free[:k], free[k + 2:])))
        name = _crossing_name(G, a, c)
        if name is None or name in path or {(u, name), (name, v)} & vetoed:
            continue
        return (path[:k] + [name] + path[k + 2:],
                segs[:k - 1] + [("inside", (a,), u, name), ("inside", (c,), name, v)] + segs[k + 2:],
                orig[:k - 1] + [orig[k - 1] + orig[k], orig[k] + orig[k + 1]] + orig[k + 2:],
                np.vstack([P[:k], mid[None], P[k + 2:]]), np.concatenate((free[:k + 1], free[k + 2:])))
    return None


def _repair(rg: RouteGraph, G, chain, length: float, vetoed):
    """Local repair of a solved box sequence until nothing changes (issue 17): skip a box met
    twice, drop a box met in one point, insert a box at a bend where the first-order (dual)
    test says it shortens — fastpathplanning's polygonal phase, for oriented boxes and with
    our fixed corners (start, exit/entry points, goal) — and re-solve the corners; when those
    find nothing, the window moves (``_window_moves``: boxes the dual test cannot see, boxes
    that can be dropped though not met in a point), each window solved exactly.

    ``chain`` = (path names, segments, per segment the graph edges it came from, corners
    (n, 3) mm, free (n,) bool). Every accepted round is feasible and not longer (a structural
    step keeps the old corners feasible or merges coincident ones; an insertion keeps the old
    polyline as a feasible point of the new problem). Returns (chain, length, changed)."""
    changed = tried_windows = False
    for _ in range(MAX_REPAIRS):
        new = chain
        while True:  # structural steps first: each only removes boxes and corners
            nxt = _restructure(G, new, vetoed)
            if nxt is None:
                break
            new = nxt
        path, segs, orig, P, free = new
        ins = _insertions(rg, G, path, segs, P, free, vetoed)
        if new is chain and not ins:
            if tried_windows:
                break
            tried_windows = True
            moved = _window_moves(rg, G, chain, length, vetoed)
            if moved is None:
                break
            chain, length = moved
            changed, tried_windows = True, False
            continue
        if ins:
            for k, c, n_ac, n_cb in sorted(ins, reverse=True, key=lambda t: t[0]):
                u, v = segs[k - 1][2], segs[k][3]
                a, b = segs[k - 1][1][0], segs[k][1][0]
                path = path[:k] + [n_ac, n_cb] + path[k + 1:]
                segs = segs[:k - 1] + [("inside", (a,), u, n_ac), ("inside", (c,), n_ac, n_cb),
                                       ("inside", (b,), n_cb, v)] + segs[k + 1:]
                orig = orig[:k - 1] + [orig[k - 1], orig[k - 1] + orig[k], orig[k]] + \
                    orig[k + 1:]
            # Each insertion at corner k (free) puts a copy of corner k before it; done from
            # the last k down, the earlier corners keep their indices: one repeat of the
            # rows does them all (the same rows, one array call instead of two per box).
            reps = np.ones(len(P), dtype=np.int64)
            for k, *_ in ins:
                reps[k] += 1
            P = np.repeat(P, reps, axis=0)
            free = np.repeat(free, reps)
        if not free.any():
            res_len = float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum())
            if res_len > length + 1e-7:
                break
            chain, length, changed = (path, segs, orig, P, free), res_len, True
            continue
        res = shortest_polyline(P, free, _regions(rg, segs, free), start_feasible=False)
        if not res.refined or res.length > length + 1e-7:
            break
        chain, length, changed = (path, segs, orig, res.points, free), res.length, True
    return chain, length, changed


@dataclass
class _Solved:
    """A graph path after the corner solve (and maybe the repair), before it is emitted.

    ``chain`` = (path names, segments, per segment the graph edges it came from, corners
    (n, 3) mm, free (n,) bool); ``length`` mm = the polyline through the corners (unrounded);
    ``solved`` = the solver's optimum was used (``chain`` may then be repaired)."""

    chain: tuple
    length: float
    solved: bool
    repaired: bool
    graph_len: float
    seq: tuple
    notes: list


def _solve(rg: RouteGraph, G: QueryGraph, path: list, options: RouteOptions,
           vetoed=frozenset(), repair: bool = True) -> _Solved:
    """The corner solve of a graph path, then (``repair``) the local repair (``_repair``)."""
    segs, seq = _label(G, path)
    if isinstance(G, QueryGraph):  # without an attribute dict per node
        gid, pos, kinds, n = G.id, G.pos, G.A.kinds, G.n
        ids = [gid(x) for x in path]
        P = np.array([pos(i) for i in ids], dtype=float)
        # (``G.kind(i) == "crossing"``: ids n, n + 1 are the start and the goal)
        kind = [kinds[i] if i < n else "end" for i in ids]
    else:
        P = np.array([G.nodes[n]["pos"] for n in path], dtype=float)
        kind = [G.nodes[n]["kind"] for n in path]
    free = np.array([k == "crossing" for k in kind])
    orig = [[(u, v)] for _, _, u, v in segs]
    waypoints = None
    if options.refine and ("exit" in kind or "entry" in kind):
        waypoints = _free_waypoints(G, path, segs, orig, P, free, kind, vetoed)
        if waypoints is not None:
            P0 = P  # (the graph length is the searched path's)
            path, segs, orig, P, free = waypoints
    solve = options.refine and bool(free.any())
    res = start_len = None
    if solve:
        # One solve with the greedy labelling (``_label``). Trying other labellings of an
        # inside edge that lies in several workspaces (which intersection its free corner
        # uses) cost a whole solve each and, since the local repair, found nothing shorter on
        # the peer problems or the exhaustive oriented reference (test_optimal_routes.py seed
        # 12 included): the repair's box insertion reaches those corners.
        res, start_len = shortest_polyline_and_start(P, free, _regions(rg, segs, free))
    if waypoints is not None:
        graph_len = float(np.linalg.norm(np.diff(P0, axis=0), axis=1).sum())
    elif start_len is not None and len(P) <= 129:
        graph_len = start_len  # (the solver's sum of P's segments: numpy's float up to 129)
    elif len(P) > 1:
        # (``np.linalg.norm(np.diff(P, axis=0), axis=1).sum()`` as norm computes it, without
        # its wrappers: the same float)
        d = P[1:] - P[:-1]
        graph_len = float(np.sqrt(np.add.reduce(d * d, axis=1)).sum())
    else:
        graph_len = 0.0
    notes: list[str] = []
    out = _Solved((list(path), segs, orig, P, free), graph_len, False, False, graph_len, seq, notes)
    if solve:
        if res.refined:
            out = _Solved((list(path), list(segs), orig, res.points, free), res.length, True,
                          False, graph_len, seq, notes)
            if repair:
                out = _repaired(rg, G, out, vetoed)
        else:
            if res.status != "no free corner":
                notes.append(f"crossing points not optimised ({res.status}); "
                             "representative points used")
            out.chain = (list(path), segs, orig, P, free)
    return out


def _passes_through(kind: list, segs: list, k: int) -> bool:
    """Is node k an exit/entry point that the path only passes through: both its edges
    (segments k - 1 and k) inside edges, not the point's transfer? ``kind``: per node. One
    test for the solve (``_free_waypoints``) and the lower bounds (``_passed_through``): a
    bound must free exactly the corners the solve frees, or it is no bound."""
    return kind[k] in ("exit", "entry") and segs[k - 1][0] == "inside" \
        and segs[k][0] == "inside"


def _passed_through(kind: list, segs: list) -> list:
    """Positions k (``_passes_through``) of the exit/entry points a path only passes through."""
    return [k for k in range(1, len(kind) - 1) if _passes_through(kind, segs, k)]


def _free_waypoints(G, path: list, segs: list, orig: list, P: np.ndarray, free: np.ndarray,
                    kind: list, vetoed):
    """The chain (path, segs, orig, P, free) with every exit/entry point that the path only
    passes through (both its edges inside edges, not its transfer) made a free corner, or None
    when there is none to change.

    Why: a link point lies in the shrunk boxes of its own workspace and of any box around it,
    so the search uses it as a stepping stone between two boxes when it is closer to the
    straight line than their crossing point — but as a fixed corner the solver could not move
    it (tests/routing/test_exhaustive_links.py: up to 66 % longer than the best sequence on
    4-7 linked boxes). Between segments labelled a != c it becomes the crossing point of a and
    c (``_crossing_name``, as the repair's ``_restructure`` does), placed where the link point
    was (inside both shrunk boxes: a feasible start, so the solve is never longer); for a == c
    it is dropped (one straight stretch inside a). ``orig`` keeps the searched edges (a veto
    of the move hides them). A replacement already in the path, or over a vetoed edge, is not
    made."""
    out, changed, k = None, False, 1
    while k < len(path) - 1:
        if not _passes_through(kind, segs, k):
            k += 1
            continue
        if out is None:
            out = [list(path), list(segs), list(orig), list(P), list(free), list(kind)]
            path, segs, orig, P, free, kind = out
        a, c = segs[k - 1][1][0], segs[k][1][0]
        u, v = segs[k - 1][2], segs[k][3]
        if a == c:
            if (u, v) in vetoed:
                k += 1
                continue
            segs[k - 1:k + 1] = [("inside", (a,), u, v)]
            orig[k - 1:k + 1] = [orig[k - 1] + orig[k]]
            for x in (path, P, free, kind):
                del x[k]
            changed = True
            continue  # (the next node is now at k)
        name = _crossing_name(G, a, c)
        if name is None or name in path or {(u, name), (name, v)} & vetoed:
            k += 1
            continue
        path[k], free[k], kind[k] = name, True, "crossing"
        segs[k - 1] = ("inside", (a,), u, name)
        segs[k] = ("inside", (c,), name, v)
        changed = True
        k += 1
    if not changed:
        return None
    return path, segs, orig, np.array(P, dtype=float).reshape(-1, 3), np.array(free, dtype=bool)


def _repaired(rg: RouteGraph, G: QueryGraph, sol: _Solved, vetoed) -> _Solved:
    """``sol`` after the local repair (unchanged if it was not solved or already repaired)."""
    if not sol.solved or sol.repaired:
        return sol
    chain, length, _ = _repair(rg, G, sol.chain, sol.length, vetoed)
    return _Solved(chain, length, True, True, sol.graph_len, _sequence(G, chain[0], chain[1]),
                   sol.notes)


#: mm per corner: how far rounding to 0.001 mm (and merging collinear corners) can move an
#: emitted route's length from its solved length — a bound, with margin (each corner moves
#: <= 0.00087 mm, so each segment changes by <= 0.0018 mm). Alternatives whose solved length
#: is this close to the best's are emitted and compared as emitted, as always.
_EMIT_SLACK_MM = 0.005


#: mm added to the lower-bound test of an alternative (``plan_routes``): far more than the
#: rounding of the corners a repair can insert could change (0.005 mm per corner).
_LB_MARGIN_MM = 1.0


#: The alternatives' heuristic is exact on the nodes of routes up to this times the first path's
#: length (``QueryGraph.search(h_radius=...)``), a lower bound elsewhere: any radius gives the
#: same paths (tests/routing/test_fastsearch.py); a search that ends beyond it expands more
#: nodes. Nodes settled by the backward search plus those expanded by the searches, summed
#: over the peer problems (k = 3; 64-1,000 boxes 5 seeds, 10,000 seed 0), against the
#: unbounded backward search: 0.73, 0.36, 0.43 and 0.17 with 1.03 (1.02-1.05 within 3 %
#: below 10,000; 1.1: 0.74, 0.39, 0.49, 0.24).
_H_RADIUS = 1.03


def _lower_bound(rg: RouteGraph, G: QueryGraph, path: list) -> float:
    """A proven lower bound (mm) on the corner-solved length of a graph path, without solving.

    The fixed corners (start, exit/entry points, goal) split the route into stretches; in a
    stretch from p to r every free corner x lies in both boxes a, b of its region (a ∩ b), so
    the stretch is at least |p - x| + |x - r| >= max(d(p, a), d(p, b)) + max(d(r, a), d(r, b))
    (d: distance to the whole box, a superset of the shrunk region), and at least |p - r|.
    The bound is the sum over stretches of the largest of these. In plain floats: a few
    corners per path, where numpy's per-call cost was most of the time. On a ``QueryGraph``
    memoised per path (the corridor ranking and the best-only screen ask for the same paths)
    and per (fixed corner, box): the fixed corners never move and the alternatives share
    most of them (start, goal, the exits and entries)."""
    memo = G.memo if isinstance(G, QueryGraph) else None
    if memo is not None:
        hit = memo.get(("lower_bound", tuple(path)))
        if hit is not None:
            return hit
    out = _lower_bound_compiled(rg, G, path) if memo is not None and bound_kernel.loaded() \
        else None
    if out is None:
        out = _lower_bound_of(rg, G, path, memo)
    if memo is not None:
        memo[("lower_bound", tuple(path))] = out
    return out


def _lower_bound_compiled(rg: RouteGraph, q: QueryGraph, path: list):
    """``_lower_bound_of`` in one compiled call (``bound_kernel.lower_bound``: the same float),
    or None when it does not apply (a path not from a fixed corner to a fixed corner, or a
    distance the kernel does not reproduce): the caller computes it in Python."""
    if len(path) < 2:
        return None
    ids = q.ids_of(path)
    cross = q.crossing_mask()
    segs, _ = _label(q, path)
    kinds, n = q.A.kinds, q.n
    passed = _passed_through([kinds[i] if i < n else "end" for i in ids.tolist()], segs)
    if passed:  # free in the solve (``_free_waypoints``): free in the bound too
        cross = cross.copy()
        cross[ids[passed]] = True
    # (2 (m - 1),) each segment's first workspace, then each segment's last
    ends = np.array([s[1][0] for s in segs] + [s[1][-1] for s in segs], dtype=np.int64)
    rows, pos_of, lo = _bound_tables(rg)
    return bound_kernel.lower_bound(ids, ends, cross, *q._columns(), rows, pos_of, lo)


def _bound_tables(rg: RouteGraph) -> tuple:
    """(``bound_kernel.box_rows`` of the set, ``_positions``): ``bound_kernel.lower_bound``'s
    per-graph tables; once per graph."""
    return rg._once("bound_tables", lambda: (bound_kernel.box_rows(
        rg.wset.rotations, rg.wset.origins, rg.wset.dims), *_positions(rg)))


def _box_lists(rg: RouteGraph):
    """(origins, rotations, dims) of the set as nested float lists per box (``inside_shrunk``'s
    tables), each box converted when first read; one set of tables per graph."""
    w = rg.wset
    return rg._once("box_lists", lambda: (LazyRows(lambda i: w.origins[i].tolist()),
                                          LazyRows(lambda i: w.rotations[i].tolist()),
                                          LazyRows(lambda i: w.dims[i].tolist())))


def _box_columns(rg: RouteGraph):
    """Per box (position): one flat float tuple — its local axes (R's columns, 3 floats each),
    each axis' dot with the origin (computed in the order ``to_box`` always used: the same
    floats), then the dims — ``to_box``'s constants in one lookup; each box converted when
    first read, one table per graph."""
    w = rg.wset

    def row(b):
        r, o, d = w.rotations[b].tolist(), w.origins[b].tolist(), w.dims[b].tolist()
        cols = [(r[0][c], r[1][c], r[2][c]) for c in range(3)]
        ro = [r[0][c] * o[0] + r[1][c] * o[1] + r[2][c] * o[2] for c in range(3)]
        return (*cols[0], *cols[1], *cols[2], *ro, *d)

    return rg._once("box_rows", lambda: LazyRows(row))


def _lower_bound_of(rg: RouteGraph, G, path: list, memo) -> float:
    segs, _ = _label(G, path)
    if isinstance(G, QueryGraph):  # without an attribute dict per node
        ids = [G.id(n) for n in path]
        P = [G.pos(i) for i in ids]
        free = [G.kind(i) == "crossing" for i in ids]
    else:
        P = [tuple(float(c) for c in G.nodes[n]["pos"]) for n in path]
        free = [G.nodes[n]["kind"] == "crossing" for n in path]
    kind = [G.kind(G.id(n)) for n in path] if isinstance(G, QueryGraph) \
        else [G.nodes[n]["kind"] for n in path]
    for k in _passed_through(kind, segs):  # free in the solve (``_free_waypoints``)
        free[k] = True
    fixed = [i for i, f in enumerate(free) if not f]
    if len(fixed) < 2:
        return 0.0
    total = float(sum(math.dist(P[a], P[b]) for a, b in zip(fixed, fixed[1:])))
    if len(fixed) == len(path):
        return total
    rows = _box_columns(rg)
    pos = rg.wset.position_of
    dist = {} if memo is None else memo.setdefault("to_box", {})

    def to_box(i, b):
        # Distance from fixed corner i to box b: x in the box frame (R's columns are the
        # local axes), minus its clamp to [0, d]; per axis in the order of the sum below
        # (the floats of the per-axis loop this replaced).
        key = (path[i], b)
        hit = dist.get(key)
        if hit is not None:
            return hit
        x0, x1, x2 = P[i]
        # r<c><i>: entry i of the box's axis c (R[i][c]); o<c>: that axis . origin
        r00, r01, r02, r10, r11, r12, r20, r21, r22, o0, o1, o2, d0, d1, d2 = rows[b]
        u = (r00 * x0 + r01 * x1 + r02 * x2) - o0
        e = u if u < 0.0 else (u - d0 if u > d0 else 0.0)
        s = 0.0 + e * e
        u = (r10 * x0 + r11 * x1 + r12 * x2) - o1
        e = u if u < 0.0 else (u - d1 if u > d1 else 0.0)
        s += e * e
        u = (r20 * x0 + r21 * x1 + r22 * x2) - o2
        e = u if u < 0.0 else (u - d2 if u > d2 else 0.0)
        s += e * e
        hit = dist[key] = math.sqrt(s)
        return hit

    gain = [0.0] * (len(fixed) - 1)
    for k, f in enumerate(free):
        if not f:
            continue
        j = bisect.bisect_left(fixed, k)  # stretch fixed[j - 1] .. fixed[j]
        ip, ir = fixed[j - 1], fixed[j]
        a, b = pos(segs[k - 1][1][-1]), pos(segs[k][1][0])
        via = max(to_box(ip, a), to_box(ip, b)) + max(to_box(ir, a), to_box(ir, b))
        gain[j - 1] = max(gain[j - 1], via - math.dist(P[ip], P[ir]))
    return total + float(sum(gain))


def _slack(sol: _Solved) -> float:
    return _EMIT_SLACK_MM * (len(sol.chain[0]) + 1)


def _emit_ranked(rg: RouteGraph, G: QueryGraph, sols: list, start, goal, options: RouteOptions,
                 robot: str, everything: bool = True, replaced: bool = False,
                 origins: bool = True) -> list:
    """[(route, origin, corners, index in sols)] sorted by emitted length (ties: by index).
    ``everything`` False: only the solved paths that might be the shortest once emitted (solved
    length within ``_slack`` of the shortest emitted one); the first item is the same.
    ``replaced`` (with ``everything`` False: the caller replaces the first item by its repair):
    when a single path can be the shortest once emitted, it is not emitted at all — the
    first item is then ``(None, None, None, index)``."""
    order = sorted(range(len(sols)), key=lambda i: sols[i].length)
    if replaced and not everything:
        i0 = order[0]
        top = sols[i0].length + _slack(sols[i0])
        if all(sols[i].length - _slack(sols[i]) > top for i in order[1:]):
            return [(None, None, None, i0)]
    out: list = []
    for i in order:
        if not everything and out and \
                sols[i].length - _slack(sols[i]) > min(f[0].length_mm for f in out):
            break  # sorted by solved length: every later one is longer still
        out.append(_emit(rg, G, sols[i], start, goal, options, robot, origins) + (i,))
    out.sort(key=lambda f: (f[0].length_mm, f[3]))
    return out


def _realise(rg: RouteGraph, G: QueryGraph, path: list, start: np.ndarray, goal: np.ndarray,
             options: RouteOptions, robot: str, vetoed=frozenset(), repair: bool = True,
             origins: bool = True):
    """Graph path -> (verified Route, per move the graph edges it came from, the solved
    crossing corners {node: (3,) mm} — empty when the solver was not used or failed).

    After the corner solve the box sequence is repaired locally (``_repair``), so the route's
    corners and ``path_nodes`` may name crossing points that the searched path did not;
    ``vetoed`` edges are never re-introduced by the repair."""
    return _emit(rg, G, _solve(rg, G, path, options, vetoed, repair), start, goal, options,
                 robot, origins)


def _emit(rg: RouteGraph, G: QueryGraph, sol: _Solved, start: np.ndarray, goal: np.ndarray,
          options: RouteOptions, robot: str, origins: bool = True):
    """A solved path -> (verified Route, origins, corners) as ``_realise`` returns them.
    ``origins`` False: origins is None (only a ``leg_check`` veto reads them; the graph
    look-ups per move cost more than the rest of the move list).

    The poses, the moves and the collinear merge are one compiled call
    (``emit_kernel.emit_moves``); every emitted move is then re-checked by
    ``legality.straight_verdicts``, the checker's own test, in one call."""
    wset = rg.wset
    path, segs, orig, P, free = sol.chain
    refined, seq, graph_len = sol.solved, sol.seq, sol.graph_len
    # (plain lists: a corner's (x, y, z) is all ``_alternate`` reads of it)
    corners = {path[k]: x for k, x, f in zip(range(len(path)), P.tolist(), free.tolist())
               if f} if refined else {}
    # Orientations: the start's on every corner ("keep"), else per corner (the kernel writes
    # the poses and rounds all but the start's: the robot is there).
    if options.orientation == "keep" or len(P) < 2:
        ypr = start[None, 3:]
    else:
        ypr = _orientations(options, wset.convention, start, goal, P)
        ypr[-1] = goal[3:]
    seg = np.array([x for kind, ws, _, _ in segs for x in (_SEG_KIND[kind], ws[0], ws[-1])],
                   dtype=np.int64).reshape(-1, 3)
    active = rg.active

    def legal(p0, p1):  # the merge's test: the straight move through the intersection
        return bool(legality.straight_verdicts(wset, p0[None], p1[None], active).legal[0])

    E, mv, used = emit_kernel.emit_moves(P, start, goal, ypr, seg, legal, *_positions(rg),
                                         len(wset))
    emitted = list(map(tuple, E.tolist()))
    rows = mv.tolist()
    out = tuple(make_move(_MOVE_KIND[c], (w0,) if c == emit_kernel.INSIDE else (w0, w1),
                          emitted[i0], emitted[i1])
                for c, w0, w1, i0, i1 in rows)
    origin = None
    if origins:
        # A veto hides the move's own graph edge when the graph has it, else the edges of the
        # searched path that the repair replaced by this move (a merged move: both moves').
        origin = [[e for k in range(i0, i1)
                   for e in ([(segs[k][2], segs[k][3])] if G.has_edge(segs[k][2], segs[k][3])
                             else orig[k])]
                  for _, _, _, i0, i1 in rows]
    if out:
        # Only the route's own workspaces (``used``, and active) active: legal then means legal
        # with more active (inside a subset of the union, a link among fewer links) — a
        # sufficient check that keeps the link scan small on large sets. The end points are
        # those of the emitted moves (rows of E), so what is checked is what is written.
        kinds = legality.straight_verdicts(wset, E[mv[:, 3], :3], E[mv[:, 4], :3],
                                           used & rg.active).kind.tolist()
        if legality.KIND_REFUSED in kinds:
            j = kinds.index(legality.KIND_REFUSED)
            raise RouteInternalError(f"the router built an illegal move {j + 1} ({out[j].kind} "
                                     f"{out[j].workspaces}: {out[j].start} -> {out[j].end}); "
                                     "this is a bug, the route was not emitted")
    xyz = E[:, :3].tolist()
    length = float(sum(math.dist(xyz[i0], xyz[i1]) for _, _, _, i0, i1 in rows))
    end = emitted[-1] if len(emitted) > 1 else _fmt_pose(start)  # (one corner: the start)
    route = make_route(out, seq, length, robot, emitted[0], end, refined, graph_len,
                       tuple(sol.notes), tuple(path))
    return route, origin, corners


def _positions(rg: RouteGraph) -> tuple[np.ndarray, int]:
    """(table int64, lo): the position in the set of workspace number w is table[w - lo]
    (-1: no such workspace), for ``emit_kernel``; once per graph."""
    def make():
        nums = np.array(rg.wset.numbers, dtype=np.int64)
        lo = int(nums.min()) if len(nums) else 0
        out = np.full(int(nums.max()) - lo + 1 if len(nums) else 1, -1, dtype=np.int64)
        out[nums - lo] = np.arange(len(nums))
        return out, lo
    return rg._once("positions", make)


#: Segment kinds as ``emit_kernel`` codes, and its move kinds by code.
_SEG_KIND = {"inside": emit_kernel.INSIDE, "transfer": emit_kernel.TRANSFER}
_MOVE_KIND = {emit_kernel.INSIDE: "inside", emit_kernel.TRANSFER: "transfer",
              emit_kernel.CROSSING: "crossing"}


def plan_routes(cell_or_set, start, goal, options: RouteOptions = RouteOptions(),
                leg_check: Callable[[Move], str | None] | None = None, *,
                best_only: bool = False) -> list[Route]:
    """Up to ``options.k`` legal routes with distinct workspace sequences, shortest first.

    See ``plan_route``; this returns the alternatives too (the first is ``plan_route``'s).
    ``best_only`` (``plan_route``): without ``leg_check`` only the first is needed, so the
    alternatives that cannot be shorter once emitted are not emitted (nor returned).
    """
    wset, robot, _ = _unpack(cell_or_set)
    _check_options(wset, options)
    start = _as_pose(start, "start")
    goal = _as_pose(goal, "goal")
    rg = route_graph(wset, options)
    if not rg.active.any():
        raise NoRoute("no workspace is active")
    rounded = goal.round(DECIMALS) + 0.0  # what the program will write (as np.round)
    same = rounded[:3].tolist() == goal[:3].tolist()
    # Start, goal and rounded goal in one containment test (``_containing_all``: one call).
    start_ws, exact_goal_ws, *rest = _containing_all(
        wset, (start, goal) if same else (start, goal, rounded), rg.active, rg)
    if not start_ws:
        raise WspcError(Code.START_OUTSIDE, f"the start {_fmt_pose(start)[:3]} is not inside any active "
                             f"workspace (nor at an exit point)")
    if not exact_goal_ws:
        raise WspcError(Code.GOAL_OUTSIDE, f"the goal {_fmt_pose(goal)[:3]} is not inside any active workspace")
    notes: list[str] = []
    goal_ws = exact_goal_ws if same else rest[0]
    if not goal_ws:
        # A goal on a face (an entry point, say) can round to just outside: nudge it inward
        # by the inset, as the router does with its own corners, and say so.
        w = exact_goal_ws[0]
        nudged = np.r_[_nudge(wset, w, wset.to_local(w, goal[:3]), rg.inset), goal[3:]]
        rounded = np.round(nudged, DECIMALS) + 0.0
        goal_ws = _containing(wset, rounded, rg.active, rg)
        if not goal_ws:  # pragma: no cover - the inset exceeds the rounding error
            raise WspcError(Code.GOAL_OUTSIDE, f"the goal {_fmt_pose(goal)[:3]} lies on a face of workspace "
                                 f"{w} and cannot be written with 3 decimals inside it")
        notes.append(f"goal moved {np.linalg.norm(rounded[:3] - goal[:3]):.4f} mm into "
                     f"workspace {w} so that its 3-decimal form is inside")
    goal = rounded
    if not _reaches(rg, start_ws, goal_ws):
        raise NoRoute(f"no legal route from workspace(s) {list(start_ws)} to "
                      f"workspace(s) {list(goal_ws)}: no chain of exit->entry paths "
                      "and intersections joins them")
    vetoed: set = set()
    last_reason = None
    q = _attach(rg, start, goal, start_ws, goal_ws)
    want_origins = leg_check is not None  # (only a veto reads a route's origins)

    for attempt in range(options.max_reroutes + 1):
        first_len = []

        def search(h_edges, h_nodes):
            # The exact heuristic for the alternatives (one backward Dijkstra, ~2 searches'
            # cost): each differs from the first path by a few hidden pivots, so each search
            # expands little more than its own detour. The first search (k = 1: the only one)
            # does not need it; its length sets how far the backward Dijkstra settles nodes.
            # With alternatives to come (and no veto, which the heuristic ignores) the first
            # path comes out of that backward search itself (``QueryGraph.first_search``).
            if not (h_edges or h_nodes):
                path = q.first_search(_H_RADIUS) if options.k > 1 and not vetoed \
                    else q.search(vetoed)
                first_len[:] = [q.length(path)]
                return path
            return q.search(vetoed | h_edges, h_nodes, exact_h=True,
                            h_radius=first_len[0] * _H_RADIUS)

        record: list = []  # every alternative search: the corridors reuse what they can
        try:
            paths = gsearch.alternative_paths(
                search, q.length, options.k, pivots=lambda p: _pivots(q, p),
                key=lambda p: _label_seq(q, p), max_searches=options.max_candidates,
                record=record)
        except nx.NetworkXNoPath:
            if last_reason is None:
                raise NoRoute(f"no legal route from workspace(s) {list(start_ws)} to "
                              f"workspace(s) {list(goal_ws)}: no chain of exit->entry paths "
                              "and intersections joins them") from None
            raise NoRoute(f"every route found was vetoed; last: {last_reason}") from None
        repair_too: set = set()  # (ids of the paths repaired in their own solve)
        if options.k > 1:
            # Corridor alternatives: one per workspace of the first route, that route with the
            # workspace avoided (``_corridor_groups``: why). Solved after the pivot
            # alternatives, so those are solved (or skipped) exactly as without them. A pivot
            # search that hid only nodes of a workspace and found a path avoiding it (or none)
            # answers that workspace's corridor without a search (``detour_paths(known=)``;
            # ~40 % of the corridors at 256-1,000 boxes).
            corr = gsearch.detour_paths(
                search, paths[0], _corridor_groups(q, paths[0]),
                key=lambda p: _label_seq(q, p), seen=[_label_seq(q, p) for p in paths],
                known=record)
            if len(corr) > options.k:
                # Each costs a corner solve: the k with the smallest lower bounds (then graph
                # lengths; a stable sort) are kept.
                lbs = [(_lower_bound(rg, q, p), q.length(p)) for p in corr]
                corr = [corr[i] for i in sorted(range(len(corr)), key=lambda i: lbs[i])[:options.k]]
            paths += corr
            r11 = _rule11_groups(q, paths[0])
            if r11:
                # The first route's rule-11 transfer avoided (``_rule11_groups``: why); at most
                # two, each solved and repaired (below). Keyed by the path: through an
                # intersection of the link's own two boxes it has the link's workspace
                # sequence, and is still another route.
                extra = gsearch.detour_paths(search, paths[0], r11, key=tuple,
                                             seen=[tuple(p) for p in paths], known=record)
                repair_too.update(map(id, extra))
                paths += extra
        # Alternatives are compared after one corner solve each; only the shortest is repaired
        # (and alternated): a repair costs several solves, and repairing every alternative
        # found nothing shorter on the peer problems.
        replace = len(paths) > 1 and options.refine
        if replace and best_only and leg_check is None:
            # Only the best is wanted: an alternative whose proven lower bound is above the
            # best solved so far (by more than what rounding and the repair's margin could
            # change) can be neither the best nor a near tie: it is not solved.
            sols = []
            for p in paths:
                if sols and id(p) not in repair_too:  # (a repair may go below the bound)
                    b = min(sols, key=lambda x: x.length)
                    if _lower_bound(rg, q, p) - _EMIT_SLACK_MM * (len(p) + 1) \
                            > b.length + _slack(b) + _LB_MARGIN_MM:
                        continue
                sols.append(_solve(rg, q, p, options, vetoed, repair=id(p) in repair_too))
        else:
            sols = [_solve(rg, q, p, options, vetoed,
                           repair=len(paths) == 1 or id(p) in repair_too) for p in paths]
        found = _emit_ranked(rg, q, sols, start, goal, options, robot,
                             everything=not best_only or leg_check is not None, replaced=replace,
                             origins=want_origins)
        if replace:
            i0 = found[0][3]  # the best as emitted; its repair starts from its own solve
            found[0] = _emit(rg, q, _repaired(rg, q, sols[i0], vetoed), start, goal, options,
                             robot, want_origins) + (i0,)
        if options.refine:
            # The first path repaired and alternated too when it is not the pick
            # (``_first_path_too``: why), before the pick's alternation, so that each starts
            # from the graph as searched and the pick's leaves the query as it always did.
            first = None
            if replace and found[0][3] != 0 and sols[0].solved:
                first = _first_path_too(rg, q, sols[0], found[0], vetoed, start, goal,
                                        options, robot, want_origins)
            found[0] = _alternate(rg, q, found[0][:3], vetoed, start, goal, options, robot,
                                  want_origins) \
                + (found[0][3],)
            if first is not None and first[0].length_mm < found[0][0].length_mm - _FIRST_MM:
                # It replaces its own one-solve item; the pick stays as an alternative unless
                # it ended on the same workspace sequence.
                rest = [f for f in found if f[3] != 0]
                if rest[0][0].workspaces == first[0].workspaces:
                    rest = rest[1:]
                found = [first] + rest
            if best_only and leg_check is None:
                # Only what could still be shorter than the best once emitted.
                done = {f[3] for f in found}
                found += [_emit(rg, q, sols[i], start, goal, options, robot, want_origins) + (i,)
                          for i in range(len(sols)) if i not in done
                          and sols[i].length - _slack(sols[i]) <= found[0][0].length_mm]
            found.sort(key=lambda ro: ro[0].length_mm)
        found = [f[:3] for f in found][:options.k]  # the corridor ones may add up to k
        if leg_check is None:
            return [_with_notes(r, notes, "") if notes else r for r, _, _ in found]
        ok = []
        for route, origin, _ in found:
            bad = None
            for move, edges in zip(route.moves, origin):
                reason = leg_check(move)
                if reason:
                    bad = (move, edges, reason)
                    break
            if bad is None:
                ok.append(route)
            else:
                vetoed.update(bad[1])
                last_reason = f"{bad[0].kind} move {bad[0].workspaces} vetoed: {bad[2]}"
                notes.append(f"re-routed: {last_reason}")
        if ok:
            return [_with_notes(r, notes, "") if notes else r for r in ok]
    raise NoRoute(f"no route survived {options.max_reroutes} re-routes; last: {last_reason}")


#: How many times the corners move onto the solver's optimum and the search runs again.
MAX_ALTERNATIONS = 8


def _alternate(rg: RouteGraph, q: QueryGraph, found, vetoed, start, goal,
               options: RouteOptions, robot: str, origins: bool = True):
    """Alternate the search and the corner solve until the path stops changing.

    The crossing points of the best route move onto the solver's optimum (in the query's view
    only; a moved point keeps the workspaces that still contain it), and the search runs again
    on the moved graph: the old path is still there with its solved length, so the new one is
    never longer as a polyline; its solve can only shorten it further. A new route replaces
    the old one only when it is strictly shorter after rounding. Bounded by
    ``MAX_ALTERNATIONS``; every step is deterministic (no seed, no clock).
    """
    route, origin, corners = found
    path = list(route.path_nodes)
    for _ in range(MAX_ALTERNATIONS):
        if not corners:
            break
        # (each corner keeps the workspaces whose shrunk boxes still hold it: one call)
        node_ws = q.A.node_ws
        kept = inside_shrunk_many(rg.wset, corners.values(),
                                  [node_ws[q.id(node)] for node in corners], rg.inset)
        for node, x, ws in zip(corners, corners.values(), kept):
            q.move(node, x, ws)
        try:
            new_path = q.search(vetoed)
        except nx.NetworkXNoPath:  # pragma: no cover - the old path is still in the graph
            break
        if new_path == path:
            break
        cand = _realise(rg, q, new_path, start, goal, options, robot, vetoed, origins=origins)
        if cand[0].length_mm >= route.length_mm - 1e-9:
            break
        (route, origin, corners), path = cand, new_path
    return route, origin, corners


#: mm: the first path's repaired and alternated route replaces the pick's only when shorter
#: by more than this. Both often end on the same corners, their lengths a few 1e-8 mm apart
#: (summation order): the pick's route is kept then, as before.
_FIRST_MM = 1e-6


def _first_path_too(rg: RouteGraph, q: QueryGraph, first: _Solved, pick, vetoed, start, goal,
                    options: RouteOptions, robot: str, origins: bool):
    """(route, origin, corners, 0): the first path (``plan_routes``' sols[0], ``first``,
    solved once) repaired and alternated as ``k = 1`` does; the query's moved points are put
    back afterwards (``QueryGraph.clear_moves``). None when its repair ends on the pick's
    repaired route (``pick``: (route, origin, corners, index), not yet alternated) — the same
    nodes, corners and length: its alternation would be the pick's, step for step (both start
    from the graph as searched, and every step is deterministic).

    Why: the pick is the shortest after one solve, but the repair and the alternation can take
    another path further (peer problems 256 boxes seed 15, 1,000 seeds 12 and 18: the first
    path ended 0.4-0.5 % shorter than the pick did). With it, ``k > 1`` is never longer than
    ``k = 1`` (the same first path, the same repair and alternation), at the cost of one more
    repair and alternation when the pick is not the first path. (The alternation's searches may
    differ from ``k = 1``'s in their arrays — unpruned after a pivot hid an inside edge — or
    heuristic — the repaired exact one: the same lengths, so only a tie between equally long
    paths can go another way; tests/routing/test_more_alternatives.py checks the lengths.)"""
    out = _emit(rg, q, _repaired(rg, q, first, vetoed), start, goal, options, robot, origins)
    if out[0].path_nodes == pick[0].path_nodes and out[2] == pick[2] \
            and out[0].length_mm == pick[0].length_mm:  # (what ``_alternate`` reads)
        return None
    out = _alternate(rg, q, out, vetoed, start, goal, options, robot, origins) + (0,)
    q.clear_moves()
    return out


def _with_notes(route: Route, notes: Sequence[str], prefix: str = "") -> Route:
    from dataclasses import replace

    return replace(route, notes=tuple(route.notes) + tuple(f"{prefix}{n}" for n in notes))


def plan_route(cell_or_set, start, goal, options: RouteOptions = RouteOptions(),
               leg_check: Callable[[Move], str | None] | None = None) -> Route:
    """The shortest legal route from ``start`` to ``goal``.

    Parameters
    ----------
    cell_or_set : Cell or WorkspaceSet
    start, goal : (6,) float
        Poses x, y, z (mm), yaw, pitch, roll (deg, the set's Euler convention). The start must
        be inside an active workspace (an exit point is on its surface, hence inside); the goal
        inside an active workspace.
    options : RouteOptions
    leg_check : callable, optional
        ``leg_check(move) -> str | None``: a reason vetoes the move (robot collision, IK ...);
        its graph edge is hidden and the next route is tried.

    Returns
    -------
    Route

    Raises
    ------
    WspcError
        501 start outside, 502 goal outside, 503 unknown active workspace, 504 bad option,
        201 too many workspaces, 405/406 malformed pose.
    NoRoute
        No legal route exists, or every route found was vetoed.
    RouteInternalError
        The router built a move the legality check refuses (a bug; nothing is emitted).
    """
    return plan_routes(cell_or_set, start, goal, options, leg_check, best_only=True)[0]
