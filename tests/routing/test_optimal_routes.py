"""Issue 17/13: routes as short as an exhaustive reference on oriented sets; a query never
changes the cached graph; no lock is held across robot-check callbacks; answers are pure."""
import threading

import networkx as nx
import numpy as np
import pytest

from planner.model.random_sets import random_point_inside, random_workspace_set
from planner.routing.crossing import box_halfspaces, shortest_polyline
from planner.routing.router import (
    NoRoute,
    RouteOptions,
    plan_route,
    plan_routes,
    route_graph,
)

DOWN = (0.0, 180.0, 0.0)
INSET = RouteOptions().inset_mm


def exhaustive_shortest(wset, s, g, cutoff=5):
    """Reference: every simple workspace sequence (intersections only, sets without links)
    from a box holding the start to a box holding the goal, up to ``cutoff`` hops; for each,
    the shortest polyline whose corners lie in consecutive intersections of the boxes shrunk
    by the router's inset (the SOCP, itself checked against SLSQP in test_crossing.py).
    A shortest route never visits a box twice (the stretch between could be straightened
    inside that convex box), so simple sequences are enough."""
    W = nx.Graph()
    W.add_nodes_from(wset.numbers)
    W.add_edges_from(wset.intersecting_pairs)
    hs = {}
    for w in wset.numbers:
        i = wset.position_of(w)
        hs[w] = box_halfspaces(wset.origins[i], wset.rotations[i], wset.dims[i], INSET)
    best = np.inf
    for a in wset.containing(s):
        for b in wset.containing(g):
            if a == b:
                best = min(best, float(np.linalg.norm(g - s)))
                continue
            for seq in nx.all_simple_paths(W, a, b, cutoff=cutoff):
                k = len(seq) - 1
                P = np.vstack([s] + [(s + g) / 2] * k + [g])
                free = np.r_[False, np.ones(k, bool), False]
                H = [None] + [(np.vstack([hs[seq[j]][0], hs[seq[j + 1]][0]]),
                               np.r_[hs[seq[j]][1], hs[seq[j + 1]][1]]) for j in range(k)] + [None]
                r = shortest_polyline(P, free, H)
                if r.refined:  # an empty intersection is infeasible: not refined, skipped
                    best = min(best, r.length)
    return best


def _oriented_problem(seed, n=7):
    rng = np.random.default_rng(seed)
    wset = random_workspace_set(rng, n, rotated=True, link_prob=0.0, intersect_prob=0.9,
                                spacing_mm=150)
    W = nx.Graph()
    W.add_nodes_from(wset.numbers)
    W.add_edges_from(wset.intersecting_pairs)
    comp = sorted(max(nx.connected_components(W), key=len))
    if len(comp) < 3:
        return None
    a, b = rng.choice(comp, 2, replace=False)
    s = random_point_inside(rng, wset, int(a))
    g = np.round(random_point_inside(rng, wset, int(b)), 3)
    return wset, s, g


@pytest.mark.parametrize("seed", [0, 3, 7, 12, 15, 21])
def test_route_never_longer_than_exhaustive_reference_on_oriented_sets(seed):
    """k=1 (no alternatives): search, corner solve, local repair, alternation. Seed 12 was
    1.3 % longer in session 3 before the relabelling that the local repair has since replaced
    (a start in two boxes; the corner was confined to the wrong pair's intersection)."""
    prob = _oriented_problem(seed)
    if prob is None:
        pytest.fail("the generator gave no component of 3 boxes: choose another seed")
    wset, s, g = prob
    route = plan_route(wset, np.r_[s, DOWN], np.r_[g, DOWN], RouteOptions(k=1, orientation="keep"))
    ref = exhaustive_shortest(wset, s, g)
    # Rounding to 0.001 mm moves each corner by <= 0.00087 mm.
    assert route.length_mm <= ref + 0.002 * (len(route.moves) + 1), (route.length_mm, ref)


def _snapshot(G):
    return (sorted((n, tuple(sorted(d.items()))) for n, d in G.nodes(data=True)),
            sorted((u, v, tuple(sorted(d.items()))) for u, v, d in G.edges(data=True)))


def test_query_never_mutates_the_cached_graph():
    """A query with vetoes (pruned edges restored), alternation (moved corners) and
    re-routes leaves the cached graph exactly as it was: nodes, edges and attributes."""
    rng = np.random.default_rng(5)
    wset = random_workspace_set(rng, 12, intersect_prob=0.6)
    opts = RouteOptions(k=2, max_workspaces=None)
    rg = route_graph(wset, opts)
    before = _snapshot(rg.G)
    W = nx.DiGraph()
    W.add_edges_from((k.src, k.dst) for k in wset.links)
    W.add_edges_from(p for a, b in wset.intersecting_pairs for p in ((a, b), (b, a)))
    comp = sorted(max(nx.strongly_connected_components(W), key=len))
    assert len(comp) >= 3
    seen = []
    calls = [0]
    for i in range(6):
        a, b = comp[i % len(comp)], comp[(i + 2) % len(comp)]
        s = np.r_[random_point_inside(rng, wset, a), DOWN]
        g = np.r_[random_point_inside(rng, wset, b), DOWN]

        def veto(m):
            calls[0] += 1
            return "blocked" if calls[0] % 3 == 1 else None

        try:
            seen.append(plan_route(wset, s, g, opts, leg_check=veto))
        except NoRoute:
            pass
    assert seen
    assert route_graph(wset, opts) is rg  # still the cached one
    assert _snapshot(rg.G) == before
    assert "start" not in rg.G and "goal" not in rg.G


def test_no_lock_held_across_robot_check_callbacks():
    """A robot check that itself plans a route on the same set (another thread, joined before
    it answers) would deadlock if the router held a lock across the callback."""
    rng = np.random.default_rng(9)
    wset = random_workspace_set(rng, 6, intersect_prob=0.8, link_prob=0.0, spacing_mm=150)
    W = nx.Graph()
    W.add_edges_from(wset.intersecting_pairs)
    comp = sorted(max(nx.connected_components(W), key=len))
    s = np.r_[random_point_inside(rng, wset, comp[0]), DOWN]
    g = np.r_[random_point_inside(rng, wset, comp[-1]), DOWN]
    inner = []

    def check(move):
        t = threading.Thread(target=lambda: inner.append(plan_route(wset, s, g)))
        t.start()
        t.join(timeout=120)
        assert not t.is_alive(), "the inner query is blocked: a lock is held across the callback"

    outer = plan_route(wset, s, g, leg_check=check)
    assert inner and inner[0].moves == outer.moves


def test_answers_are_pure_functions_of_their_inputs():
    """The same query twice, with other queries (and their moved corners) in between, on the
    cached graph and on a fresh one: identical routes."""
    rng = np.random.default_rng(21)
    wset = random_workspace_set(rng, 10, intersect_prob=0.7, link_prob=0.2)
    W = nx.DiGraph()
    W.add_edges_from((k.src, k.dst) for k in wset.links)
    W.add_edges_from(p for a, b in wset.intersecting_pairs for p in ((a, b), (b, a)))
    comp = sorted(max(nx.strongly_connected_components(W), key=len))
    pts = [np.r_[random_point_inside(rng, wset, comp[i % len(comp)]), DOWN] for i in range(6)]
    opts = RouteOptions(max_workspaces=None)
    first = [plan_routes(wset, pts[i], pts[i + 1], opts) for i in range(5)]
    again = [plan_routes(wset, pts[i], pts[i + 1], opts) for i in reversed(range(5))][::-1]
    from planner.model.workspace import WorkspaceSet

    fresh = WorkspaceSet(wset.workspaces, wset.convention, wset.source)
    third = [plan_routes(fresh, pts[i], pts[i + 1], opts) for i in range(5)]
    for a, b, c in zip(first, again, third):
        assert [r.moves for r in a] == [r.moves for r in b] == [r.moves for r in c]
