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


def test_known_searches_answer_corridors_as_their_own_search():
    """``detour_paths(known=)``: a corridor answered by an earlier (pivot) search must be what
    its own search finds — the same path, or no path — and networkx's length avoiding the
    workspace; the reuse must happen on these problems (or the test proves nothing)."""
    reused = sum(_reused_checked(n, seed) for n, seed in PROBLEMS)
    assert reused >= 3


def _reused_checked(n, seed):
    p = pp.make_problem(n, seed)
    opts, rg, q = _query(p, 3)
    first = q.search()
    L0 = q.length(first)
    U = q.materialise()

    def search(e, m):
        return q.search(e, m, exact_h=True, h_radius=L0 * 1.03)

    record = []
    gsearch.alternative_paths(lambda e, m: q.search(e, m) if (e or m) else first, q.length, 3,
                              pivots=lambda x: R._pivots(q, x), key=lambda x: R._label(q, x)[1],
                              record=record)
    reused = 0
    for group in R._corridor_groups(q, first):
        hide = frozenset(group)
        hit = gsearch._known_answer(record, hide, "start")
        if hit is False:
            continue
        reused += 1
        ref = _avoiding(q, U, group)
        if hit is None:
            assert ref is None
            with pytest.raises(nx.NetworkXNoPath):
                search((), group)
            continue
        assert hit == search((), group)
        assert abs(q.length(hit) - ref[0]) <= 1e-9 * ref[0]
    return reused


def test_known_answer_needs_every_hidden_item_implied():
    """The reuse rule on a small graph: a known search answers a group only when its hidden
    nodes are in the group and each hidden edge ends at a group node or starts at one that is
    not the source; the known path must avoid the group."""
    G = nx.DiGraph()
    G.add_weighted_edges_from([("s", "a", 1), ("a", "g", 1), ("s", "b", 2), ("b", "g", 2),
                               ("s", "c", 3), ("c", "g", 3), ("s", "g", 9)])

    def search(e, m):
        return gsearch.shortest_route(G, "s", "g", gsearch.hide_edges("weight", e, nodes=m))

    calls = []

    def counted(e, m):
        calls.append((e, m))
        return search(e, m)

    known = [(frozenset(), frozenset({"a"}), search((), {"a"}))]  # s-b-g
    assert gsearch._known_answer(known, frozenset({"a", "c"}), "s") == ["s", "b", "g"]
    assert gsearch._known_answer(known, frozenset({"b"}), "s") is False  # {a} not in {b}
    assert gsearch._known_answer(known, frozenset({"a", "b"}), "s") is False  # path uses b
    e_known = [(frozenset({("a", "g")}), frozenset(), search({("a", "g")}, ()))]
    assert gsearch._known_answer(e_known, frozenset({"a"}), "s") == ["s", "b", "g"]
    s_known = [(frozenset({("s", "a")}), frozenset(), search({("s", "a")}, ()))]
    assert gsearch._known_answer(s_known, frozenset({"s"}), "s") is False  # the source
    none = [(frozenset(), frozenset({"a", "b", "c"}), None)]
    assert gsearch._known_answer(none, frozenset({"a", "b", "c", "x"}), "s") is None
    got = gsearch.detour_paths(counted, ["s", "a", "g"], [["a", "c"], ["b"], ["a", "b"]],
                               key=tuple, known=known)
    ref = gsearch.detour_paths(search, ["s", "a", "g"], [["a", "c"], ["b"], ["a", "b"]],
                               key=tuple)
    assert got == ref and len(calls) == 2


@pytest.mark.parametrize("n, seed", [(64, 0), (256, 1), (256, 3), (1000, 0)])
def test_routes_with_and_without_the_reuse_are_identical(n, seed, monkeypatch):
    """``plan_routes`` (every alternative) and ``plan_route`` with the corridors' reuse and with
    every corridor searched: the same routes, corner for corner."""
    p = pp.make_problem(n, seed)
    opts = R.RouteOptions(k=3, **OPTS)
    args = (p.wset, p.pose(p.start), p.pose(p.goal), opts)
    got = (R.plan_routes(*args), R.plan_route(*args))
    plain = gsearch.detour_paths

    def no_reuse(*a, known=(), **kw):
        return plain(*a, **kw)

    monkeypatch.setattr(gsearch, "detour_paths", no_reuse)
    ref = (R.plan_routes(*args), R.plan_route(*args))
    assert [r.moves for r in got[0]] == [r.moves for r in ref[0]]
    assert got[1].moves == ref[1].moves and got[1].length_mm == ref[1].length_mm
