"""The router's array search (planner.routing.query / fastsearch) against the networkx
reference: Dijkstra on the query's graph materialised as one plain networkx graph (unpruned,
every pair of a workspace's points joined), with vetoes and moved points; and the compiled
search against the interpreted one (same source, same paths)."""
import math

import networkx as nx
import numpy as np
import pytest

from benchmarks.routes import _graph_inputs, _queries, naive_point_graph
from graphs import search as gsearch
from planner.model.random_sets import random_workspace_set
from planner.routing import fastsearch
from planner.routing import query
from planner.routing import router as routing
from planner.routing.query import inside_shrunk


def _case(seed, n):
    rng = np.random.default_rng(seed)
    wset = random_workspace_set(rng, n)
    rg = routing._build_route_graph(wset, np.ones(len(wset), dtype=bool), 0.01)
    queries, _ = _queries(wset, rng, 6)
    return wset, rg, queries


def _reference_graph(wset, rg, q):
    """The query's graph in networkx, every pair of a workspace's points joined (no pruning)."""
    full = naive_point_graph(*_graph_inputs(wset, rg))
    U = nx.compose(q.overlay(), full)
    U.add_edges_from(q.overlay().edges(data=True))
    return U



def _attach(wset, rg, s, g):
    """The query's graph for start s and goal g, with their workspaces as the router finds
    them (``_containing``)."""
    return routing._attach(rg, s, g, routing._containing(wset, s, rg.active),
                           routing._containing(wset, g, rg.active))

@pytest.mark.parametrize("seed,n", [(1, 16), (2, 40), (3, 120)])
def test_search_is_dijkstra_on_the_full_graph(seed, n):
    wset, rg, queries = _case(seed, n)
    for s, g in queries:
        q = _attach(wset, rg, s, g)
        U = _reference_graph(wset, rg, q)
        ref = nx.dijkstra_path_length(U, "start", "goal")
        path = q.search()
        assert q.length(path) == pytest.approx(ref, rel=1e-9)
        assert all(q.raw_edge(a, b) is not None for a, b in zip(path, path[1:]))
        # Veto the path's middle edge (an inside edge: the search switches to the unpruned
        # arrays) and compare with networkx's search hiding the same edge.
        mid = len(path) // 2
        veto = {(path[mid - 1], path[mid])}
        try:
            ref2 = nx.dijkstra_path_length(U, "start", "goal",
                                           weight=gsearch.hide_edges("weight", veto))
        except nx.NetworkXNoPath:
            ref2 = None
        try:
            got2 = q.length(q.search(veto))
        except nx.NetworkXNoPath:
            got2 = None
        assert (got2 is None) == (ref2 is None)
        if ref2 is not None:
            assert got2 == pytest.approx(ref2, rel=1e-9)


def test_moved_points_search_the_moved_graph():
    """Crossing points moved (as the alternation does) keep only the workspaces that still
    hold them: the search equals Dijkstra on the materialised moved graph with the edges left
    without a workspace removed."""
    wset, rg, queries = _case(7, 60)
    rng = np.random.default_rng(0)
    for s, g in queries:
        q = _attach(wset, rg, s, g)
        crossings = [i for i, k in enumerate(rg.A.kinds) if k == "crossing"]
        for i in rng.choice(crossings, min(15, len(crossings)), replace=False).tolist():
            name = rg.A.names[i]
            x = rg.A.pos[i] + rng.normal(0, 5.0, 3)
            q.move(name, x, inside_shrunk(wset, x, rg.A.node_ws[i], rg.inset))
        U = q.materialise()
        U.remove_edges_from([(a, b) for a, b, d in U.edges(data=True)
                             if d["kind"] == "inside" and not d["workspaces"]])
        try:
            ref = nx.dijkstra_path_length(U, "start", "goal")
        except nx.NetworkXNoPath:
            ref = None
        try:
            got = q.length(q.search())
        except nx.NetworkXNoPath:
            got = None
        assert (got is None) == (ref is None)
        if ref is not None:
            assert got == pytest.approx(ref, rel=1e-9)


def test_compiled_search_equals_interpreted():
    if not fastsearch.warm():  # pragma: no cover - numba is a dependency
        pytest.skip("numba not importable")
    wset, rg, queries = _case(4, 200)
    A = rg.A
    rng = np.random.default_rng(1)
    n = A.n_nodes
    for s, g in queries:
        q = _attach(wset, rg, s, g)
        P = np.vstack([A.pos, [s[:3], g[:3]]])
        for frac in (0.0, 0.3):
            U, V = A.edges()
            pick = rng.random(len(U)) < frac
            keys = np.unique(U[pick] * (n + 2) + V[pick])
            ok = rng.random(A.n_memberships) >= frac / 3
            args = (A, P, ok, ok[np.argsort(A.nw_pos)], np.zeros(n + 2, dtype=bool), q.s_nbr,
                    q.g_in, q.direct is not None, keys)
            a = fastsearch.search(*args, compiled=True)
            b = fastsearch.search(*args, compiled=False)
            assert a == b
            if frac == 0.0:
                assert a and math.isclose(q.length([q.name(i) for i in a]),
                                          q.length(q.search()), rel_tol=1e-12)


@pytest.mark.parametrize("seed,n", [(1, 16), (3, 120)])
@pytest.mark.parametrize("compiled", [False, True])
def test_exact_heuristic_is_the_length_to_the_goal(seed, n, compiled):
    """``fastsearch.to_goal`` equals networkx's Dijkstra backwards from the goal on the same
    (pruned) graph materialised, links included, node by node; searches using it as the
    heuristic, with pivots hidden as the alternatives hide them, have the lengths of networkx
    on the full reference graph (no pruning)."""
    if compiled and not fastsearch.warm():  # pragma: no cover - numba is a dependency
        pytest.skip("numba not importable")
    wset, rg, queries = _case(seed, n)
    rng = np.random.default_rng(seed)
    for s, g in queries:
        q = _attach(wset, rg, s, g)
        U = _reference_graph(wset, rg, q)
        ref = nx.single_source_dijkstra_path_length(q.materialise().reverse(copy=False), "goal")
        P = np.vstack([rg.A.pos, [s[:3], g[:3]]])
        h = fastsearch.to_goal(rg.A, P, q.g_in, compiled=compiled)
        for i, name in enumerate(rg.A.names):
            if name in ref:
                assert h[i] == pytest.approx(ref[name], rel=1e-9, abs=1e-9)
            else:
                assert h[i] == math.inf
        try:
            path = q.search()
        except nx.NetworkXNoPath:
            continue
        assert q.length(q.search(exact_h=True)) == pytest.approx(q.length(path), rel=1e-12)
        inner = path[1:-1]
        for _ in range(4):
            nodes = set(rng.choice(inner, min(2, len(inner)), replace=False).tolist()) \
                if inner else set()
            k = int(rng.integers(len(path) - 1))
            edges = {(path[k], path[k + 1])}
            w = gsearch.hide_edges("weight", edges, nodes=nodes)
            try:
                want = nx.dijkstra_path_length(U, "start", "goal", weight=w)
            except nx.NetworkXNoPath:
                want = None
            try:
                got = q.length(q.search(edges, nodes, exact_h=True))
            except nx.NetworkXNoPath:
                got = None
            assert (got is None) == (want is None)
            if want is not None:
                assert got == pytest.approx(want, rel=1e-9)


def test_routing_warm_loads_every_routing_kernel():
    # planner.routing.warm(): the search and the legality re-check of emitted moves both run
    # compiled afterwards (the re-check once ran the numpy reference in every small query).
    from planner import routing as routing_pkg
    from planner.rules import legality_kernel

    assert routing_pkg.warm()
    assert fastsearch._KERNEL is not None and fastsearch._TO_GOAL is not None
    assert legality_kernel.loaded()


@pytest.mark.parametrize("seed,n", [(1, 16), (3, 120), (5, 300)])
@pytest.mark.parametrize("compiled", [False, True])
def test_bounded_heuristic_is_consistent_and_keeps_the_paths(seed, n, compiled):
    """``to_goal(radius=...)``: exact where settled, a lower bound on networkx's length to the
    goal everywhere, consistent on every edge of the query's graph; the alternatives
    (``alternative_paths`` as the router runs it) are the same paths with any radius as with
    the unbounded heuristic."""
    if compiled and not fastsearch.warm():  # pragma: no cover - numba is a dependency
        pytest.skip("numba not importable")
    wset, rg, queries = _case(seed, n)
    for s, g in queries:
        q = _attach(wset, rg, s, g)
        M = q.materialise()
        ref = nx.single_source_dijkstra_path_length(M.reverse(copy=False), "goal")
        P = np.vstack([rg.A.pos, [s[:3], g[:3]]])
        try:
            L1 = q.length(q.search())
        except nx.NetworkXNoPath:
            continue
        exact = fastsearch.to_goal(rg.A, P, q.g_in, compiled=compiled)
        ids = {name: i for i, name in enumerate(rg.A.names)}
        ids.update(start=q.n, goal=q.n + 1)
        for f in (0.0, 0.5, 1.0, 1.1, 1.5):
            h = fastsearch.to_goal(rg.A, P, q.g_in, radius=L1 * f, compiled=compiled)
            assert (h <= exact + 1e-9).all()
            # Exact on every node of a route within the radius (those are settled).
            through = exact + np.linalg.norm(P - P[q.n], axis=1)
            near = through < L1 * f - 1e-6
            np.testing.assert_allclose(h[near], exact[near], rtol=1e-12)
            for name, i in ids.items():
                assert h[i] <= ref.get(name, math.inf) + 1e-9
            for u, v, d in M.edges(data=True):
                assert h[ids[u]] <= d["weight"] + h[ids[v]] + 1e-9, (u, v)

        def alternatives(radius):
            def search(e, nodes):
                if not (e or nodes):
                    return q.search()
                return q.search(e, nodes, exact_h=True, h_radius=radius)
            q._h_cache.clear()
            return gsearch.alternative_paths(search, q.length, 4,
                                             pivots=lambda p: routing._pivots(q, p))

        want = alternatives(math.inf)
        for f in (0.0, 0.9, 1.1, 1.25):
            assert alternatives(L1 * f) == want


def _inside_reference(wset, x, workspaces, inset):
    """The shrunk-box test in each box's own frame (``WorkspaceSet.to_local``)."""
    out = []
    for w in workspaces:
        u = wset.to_local(w, x)
        d = wset.dims[wset.position_of(w)]
        lo = np.minimum(inset, d / 2)
        if np.all((u >= lo - 1e-9) & (u <= d - lo + 1e-9)):
            out.append(int(w))
    return tuple(out)


def test_memberships_and_path_edges_after_moves():
    """``inside_shrunk`` (with and without the graph's float tables) against the box test in
    each box's own frame, and ``path_kind_ws`` against ``kind_ws`` edge by edge, on paths
    whose crossing points moved (some out of a box)."""
    rng = np.random.default_rng(3)
    n_in = n_out = n_moved = 0
    for seed, n in [(1, 16), (2, 40), (3, 120), (7, 60)]:
        wset, rg, queries = _case(seed, n)
        tables = routing._box_lists(rg)
        crossings = [i for i, k in enumerate(rg.A.kinds) if k == "crossing"]
        for s, g in queries:
            q = _attach(wset, rg, s, g)
            path = q.search()
            on_path = [q.id(a) for a in path if q.kind(q.id(a)) == "crossing"]
            others = rng.choice(crossings, min(10, len(crossings)), replace=False).tolist()
            for i in on_path + [i for i in others if i not in on_path]:
                x = rg.A.pos[i] + rng.normal(0, 5.0, 3)
                ref = _inside_reference(wset, x, rg.A.node_ws[i], rg.inset)
                got = inside_shrunk(wset, x, rg.A.node_ws[i], rg.inset, tables)
                assert got == ref == inside_shrunk(wset, x, rg.A.node_ws[i], rg.inset)
                n_in += len(ref)
                n_out += len(rg.A.node_ws[i]) - len(ref)
                q.move(rg.A.names[i], x, got)
            n_moved += len(on_path)
            assert q.path_kind_ws(path) == [q.kind_ws(a, b) for a, b in zip(path, path[1:])]
    assert n_in and n_out and n_moved  # both outcomes, and paths through moved points


@pytest.mark.parametrize("compiled", [False, True])
def test_reused_work_arrays_give_the_fresh_search(compiled):
    """``search(work=)`` reuses one set of work arrays for many searches: each must give the
    path of a search with fresh arrays, whatever the previous one left in them (here: a
    search hiding much, then one hiding little, then one finding nothing, in turn)."""
    if compiled and not fastsearch.warm():  # pragma: no cover - numba is a dependency
        pytest.skip("numba not importable")
    wset, rg, queries = _case(4, 200)
    A = rg.A
    n = A.n_nodes
    rng = np.random.default_rng(3)
    work = fastsearch.work_arrays(A)
    U, V = A.edges()
    found = 0
    for s, g in queries:
        q = _attach(wset, rg, s, g)
        P = np.vstack([A.pos, [s[:3], g[:3]]])
        for frac in (0.5, 0.0, 0.2, 1.0, 0.05):
            pick = rng.random(len(U)) < frac
            keys = np.unique(U[pick] * (n + 2) + V[pick])
            blocked = rng.random(n + 2) < frac / 4
            blocked[n] = blocked[n + 1] = False
            args = (A, P, None, None, blocked, q.s_nbr, q.g_in, frac < 1.0 and q.direct is not None,
                    keys)
            if frac == 1.0:  # nothing left but perhaps the direct edge, which is off: no path
                args = args[:4] + (np.ones(n + 2, dtype=bool),) + args[5:]
                args[4][n] = False
            fresh = fastsearch.search(*args, compiled=compiled)
            assert fastsearch.search(*args, compiled=compiled, work=work) == fresh
            found += bool(fresh)
    assert found  # the comparison covered searches that find a path


def test_touched_reset_across_runtimes_and_exact_h():
    """The compiled search resets only the work entries the previous search changed
    (``work_arrays``' ``touched`` list): compiled and interpreted searches in turn on one set
    of work arrays, with and without the exact heuristic (few nodes touched / many), each
    give the path of a search with fresh arrays in the interpreted runtime."""
    if not fastsearch.warm():  # pragma: no cover - numba is a dependency
        pytest.skip("numba not importable")
    wset, rg, queries = _case(5, 120)
    A = rg.A
    n = A.n_nodes
    rng = np.random.default_rng(11)
    work = fastsearch.work_arrays(A)
    U, V = A.edges()
    compared = 0
    for s, g in queries:
        q = _attach(wset, rg, s, g)
        P = np.vstack([A.pos, [s[:3], g[:3]]])
        hg = fastsearch.to_goal(A, P, q.g_in)
        for i, frac in enumerate((0.0, 0.3, 0.02, 0.6, 0.0, 0.1)):
            pick = rng.random(len(U)) < frac
            keys = np.unique(U[pick] * (n + 2) + V[pick])
            blocked = rng.random(n + 2) < frac / 3
            blocked[n] = blocked[n + 1] = False
            args = (A, P, None, None, blocked, q.s_nbr, q.g_in, q.direct is not None, keys)
            h = hg if i % 2 else None
            ref = fastsearch.search(*args, compiled=False, hg=h)
            got = fastsearch.search(*args, compiled=i % 3 != 2, hg=h, work=work)
            assert got == ref
            compared += bool(ref)
    assert compared  # some searches found a path


def test_query_search_hiding_nodes_and_goal_edges_is_dijkstra():
    """``QueryGraph.search`` builds its hidden-node mask and edges into the goal per search
    (shared all-False / unhidden arrays when nothing is hidden): hiding a path's inner nodes or
    its last edge, then nothing, equals networkx on the same graph each time."""
    wset, rg, queries = _case(2, 40)
    for s, g in queries:
        q = _attach(wset, rg, s, g)
        U = _reference_graph(wset, rg, q)
        first = q.search()
        for hide_e, hide_n in ((((first[-2], "goal"),), ()), ((), tuple(first[1:-1])), ((), ())):
            H = U.copy()
            H.remove_edges_from(hide_e)
            H.remove_nodes_from(hide_n)
            try:
                ref = nx.dijkstra_path_length(H, "start", "goal")
            except nx.NetworkXNoPath:
                ref = None
            try:
                got = q.length(q.search(hide_e, hide_n))
            except nx.NetworkXNoPath:
                got = None
            assert (got is None) == (ref is None)
            if ref is not None:
                assert got == pytest.approx(ref, rel=1e-9)
        assert q.length(q.search()) == pytest.approx(q.length(first), rel=1e-12)


@pytest.mark.parametrize("compiled", [False, True])
def test_cut_test_keeps_every_path_and_ends_cut_off_searches(compiled):
    """``search(cut_after=)`` (the test whether hidden nodes or edges cut the goal off) must
    return what the search without it returns — tested from the first expansion on
    (``cut_after=1``), with and without the exact heuristic, on random hides — and a search
    whose goal is cut off (every edge into the goal's workspaces from outside hidden) must end
    once the goal's small side is exhausted, not after expanding the start's whole side."""
    if compiled and not fastsearch.warm():  # pragma: no cover - numba is a dependency
        pytest.skip("numba not importable")
    wset, rg, queries = _case(4, 200)
    A = rg.A
    n = A.n_nodes
    rng = np.random.default_rng(7)
    U, V = A.edges()
    found = none = 0
    for s, g in queries:
        q = _attach(wset, rg, s, g)
        P = np.vstack([A.pos, [s[:3], g[:3]]])
        hg = fastsearch.to_goal(A, P, q.g_in, compiled=compiled)
        for frac in (0.0, 0.05, 0.2, 0.5):
            pick = rng.random(len(U)) < frac
            keys = np.unique(U[pick] * (n + 2) + V[pick])
            blocked = rng.random(n + 2) < frac / 4
            blocked[n] = blocked[n + 1] = False
            args = (A, P, None, None, blocked, q.s_nbr, q.g_in, q.direct is not None, keys)
            for h in (None, hg):
                ref = fastsearch.search(*args, compiled=compiled, hg=h)
                assert fastsearch.search(*args, compiled=compiled, hg=h, cut_after=1) == ref
                found += bool(ref)
                none += not ref
        # The goal's side cut off: its in-edges from outside its own nodes hidden.
        g_nodes = set(np.flatnonzero(q.g_in).tolist())
        cut = np.array([u not in g_nodes and v in g_nodes for u, v in zip(U.tolist(), V.tolist())])
        keys = np.unique(U[cut] * (n + 2) + V[cut])
        s_nbr = np.array([v for v in q.s_nbr.tolist() if v not in g_nodes], dtype=np.int64)
        args = (A, P, None, None, np.zeros(n + 2, dtype=bool), s_nbr, q.g_in, False, keys)
        work0, work1 = fastsearch.work_arrays(A), fastsearch.work_arrays(A)
        assert fastsearch.search(*args, compiled=compiled, hg=hg, work=work0) == []
        assert fastsearch.search(*args, compiled=compiled, hg=hg, work=work1, cut_after=1) == []
        slow, fast = int(work0[2].sum()), int(work1[2].sum())
        assert fast <= 16 * len(g_nodes) + 1  # exhausted once the budget covers the goal's side
        if slow > 32 * len(g_nodes):
            assert fast < slow
    assert found and none


@pytest.mark.parametrize("compiled", [False, True])
@pytest.mark.parametrize("seed,n", [(1, 16), (2, 40), (3, 120), (4, 200)])
def test_first_and_h_is_the_search_and_the_bounded_heuristic(seed, n, compiled):
    """``first_and_h``: the backward search that also settles the start gives the forward
    search's path (and networkx's length) and, for the radius factor * that length, the
    heuristic ``to_goal(radius=...)`` gives; ``QueryGraph.first_search`` returns the path of
    ``search()`` and leaves the heuristic that the alternatives' searches then use."""
    if compiled and not fastsearch.warm():  # pragma: no cover - numba is a dependency
        pytest.skip("numba not importable")
    wset, rg, queries = _case(seed, n)
    A = rg.A
    for s, g in queries:
        q = _attach(wset, rg, s, g)
        P = np.vstack([A.pos, [s[:3], g[:3]]])
        fwd = fastsearch.search(A, P, None, None, np.zeros(A.n_nodes + 2, dtype=bool), q.s_nbr,
                                q.g_in, q.direct is not None, compiled=compiled)
        path, h, radius = fastsearch.first_and_h(A, P, q.g_in, q.s_nbr, q.direct is not None,
                                                 1.03, compiled=compiled)
        assert path == fwd
        if not fwd:
            assert radius == math.inf
            continue
        L = sum(math.dist(P[a], P[b]) for a, b in zip(path, path[1:]))
        assert radius == pytest.approx(1.03 * L, rel=1e-12)
        ref = fastsearch.to_goal(A, P, q.g_in, radius=radius, compiled=compiled)
        assert np.array_equal(h, ref)
        U = _reference_graph(wset, rg, q)
        assert L == pytest.approx(nx.dijkstra_path_length(U, "start", "goal"), rel=1e-9)
        q2 = _attach(wset, rg, s, g)
        assert q2.first_search(1.03) == q.search()
        mid = path[len(path) // 2]
        if mid < A.n_nodes:  # an alternative's search with the cached heuristic
            name = q.name(mid)
            try:
                got = q2.search((), (name,), exact_h=True, h_radius=q2.length(q.search()) * 1.03)
            except nx.NetworkXNoPath:
                got = None
            try:
                want = q.search((), (name,))
            except nx.NetworkXNoPath:
                want = None
            assert got == want


def _effective_moved_h(P, hg, moved, ids):
    """The heuristic ``search(hg=, moved=)`` uses, in numpy (graphs.astar, "Moved points")."""
    mx, my, mz, c, s = moved
    h = hg.copy()
    M = np.stack([mx, my, mz], axis=1)
    for q in range(len(c)):
        cone = np.linalg.norm(P - M[q], axis=1) + c[q]
        with np.errstate(invalid="ignore"):
            shift = np.where(np.isfinite(hg) & (s[q] < math.inf), hg - s[q], -math.inf)
        h = np.minimum(h, np.maximum(cone, shift))
    h[ids] = c
    return h


@pytest.mark.parametrize("compiled", [False, True])
@pytest.mark.parametrize("seed,n", [(7, 60), (3, 120), (5, 300)])
def test_moved_heuristic_is_consistent_and_keeps_the_lengths(seed, n, compiled, monkeypatch):
    """The heuristic of the graph before the moves, repaired for the moved points
    (``fastsearch.moved_h``, used by ``QueryGraph.search`` once points moved): a lower bound
    on networkx's length to the goal in the moved graph, consistent on each of its edges, and
    the search with it finds networkx's length. Moves in every direction (not only the
    alternation's shortening ones); the compiled and interpreted repairs agree."""
    if compiled and not fastsearch.warm():  # pragma: no cover - numba is a dependency
        pytest.skip("numba not importable")
    monkeypatch.setattr(query, "MOVED_H_MIN_NODES", 0)  # (small graphs: use it here too)
    calls = []
    real = fastsearch.moved_h
    monkeypatch.setattr(fastsearch, "moved_h", lambda *a, **k: calls.append(1) or real(*a, **k))
    wset, rg, queries = _case(seed, n)
    rng = np.random.default_rng(seed)
    crossings = [i for i, k in enumerate(rg.A.kinds) if k == "crossing"]
    tried = 0
    for s, g in queries:
        q = _attach(wset, rg, s, g)
        try:
            path = q.first_search(1.03)
        except nx.NetworkXNoPath:
            continue
        # the route's own points (as the alternation moves them) and some others
        on_path = [q.id(a) for a in path[1:-1] if q.id(a) < q.n and rg.A.kinds[q.id(a)] == "crossing"]
        others = rng.choice(crossings, min(6, len(crossings)), replace=False).tolist()
        for i in dict.fromkeys(on_path + others):
            x = rg.A.pos[i] + rng.normal(0, 5.0, 3)
            q.move(rg.A.names[i], x, inside_shrunk(wset, x, rg.A.node_ws[i], rg.inset))
        U = q.materialise()
        U.remove_edges_from([(a, b) for a, b, d in U.edges(data=True)
                             if d["kind"] == "inside" and not d["workspaces"]])
        ref = nx.single_source_dijkstra_path_length(U.reverse(copy=False), "goal")
        P = np.stack(q._columns(), axis=1)
        ids = list(q.moved)
        hg = q._h_cache[rg.A.pruned][1]
        # (nw_ok, wn_ok, g_in of the moved graph as the search makes them)
        nw_ok = np.ones(rg.A.n_memberships, dtype=bool)
        for m, (_, keep) in q.moved.items():
            for j, w in zip(range(rg.A.nw_ptr[m], rg.A.nw_ptr[m + 1]), rg.A.node_ws[m]):
                nw_ok[j] = w in keep
        wn_ok = np.ones_like(nw_ok)
        wn_ok[rg.A.nw_pos[~nw_ok]] = False
        g_in = q.g_in.copy()
        for m, (_, keep) in q.moved.items():
            if m not in q.g_tr and set(keep).isdisjoint(q.goal_ws):
                g_in[m] = False
        h2, moved = real(rg.A, q._columns(), nw_ok, wn_ok, g_in, hg, ids, compiled=compiled)
        h3, moved3 = real(rg.A, q._columns(), nw_ok, wn_ok, g_in, hg, ids,
                          compiled=not compiled)
        np.testing.assert_array_equal(h2, h3)
        for a, b in zip(moved, moved3):
            np.testing.assert_array_equal(a, b)
        h = _effective_moved_h(P, h2, moved, ids)
        idx = {name: i for i, name in enumerate(rg.A.names)}
        idx.update(start=q.n, goal=q.n + 1)
        assert h[q.n + 1] == 0.0
        for name, i in idx.items():
            if name != "start":
                assert h[i] <= ref.get(name, math.inf) + 1e-9, name
        for u, v, d in U.edges(data=True):
            if u != "start":
                assert h[idx[u]] <= d["weight"] + h[idx[v]] + 1e-9, (u, v)
        before = len(calls)
        got = q.length(q.search())
        assert len(calls) == before + 1  # (the search used the repaired heuristic)
        if "start" in ref:
            assert got == pytest.approx(ref["start"], rel=1e-9)
            tried += 1
    assert tried >= 2


def test_path_memos_follow_the_moves():
    """A query memoises each path's ids (entered by its searches), length and edge kinds
    (``ids_of``, ``length``, ``path_kind_ws``): each must equal its unmemoised form — ``id``
    name by name, ``length_reference``, ``kind_ws`` edge by edge — before and after points
    move (a move clears what depends on the positions) and after ``clear_moves``, also for
    paths the searches hiding nodes return."""
    rng = np.random.default_rng(5)
    n_changed = n_cleared = 0
    for seed, n in [(1, 16), (3, 120), (7, 60)]:
        wset, rg, queries = _case(seed, n)
        for s, g in queries:
            q = _attach(wset, rg, s, g)
            try:
                first = q.search()
            except nx.NetworkXNoPath:
                continue
            paths = [first]
            for a in first[1:-1]:
                try:
                    paths.append(q.search((), frozenset([a])))
                except nx.NetworkXNoPath:
                    pass
            for rnd in range(2):
                for p in paths:
                    assert q.ids_of(p).tolist() == [q.id(a) for a in p]
                    assert q.length(p) == q.length_reference(p)
                    assert q.path_kind_ws(p) == [q.kind_ws(a, b) for a, b in zip(p, p[1:])]
                before = [q.length(p) for p in paths]
                for a in first[1:-1]:
                    i = q.id(a)
                    if q.kind(i) == "crossing":
                        x = rg.A.pos[i] + rng.normal(0, 5.0, 3)
                        q.move(a, x, inside_shrunk(wset, x, rg.A.node_ws[i], rg.inset))
                n_changed += [q.length_reference(p) for p in paths] != before
            moved = [q.length(p) for p in paths]  # memoised in the moved state
            q.clear_moves()  # back to the built points: nothing of the moved state may stay
            for p in paths:
                assert q.length(p) == q.length_reference(p)
                assert q.path_kind_ws(p) == [q.kind_ws(a, b) for a, b in zip(p, p[1:])]
            n_cleared += [q.length(p) for p in paths] != moved
    assert n_changed  # some moves changed a memoised length
    assert n_cleared  # and clearing the moves changed some back
