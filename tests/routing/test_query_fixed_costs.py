"""The query's fixed-cost shortcuts (issue 17) give the answers of the long way round.

``_containing_all`` tests start, goal and rounded goal in one call: it must name the same
workspaces as the model's own one-point ``WorkspaceSet.containing`` (restricted to the active
ones), on small sets (one batched test) and large ones (the bounding-ball filter). ``_emit``
skips the per-move origins when no ``leg_check`` will read them: the route must not change."""
import numpy as np
import pytest

from benchmarks import peer_problems as pp
from benchmarks.routes import _queries
from planner.model.random_sets import random_workspace_set
from planner.routing import router as routing
from planner.routing.route import NoRoute


@pytest.mark.parametrize("n", [30, routing._BALLS_FROM + 20])
def test_containing_all_matches_the_model_point_by_point(n):
    rng = np.random.default_rng(n)
    wset = random_workspace_set(rng, n)
    opts = routing.RouteOptions(max_workspaces=None)
    rg = routing.route_graph(wset, opts)
    active = rg.active.copy()
    active[::3] = False  # some boxes inactive: they must not be named
    lo, hi = wset.origins.min(axis=0), wset.origins.max(axis=0)
    # Random points, plus box corners and centres (on a surface, inside): every case.
    pts = list(rng.uniform(lo, hi, size=(60, 3)))
    pts += list(wset.origins[:20]) + [wset.centre(w.number) for w in list(wset)[:20]]
    hits = 0
    for i in range(0, len(pts) - 2, 3):
        trio = [np.r_[p, 0.0, 0.0, 0.0] for p in pts[i:i + 3]]
        got = routing._containing_all(wset, trio, active, rg)
        for p, ws in zip(trio, got):
            want = tuple(w for w in wset.containing(p[:3]) if active[wset.position_of(w)])
            assert ws == want
            hits += bool(ws)
    assert hits >= 10


@pytest.mark.parametrize("seed", [0, 1])
def test_emit_without_origins_is_the_same_route(seed):
    rng = np.random.default_rng(seed)
    wset = random_workspace_set(rng, 30)
    queries, _ = _queries(wset, rng, 6)
    checked = 0
    for orientation in ("keep", "interpolate"):
        opts = routing.RouteOptions(k=1, max_workspaces=None, orientation=orientation)
        rg = routing.route_graph(wset, opts)
        for s, g in queries:
            g = np.round(g, 3) + 0.0
            sw = routing._containing(wset, s, rg.active)
            gw = routing._containing(wset, g, rg.active)
            if not sw or not gw or not routing._reaches(rg, sw, gw):
                continue
            q = routing._attach(rg, s, g, sw, gw)
            sol = routing._solve(rg, q, q.search(), opts)
            a, orig, _ = routing._emit(rg, q, sol, s, g, opts, "R")
            b, none, _ = routing._emit(rg, q, sol, s, g, opts, "R", origins=False)
            assert none is None and len(orig) == len(a.moves)
            assert a == b and a.path_nodes == b.path_nodes
            # Every pose as the program writes it: 3 decimals, the start's orientation kept.
            for m in a.moves[1:]:
                assert m.start == tuple(np.round(m.start, 3) + 0.0)
            if orientation == "keep" and a.moves:
                assert a.moves[-1].end[3:] == tuple(np.round(s[3:], 3) + 0.0)
            checked += 1
    assert checked >= 4


@pytest.mark.parametrize("n,seed", [(16, 0), (64, 1)])
def test_leg_check_that_accepts_all_is_plan_route(n, seed):
    """With a ``leg_check`` the origins are built (a veto reads them); accepting every move
    must give the route found without one."""
    prob = pp.make_problem(n, seed)
    opts = routing.RouteOptions(k=3, max_workspaces=None, orientation="keep")
    s, g = prob.pose(prob.start), prob.pose(prob.goal)
    try:
        one = routing.plan_route(prob.wset, s, g, opts)
    except NoRoute:  # pragma: no cover - the peer problems are connected
        pytest.fail("peer problem without a route")
    two = routing.plan_route(prob.wset, s, g, opts, leg_check=lambda m: None)
    assert one.moves == two.moves and one.length_mm == two.length_mm
