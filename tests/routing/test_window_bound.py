"""The window moves' dual lower bound (``repair_kernel._dual_bound``, its numpy reference
``router._window_dual_bound``): never above the exact window solve (Clarabel's conic optimum,
an independent solver) on many random windows through box intersections of the peer sets,
tight on most of them, the kernel equal to the reference, and not applied where it is not
proven (boxes with different axes, empty regions)."""
import numpy as np
import pytest

from benchmarks import peer_problems as pp
from planner.model.random_sets import random_workspace_set
from planner.routing import repair_kernel as rk
from planner.routing import router as routing
from planner.routing.crossing import shortest_polyline

if not rk.warm():  # numba is a dependency: its absence is a broken install, not a skip
    raise RuntimeError("numba is not importable: the repair kernels cannot be tested")


def _region(HA, Hb, a, b):
    """The shrunk intersection of boxes a, b (positions; same axes) as world-axis lo, hi."""
    return -np.minimum(Hb[a, 3:], Hb[b, 3:]), np.minimum(Hb[a, :3], Hb[b, :3])


def _random_windows(rng, rg, q):
    """q windows (p, r, box positions (m + 1,), start corners (m, 3)) of m = 1 or 2 corners
    through non-empty box intersections, p and r anywhere near them (mm)."""
    HA, Hb = routing._box_tables(rg)
    n = len(rg.wset.numbers)
    pairs = [(a, b) for a in range(n) for b in range(n) if a != b
             and np.all(np.subtract(*_region(HA, Hb, a, b)[::-1]) > 0)]
    out = []
    while len(out) < q:
        a, c = pairs[rng.integers(len(pairs))]
        nxt = [b for x, b in pairs if x == c and b != a]
        labs = [a, c] if rng.random() < 0.4 or not nxt else [a, c, nxt[rng.integers(len(nxt))]]
        x0 = []
        for t in range(len(labs) - 1):
            lo, hi = _region(HA, Hb, labs[t], labs[t + 1])
            x0.append(rng.uniform(lo, hi))
        x0 = np.array(x0)
        centre = x0.mean(axis=0)
        p = centre + rng.normal(size=3) * rng.choice([5.0, 50.0, 300.0])
        r = centre + rng.normal(size=3) * rng.choice([5.0, 50.0, 300.0])
        if rng.random() < 0.2:  # p or r inside the first / last region (a zero segment)
            p = x0[0].copy() if rng.random() < 0.5 else p
            r = x0[-1].copy() if rng.random() < 0.5 else r
        out.append((p, r, np.array(labs), x0))
    return out


def _exact(rg, p, r, labs, x0):
    """The window's optimum by Clarabel: corners p, x0 (free), r; mm."""
    m = len(x0)
    reg = np.array([[labs[t], labs[t + 1]] for t in range(m)], dtype=np.int64)
    res = shortest_polyline(np.vstack([p, x0, r]), np.array([False] + [True] * m + [False]),
                            routing._pair_regions(rg, reg), start_feasible=False,
                            solver="clarabel")
    assert res.refined, res.status
    return res.length


@pytest.mark.parametrize("n, seed", [(64, 0), (256, 3), (1000, 1)])
def test_dual_bound_never_above_the_exact_window(n, seed):
    rg = routing.route_graph(pp.make_problem(n, seed).wset,
                             routing.RouteOptions(max_workspaces=None))
    HA, Hb = routing._box_tables(rg)
    nums = rg.wset.numbers
    rng = np.random.default_rng([n, seed])
    gaps = []
    for p, r, labs, x0 in _random_windows(rng, rg, 150):
        exact = _exact(rg, p, r, labs, x0)
        got = rk.dual_bound(p, r, labs, x0, HA, Hb)
        ref = routing._window_dual_bound(rg, p, r, [nums[t] for t in labs], x0)
        assert np.isfinite(got)
        assert got <= exact + 1e-6, (got, exact)
        assert abs(got - ref) <= 1e-9 * max(1.0, abs(ref)), (got, ref)
        gaps.append(exact - got)
    gaps = np.array(gaps)
    # informative: within 1e-3 mm of the optimum on most windows (50 iterations, no target;
    # the rest are where the heuristic's coordinate steps stall at a box corner)
    assert np.mean(gaps < 1e-3) > 0.6, np.quantile(gaps, [0.5, 0.8, 0.9])


def test_dual_bound_stops_at_its_target():
    """With ``here`` (the current window's length) 0.01 mm below the exact optimum, the bound
    proves on most windows that they cannot gain (bound >= here - tol, what the router asks),
    and is still never above the optimum."""
    rg = routing.route_graph(pp.make_problem(64, 2).wset,
                             routing.RouteOptions(max_workspaces=None))
    HA, Hb = routing._box_tables(rg)
    rng = np.random.default_rng(7)
    proved = 0
    for p, r, labs, x0 in _random_windows(rng, rg, 100):
        exact = _exact(rg, p, r, labs, x0)
        here = exact - 0.01  # a current window 0.01 mm shorter than the best through these
        got = rk.dual_bound(p, r, labs, x0, HA, Hb, here=here)
        assert got <= exact + 1e-6
        proved += got >= here - 1e-5
    assert proved > 80


def test_dual_bound_not_applied_without_shared_axes_or_on_empty_regions():
    rng = np.random.default_rng(0)
    rg = routing.route_graph(random_workspace_set(rng, 20),
                             routing.RouteOptions(max_workspaces=None))
    HA, Hb = routing._box_tables(rg)
    a, b = next((a, b) for a in range(20) for b in range(20)
                if not np.array_equal(HA[a], HA[b]))
    p, r, x0 = np.zeros(3), np.ones(3) * 100, np.ones((1, 3)) * 50
    assert rk.dual_bound(p, r, [a, b], x0, HA, Hb) == -np.inf
    nums = rg.wset.numbers
    assert routing._window_dual_bound(rg, p, r, [nums[a], nums[b]], x0) == -np.inf
    # two disjoint boxes of an axis-aligned set: an empty region
    rg = routing.route_graph(pp.make_problem(64, 0).wset,
                             routing.RouteOptions(max_workspaces=None))
    HA, Hb = routing._box_tables(rg)
    n = len(rg.wset.numbers)
    a, b = next((a, b) for a in range(n) for b in range(n) if a != b
                and np.any(np.subtract(*_region(HA, Hb, a, b)[::-1]) < 0))
    nums = rg.wset.numbers
    assert rk.dual_bound(p, r, [a, b], x0, HA, Hb) == -np.inf
    assert routing._window_dual_bound(rg, p, r, [nums[a], nums[b]], x0) == -np.inf
