"""``router._lower_bound_of`` (the alternatives' ranking and screen) against a frozen copy of its
per-axis form: the same floats, bit for bit, on the peer problems' alternatives — the corridor
ranking sorts by these values, so any change of rounding could change which are solved. That
the bound is below the solved length is tested in test_query_shortcuts.py."""
import bisect
import math

import numpy as np
import pytest

from benchmarks import peer_problems as pp
from benchmarks.routes import _queries
from graphs import search as gsearch
from planner.model.random_sets import random_workspace_set
from planner.routing import bound_kernel
from planner.routing import router as R
from planner.routing.route import NoRoute

OPTS = dict(max_workspaces=None, orientation="keep")


def _reference(rg, G, path):
    """The bound as computed before the flat per-box rows (session 6), unmemoised; since
    session 7 an exit/entry point that the path only passes through (both its edges inside
    edges) is free, as in the corner solve (``router._free_waypoints``)."""
    segs, _ = R._label(G, path)
    ids = [G.id(n) for n in path]
    P = [G.pos(i) for i in ids]
    kinds = [G.kind(i) for i in ids]
    free = [kd == "crossing" or (kd in ("exit", "entry") and 0 < k < len(path) - 1
                                 and segs[k - 1][0] == segs[k][0] == "inside")
            for k, kd in enumerate(kinds)]
    fixed = [i for i, f in enumerate(free) if not f]
    if len(fixed) < 2:
        return 0.0
    total = float(sum(math.dist(P[a], P[b]) for a, b in zip(fixed, fixed[1:])))
    if len(fixed) == len(path):
        return total
    w = rg.wset

    def to_box(i, b):
        r, o, d = w.rotations[b].tolist(), w.origins[b].tolist(), w.dims[b].tolist()
        rc = tuple((r[0][c], r[1][c], r[2][c]) for c in range(3))
        oc = tuple(r[0][c] * o[0] + r[1][c] * o[1] + r[2][c] * o[2] for c in range(3))
        x, s = P[i], 0.0
        for c in range(3):
            rr = rc[c]
            u = (rr[0] * x[0] + rr[1] * x[1] + rr[2] * x[2]) - oc[c]
            e = u if u < 0.0 else (u - d[c] if u > d[c] else 0.0)
            s += e * e
        return math.sqrt(s)

    pos = w.position_of
    gain = [0.0] * (len(fixed) - 1)
    for k, f in enumerate(free):
        if not f:
            continue
        j = bisect.bisect_left(fixed, k)
        ip, ir = fixed[j - 1], fixed[j]
        a, b = pos(segs[k - 1][1][-1]), pos(segs[k][1][0])
        via = max(to_box(ip, a), to_box(ip, b)) + max(to_box(ir, a), to_box(ir, b))
        gain[j - 1] = max(gain[j - 1], via - math.dist(P[ip], P[ir]))
    return total + float(sum(gain))


@pytest.fixture(params=["compiled", "python"])
def kernel(request, monkeypatch):
    """The bound (and lengths) by ``bound_kernel`` or by the Python version."""
    if request.param == "compiled":
        assert bound_kernel.warm()
    else:
        monkeypatch.setattr(bound_kernel, "_KERNEL", None)
    return request.param


def _alternatives(q):
    first = q.search()
    paths = gsearch.alternative_paths(lambda e, m: q.search(e, m), q.length, 5,
                                      pivots=lambda x: R._pivots(q, x),
                                      key=lambda x: R._label(q, x)[1])
    return paths + gsearch.detour_paths(lambda e, m: q.search(e, m), first,
                                        R._corridor_groups(q, first),
                                        key=lambda x: R._label(q, x)[1])


def _peer_query(n: int, seed: int):
    """(problem, graph, query) of peer problem (n, seed): the router's own start and goal
    containment and attach, as ``plan_routes`` makes them (k = 3)."""
    p = pp.make_problem(n, seed)
    rg = R.route_graph(p.wset, R.RouteOptions(k=3, **OPTS))
    start, goal = p.pose(p.start), p.pose(p.goal)
    sw, gw = R._containing_all(p.wset, (start, goal), rg.active, rg)
    return p, rg, R._attach(rg, start, goal, sw, gw)


@pytest.mark.parametrize("n", [16, 64, 256, 1000])
def test_lower_bound_is_the_frozen_per_axis_bound(n, kernel):
    checked = 0
    for seed in range(5):
        p, rg, q = _peer_query(n, seed)
        for path in _alternatives(q):
            assert R._lower_bound(rg, q, path) == _reference(rg, q, path)
            assert q.length(path) == q.length_reference(path)
            checked += 1
    assert checked >= 5


@pytest.mark.parametrize("n", [16, 256, 1000])
def test_compiled_bound_after_moved_points(n):
    """Corners moved as the alternation moves them (``QueryGraph.move``): the kernel reads the
    moved positions (``_columns``), bit for bit the frozen bound and the Python length."""
    assert bound_kernel.warm()
    rng = np.random.default_rng(n)
    moved = 0
    for seed in range(5):
        p, rg, q = _peer_query(n, seed)
        paths = _alternatives(q)
        for path in paths[:3]:
            free = [a for a in path[1:-1] if q.kind(q.id(a)) == "crossing"]
            if free:
                a = free[int(rng.integers(len(free)))]
                q.move(a, np.add(q.pos(a), rng.normal(scale=0.5, size=3)), q.ws(q.id(a)))
                moved += 1
            for other in paths:
                got = R._lower_bound_compiled(rg, q, other)
                assert got is not None and got == _reference(rg, q, other)
                assert q.length(other) == q.length_reference(other)
                if q.kind(q.id(other[1])) == "crossing":  # not from a fixed corner: Python's
                    assert R._lower_bound_compiled(rg, q, other[1:]) is None
    assert moved >= 3


def test_compiled_distance_is_math_dist():
    """``bound_kernel._dist`` is CPython's ``math.dist``, bit for bit, over magnitudes and
    differences from 1e-9 to 1e6 mm (and equal coordinates)."""
    assert bound_kernel.warm()
    rng = np.random.default_rng(1)
    a = rng.normal(size=(20000, 3)) * rng.choice([1e-6, 1.0, 1e3, 1e6], size=(20000, 1))
    b = a + rng.normal(size=(20000, 3)) * rng.choice([1e-9, 1e-3, 1.0, 1e3], size=(20000, 1))
    b[::5, 1] = a[::5, 1]
    b[::11] = a[::11]
    for x, y in zip(a.tolist(), b.tolist()):
        assert bound_kernel._dist(*x, *y) == math.dist(x, y)


def test_box_table_is_the_box_columns():
    """``bound_kernel.box_rows`` (numpy, whole set) holds ``router._box_columns``' floats."""
    p = pp.make_problem(256, 0)
    rg = R.route_graph(p.wset, R.RouteOptions(k=3, **OPTS))
    w = p.wset
    rows = bound_kernel.box_rows(w.rotations, w.origins, w.dims)
    cols = R._box_columns(rg)
    for b in range(len(rows)):
        assert tuple(rows[b].tolist()) == cols[b]


def _pivots_reference(G, path):
    """``router._pivots`` as before the memoised kinds (session 6): an edge test per edge."""
    out = []
    for u, v in zip(path, path[1:]):
        if G.is_transfer(u, v):
            out.append((u, v))
        elif G.kind(G.id(v)) == "crossing":
            out.append(v)
    return out


def _groups_reference(q, path):
    """``router._corridor_groups`` as before the per-graph frozensets (session 6)."""
    ends = set(q.start_ws) | set(q.goal_ws)
    out, done = [], set()
    for w in R._label(q, path)[1]:
        if w in ends or w in done:
            continue
        done.add(w)
        out.append([q.A.names[i] for i in q.A.members(w).tolist()])
    return out


@pytest.mark.parametrize("n", [16, 256, 1000])
def test_pivots_and_groups_are_the_frozen_ones(n):
    """The pivots (by the memoised edge kinds) and the corridor groups (cached frozensets):
    the same as the per-edge test and the per-call lists, on every alternative, also after a
    crossing point moved (the peer problems have crossings, no transfers: those are tested on
    the sets with links below)."""
    kinds = set()
    for seed in range(5):
        p, rg, q = _peer_query(n, seed)
        paths = _alternatives(q)
        for rnd in range(2):
            for path in paths:
                got = R._pivots(q, path)
                assert got == _pivots_reference(q, path)
                kinds.update(type(x) for x in got)
                assert [set(g) for g in R._corridor_groups(q, path)] == \
                    [set(g) for g in _groups_reference(q, path)]
            free = [a for a in paths[0][1:-1] if q.kind(q.id(a)) == "crossing"]
            if free:
                q.move(free[0], np.add(q.pos(free[0]), 0.3), q.ws(q.id(free[0])))
    assert str in kinds


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pivots_and_bound_on_sets_with_links(seed, monkeypatch):
    """Random oriented sets with exit/entry links (transfers, start/goal transfers): every
    pivot list and every lower bound the router asks for is the frozen one."""
    assert bound_kernel.warm()
    rng = np.random.default_rng(seed)
    wset = random_workspace_set(rng, 30)
    queries, _ = _queries(wset, rng, 8)
    opts = R.RouteOptions(k=3, max_workspaces=None)
    seen = {"transfer": 0, "bounds": 0}
    pivots, bound = R._pivots, R._lower_bound

    def check_pivots(G, path):
        out = pivots(G, path)
        assert out == _pivots_reference(G, path)
        seen["transfer"] += sum(type(x) is tuple for x in out)
        return out

    def check_bound(rg, G, path):
        out = bound(rg, G, path)
        assert out == _reference(rg, G, path)
        seen["bounds"] += 1
        return out

    monkeypatch.setattr(R, "_pivots", check_pivots)
    monkeypatch.setattr(R, "_lower_bound", check_bound)
    for s, g in queries:
        try:
            R.plan_routes(wset, s, g, opts)
            R.plan_routes(wset, s, g, opts, best_only=True)
        except NoRoute:
            continue
    assert seen["transfer"] >= 1 and seen["bounds"] >= 1
