"""Issue 17: the router's route is as short as the best of EVERY box sequence, on small oriented
sets (the independent check of optimality).

The reference (sequence_reference.py, shared with test_exhaustive_links.py) enumerates every
simple sequence of intersecting boxes (no length cut-off) from each box holding the start to
each box holding the goal and solves the shortest polyline of each: corners in consecutive
intersections of the boxes shrunk by the router's inset (the same feasible region as the
router's), start and goal fixed. A shortest route never meets a box
twice (the stretch between two visits is straight inside that convex box), so the simple
sequences hold the optimum. Each sequence is solved by the corner SOCP on its own
(``crossing.shortest_polyline``, checked against SLSQP in ``test_crossing.py``), with no
search, no representative points, no repair: what the router must find by search + solve +
repair, the reference finds by brute force.

Tolerance: the router writes every corner with 3 decimals (at most 0.00087 mm per corner, so
at most 0.002 mm per move end) and the solver's faces are tightened by 1e-6 mm; the route is
checked against the reference within 0.002 mm per move + 1e-6 relative, both ways (never
longer, and never shorter: that would mean the reference missed a sequence).
"""
import networkx as nx
import numpy as np

from planner.model.random_sets import random_point_inside, random_workspace_set
from planner.routing.router import RouteOptions, plan_route
from sequence_reference import best_of_every_sequence  # (tests/routing: on sys.path)

INSET = RouteOptions().inset_mm
DOWN = (0.0, 180.0, 0.0)
SEEDS = range(40)


def _problem(seed: int):
    """4-7 rotated boxes, most of them overlapping, no links; start and goal in the largest
    component, in no common box (None when there is no such pair)."""
    n = 4 + seed % 4
    rng = np.random.default_rng([17, seed])
    wset = random_workspace_set(rng, n, rotated=True, link_prob=0.0, intersect_prob=0.9,
                                spacing_mm=150.0)
    W = nx.Graph()
    W.add_nodes_from(wset.numbers)
    W.add_edges_from(wset.intersecting_pairs)
    comp = sorted(max(nx.connected_components(W), key=len))
    if len(comp) < 3:
        return None
    for _ in range(20):  # start and goal in no common box: a route crosses intersections
        a, b = (int(x) for x in rng.choice(comp, 2, replace=False))
        s = random_point_inside(rng, wset, a)
        g = np.round(random_point_inside(rng, wset, b), 3)
        if not set(wset.containing(s)) & set(wset.containing(g)):
            return wset, W, s, g
    return None


def test_route_is_the_best_of_every_box_sequence_on_small_oriented_sets():
    """k = 1 (search, solve, repair, alternation) and k = 3 (alternatives too)."""
    checked, longer = 0, []
    for seed in SEEDS:
        prob = _problem(seed)
        if prob is None:
            continue
        wset, W, s, g = prob
        ref, solved, _ = best_of_every_sequence(wset, s, g, INSET)
        assert np.isfinite(ref) and solved >= 1, seed
        for k in (1, 3):
            route = plan_route(wset, np.r_[s, DOWN], np.r_[g, DOWN],
                               RouteOptions(k=k, orientation="keep"))
            tol = 0.002 * (len(route.moves) + 1) + 1e-6 * ref
            if route.length_mm > ref + tol:
                longer.append((seed, k, round(route.length_mm, 4), round(ref, 4), route.workspaces))
            # Never shorter either: the router's corners obey the same regions, so a shorter
            # route would mean the enumeration (the reference) is wrong.
            assert route.length_mm >= ref - tol, (seed, k, route.length_mm, ref)
        checked += 1
    assert checked >= 30, f"only {checked} usable problems: change the generator settings"
    assert not longer, f"longer than the best box sequence (seed, k, ours, best, seq): {longer}"
