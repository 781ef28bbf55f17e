"""planner.routing.crossing: the SOCP for the shortest polyline through boxes, against brute force."""
import numpy as np
import pytest
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation

from planner.routing.crossing import box_halfspaces, shortest_polyline


def _box(rng, rotated=True):
    o = rng.uniform(-50, 50, 3)
    R = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix() if rotated else np.eye(3)
    d = rng.uniform(20, 80, 3)
    return o, R, d


def _length(P):
    return float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum())


def _scipy_best(P, free, hs, rng, starts=6):
    """Independent optimum: SLSQP over the free corners from several starting points."""
    idx = np.flatnonzero(free)

    def unpack(z):
        Q = P.copy()
        Q[idx] = z.reshape(-1, 3)
        return Q

    cons = [{"type": "ineq", "fun": (lambda z, k=k, j=j: hs[k][1] - hs[k][0] @ z.reshape(-1, 3)[j])}
            for j, k in enumerate(idx)]
    best = np.inf
    for s in range(starts):
        z0 = (P[idx] + (rng.normal(0, 5, (len(idx), 3)) if s else 0)).ravel()
        res = minimize(lambda z: _length(unpack(z)), z0, constraints=cons, method="SLSQP",
                       options={"ftol": 1e-12, "maxiter": 500})
        Q = unpack(res.x)
        if all(np.max(hs[k][0] @ Q[k] - hs[k][1]) <= 1e-6 for k in idx):
            best = min(best, _length(Q))
    return best


def _feasible_point(o, R, d, inset):
    return o + R @ (d / 2)


@pytest.mark.parametrize("seed", range(10))
def test_one_free_corner_matches_scipy(seed):
    rng = np.random.default_rng(seed)
    o, R, d = _box(rng, rotated=seed % 2 == 0)
    A, b = box_halfspaces(o, R, d, inset=0.5)
    P = np.array([o + rng.uniform(-150, 150, 3), _feasible_point(o, R, d, 0.5),
                  o + rng.uniform(-150, 150, 3)])
    free = np.array([False, True, False])
    hs = [None, (A, b), None]
    res = shortest_polyline(P, free, hs)
    assert res.refined, res.status
    assert res.length <= _length(P) + 1e-9
    assert np.max(A @ res.points[1] - b) <= 1e-6
    assert np.allclose(res.points[[0, 2]], P[[0, 2]])
    assert res.length == pytest.approx(_scipy_best(P, free, hs, rng), abs=1e-4)


@pytest.mark.parametrize("seed", range(6))
def test_chain_of_intersections_matches_scipy(seed):
    """Two free corners, each in the intersection of two overlapping boxes."""
    rng = np.random.default_rng(100 + seed)
    boxes = []
    o, R, d = _box(rng)
    boxes.append((o, R, d))
    for _ in range(2):
        c = boxes[-1][0] + boxes[-1][1] @ (boxes[-1][2] * rng.uniform(0.4, 0.9, 3))
        R2 = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
        d2 = rng.uniform(30, 80, 3)
        boxes.append((c - R2 @ (d2 / 2), R2, d2))
    hs_boxes = [box_halfspaces(*bx, inset=0.1) for bx in boxes]
    # Representative points in each intersection: alternate projections.
    reps = []
    for a, bb in ((0, 1), (1, 2)):
        x = (boxes[a][0] + boxes[bb][0]) / 2
        for _ in range(2000):
            for (oo, RR, dd) in (boxes[a], boxes[bb]):
                x = oo + RR @ np.clip(RR.T @ (x - oo), 0.1, dd - 0.1)
        reps.append(x)
    start = boxes[0][0] + boxes[0][1] @ (boxes[0][2] * 0.1)
    goal = boxes[2][0] + boxes[2][1] @ (boxes[2][2] * 0.9)
    P = np.array([start, reps[0], reps[1], goal])
    free = np.array([False, True, True, False])
    hs = [None,
          (np.vstack([hs_boxes[0][0], hs_boxes[1][0]]), np.r_[hs_boxes[0][1], hs_boxes[1][1]]),
          (np.vstack([hs_boxes[1][0], hs_boxes[2][0]]), np.r_[hs_boxes[1][1], hs_boxes[2][1]]),
          None]
    if any(np.max(hs[k][0] @ P[k] - hs[k][1]) > 1e-6 for k in (1, 2)):
        pytest.skip("random boxes do not overlap enough")
    res = shortest_polyline(P, free, hs)
    assert res.length <= _length(P) + 1e-9  # never longer than the representative points
    if res.refined:
        for k in (1, 2):
            assert np.max(hs[k][0] @ res.points[k] - hs[k][1]) <= 1e-6
    assert res.length == pytest.approx(_scipy_best(P, free, hs, rng), abs=1e-3)


def test_straight_line_through_box_is_found():
    A, b = box_halfspaces([0, 0, 0], np.eye(3), [10, 10, 10], 0.01)
    P = np.array([[-5, 5, 5], [9, 9, 9], [20, 5, 5]], float)
    res = shortest_polyline(P, [False, True, False], [None, (A, b), None])
    assert res.refined and res.length == pytest.approx(25.0, abs=1e-5)


def test_no_free_corner_and_infeasible_fallback():
    P = np.array([[0, 0, 0], [1, 0, 0]], float)
    res = shortest_polyline(P, [False, False], [None, None])
    assert not res.refined and res.status == "no free corner" and res.length == 1.0
    # Contradictory half-spaces (x <= 0 and x >= 1): the solver fails, the start comes back.
    A = np.array([[1.0, 0, 0], [-1.0, 0, 0]])
    b = np.array([0.0, -1.0])
    P = np.array([[0, 0, 0], [0.5, 0, 0], [1, 0, 0]], float)
    res = shortest_polyline(P, [False, True, False], [None, (A, b), None])
    assert not res.refined and res.status.startswith("fallback")
    assert np.array_equal(res.points, P)


def test_shape_check():
    with pytest.raises(ValueError):
        shortest_polyline(np.zeros((3, 3)), [True, False], [None] * 3)


@pytest.mark.parametrize("corner", [(8, 5, 0), (12, 5, 0), (8, 5, -1), (12, 10, 1)])
def test_regression_pull_back_with_starting_points_on_the_faces(corner):
    """Regression (issue 17): the starting corners lie on the region's faces (as the router's
    alternating projections leave them). The solver's optimum broke a half-space by solver noise
    and the old pull-back moved the corner all the way back to its start (22.434 mm instead of
    the optimum 2 * sqrt(10^2 + 5^2) = 22.3607 mm). Region: x in [8, 12], y in [5, 10], z in [-1, 1]."""
    A, b = box_halfspaces(np.array([8.0, 5.0, -1.0]), np.eye(3), np.array([4.0, 5.0, 2.0]))
    P = np.array([[0.0, 0.0, 0.0], corner, [20.0, 0.0, 0.0]])
    assert np.max(A @ P[1] - b) == pytest.approx(0.0, abs=1e-12)  # on a face, not inside
    res = shortest_polyline(P, np.array([False, True, False]), [None, (A, b), None])
    assert res.refined, res.status
    assert np.max(A @ res.points[1] - b) <= 0.0  # inside the true region, no tolerance
    assert res.length == pytest.approx(2 * np.hypot(10.0, 5.0), abs=1e-5)


@pytest.mark.parametrize("seed", range(4))
def test_pull_back_rotated_face_starts_match_scipy(seed):
    """Starting corners at vertices of a rotated box (on three faces): the optimum is the
    independent SLSQP optimum, and the solved corner is inside the true half-spaces."""
    rng = np.random.default_rng(200 + seed)
    o, R, d = _box(rng)
    A, b = box_halfspaces(o, R, d)
    vertex = o + R @ (d * rng.integers(0, 2, 3))
    P = np.array([o + rng.uniform(-150, 150, 3), vertex, o + rng.uniform(-150, 150, 3)])
    free = np.array([False, True, False])
    res = shortest_polyline(P, free, [None, (A, b), None])
    assert np.max(A @ res.points[1] - b) <= 0.0
    assert res.length == pytest.approx(_scipy_best(P, free, [None, (A, b), None], rng), abs=1e-4)


def _chain(rng, n_free):
    """A chain start -> n_free corners, each in the intersection of two overlapping rotated
    boxes around a random walk, -> goal; the boxes' centres are feasible starting points."""
    c = np.cumsum(rng.normal(0, 40, (n_free + 2, 3)), axis=0)
    P, hs = [c[0]], [None]
    for k in range(1, n_free + 1):
        rows = []
        for _ in range(2):
            R = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
            d = rng.uniform(20, 60, 3)
            rows.append(box_halfspaces(c[k] - R @ (d / 2), R, d, 0.01))
        P.append(c[k])
        hs.append((np.vstack([r[0] for r in rows]), np.concatenate([r[1] for r in rows])))
    P.append(c[-1])
    hs.append(None)
    return np.array(P), np.r_[False, np.ones(n_free, bool), False], hs


@pytest.mark.parametrize("seed", range(8))
def test_stacked_halfspaces_and_infeasible_starts_give_the_same_optimum(seed):
    """The router's stacked form (nf, h, 3) equals the per-corner list; with
    ``start_feasible=False`` a start outside the regions (the repair's) still gives that
    optimum, and a corner with fewer rows is padded harmlessly."""
    rng = np.random.default_rng([5, seed])
    P, free, hs = _chain(rng, 2 + seed % 5)
    ref = shortest_polyline(P, free, hs)
    assert ref.refined, ref.status
    fk = np.flatnonzero(free)
    stacked = (np.stack([hs[k][0] for k in fk]), np.stack([hs[k][1] for k in fk]))
    assert abs(shortest_polyline(P, free, stacked).length - ref.length) <= 1e-9 * ref.length
    far = P.copy()
    far[fk] += 500.0  # far outside every region
    out = shortest_polyline(far, free, hs, start_feasible=False)
    assert out.refined, out.status
    assert abs(out.length - ref.length) <= 1e-6 * ref.length
    short = list(hs)
    short[fk[0]] = (hs[fk[0]][0][:6], hs[fk[0]][1][:6])  # one box only: a larger region
    # (within the solvers' relative tolerance: the larger region may not change the optimum)
    assert shortest_polyline(P, free, short).length <= ref.length * (1.0 + 1e-10)
    with pytest.raises(ValueError):
        shortest_polyline(P, free, (stacked[0][:-1], stacked[1][:-1]))


@pytest.mark.parametrize("seed", range(12))
def test_router_fast_path_gives_the_general_paths_results(seed):
    """``shortest_polyline`` with the router's arrays takes ``_compiled_fast``; the general
    path (the same half-spaces as a per-corner list) gives exactly the same result: points,
    length, refined and status — a solved start, a start already optimal (refused as longer
    by a hair or kept), and an infeasible start with and without ``start_feasible``."""
    from planner.routing import chain_socp, crossing

    if not chain_socp.kernel_available():
        pytest.skip("numba is not installed: no compiled solver, no fast path")
    rng = np.random.default_rng([17, seed])
    P, free, hs = _chain(rng, 1 + seed % 6)
    fk = np.flatnonzero(free)
    stacked = (np.stack([hs[k][0] for k in fk]), np.stack([hs[k][1] for k in fk]))
    opt = shortest_polyline(P, free, hs).points
    far = P.copy()
    far[fk] += 300.0
    # The regions moved 300 mm away: the (infeasible) start P is shorter than their optimum.
    t = np.full(3, 300.0)
    moved = (stacked[0], stacked[1] + stacked[0] @ t)
    moved_hs = [None if h is None else (h[0], h[1] + h[0] @ t) for h in hs]
    statuses = set()
    for start, feasible, st, per in ((P, True, stacked, hs), (opt, True, stacked, hs),
                                     (far, False, stacked, hs), (far, True, stacked, hs),
                                     (P, True, moved, moved_hs)):
        start = np.ascontiguousarray(start)
        fast = crossing._compiled_fast(start, free, st, feasible)
        assert fast is not None  # the fast path answered (else this test would test nothing)
        assert fast[1] == _length(start)  # (the router's graph length, bit for bit)
        fast = fast[0]
        got = shortest_polyline(start, free, st, start_feasible=feasible)
        ref = shortest_polyline(start, free, list(per), start_feasible=feasible)
        for r in (fast, got):
            assert np.array_equal(r.points, ref.points)
            assert (r.length, r.refined, r.status) == (ref.length, ref.refined, ref.status)
        statuses.add(ref.status)
    assert "fallback: solver result not shorter (Solved)" in statuses
    # Arguments the fast path does not take go the general way (same answers).
    assert crossing._compiled_fast(P.astype(np.float32), free, stacked, True) is None
    assert crossing._compiled_fast(P, free, (stacked[0][:-1], stacked[1][:-1]), True) is None
    assert crossing._compiled_fast(P, np.zeros(len(P), bool), stacked, True) is None
