"""Route search on random workspace sets (16 and 1,000 boxes), and the point-graph build.

* **Search**: the router's search (A*, straight-distance heuristic, over the pruned point graph
  as CSR arrays plus the query's start and goal, compiled by numba — ``planner.routing.warm()`` is
  called first, as a long-running process would; ``route_attach_ms_*`` is attaching the start
  and goal, timed apart) vs the baseline: networkx's plain Dijkstra (``nx.dijkstra_path``) on
  the unpruned point graph (every pair of points in a workspace joined) with the same start
  and goal. Queries join random points of two workspaces of the
  largest strongly connected part of the point graph's reach (``_routable``: workspaces and
  nodes, memberships both ways, transfers), so every query has a route — the workspace graph
  alone also joins boxes that merely touch; the lengths must agree (counted:
  ``*_disagreements``).
* **Build**: ``routing._build_route_graph`` on a fresh set (intersection test = AABB sweep +
  SAT on the candidates, the set's links, crossing points, CSR clique edges with pruning; the
  networkx form is not built) vs all-pairs SAT plus the Python double loop that built the
  unpruned networkx graph before, and vs the session-3 build (``baselines/build_s3.py``:
  crossing points by alternating projections, memberships by a k-d tree), interleaved on the
  same fresh sets. ``graph_build_ms_10000`` splits a fresh 10,000-box build into its parts.
* ``route_plan_ms_1000``: the whole ``plan_route`` (k=1: search, conic refinement of the
  crossing points, rounding, legality re-check) on the same queries.
"""
from __future__ import annotations

import math
import statistics
import time
from collections import defaultdict
from dataclasses import replace

import networkx as nx
import numpy as np

from planner.model import geometry as geo
from planner.model.random_sets import random_point_inside, random_workspace_set
from planner.model.workspace import WorkspaceSet
from planner.routing import warm as routing_warm
from planner.routing import router as routing

from .baselines import build_s3
from .harness import best_time

DOWN = np.array([0.0, 180.0, 0.0])
OPTIONS = routing.RouteOptions(k=1, max_workspaces=None)


def naive_point_graph(points, memberships, transfers=(), kinds=None) -> nx.DiGraph:
    """The point graph as it was built before (baseline): Python double loop per workspace,
    every ordered pair joined, no pruning. Same nodes and attributes as ``point_graph``."""
    kinds = kinds or {}
    G = nx.DiGraph()
    pos = {n: tuple(float(c) for c in p) for n, p in points.items()}
    members: dict = defaultdict(list)
    node_ws = {}
    for n, ws in memberships.items():
        ws = tuple(sorted(set(ws)))
        node_ws[n] = ws
        for w in ws:
            members[w].append(n)
    G.add_nodes_from((n, {"pos": p, "workspaces": node_ws.get(n, ()),
                          "kind": kinds.get(n, "point")}) for n, p in pos.items())
    shared: dict = defaultdict(list)
    for w, nodes in members.items():
        for i, u in enumerate(nodes):
            for v in nodes[i + 1:]:
                shared[(u, v)].append(w)
    for (u, v), ws in shared.items():
        length = math.dist(pos[u], pos[v])
        ws = tuple(sorted(ws))
        G.add_edge(u, v, weight=length, kind="inside", workspaces=ws)
        G.add_edge(v, u, weight=length, kind="inside", workspaces=ws)
    for u, v, attrs in transfers:
        if not G.has_edge(u, v):
            G.add_edge(u, v, weight=math.dist(pos[u], pos[v]), kind="transfer", **attrs)
    G.graph["members"] = {w: tuple(ns) for w, ns in members.items()}
    return G


def _graph_inputs(wset: WorkspaceSet, rg: routing.RouteGraph):
    """The arguments ``point_graph`` is given for ``rg`` (read back from its arrays)."""
    A = rg.A
    pos = {n: tuple(float(c) for c in p) for n, p in zip(A.names, A.pos)}
    mem = dict(zip(A.names, A.node_ws))
    kinds = dict(zip(A.names, A.kinds))
    # Every active link; the naive builder keeps one whose ends share a workspace inside.
    tr = [(A.names[u], A.names[v], {"workspaces": ws}) for u, v, ws in rg.transfers]
    return pos, mem, tr, kinds


def all_pairs_sat(wset: WorkspaceSet) -> int:
    """Baseline intersection test: SAT on every pair (vectorised, no AABB sweep)."""
    m = len(wset)
    ia, ib = np.triu_indices(m, 1)
    hit = np.zeros(len(ia), dtype=bool)
    for s in range(0, len(ia), 50_000):
        a, b = ia[s:s + 50_000], ib[s:s + 50_000]
        hit[s:s + 50_000] = geo.boxes_intersect(wset.origins[a], wset.rotations[a], wset.dims[a],
                                                wset.origins[b], wset.rotations[b], wset.dims[b])
    return int(hit.sum())


def _fresh(wset: WorkspaceSet) -> WorkspaceSet:
    """The same set as a new object (its cached arrays and pairs not yet computed)."""
    return WorkspaceSet(wset.workspaces, wset.convention, wset.source)


def _routable(wset: WorkspaceSet, rg: routing.RouteGraph) -> list[int]:
    """The workspaces of the largest strongly connected part of the POINT graph's reach: a
    point inside workspace a joins every node in a, so a -> b has a route iff b is reached in
    the graph of workspaces and nodes (membership edges both ways, transfers exit -> entry).
    The workspace graph alone over-counts: an intersecting pair whose shrunk boxes do not meet
    (touching boxes) has no crossing point."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    A, m = rg.A, len(wset)
    node = np.repeat(np.arange(A.n_nodes), np.diff(A.nw_ptr)) + m
    ws = np.array([wset.position_of(w) for w in A.ws_keys.tolist()], dtype=np.int64)[A.nw_slot]
    t_src = np.repeat(np.arange(A.n_nodes), np.diff(A.t_ptr)) + m
    src = np.concatenate([node, ws, t_src])
    dst = np.concatenate([ws, node, A.t_dst + m])
    C = csr_matrix((np.ones(len(src), dtype=np.int8), (src, dst)), shape=(m + A.n_nodes,) * 2)
    _, label = connected_components(C, directed=True, connection="strong")
    big = np.bincount(label[:m]).argmax()
    return [wset.numbers[i] for i in np.flatnonzero(label[:m] == big).tolist()]


def _queries(wset: WorkspaceSet, rng, n: int, rg: routing.RouteGraph | None = None):
    rg = rg or routing._build_route_graph(wset, np.ones(len(wset), dtype=bool), OPTIONS.inset_mm)
    comp = _routable(wset, rg)
    out = []
    for _ in range(n):
        a, b = (int(x) for x in rng.choice(comp, 2))
        out.append((np.r_[random_point_inside(rng, wset, a), DOWN],
                    np.r_[random_point_inside(rng, wset, b), DOWN]))
    return out, len(comp)


def _search_times(rg: routing.RouteGraph, queries, *, baseline: bool):
    """Ours: attach the query (its own overlay; the cached graph is not changed) + A*.
    Baseline: networkx's Dijkstra on the query's graph as one plain networkx graph (the copy
    is made outside the timing)."""
    wset = rg.wset
    ours, base, lengths, attach = [], [], [], []
    for s, g in queries:
        sw = routing._containing(wset, s, rg.active)
        gw = routing._containing(wset, g, rg.active)
        t0 = time.perf_counter()
        q = routing._attach(rg, s, g, sw, gw)
        t_att = time.perf_counter()
        path = q.search()
        t1 = time.perf_counter()
        ours.append(t1 - t_att)
        attach.append(t_att - t0)
        lengths.append(q.length(path))
    if baseline:
        for s, g in queries:
            sw = routing._containing(wset, s, rg.active)
            gw = routing._containing(wset, g, rg.active)
            q = routing._attach(rg, s, g, sw, gw)
            U = q.materialise()  # the networkx union of the query and the graph
            t0 = time.perf_counter()
            L = nx.dijkstra_path_length(U, "start", "goal", weight="weight")
            base.append((time.perf_counter() - t0, L))
    return ours, base, lengths, attach


def measure(n: int, n_queries: int, *, seed: int = 11, build_repeat: int = 1,
            baseline: bool = True) -> dict:
    """Search (ours, baseline) and build timings at n workspaces; ms."""
    rng = np.random.default_rng(seed)
    wset = random_workspace_set(rng, n)
    queries, comp = _queries(wset, rng, n_queries)
    active = np.ones(len(wset), dtype=bool)
    # Build (fresh set each time: the intersecting pairs are part of the build), interleaved
    # with the session-3 build on the same fresh sets.
    t_build, t_s3 = _build_times(wset, active, build_repeat)
    rg = routing._build_route_graph(wset, active, OPTIONS.inset_mm)
    out = {"n": n, "nodes": rg.A.n_nodes, "edges": len(rg.A.edges()[0]),
           "routable_workspaces": comp, "queries": len(queries),
           "build_ms": t_build * 1e3, "build_s3_ms": t_s3 * 1e3}
    ours, _, lengths, attach = _search_times(rg, queries, baseline=False)
    out["search_ms"] = statistics.median(ours) * 1e3
    out["attach_ms"] = statistics.median(attach) * 1e3
    if baseline:
        inputs = _graph_inputs(wset, rg)
        fresh = _fresh(wset)

        def naive_build():
            all_pairs_sat(fresh)
            return naive_point_graph(*inputs)

        t_naive = best_time(naive_build, repeat=build_repeat)
        full = replace(rg, _lazy={"G": naive_point_graph(*inputs)})
        out["baseline_nodes"] = full.G.number_of_nodes()
        out["baseline_edges"] = full.G.number_of_edges()
        out["baseline_build_ms"] = t_naive * 1e3
        _, base, _, _ = _search_times(full, queries, baseline=True)
        out["baseline_search_ms"] = statistics.median(t for t, _ in base) * 1e3
        out["disagreements"] = sum(abs(L - Lb) > 1e-6 * max(1.0, Lb)
                                   for L, (_, Lb) in zip(lengths, base))
    return out


def _build_times(wset: WorkspaceSet, active: np.ndarray, repeat: int) -> tuple[float, float]:
    """Best wall time (s) of our build and of the session-3 build, each on a fresh copy of the
    set, alternating, ``repeat`` rounds."""
    ours = s3 = math.inf
    for _ in range(repeat):
        ours = min(ours, best_time(
            lambda: routing._build_route_graph(_fresh(wset), active, OPTIONS.inset_mm), repeat=1))
        s3 = min(s3, best_time(
            lambda: build_s3.build_route_graph(_fresh(wset), active, OPTIONS.inset_mm), repeat=1))
    return ours, s3


def build_parts(n: int = 10_000, *, seed: int = 23, repeat: int = 2) -> dict:
    """Where a fresh build at n boxes goes (ms, best of ``repeat``): the set's geometry arrays
    (rotations from the angles), its intersecting pairs, its links, then the point graph; and
    the session-3 graph step on the same set (pairs and links cached, as for ours)."""
    wset = random_workspace_set(np.random.default_rng(seed), n)
    active = np.ones(n, dtype=bool)
    best = {}
    for _ in range(repeat):
        f = _fresh(wset)
        t = [time.perf_counter()]
        _ = f.rotations, f.origins, f.dims
        t.append(time.perf_counter())
        _ = f.intersecting_positions
        t.append(time.perf_counter())
        _ = f.link_arrays
        t.append(time.perf_counter())
        routing._build_route_graph(f, active, OPTIONS.inset_mm)
        t.append(time.perf_counter())
        build_s3.build_route_graph(f, active, OPTIONS.inset_mm)
        t.append(time.perf_counter())
        for k, dt in zip(("arrays", "pairs", "links", "graph", "graph_s3"), np.diff(t)):
            best[k] = min(best.get(k, math.inf), float(dt) * 1e3)
    best["total"] = best["arrays"] + best["pairs"] + best["links"] + best["graph"]
    return {k: round(v, 1) for k, v in best.items()}


def _plan_ms(n: int, n_queries: int, seed: int = 11) -> float:
    rng = np.random.default_rng(seed)
    wset = random_workspace_set(rng, n)
    queries, _ = _queries(wset, rng, n_queries)
    routing.route_graph(wset, OPTIONS)  # built once (cached), not timed
    ts = []
    for s, g in queries:
        t0 = time.perf_counter()
        routing.plan_route(wset, s, g, OPTIONS)
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts) * 1e3


def run(quick: bool) -> dict:
    # Every routing kernel loaded first, as a long-running process would (``planner.routing.warm``):
    # the search, and since session 6 the build's (pairs, crossing points, memberships). The
    # session-3 baseline reads the set's intersecting pairs from today's ``WorkspaceSet``, so it
    # gets the compiled pair test too: its ratio compares the rest of the build.
    routing_warm()
    q = 30 if quick else 200
    small = measure(16, q, build_repeat=3 if quick else 10)
    large = measure(1000, q, build_repeat=3 if quick else 5)
    return {
        "route_search_ms_16": round(small["search_ms"], 3),
        "route_search_baseline_ms_16": round(small["baseline_search_ms"], 3),
        "route_search_speedup_16": round(small["baseline_search_ms"] / small["search_ms"], 2),
        "route_attach_ms_16": round(small["attach_ms"], 3),
        "route_attach_ms_1000": round(large["attach_ms"], 3),
        "route_search_ms_1000": round(large["search_ms"], 3),
        "route_search_baseline_ms_1000": round(large["baseline_search_ms"], 3),
        "route_search_speedup_1000": round(large["baseline_search_ms"] / large["search_ms"], 2),
        "route_search_disagreements": small["disagreements"] + large["disagreements"],
        "route_graph_1000": {k: large[k] for k in ("nodes", "edges", "baseline_edges",
                                                    "routable_workspaces", "queries")},
        "graph_build_ms_1000": round(large["build_ms"], 1),
        "graph_build_baseline_ms_1000": round(large["baseline_build_ms"], 1),
        "graph_build_speedup_1000": round(large["baseline_build_ms"] / large["build_ms"], 2),
        "graph_build_s3_ms_1000": round(large["build_s3_ms"], 1),
        "graph_build_speedup_vs_s3_1000": round(large["build_s3_ms"] / large["build_ms"], 2),
        "graph_build_ms_10000": build_parts(10_000, repeat=1 if quick else 3),
        "route_plan_ms_1000": round(_plan_ms(1000, 20 if quick else 100), 2),
    }
