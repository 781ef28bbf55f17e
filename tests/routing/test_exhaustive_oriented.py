"""Issue 17: the router's route is as short as the best of EVERY box sequence, on small oriented
sets (the independent check of optimality).

The reference enumerates every simple sequence of intersecting boxes (no length cut-off) from
each box holding the start to each box holding the goal and solves the shortest polyline of
each: corners in consecutive intersections of the boxes shrunk by the router's inset (the same
feasible region as the router's), start and goal fixed. A shortest route never meets a box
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
from planner.routing.crossing import box_halfspaces, shortest_polyline
from planner.routing.router import RouteOptions, plan_route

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


def best_of_every_sequence(wset, W, s, g) -> tuple[float, int]:
    """(shortest length over every simple box sequence, how many sequences were solved)."""
    hs = {}
    for w in wset.numbers:
        i = wset.position_of(w)
        hs[w] = box_halfspaces(wset.origins[i], wset.rotations[i], wset.dims[i],
                               min(INSET, float(wset.dims[i].min()) / 2))
    best, solved = np.inf, 0
    in_s, in_g = set(wset.containing(s)), set(wset.containing(g))
    for a in sorted(in_s):
        for b in sorted(in_g):
            if a == b:
                best = min(best, float(np.linalg.norm(g - s)))
                continue
            for seq in nx.all_simple_paths(W, a, b):
                # Exact pruning: a later box holding the start (an earlier one holding the
                # goal) makes the sequence from (to) that box, which is also enumerated, at
                # least as short (triangle inequality inside that box).
                if in_s & set(seq[1:]) or in_g & set(seq[:-1]):
                    continue
                k = len(seq) - 1
                P = np.vstack([s] + [(s + g) / 2] * k + [g])
                free = np.r_[False, np.ones(k, bool), False]
                H = [None] + [(np.vstack([hs[seq[j]][0], hs[seq[j + 1]][0]]),
                               np.r_[hs[seq[j]][1], hs[seq[j + 1]][1]]) for j in range(k)] + [None]
                # The mid-point start is usually infeasible: take the solver's optimum as is.
                r = shortest_polyline(P, free, H, start_feasible=False)
                if r.refined:  # an empty (shrunk) intersection is infeasible: no route there
                    best = min(best, r.length)
                    solved += 1
    return best, solved


def test_route_is_the_best_of_every_box_sequence_on_small_oriented_sets():
    """k = 1 (search, solve, repair, alternation) and k = 3 (alternatives too)."""
    checked, longer = 0, []
    for seed in SEEDS:
        prob = _problem(seed)
        if prob is None:
            continue
        wset, W, s, g = prob
        ref, solved = best_of_every_sequence(wset, W, s, g)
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
