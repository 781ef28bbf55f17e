"""Issue 17's length target on the peer problems where the local repair used to fall short of
fastpathplanning (fpp): our route is at most 0.1 % longer than fpp's polygonal path, and no
longer than our own corner solve over the box sequence fpp found (an independent search).

fpp is run here, live (its preprocessing costs ~20 s at 1,000 boxes): it is an optional
extra (``wspc-planner[peers]``), so the test is skipped only when it is not installed."""
import numpy as np
import pytest

from benchmarks import peer_problems as pp
from planner.routing.crossing import shortest_polyline
from planner.routing.router import RouteOptions, _box_tables, plan_route, route_graph

fpp = pytest.importorskip("fastpathplanning")

#: Relative slack of issue 17's done-when (ours <= best peer + 0.1 %).
REL = 1e-3


def _fpp(problem: pp.PeerProblem):
    """fpp's polygonal phase as ``benchmarks.peers`` runs it: (box sequence as our workspace
    numbers, length mm)."""
    from fastpathplanning.polygonal import iterative_planner

    S = fpp.SafeSet(problem.lo, problem.hi, verbose=False)
    planner, _ = S.G.shortest_path(problem.goal)
    seq0, _, _ = planner(problem.start)
    seq, traj, _, _ = iterative_planner(S.B, problem.start, problem.goal, seq0, verbose=False)
    return [int(b) + 1 for b in seq], pp.polyline_length(np.asarray(traj))


def _our_solve_over(problem: pp.PeerProblem, rg, seq) -> float:
    """Our corner solve (the router's shrunk boxes) over a given box sequence, start to goal."""
    HA, Hb = _box_tables(rg)
    pos = problem.wset.position_of
    n = len(seq) + 1  # start, one corner per consecutive pair, goal
    P = np.repeat(((problem.start + problem.goal) / 2)[None], n, axis=0)
    P[0], P[-1] = problem.start, problem.goal
    free = np.r_[False, np.ones(n - 2, bool), False]
    idx = np.array([[pos(a), pos(b)] for a, b in zip(seq, seq[1:])])
    res = shortest_polyline(P, free, (HA[idx].reshape(-1, 12, 3), Hb[idx].reshape(-1, 12)),
                            start_feasible=False)
    assert res.refined
    return res.length


# 1000/2 and 1000/3 fell short by 0.25 % and 0.68 % before the window moves (a box dropped
# between two boxes that meet; a box inserted where the corner is not inside it). 256/3 fell
# short by 2.35 % until the corridor alternatives (k > 1): fpp's corridor is 3 % longer through
# our representative points (952 vs 923 mm), so no pivot branch reached it; the first route
# with workspace 167 (or 11) avoided is that corridor. k = 1 is one search, so it still does —
# a search limit, README "Known limits".
@pytest.mark.parametrize("n, seed, k", [
    (1000, 2, 1), (1000, 2, 3), (1000, 3, 1), (1000, 3, 3), (256, 3, 3),
    pytest.param(256, 3, 1, marks=pytest.mark.xfail(
        strict=True, reason="k = 1 searches one corridor only"))])
def test_route_as_short_as_fpp(n, seed, k, _fpp_cache={}):
    p = pp.make_problem(n, seed)
    if (n, seed) not in _fpp_cache:
        _fpp_cache[(n, seed)] = _fpp(p)
    seq, fpp_len = _fpp_cache[(n, seed)]
    opts = RouteOptions(k=k, max_workspaces=None, orientation="keep")
    rg = route_graph(p.wset, opts)
    ours = plan_route(p.wset, p.pose(p.start), p.pose(p.goal), opts).length_mm
    over_seq = _our_solve_over(p, rg, seq)
    # fpp's own length and our solve over its sequence agree (the same problem, our inset).
    assert abs(over_seq - fpp_len) <= 1e-3 * fpp_len
    assert ours <= over_seq * (1 + REL)
    assert ours <= fpp_len * (1 + REL)
