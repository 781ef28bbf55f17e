"""The route graph's build (planner/routing/router.py): crossing points and memberships,
checked against independent oracles — a linear program for "is the shrunk intersection
empty", the dense points x boxes containment test for the memberships."""
import numpy as np
import pytest
from scipy.optimize import linprog

from planner.model import geometry as geo
from planner.model.random_sets import random_workspace_set
from planner.routing import router as routing

INSET = 0.01

SETS = [  # (seed, n, generator options): rotated, axis-aligned (faces meet exactly), dense
    (1, 120, {}),
    (2, 150, {"axis_aligned": True, "intersect_prob": 0.7}),
    (3, 60, {"intersect_prob": 1.0, "size_mm": (5.0, 250.0)}),
    (4, 80, {"rotated": False, "intersect_prob": 0.9, "spacing_mm": 120.0}),
]


def _depth_lp(wset, a: int, b: int, inset: float) -> float:
    """max t such that a point lies t mm inside both boxes shrunk by inset (LP, HiGHS):
    t >= 0 iff the shrunk intersection is non-empty."""
    rows, rhs = [], []
    for i in (a, b):
        o, R, d = wset.origins[i], wset.rotations[i], wset.dims[i]
        lo = np.minimum(inset, d / 2)
        for k in range(3):
            ax = R[:, k]
            # lo_k + t <= ax.(x - o) <= d_k - lo_k - t
            rows.append(np.r_[-ax, 1.0])
            rhs.append(-lo[k] - ax @ o)
            rows.append(np.r_[ax, 1.0])
            rhs.append(d[k] - lo[k] + ax @ o)
    res = linprog(np.r_[0, 0, 0, -1.0], A_ub=np.array(rows), b_ub=np.array(rhs),
                  bounds=[(None, None)] * 3 + [(None, 1e4)], method="highs")
    assert res.status == 0
    return float(-res.fun)


def _local_violation(wset, i: np.ndarray, x: np.ndarray, inset: float) -> np.ndarray:
    u = np.array([geo.world_to_local(p, wset.origins[j], wset.rotations[j])
                  for p, j in zip(x, i)]).reshape(-1, 3)
    d = wset.dims[i]
    lo = np.minimum(inset, d / 2)
    return np.maximum(lo - u, u - (d - lo)).max(axis=1) if len(u) else np.zeros(0)


@pytest.mark.parametrize("seed,n,kw", SETS)
def test_crossing_points_inside_both_or_intersection_empty(seed, n, kw):
    wset = random_workspace_set(np.random.default_rng(seed), n, **kw)
    pa, pb = wset.intersecting_positions
    assert len(pa) > 10
    x, ok = routing._intersection_points(wset, pa, pb, INSET)
    # Found: inside both shrunk boxes (each in its own frame, by geometry's own transform).
    assert np.all(_local_violation(wset, pa[ok], x[ok], INSET) <= 1e-9)
    assert np.all(_local_violation(wset, pb[ok], x[ok], INSET) <= 1e-9)
    # Not found: the LP agrees the shrunk intersection is empty (or a hair thick at most), so
    # every pair whose shrunk intersection has depth gets its point.
    for a, b in zip(pa[~ok].tolist(), pb[~ok].tolist()):
        assert _depth_lp(wset, a, b, INSET) <= 1e-7, (a, b)


@pytest.mark.parametrize("seed,n,kw", SETS)
def test_vertex_mean_alone_inside_or_empty(seed, n, kw):
    """The fallback (mean of the clipped edges' end points) on EVERY pair, not only where the
    centre segment misses: inside both shrunk boxes, or the LP finds no depth."""
    wset = random_workspace_set(np.random.default_rng(seed), n, **kw)
    pa, pb = wset.intersecting_positions
    o, R, d = wset.origins, wset.rotations, wset.dims
    lo = np.minimum(INSET, d / 2)
    args_a = (o[pa], R[pa], lo[pa], (d - lo)[pa])
    args_b = (o[pb], R[pb], lo[pb], (d - lo)[pb])
    sum_a, n_a = routing._clipped_edges(*args_a, *args_b)
    sum_b, n_b = routing._clipped_edges(*args_b, *args_a)
    found = n_a + n_b > 0
    x = (sum_a + sum_b)[found] / (n_a + n_b)[found][:, None]
    assert np.all(_local_violation(wset, pa[found], x, INSET) <= 1e-9)
    assert np.all(_local_violation(wset, pb[found], x, INSET) <= 1e-9)
    for a, b in zip(pa[~found].tolist(), pb[~found].tolist()):
        assert _depth_lp(wset, a, b, INSET) <= 1e-7, (a, b)
    # The centre segment misses on some pairs of these sets, so the fallback is exercised.
    _, hit = routing._centre_segment_points(*args_a, *args_b)
    assert (~hit & found).any()


def test_crossing_points_thin_and_touching():
    # Two world-aligned boxes overlapping by 3 * inset (a shrunk intersection inset thick), by
    # 0.5 mm, by inset (empty once shrunk) and touching.
    from planner.model.workspace import Workspace, WorkspaceSet

    def box(num, x):
        return Workspace(num, (x, 0.0, 0.0, 0.0, 0.0, 0.0), (100.0, 100.0, 100.0), 5.0)

    for x, want in ((100.0 - 3 * INSET, True), (99.5, True), (100.0 - INSET, False), (100.0, False)):
        wset = WorkspaceSet((box(1, 0.0), box(2, x)))
        pa, pb = wset.intersecting_positions
        assert len(pa) == 1
        p, ok = routing._intersection_points(wset, pa, pb, INSET)
        assert bool(ok[0]) is want, x
        if want:
            assert x + INSET - 1e-9 <= p[0, 0] <= 100.0 - INSET + 1e-9


@pytest.mark.parametrize("seed,n,kw", SETS)
def test_memberships_equal_dense_containment(seed, n, kw):
    wset = random_workspace_set(np.random.default_rng(seed), n, **kw)
    active = np.ones(len(wset), dtype=bool)
    active[::5] = False
    rg = routing._build_route_graph(wset, active, INSET)
    A = rg.A
    d = wset.dims
    lo = np.minimum(INSET, d / 2)
    # Dense: every node against every active box, shrunk (corner moved by lo, sizes d - 2 lo).
    o_s = wset.origins + np.einsum("mij,mj->mi", wset.rotations, lo)
    inside = geo.points_in_boxes(A.pos, o_s, wset.rotations, d - 2 * lo, 1e-9) & active[None]
    nums = np.array(wset.numbers)
    for i in range(A.n_nodes):
        assert A.node_ws[i] == tuple(sorted(nums[inside[i]].tolist())), A.names[i]
    # One crossing node per active intersecting pair whose shrunk intersection is non-empty.
    pa, pb = wset.intersecting_positions
    both = active[pa] & active[pb]
    _, ok = routing._intersection_points(wset, pa[both], pb[both], INSET)
    assert sum(k == "crossing" for k in A.kinds) == int(ok.sum())


@pytest.mark.parametrize("seed,n", [(5, 200), (6, 400)])
def test_benchmark_queries_all_have_a_point_level_route(seed, n):
    """benchmarks/routes.py picks its queries from the point graph's reach (``_routable``):
    each has a route in the networkx form of the query's graph (an independent search)."""
    import networkx as nx

    from benchmarks.routes import _queries

    rng = np.random.default_rng(seed)
    wset = random_workspace_set(rng, n)
    rg = routing._build_route_graph(wset, np.ones(n, dtype=bool), INSET)
    queries, size = _queries(wset, rng, 12, rg)
    assert size > 1
    for s, g in queries:
        sw = routing._containing(wset, s, rg.active)
        gw = routing._containing(wset, g, rg.active)
        q = routing._attach(rg, s, g, sw, gw)
        U = q.materialise()  # the networkx union of the query and the graph
        assert nx.has_path(U, "start", "goal")
