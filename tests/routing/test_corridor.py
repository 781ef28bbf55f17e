"""The corridor alternatives (``router._corridor_groups`` + ``graphs.search.detour_paths``):
the first route with one of its workspaces avoided.

Checked against networkx's Dijkstra on the query's graph materialised with that workspace's
nodes removed (an independent search), and the router's use of them: with ``k = 3`` the route
is no longer than any of them once corner-solved, which the pivot alternatives alone miss at
256 boxes seed 3 (README "Routes are not proven optimal"); ``plan_routes`` returns at most k."""
import networkx as nx
import pytest

from benchmarks import peer_problems as pp
from graphs import search as gsearch
from planner.routing import router as R

OPTS = dict(max_workspaces=None, orientation="keep")
PROBLEMS = [(64, s) for s in range(3)] + [(256, s) for s in range(5)]


def _query(p, k):
    opts = R.RouteOptions(k=k, **OPTS)
    rg = R.route_graph(p.wset, opts)
    start, goal = p.pose(p.start), p.pose(p.goal)
    sw = R._containing(p.wset, start, rg.active, rg)
    gw = R._containing(p.wset, goal, rg.active, rg)
    return opts, rg, R._attach(rg, start, goal, sw, gw)


def _avoiding(q, U, group):
    """Dijkstra on the materialised graph without ``group``'s nodes: (length, path) or None."""
    H = U.copy()
    H.remove_nodes_from(group)
    try:
        return nx.single_source_dijkstra(H, "start", "goal", weight="weight")
    except nx.NetworkXNoPath:
        return None


@pytest.mark.parametrize("n, seed", PROBLEMS)
def test_corridor_searches_are_the_shortest_avoiding_each_workspace(n, seed):
    p = pp.make_problem(n, seed)
    _, rg, q = _query(p, 3)
    first = q.search()
    U = q.materialise()
    groups = R._corridor_groups(q, first)
    seq = R._label(q, first)[1]
    assert len(groups) == len([w for w in seq if w not in q.start_ws + q.goal_ws])
    for group in groups:
        ref = _avoiding(q, U, group)
        if ref is None:  # a workspace every route needs
            with pytest.raises(nx.NetworkXNoPath):
                q.search((), group)
            continue
        got = q.search((), group)
        assert abs(q.length(got) - ref[0]) <= 1e-9 * ref[0]
        assert set(got).isdisjoint(group)
    # detour_paths keeps one path per new workspace sequence, in the groups' order.
    paths = gsearch.detour_paths(lambda e, m: q.search(e, m), first, groups,
                                 key=lambda x: R._label(q, x)[1])
    seqs = [R._label(q, x)[1] for x in paths]
    assert len(set(seqs)) == len(seqs) and seq not in seqs


@pytest.mark.parametrize("n, seed", PROBLEMS)
def test_k3_route_no_longer_than_any_solved_corridor(n, seed):
    """Each first route with one workspace avoided (networkx's path, not the router's search),
    corner-solved once: the ``k = 3`` route is no longer than the shortest of them (rounding:
    0.005 mm per corner). Fails on 256/3 without the corridor alternatives (861.74 mm against
    849.52)."""
    p = pp.make_problem(n, seed)
    opts, rg, q = _query(p, 3)
    first = q.search()
    U = q.materialise()
    best = float("inf")
    for group in R._corridor_groups(q, first):
        ref = _avoiding(q, U, group)
        if ref is None:
            continue
        sol = R._solve(rg, q, ref[1], opts, repair=False)
        best = min(best, sol.length + R._slack(sol))
    ours = R.plan_route(p.wset, p.pose(p.start), p.pose(p.goal), opts)
    assert ours.length_mm <= best


@pytest.mark.parametrize("k", [1, 2, 3, 5])
def test_plan_routes_returns_at_most_k(k):
    p = pp.make_problem(256, 3)
    routes = R.plan_routes(p.wset, p.pose(p.start), p.pose(p.goal), R.RouteOptions(k=k, **OPTS))
    assert 1 <= len(routes) <= k
    lengths = [r.length_mm for r in routes]
    assert lengths == sorted(lengths)
    assert routes[0].length_mm == R.plan_route(p.wset, p.pose(p.start), p.pose(p.goal),
                                               R.RouteOptions(k=k, **OPTS)).length_mm
