"""More alternatives never give a longer route: ``k = 3`` is never longer than ``k = 1``.

``k = 1`` repairs and alternates its one path. ``k > 1`` solves every alternative once and
repairs and alternates the shortest of them, the pick; the first path (the one ``k = 1`` takes)
can end shorter than the pick once repaired and alternated (peer problems 256 boxes seed 15,
1,000 seeds 12 and 18: the pick's route was 0.4-0.55 % longer than ``k = 1``'s). So
``plan_routes`` repairs and alternates the first path too when it is not the pick
(``router._first_path_too``) and keeps the shorter.

Checked against what the test computes itself, nothing copied from an earlier run: ``k = 1``
on the same problem, and the pick's route alone (the selection as it was, ``_first_path_too``
switched off) — the answer is never longer than either."""
import numpy as np
import pytest

from benchmarks import peer_problems as pp
from benchmarks.routes import _queries
from planner import routing as routing_pkg
from planner.model.random_sets import random_workspace_set
from planner.routing import router as R
from planner.routing.route import NoRoute

#: mm: k = 3 may exceed k = 1 by this (the first path's route replaces the pick's only when
#: shorter by more than ``R._FIRST_MM``, the same 1e-6 mm).
TOL_MM = 1e-6

#: Seeds 0-19: they include the three problems where the pick alone was longer than k = 1.
SEEDS = range(20)


@pytest.fixture(scope="module", autouse=True)
def _warm():
    routing_pkg.warm()  # (the compiled kernels, as the bench runs them: the same routes)


def _lengths(wset, s, g, k: int, **opts) -> tuple[float, list[float]]:
    """(``plan_route``'s length, ``plan_routes``' lengths) mm; the routes' workspace sequences
    are distinct (``plan_routes``' promise, which the first path's route must keep)."""
    o = R.RouteOptions(k=k, max_workspaces=None, **opts)
    routes = R.plan_routes(wset, s, g, o)
    seqs = [r.workspaces for r in routes]
    assert len(set(seqs)) == len(seqs), seqs
    return R.plan_route(wset, s, g, o).length_mm, [r.length_mm for r in routes]


def _pick_only(monkeypatch, wset, s, g, **opts) -> float:
    """``k = 3``'s length with the pick's route alone (the first path not repaired)."""
    with monkeypatch.context() as m:
        m.setattr(R, "_first_path_too", lambda *a, **kw: None)
        return R.plan_route(wset, s, g, R.RouteOptions(k=3, max_workspaces=None,
                                                       **opts)).length_mm


@pytest.mark.parametrize("n", [64, 256, 1000])
def test_k3_never_longer_than_k1_on_peer_problems(n, monkeypatch):
    won = []
    for seed in SEEDS:
        p = pp.make_problem(n, seed)
        s, g = p.pose(p.start), p.pose(p.goal)
        k1, _ = _lengths(p.wset, s, g, 1, orientation="keep")
        k3, all3 = _lengths(p.wset, s, g, 3, orientation="keep")
        pick = _pick_only(monkeypatch, p.wset, s, g, orientation="keep")
        assert k3 <= k1 + TOL_MM, (n, seed, k3, k1)
        assert k3 <= pick + TOL_MM, (n, seed, k3, pick)
        k2, _ = _lengths(p.wset, s, g, 2, orientation="keep")  # (any k > 1: the same rule)
        assert k2 <= k1 + TOL_MM, (n, seed, k2, k1)
        # plan_routes: the same first route, shortest first, at most k
        assert all3[0] == k3 and all3 == sorted(all3) and len(all3) <= 3, (n, seed, all3)
        if k3 < pick - TOL_MM:
            won.append(seed)
    if n >= 256:
        # Else the check above proves nothing new: on these seeds the pick alone was longer
        # than k = 1 (256: seed 15; 1,000: seeds 12 and 18). Should a better repair close
        # those gaps, this fails: look for other cases (more seeds) rather than drop it.
        assert won, f"n={n}: the first path's route never beat the pick's on seeds 0-19"


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_k3_never_longer_than_k1_oriented(seed, monkeypatch):
    """Rotated boxes with links, orientations interpolated (the default options)."""
    rng = np.random.default_rng([7, seed])
    wset = random_workspace_set(rng, 30)
    queries, _ = _queries(wset, rng, 8)
    done = 0
    for s, g in queries:
        try:
            k1, _ = _lengths(wset, s, g, 1)
        except NoRoute:
            continue
        k3, all3 = _lengths(wset, s, g, 3)
        assert k3 <= k1 + TOL_MM, (seed, k3, k1)
        assert k3 <= _pick_only(monkeypatch, wset, s, g) + TOL_MM
        assert all3[0] == k3 and all3 == sorted(all3)
        done += 1
    assert done >= 4


@pytest.mark.parametrize("n, seed", [(256, 15), (1000, 12), (1000, 18)])
def test_a_leg_check_that_vetoes_nothing_changes_nothing(n, seed):
    """With a ``leg_check`` every alternative is emitted with its graph edges (the re-route
    path): the same first route as ``plan_route``, and not longer than ``k = 1``."""
    p = pp.make_problem(n, seed)
    s, g = p.pose(p.start), p.pose(p.goal)
    o = R.RouteOptions(k=3, max_workspaces=None, orientation="keep")
    asked = []
    checked = R.plan_routes(p.wset, s, g, o, leg_check=lambda m: asked.append(m) or None)
    plain = R.plan_route(p.wset, s, g, o)
    assert asked and checked[0].moves == plain.moves and checked[0].length_mm == plain.length_mm
    k1 = R.plan_route(p.wset, s, g, R.RouteOptions(k=1, max_workspaces=None,
                                                   orientation="keep")).length_mm
    assert checked[0].length_mm <= k1 + TOL_MM
