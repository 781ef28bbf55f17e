"""benchmarks.peer_problems: the problem generator of the peer benchmark and the legality check
of peer paths. No peer library (fastpathplanning, drake) is needed or imported here."""
import itertools

import networkx as nx
import numpy as np
import pytest

from benchmarks import peer_problems as pp
from planner.routing.router import RouteOptions, plan_route
from planner.model.workspace import Workspace, WorkspaceSet


def _boxes_set(lo, hi) -> WorkspaceSet:
    ws = tuple(Workspace(number=i + 1, origin=(*map(float, l), 0.0, 0.0, 0.0),
                         dimensions=tuple(float(x) for x in np.subtract(h, l)), tolerance=5.0)
               for i, (l, h) in enumerate(zip(lo, hi)))
    return WorkspaceSet(ws)


def _problem(lo, hi, start, goal) -> pp.PeerProblem:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return pp.PeerProblem(len(lo), 0, _boxes_set(lo, hi), lo, hi, np.asarray(start, float),
                          np.asarray(goal, float), 0, len(lo) - 1, len(lo), len(lo) - 1)


# An L of two boxes: A = [0,100]x[0,20]x[0,20], B = [80,100]x[0,100]x[0,20] (overlap 20 mm).
L_LO = [[0, 0, 0], [80, 0, 0]]
L_HI = [[100, 20, 20], [100, 100, 20]]
L_PROB = _problem(L_LO, L_HI, [10, 10, 10], [90, 90, 10])


@pytest.mark.parametrize("n", [8, 16, 64])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_problem_is_the_benchmark_problem(n, seed):
    p = pp.make_problem(n, seed)
    w = p.wset
    assert len(w) == n and p.n == n and w.links == ()
    assert np.allclose(w.rotations, np.eye(3))  # axis-aligned
    assert np.allclose(p.lo, w.origins) and np.allclose(p.hi, w.origins + w.dims)
    assert np.all(p.hi - p.lo > 0)
    # start and goal well inside their (different) boxes ...
    assert p.start_box != p.goal_box
    for pt, b in ((p.start, p.start_box), (p.goal, p.goal_box)):
        assert np.all(pt > p.lo[b]) and np.all(pt < p.hi[b])
        assert w.contains(pt[None])[0, b]
    # ... of one connected component of the overlap graph, p.hops apart.
    G = pp.overlap_graph(p.lo, p.hi)
    assert nx.has_path(G, p.start_box, p.goal_box)
    assert nx.shortest_path_length(G, p.start_box, p.goal_box) == p.hops >= 1
    assert len(nx.node_connected_component(G, p.start_box)) == p.component


def test_problem_is_deterministic_and_seeds_differ():
    a, b, c = pp.make_problem(64, 3), pp.make_problem(64, 3), pp.make_problem(64, 4)
    for f in ("lo", "hi", "start", "goal"):
        assert np.array_equal(getattr(a, f), getattr(b, f))
    assert (a.start_box, a.goal_box) == (b.start_box, b.goal_box)
    assert not np.array_equal(a.lo, c.lo)
    assert pp.problems([8, 16], [0, 1])[3].n == 16


def test_large_problem_has_a_big_component():
    p = pp.make_problem(1000, 0)
    assert p.component >= 500 and p.hops >= 3


def test_too_small_is_refused():
    with pytest.raises(ValueError):
        pp.make_problem(1, 0)


def test_overlap_graph_matches_brute_force():
    rng = np.random.default_rng(5)
    lo = rng.uniform(0, 300, (80, 3))
    hi = lo + rng.uniform(5, 80, (80, 3))
    for m in (0.0, 1.0, 10.0):
        G = pp.overlap_graph(lo, hi, m)
        want = {(i, j) for i, j in itertools.combinations(range(80), 2)
                if np.all(np.minimum(hi[i], hi[j]) - np.maximum(lo[i], lo[j]) >= m)}
        assert {tuple(sorted(e)) for e in G.edges} == want


def test_legal_paths_pass():
    # Through the overlap of the L: legal; a straight move inside one box: legal.
    assert pp.path_violations(L_PROB, [[10, 10, 10], [90, 10, 10], [90, 90, 10]]) == []
    one = _problem(L_LO, L_HI, [10, 10, 10], [95, 15, 15])
    assert pp.path_violations(one, [[10, 10, 10], [95, 15, 15]]) == []
    # On a face and a hair (below the surface tolerance) outside: still legal.
    assert pp.path_violations(L_PROB, [[10, 10, 10], [100 + 1e-5, 20, 10], [90, 90, 10]]) == []
    # Repeated corners (zero-length segments) are harmless.
    assert pp.path_violations(L_PROB, [[10, 10, 10], [10, 10, 10], [90, 10, 10],
                                       [90, 90, 10]]) == []


def test_corner_cutting_is_refused():
    # Both ends inside, the straight line leaves the union across the L's inner corner:
    # a check of the corners alone would accept it.
    bad = pp.path_violations(L_PROB, [[10, 10, 10], [90, 90, 10]])
    assert len(bad) == 1 and "segment 0" in bad[0]
    bad = pp.path_violations(L_PROB, [[10, 10, 10], [85, 10, 10], [85, 50, 10],
                                      [50, 50, 10], [90, 90, 10]])
    assert [b.split()[1] for b in bad] == ["2", "3"]
    # A gap between two boxes that do not touch.
    gap = _problem([[0, 0, 0], [30, 0, 0]], [[20, 20, 20], [50, 20, 20]], [5, 5, 5], [45, 5, 5])
    assert pp.path_violations(gap, [[5, 5, 5], [45, 5, 5]])
    # Just outside a face, beyond the surface tolerance.
    assert pp.path_violations(L_PROB, [[10, 10, 10], [90, 20.01, 10], [90, 90, 10]]) == []
    assert pp.path_violations(L_PROB, [[10, 10, 10], [50, 20.01, 10], [90, 90, 10]])


def test_wrong_ends_and_malformed_paths_are_refused():
    ok = [[10, 10, 10], [90, 10, 10], [90, 90, 10]]
    assert pp.path_violations(L_PROB, [[10, 10, 11]] + ok[1:])[0].startswith("starts")
    assert pp.path_violations(L_PROB, ok[:-1] + [[90, 90.01, 10]])[0].startswith("ends")
    # Within the end tolerance (the goal written with 3 decimals).
    assert pp.path_violations(L_PROB, ok[:-1] + [[90, 90.0004, 10]]) == []
    assert pp.path_violations(L_PROB, [[10, 10, 10]])
    assert pp.path_violations(L_PROB, [[10, 10], [90, 90]])
    assert pp.path_violations(L_PROB, [[10, 10, 10], [np.nan, 10, 10], [90, 90, 10]])


def test_polyline_length():
    assert pp.polyline_length([[0, 0, 0], [3, 4, 0], [3, 4, 12]]) == pytest.approx(17.0)
    assert pp.polyline_length([[1, 2, 3]]) == 0.0


@pytest.mark.parametrize("n,seed", [(8, 0), (16, 1), (64, 2)])
def test_our_router_solves_peer_problems_legally(n, seed):
    p = pp.make_problem(n, seed)
    r = plan_route(p.wset, p.pose(p.start), p.pose(p.goal),
                   RouteOptions(k=1, max_workspaces=None, orientation="keep"))
    P = np.array([r.moves[0].start[:3]] + [m.end[:3] for m in r.moves])
    assert pp.path_violations(p, P) == []
    assert pp.polyline_length(P) == pytest.approx(r.length_mm, rel=1e-9)
    assert r.length_mm >= np.linalg.norm(p.goal - p.start) - 1e-3
