"""The query's shortcuts (issue 17) give the answers of the long way round.

``plan_route`` emits only the alternatives that can still be the shortest once rounded (and
none when one alternative's solved length settles it); ``plan_routes`` emits and returns them
all. The first route must be the same, move for move, on oriented sets with links and on the
peer benchmark's axis-aligned problems."""
import numpy as np
import pytest

from benchmarks import peer_problems as pp
from benchmarks.routes import _queries
from planner.model.random_sets import random_workspace_set
from planner.routing import router as routing
from planner.routing.route import NoRoute


def _same(a, b):
    assert a.moves == b.moves
    assert a.length_mm == b.length_mm
    assert a.path_nodes == b.path_nodes


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("k", [1, 3, 5])
def test_plan_route_is_the_first_of_plan_routes_oriented(seed, k):
    rng = np.random.default_rng(seed)
    wset = random_workspace_set(rng, 30)
    queries, _ = _queries(wset, rng, 6)
    opts = routing.RouteOptions(k=k, max_workspaces=None)
    done = 0
    for s, g in queries:
        try:
            one = routing.plan_route(wset, s, g, opts)
        except NoRoute:
            continue
        _same(one, routing.plan_routes(wset, s, g, opts)[0])
        done += 1
    assert done >= 3


@pytest.mark.parametrize("n,seed", [(16, 0), (64, 0), (64, 1), (256, 3)])
@pytest.mark.parametrize("k", [3, 5])
def test_plan_route_is_the_first_of_plan_routes_peers(n, seed, k):
    prob = pp.make_problem(n, seed)
    opts = routing.RouteOptions(k=k, max_workspaces=None, orientation="keep")
    s, g = prob.pose(prob.start), prob.pose(prob.goal)
    _same(routing.plan_route(prob.wset, s, g, opts), routing.plan_routes(prob.wset, s, g, opts)[0])


@pytest.mark.parametrize("seed", [0, 3])
def test_emitted_length_is_within_the_slack_of_the_solved_length(seed):
    """The bound the shortcut relies on: rounding to 0.001 mm and merging collinear corners
    move a route's length by less than ``_slack`` from its solved length."""
    rng = np.random.default_rng(seed)
    wset = random_workspace_set(rng, 30)
    queries, _ = _queries(wset, rng, 8)
    opts = routing.RouteOptions(k=1, max_workspaces=None)
    rg = routing.route_graph(wset, opts)
    checked = 0
    for s, g in queries:
        sw = routing._containing(wset, s, rg.active)
        gw = routing._containing(wset, np.round(g, 3), rg.active)
        if not sw or not gw or not routing._reaches(rg, sw, gw):
            continue
        q = routing._attach(rg, s, np.round(g, 3), sw, gw)
        for path in [q.search()]:
            for repair in (False, True):
                sol = routing._solve(rg, q, path, opts, repair=repair)
                route = routing._emit(rg, q, sol, s, np.round(g, 3), opts, "")[0]
                assert abs(route.length_mm - sol.length) <= routing._slack(sol)
                checked += 1
    assert checked >= 4


def _box_distance(wset, w, x):
    """Distance (mm) from x to box w, by the set's own local frame (independent of the
    router's vectorised form)."""
    u = wset.to_local(w, x)
    d = wset.dims[wset.position_of(w)]
    return float(np.linalg.norm(u - np.clip(u, 0.0, d)))


@pytest.mark.parametrize("seed", [0, 1, 4])
def test_lower_bound_is_below_the_solved_length(seed):
    """``_lower_bound`` (the bound that lets plan_route skip an alternative's solve) never
    exceeds the solved length of the path, on oriented sets with links; and for a path with
    one free corner between start and goal it is the closed form by the set's own frames."""
    rng = np.random.default_rng(seed)
    wset = random_workspace_set(rng, 30)
    queries, _ = _queries(wset, rng, 8)
    opts = routing.RouteOptions(k=5, max_workspaces=None)
    rg = routing.route_graph(wset, opts)
    from graphs import search as gsearch

    checked = tight = 0
    for s, g in queries:
        g = np.round(g, 3)
        sw = routing._containing(wset, s, rg.active)
        gw = routing._containing(wset, g, rg.active)
        if not sw or not gw or not routing._reaches(rg, sw, gw):
            continue
        q = routing._attach(rg, s, g, sw, gw)
        paths = gsearch.alternative_paths(lambda e, n: q.search(e, n), q.length, 5,
                                          pivots=lambda p: routing._pivots(q, p))
        for path in paths:
            lb = routing._lower_bound(rg, q, path)
            sol = routing._solve(rg, q, path, opts, repair=False)
            assert lb <= sol.length + 1e-9
            checked += 1
            tight += lb > np.linalg.norm(np.subtract(g[:3], s[:3])) + 1e-6
            kinds = [q.nodes[n]["kind"] for n in path]
            if kinds.count("crossing") == 1 and len(path) == 3:
                segs, _ = routing._label(q, path)
                a, b = segs[0][1][-1], segs[1][1][0]
                p0, p1 = np.asarray(s[:3]), np.asarray(g[:3])
                ref = max(np.linalg.norm(p1 - p0),
                          max(_box_distance(wset, a, p0), _box_distance(wset, b, p0))
                          + max(_box_distance(wset, a, p1), _box_distance(wset, b, p1)))
                assert lb == pytest.approx(ref, rel=1e-9, abs=1e-9)
    assert checked >= 10
    assert tight >= 1  # the bound is more than the straight distance somewhere


def test_label_memo_follows_moved_points():
    """The per-query memo of ``_label`` answers as a fresh labelling does, before and after
    crossing points move (a moved point keeps only the workspaces still holding it)."""
    moved = 0
    for n, seed in [(64, 0), (64, 1), (256, 0)]:
        prob = pp.make_problem(n, seed)
        wset = prob.wset
        opts = routing.RouteOptions(k=1, max_workspaces=None)
        rg = routing.route_graph(wset, opts)
        s, g = prob.pose(prob.start), np.round(prob.pose(prob.goal), 3)
        sw = routing._containing(wset, s, rg.active)
        gw = routing._containing(wset, g, rg.active)
        q = routing._attach(rg, s, g, sw, gw)
        path = q.search()
        assert routing._label(q, path) == routing._label_edges(q, path)
        assert routing._label(q, path) == routing._label_edges(q, path)  # from the memo
        segs, seq = routing._label_edges(q, path)
        assert seq == routing._sequence(q, path, segs)  # (built in the labelling's pass)
        assert routing._label_edges(q.materialise(), path) == (segs, seq)  # networkx's view
        for name in path:
            if q.nodes[name]["kind"] != "crossing":
                continue
            i = q.id(name)
            try:
                routing._label(q, path)  # memoised before the move
            except (KeyError, IndexError):
                break  # an earlier move left an edge of the path without a workspace
            # Keep the point in one of its two workspaces only (the other one alternately).
            ws = rg.A.node_ws[i]
            if len(ws) < 2:
                continue
            keep = ws[moved % 2]
            q.move(name, rg.A.pos[i], (keep,))
            assert not q.memo  # nothing derived from the old positions survives a move
            moved += 1
            try:
                fresh = routing._label_edges(q, path)
            except (KeyError, IndexError):
                continue  # an edge of the path lost its last workspace: no labelling at all
            assert routing._label(q, path) == fresh
    assert moved >= 3


@pytest.mark.parametrize("seed", [0, 1])
def test_containing_with_the_bounding_balls_is_wset_contains(seed, monkeypatch):
    """``_containing(..., rg)`` tests only the boxes whose bounding ball holds the point: the
    same workspaces as ``wset.contains`` on every box, for points inside, outside, on faces
    (the surface tolerance) and at the graph's nodes, with some workspaces inactive."""
    monkeypatch.setattr(routing, "_BALLS_FROM", 0)  # the ball test on this small set too
    rng = np.random.default_rng(seed)
    wset = random_workspace_set(rng, 60)
    active = rng.random(len(wset)) < 0.8
    rg = routing._build_route_graph(wset, active, 0.01)
    lo, hi = wset.origins.min(axis=0) - 50, wset.origins.max(axis=0) + 50
    pts = [rng.uniform(lo, hi) for _ in range(300)] + list(rg.A.pos[:200])
    for i in rng.choice(len(wset), 40).tolist():  # on a face, just in and just out of it
        local = rng.uniform(0, 1, 3) * wset.dims[i]
        local[int(rng.integers(3))] = 0.0
        for off in (0.0, 0.5, 1.5):
            u = local.copy()
            u[np.argmin(local)] -= off * wset.surface_eps[i]
            pts.append(wset.origins[i] + wset.rotations[i] @ u)
    seen = 0
    for p in pts:
        want = tuple(int(n) for n, hit in zip(wset.numbers, wset.contains(p[None])[0] & active)
                     if hit)
        assert routing._containing(wset, p, active, rg) == want
        assert routing._containing(wset, p, active) == want
        seen += bool(want)
    assert seen > 50


@pytest.mark.parametrize("seed", [0, 5])
def test_memoised_detours_are_the_crossing_pairs_of_common_neighbours(seed):
    """``router._detours`` (memoised per graph) against the graph's own nodes: for every pair
    of intersecting workspaces a, b, the boxes c ≠ a, b with crossing points a∩c and c∩b that
    are two different nodes, in the order of the set — the detours ``_via`` allows."""
    wset = random_workspace_set(np.random.default_rng(seed), 40)
    rg = routing.route_graph(wset, routing.RouteOptions(max_workspaces=None))
    names = set(rg.A.names)

    def node(x, y):
        name = f"x:{min(x, y)}&{max(x, y)}"
        return name if name in names else None

    nums = wset.numbers
    pairs = [(a, b) for a in nums for b in nums if a != b and node(a, b)]
    assert pairs
    found = 0
    for a, b in pairs:
        ref = [(c, node(a, c), node(c, b)) for c in nums
               if c not in (a, b) and node(a, c) and node(c, b) and node(a, c) != node(c, b)]
        assert list(routing._detours(rg, a, b)) == ref
        assert routing._detours(rg, a, b) is routing._detours(rg, a, b)  # memoised
        found += len(ref)
    assert found  # some pairs have detours


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_label_sequence_on_oriented_sets_with_links(seed):
    """The labelling builds the workspace sequence in its own pass: the same as
    ``_sequence`` of its segments on every path routed on random sets with exit/entry links
    (transfer segments included), for the query's graph and networkx's view of it."""
    rng = np.random.default_rng(seed)
    wset = random_workspace_set(rng, 30)
    queries, _ = _queries(wset, rng, 8)
    opts = routing.RouteOptions(k=3, max_workspaces=None)
    seen = {"transfer": 0, "paths": 0}
    real = routing._label_edges

    def check(G, path):
        segs, seq = real(G, path)
        assert seq == routing._sequence(G, path, segs)
        seen["paths"] += 1
        seen["transfer"] += sum(kind == "transfer" for kind, _, _, _ in segs)
        return segs, seq

    routing._label_edges = check
    try:
        for s, g in queries:
            try:
                routing.plan_routes(wset, s, g, opts)
            except NoRoute:
                continue
    finally:
        routing._label_edges = real
    assert seen["paths"] >= 10
    assert seen["transfer"] >= 1
