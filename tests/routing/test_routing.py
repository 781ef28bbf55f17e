"""planner.routing.router: shortest legal routes, on the spec's example and on random sets."""
import math
from pathlib import Path

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.rules import legality
from planner.model.errors import WspcError
from planner.model.random_sets import random_point_inside, random_workspace_set
from planner.routing.route import Move
from planner.routing.router import (NoRoute, RouteOptions, _query, plan_route, plan_routes,
                             route_graph)
from planner.model.workspace import Workspace, WorkspaceSet

ROOT = Path(__file__).resolve().parents[2]
DOWN = (0.0, 180.0, 0.0)

try:
    import oracle  # tests/oracle.py: the independent dense-sampling oracle
except ImportError:  # pragma: no cover
    oracle = None


# -- an independent dense-sampling check, from the spec alone (no planner.model.geometry) ----------

def _rz(a):
    c, s = math.cos(math.radians(a)), math.sin(math.radians(a))
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _ry(a):
    c, s = math.cos(math.radians(a)), math.sin(math.radians(a))
    return np.array([[c, 0, s], [0, 1.0, 0], [-s, 0, c]])


def _rx(a):
    c, s = math.cos(math.radians(a)), math.sin(math.radians(a))
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def _my_rot(yaw, pitch, roll, convention):
    if convention == "zyx":
        return _rz(yaw) @ _ry(pitch) @ _rx(roll)
    return _rx(roll) @ _ry(pitch) @ _rz(yaw)


def _my_boxes(wset):
    return {w.number: (np.array(w.origin[:3]), _my_rot(*w.origin[3:], wset.convention),
                       np.array(w.dimensions)) for w in wset}


def _my_inside(boxes, P, slack=1e-6):
    """(n,) bool: each point inside some box (closed, slack mm)."""
    ok = np.zeros(len(P), dtype=bool)
    for o, R, d in boxes.values():
        u = (P - o) @ R
        ok |= np.all((u >= -slack) & (u <= d + slack), axis=1)
    return ok


def _my_at(boxes, wset, p, owner, local):
    o, R, d = boxes[owner]
    c = o + R @ np.array(local)
    u = (np.asarray(p) - o) @ R
    return (np.linalg.norm(np.asarray(p) - c) < wset[owner].tolerance
            and np.all((u >= -1e-6) & (u <= d + 1e-6)))


def dense_legal(wset, move: Move, step=0.25) -> bool:
    boxes = _my_boxes(wset)
    p0, p1 = np.array(move.start[:3]), np.array(move.end[:3])
    if move.kind == "transfer":
        i, j = move.workspaces
        ex, en = wset[i].exit_to(j), wset[j].entry_from(i)
        if _my_at(boxes, wset, p0, i, ex.local) and _my_at(boxes, wset, p1, j, en.local):
            return True
    n = max(2, int(np.linalg.norm(p1 - p0) / step) + 2)
    t = np.linspace(0, 1, n)[:, None]
    return bool(_my_inside(boxes, p0 + t * (p1 - p0)).all())


def oracle_legal(wset, move):
    boxes = {w.number: oracle.Box(w.origin, w.dimensions, wset.convention) for w in wset}
    links = [(boxes[k.src], k.exit_world, wset[k.src].tolerance,
              boxes[k.dst], k.entry_world, wset[k.dst].tolerance) for k in wset.links]
    return oracle.oracle_straight_legal(list(boxes.values()), links, move.start, move.end)


def assert_route_ok(wset, route, start, goal, active=None):
    assert route.moves, "non-trivial query should give moves"
    assert np.allclose(route.moves[0].start[:3], start[:3], atol=1e-9)
    for a, b in zip(route.moves, route.moves[1:]):
        assert a.end == b.start
    assert np.allclose(route.moves[-1].end[:3], np.round(goal[:3], 3), atol=1e-9)
    p0 = np.array([m.start[:3] for m in route.moves])
    p1 = np.array([m.end[:3] for m in route.moves])
    assert legality.straight_verdicts(wset, p0, p1, active).legal.all()
    for m in route.moves:
        assert dense_legal(wset, m), m
        if oracle is not None:
            assert oracle_legal(wset, m) is not False, m
        # emitted coordinates have 3 decimals
        assert all(abs(x * 1000 - round(x * 1000)) < 1e-6 for x in m.end)
    assert route.length_mm == pytest.approx(sum(m.length for m in route.moves))


# -- the spec's example ---------------------------------------------------------------------

@pytest.fixture(scope="module")
def spec():
    from planner.rules.validation import parse_xml

    return parse_xml(ROOT / "configs" / "spec_example.xml")


def _centre_pose(wset, n, ypr=DOWN):
    return np.r_[wset.centre(n), ypr]


def test_spec_1_to_3_goes_via_2(spec):
    s, g = _centre_pose(spec, 1), _centre_pose(spec, 3)
    r = plan_route(spec, s, g)
    assert r.workspaces == (1, 2, 3)
    assert [m.kind for m in r.moves] == ["inside", "transfer", "inside", "transfer", "inside"]
    assert [m.workspaces for m in r.moves if m.kind == "transfer"] == [(1, 2), (2, 3)]
    assert_route_ok(spec, r, s, g)


def test_spec_3_to_2_both_ways(spec):
    s, g = _centre_pose(spec, 3), _centre_pose(spec, 2)
    routes = plan_routes(spec, s, g, RouteOptions(k=3))
    seqs = [r.workspaces for r in routes]
    assert seqs[0] == (3, 2)  # direct: 3.Ex2 -> 2.En1
    assert (3, 1, 2) in seqs  # the other way the spec allows: 3 -> 1 -> 2
    lengths = [r.length_mm for r in routes]
    assert lengths == sorted(lengths)
    for r in routes:
        assert_route_ok(spec, r, s, g)
    assert plan_route(spec, s, g).workspaces == (3, 2)


def test_spec_2_to_1_via_3(spec):
    s, g = _centre_pose(spec, 2), _centre_pose(spec, 1)
    r = plan_route(spec, s, g, RouteOptions(k=1))
    assert r.workspaces == (2, 3, 1)
    assert_route_ok(spec, r, s, g)


def test_spec_start_at_exit_point_transfers_first(spec):
    link = spec.link(1, 2)
    s = np.r_[link.exit_world, DOWN]
    g = _centre_pose(spec, 2)
    r = plan_route(spec, s, g)
    assert r.moves[0].kind == "transfer" and r.moves[0].workspaces == (1, 2)
    assert r.workspaces == (1, 2)
    assert_route_ok(spec, r, s, g)
    # ... and a goal at the entry point is reached by the transfer itself.
    g2 = np.r_[spec.link(1, 2).entry_world, DOWN]
    r2 = plan_route(spec, _centre_pose(spec, 1), g2)
    assert r2.moves[-1].kind == "transfer"


def test_fixture_spec_set_same_topology():
    from wspc_fixtures import spec_set

    ws = spec_set()
    assert plan_route(ws, _centre_pose(ws, 1), _centre_pose(ws, 3)).workspaces == (1, 2, 3)
    assert plan_route(ws, _centre_pose(ws, 2), _centre_pose(ws, 1)).workspaces == (2, 3, 1)


def test_same_workspace_single_move_and_trivial(spec):
    s = _centre_pose(spec, 1)
    g = s + np.r_[10, 10, 10, 0, 0, 0]
    r = plan_route(spec, s, g)
    assert [m.kind for m in r.moves] == ["inside"] and r.workspaces == (1,)
    r0 = plan_route(spec, s, s)
    assert r0.moves == () and r0.length_mm == 0 and r0.workspaces == (1,)


def test_orientation_keep_and_interpolate(spec):
    s, g = _centre_pose(spec, 1), _centre_pose(spec, 3, (30.0, 150.0, 10.0))
    keep = plan_route(spec, s, g, RouteOptions(orientation="keep"))
    assert all(m.end[3:] == DOWN for m in keep.moves)
    inter = plan_route(spec, s, g, RouteOptions(orientation="interpolate"))
    assert inter.moves[-1].end[3:] == (30.0, 150.0, 10.0)
    mids = np.array([m.end[3:] for m in inter.moves[:-1]])
    assert np.all(mids[:, 0] >= -1e-3) and np.all(mids[:, 0] <= 30 + 1e-3)  # yaw in between
    assert np.all(np.diff(mids[:, 0]) >= -1e-3)  # monotone with arc length


# -- intersecting workspaces ----------------------------------------------------------------

@pytest.fixture(scope="module")
def inter():
    from planner.rules.validation import parse_xml

    return parse_xml(ROOT / "configs" / "intersecting.xml")


def test_intersecting_route_goes_through_the_intersection(inter):
    s, g = _centre_pose(inter, 1), _centre_pose(inter, 2)
    r = plan_route(inter, s, g)
    assert r.workspaces == (1, 2)
    assert all(m.kind != "transfer" for m in r.moves)
    assert any(m.kind == "crossing" and m.workspaces == (1, 2) for m in r.moves)
    assert_route_ok(inter, r, s, g)
    r3 = plan_route(inter, _centre_pose(inter, 3), g)
    assert r3.workspaces == (3, 1, 2)
    assert r3.refined
    assert r3.length_mm <= r3.graph_length_mm + 1e-2
    assert_route_ok(inter, r3, _centre_pose(inter, 3), g)


def test_crossing_with_bend_uses_the_intersection():
    """An L-shaped pair: the shortest path must bend inside the overlap."""
    a = Workspace(1, (0, 0, 0, 0, 0, 0), (100, 20, 20), 5)
    b = Workspace(2, (80, 0, 0, 0, 0, 0), (20, 100, 20), 5)
    ws = WorkspaceSet((a, b))
    s, g = np.r_[5, 10, 10, DOWN], np.r_[90, 95, 10, DOWN]
    r = plan_route(ws, s, g)
    assert r.workspaces == (1, 2) and r.refined
    corner = np.array(r.moves[0].end[:3])
    assert 80 <= corner[0] <= 100 and 0 <= corner[1] <= 20
    # The optimum hugs the inner corner (80, 20) of the L.
    assert corner[0] == pytest.approx(80.01, abs=1e-2) and corner[1] == pytest.approx(19.99, abs=1e-2)
    assert_route_ok(ws, r, s, g)


# -- errors ---------------------------------------------------------------------------------

def test_errors(spec):
    inside = _centre_pose(spec, 1)
    with pytest.raises(WspcError) as e:
        plan_route(spec, np.r_[0, 0, 0, DOWN], inside)
    assert e.value.code == 501
    with pytest.raises(WspcError) as e:
        plan_route(spec, inside, np.r_[0, 0, 0, DOWN])
    assert e.value.code == 502
    with pytest.raises(WspcError) as e:
        plan_route(spec, inside, inside, RouteOptions(active=(1, 9)))
    assert e.value.code == 503
    for bad in (RouteOptions(k=0), RouteOptions(inset_mm=0.0), RouteOptions(inset_mm=10.0),
                RouteOptions(orientation="spin"), RouteOptions(max_reroutes=-1)):
        with pytest.raises(WspcError) as e:
            plan_route(spec, inside, inside, bad)
        assert e.value.code == 504
    with pytest.raises(WspcError) as e:
        plan_route(spec, inside[:5], inside)
    assert e.value.code == 405
    with pytest.raises(WspcError) as e:
        plan_route(spec, np.r_[inside[:5], np.nan], inside)
    assert e.value.code == 406
    with pytest.raises(WspcError) as e:
        plan_route(random_workspace_set(np.random.default_rng(0), 17), inside, inside)
    assert e.value.code == 201


def test_no_route(spec):
    # Only 1 and 3 active: 3 -> 1 exists, 1 -> 3 does not (it needs 2).
    opts = RouteOptions(active=(1, 3))
    with pytest.raises(NoRoute) as e:
        plan_route(spec, _centre_pose(spec, 1), _centre_pose(spec, 3), opts)
    assert "no legal route" in e.value.reason
    assert plan_route(spec, _centre_pose(spec, 3), _centre_pose(spec, 1), opts).workspaces == (3, 1)
    # Goal in an inactive workspace is "outside".
    with pytest.raises(WspcError) as e:
        plan_route(spec, _centre_pose(spec, 1), _centre_pose(spec, 2), opts)
    assert e.value.code == 502


def test_veto_reroutes(spec):
    s, g = _centre_pose(spec, 3), _centre_pose(spec, 2)
    seen = []

    def no_direct(move):
        seen.append(move)
        return "collides with the fixture" if move.workspaces == (3, 2) else None

    r = plan_route(spec, s, g, RouteOptions(k=1), leg_check=no_direct)
    assert r.workspaces == (3, 1, 2)
    assert any("vetoed" in n for n in r.notes)
    assert_route_ok(spec, r, s, g)
    with pytest.raises(NoRoute) as e:
        plan_route(spec, s, g, RouteOptions(k=1), leg_check=lambda m: "blocked")
    assert "vetoed" in e.value.reason
    with pytest.raises(NoRoute):
        plan_route(spec, s, g, RouteOptions(k=1, max_reroutes=0),
                   leg_check=lambda m: "x" if m.kind == "transfer" else None)


# -- random sets (hypothesis) ---------------------------------------------------------------

def _workspace_reachable(wset, start_ws, goal_ws):
    G = nx.DiGraph()
    G.add_nodes_from(wset.numbers)
    G.add_edges_from((k.src, k.dst) for k in wset.links)
    for a, b in wset.intersecting_pairs:
        G.add_edge(a, b)
        G.add_edge(b, a)
    return any(nx.has_path(G, a, b) for a in start_ws for b in goal_ws)


def _brute_force_shortest(wset, s, g, options):
    rg = route_graph(wset, options)
    start_ws = wset.containing(s[:3])
    goal_ws = wset.containing(np.round(g[:3], 3))
    with _query(rg, s, np.round(g, 3), start_ws, goal_ws) as G:
        best = math.inf
        # <= 5 edges covers every corner sequence through 3 workspaces (2 transfers).
        for path in nx.all_simple_paths(G, "start", "goal", cutoff=5):
            best = min(best, sum(G.edges[u, v]["weight"] for u, v in zip(path, path[1:])))
        try:
            dij = nx.dijkstra_path_length(G, "start", "goal")
        except nx.NetworkXNoPath:
            dij = math.inf
    return best, dij


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(2, 3), rotated=st.booleans(),
       intersect=st.sampled_from([0.0, 0.5, 1.0]))
def test_random_small_sets_shortest_and_legal(seed, n, rotated, intersect):
    rng = np.random.default_rng(seed)
    wset = random_workspace_set(rng, n, rotated=rotated, link_prob=0.6, intersect_prob=intersect,
                                neighbours=2)
    a, b = (int(x) for x in rng.integers(1, n + 1, 2))
    s = np.r_[random_point_inside(rng, wset, a), DOWN]
    g = np.r_[random_point_inside(rng, wset, b), 20.0, 160.0, -10.0]
    opts = RouteOptions(k=2)
    brute, dij = _brute_force_shortest(wset, s, g, opts)
    if math.isinf(dij):
        with pytest.raises(NoRoute):
            plan_route(wset, s, g, opts)
        assert not _workspace_reachable(wset, wset.containing(s[:3]), wset.containing(g[:3])) \
            or wset.intersecting_pairs  # only a touching/thin intersection could be unusable
        return
    r = plan_route(wset, s, g, opts)
    assert_route_ok(wset, r, s, g)
    assert dij <= brute + 1e-9
    # Refinement never lengthens: shortest over the point graph bounds the route (+ rounding).
    assert r.length_mm <= brute + 0.01 * (len(r.moves) + 1)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(4, 12), axis_aligned=st.booleans())
def test_random_sets_found_when_reachable_and_legal(seed, n, axis_aligned):
    rng = np.random.default_rng(seed)
    wset = random_workspace_set(rng, n, axis_aligned=axis_aligned, link_prob=0.5,
                                intersect_prob=0.4, convention=["zyx", "xyz"][seed % 2])
    a, b = (int(x) for x in rng.integers(1, n + 1, 2))
    s = np.r_[random_point_inside(rng, wset, a), DOWN]
    g = np.r_[random_point_inside(rng, wset, b), DOWN]
    reachable = _workspace_reachable(wset, wset.containing(s[:3]), wset.containing(g[:3]))
    try:
        r = plan_route(wset, s, g, RouteOptions(k=1))
    except NoRoute:
        assert not reachable
        return
    assert reachable
    assert_route_ok(wset, r, s, g)


def test_generated_sets_are_valid():
    from planner.rules.validation import validate

    for seed in range(5):
        ws = random_workspace_set(np.random.default_rng(seed), 40, link_prob=0.5)
        assert validate(ws, max_workspaces=1000) == []
        assert len(ws.links) > 0 and len(ws.intersecting_pairs) > 0
