"""Issue 17 with links (rule 13.2): on small oriented sets whose workspaces are joined by
exit -> entry transfers as well as intersections, the router's route is as short as the best
of EVERY workspace sequence (sequence_reference.py: every simple sequence, each step an
intersection or a link, rule 11's start-at-exit / goal-at-entry transfers included, each
sequence solved by the corner SOCP on its own).

Problems: 4-7 rotated boxes, links between near neighbours with probability 0.3-0.5; start
and goal in no common box, the goal reachable from the start. One problem in three puts the
start near an exit point (within the tolerance radius R, inside its box) and the goal near an
entry point, so that rule 11's direct transfers are in play.

On SEEDS: 189 problems, 378 routes (k = 1 and 3); 6 longer than the reference, each a
strict xfail with its cause (``KNOWN_LONGER``). Before session 7's two router changes (link
points passed through freed; the rule-11 transfer avoided as an alternative) 120 were, up to
66 % (``test_never_longer_than_with_link_points_fixed`` compares with both switched off).

Tolerance as test_exhaustive_oriented.py (its docstring): 0.002 mm per move + 1e-6 relative,
both ways (never longer; never shorter, which would mean the reference missed a sequence).
"""
import networkx as nx
import numpy as np
import pytest

from planner.model.random_sets import random_point_inside, random_workspace_set
from planner.routing.router import NoRoute, RouteOptions, plan_route
from sequence_reference import best_of_every_sequence, workspace_digraph

INSET = RouteOptions().inset_mm
DOWN = (0.0, 180.0, 0.0)
SEEDS = range(200)


def _near(rng, wset, number: int, world) -> np.ndarray:
    """A point of box ``number`` within 4 mm of ``world`` (a point on its surface): each local
    coordinate moved by at most 2 mm and kept 0.3 mm inside (< R = 5 mm away)."""
    d = wset.dims[wset.position_of(number)]
    u = wset.to_local(number, world) + rng.uniform(-2.0, 2.0, 3)
    return wset.to_world(number, np.clip(u, 0.3, d - 0.3))


def _problem(seed: int):
    """(wset, start, goal) or None when the set has no usable pair."""
    n = 4 + seed % 4
    rng = np.random.default_rng([1713, seed])
    wset = random_workspace_set(rng, n, rotated=True, link_prob=0.3 + 0.1 * (seed % 3),
                                intersect_prob=0.5 + 0.1 * (seed % 5), spacing_mm=150.0)
    W = workspace_digraph(wset)
    links = wset.links
    for _ in range(20):  # start and goal in no common box: a route crosses intersections
        if seed % 3 == 2 and links:  # near an exit and near an entry (rule 11)
            ka, kb = (links[int(i)] for i in rng.integers(0, len(links), 2))
            s = _near(rng, wset, ka.src, ka.exit_world)
            g = _near(rng, wset, kb.dst, kb.entry_world)
        else:
            a, b = (int(x) for x in rng.choice(wset.numbers, 2, replace=False))
            s, g = random_point_inside(rng, wset, a), random_point_inside(rng, wset, b)
        g = np.round(g, 3)
        in_s, in_g = set(wset.containing(s)), set(wset.containing(g))
        if in_s and in_g and not in_s & in_g \
                and any(nx.has_path(W, a, b) for a in in_s for b in in_g):
            return wset, s, g
    return None


def check(seed: int) -> list:
    """[(k, ours mm, reference mm, our sequence, the reference's (sequence, steps))] per k,
    or [] when the seed gives no problem; asserts never shorter."""
    prob = _problem(seed)
    if prob is None:
        return []
    wset, s, g = prob
    ref, solved, arg = best_of_every_sequence(wset, s, g, INSET)
    assert np.isfinite(ref) and solved >= 1, seed
    out = []
    for k in (1, 3):
        try:
            route = plan_route(wset, np.r_[s, DOWN], np.r_[g, DOWN],
                               RouteOptions(k=k, orientation="keep"))
        except NoRoute as e:  # the reference found one: the router must too
            raise AssertionError((seed, k, str(e), ref, arg)) from None
        tol = 0.002 * (len(route.moves) + 1) + 1e-6 * ref
        # Never shorter: the router's corners obey the same regions and fixed points, so a
        # shorter route would mean the enumeration (the reference) is wrong.
        assert route.length_mm >= ref - tol, (seed, k, route.length_mm, ref, arg)
        out.append((k, route.length_mm, ref, tol, route.workspaces, arg))
    return out


#: (seed, k) known to be longer than the reference, with the cause (README "Known limits").
#: Every one is a rule-11 problem (the start at an exit or the goal at an entry): the route's
#: first (last) move is that link's direct transfer, shortest in the graph; the better route
#: through intersections is longer there (representative points) and shorter solved.
KNOWN_LONGER = {
    (14, 1): "k = 1 is one search: its path takes the start's transfer 4 -> 5 (219.63 mm); "
             "the best, 4, 6, 5 through intersections, is 171.76 mm (k = 3 finds it)",
    (122, 1): "k = 1 is one search: the start's transfer 6 -> 3 (319.38 mm); 6, 2, 5 through "
              "intersections is 0.09 % shorter (k = 3 finds it)",
    (137, 1): "k = 1 is one search: the start's transfer 4 -> 1 (151.52 mm); through the "
              "intersection of 4 and 1 it is 144.14 mm (k = 3 finds it)",
    (170, 1): "k = 1 is one search: the start's transfer 6 -> 2 (303.54 mm); 3, 1 through "
              "their intersection is 295.62 mm (k = 3 finds it)",
    (149, 1): "the goal's transfer 1 -> 4 (174.32 mm); 1, 2, 3, 4 through intersections is "
              "158.82 mm, two boxes away: neither the search nor the repair reaches it",
    (149, 3): "as k = 1: the rule-11 corridor (the link avoided) gives 1, 2, 4 (197.69 mm "
              "repaired); the pivot branch of the goal's transfer ends on the same workspace "
              "sequence by the link's exit, and is not branched further",
}
#: How much longer than the reference a known case may be (the worst: seed 14, k = 1).
MAX_EXCESS = 0.28


def test_route_is_the_best_of_every_sequence_with_links_on_small_oriented_sets():
    """k = 1 and k = 3 on every seed: within the tolerance of the reference, but the known
    cases (``KNOWN_LONGER``, each a strict xfail below) within ``MAX_EXCESS``."""
    checked, longer, with_link, rule11 = 0, [], 0, 0
    for seed in SEEDS:
        rows = check(seed)
        if not rows:
            continue
        checked += 1
        steps = rows[0][5][1]
        with_link += any(st.startswith("l") for st in steps)
        rule11 += any("<" in st or ">" in st for st in steps)
        for k, ours, ref, tol, seq, arg in rows:
            if (seed, k) in KNOWN_LONGER:
                assert ours <= ref * (1 + MAX_EXCESS), (seed, k, ours, ref)
            elif ours > ref + tol:
                longer.append((seed, k, round(ours, 4), round(ref, 4), seq, arg))
    assert checked >= 150, f"only {checked} usable problems: change the generator settings"
    # The references must exercise the links: best sequences with a transfer, and with a
    # rule-11 transfer from the start or to the goal.
    assert with_link >= 20 and rule11 >= 10, (with_link, rule11)
    assert not longer, f"longer than the best sequence (seed, k, ours, best, seq, ref): {longer}"


@pytest.mark.parametrize("seed, k", sorted(KNOWN_LONGER))
@pytest.mark.xfail(strict=True, reason="known longer than the exhaustive reference "
                   "(KNOWN_LONGER: the cause per case)")
def test_known_longer_cases(seed, k):
    """Fails (xfail) while the case is longer than the reference; passing means fixed."""
    (row,) = [r for r in check(seed) if r[0] == k]
    _, ours, ref, tol, _, _ = row
    assert ours <= ref + tol, KNOWN_LONGER[(seed, k)]


def test_never_longer_than_with_link_points_fixed(monkeypatch):
    """Session 7's two changes — link points passed through freed (``_free_waypoints``), the
    rule-11 transfer avoided as an alternative (``_rule11_groups``) — never lengthen a route
    on these problems (k = 1 and 3), against the router with both switched off."""
    from planner.routing import router as R

    new, old = {}, {}
    problems = [(seed, _problem(seed)) for seed in SEEDS]
    problems = [(seed, p) for seed, p in problems if p is not None]
    for lengths in (new, old):
        if lengths is old:
            monkeypatch.setattr(R, "_free_waypoints", lambda *a: None)
            monkeypatch.setattr(R, "_passed_through", lambda kind, segs: [])
            monkeypatch.setattr(R, "_rule11_groups", lambda q, path: [])
        for seed, (wset, s, g) in problems:
            for k in (1, 3):
                lengths[seed, k] = plan_route(wset, np.r_[s, DOWN], np.r_[g, DOWN],
                                              RouteOptions(k=k, orientation="keep")).length_mm
    longer = [(key, new[key], old[key]) for key in new if new[key] > old[key] + 1e-6]
    shorter = sum(new[key] < old[key] - 1e-6 for key in new)
    assert not longer, longer
    assert shorter >= 100, shorter  # (114 of 378 on these seeds)
