"""planner.routing.chain_socp: the compiled corner solver, against Clarabel (the same SOCP through
``shortest_polyline(..., solver="clarabel")``), numpy's dense solve of its Newton system, exact
straight-line optima and an independent local optimiser (scipy SLSQP) plus a grid."""
import numpy as np
import pytest
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation

from planner.routing import chain_socp
from planner.routing.crossing import TIGHTEN_MM, box_halfspaces, shortest_polyline

def _length(P):
    return float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum())


def _box_around(rng, p, lo=15.0, hi=90.0):
    """A random oriented box (o, R, d) that contains the point p well inside."""
    R = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
    d = rng.uniform(lo, hi, 3)
    u = d * rng.uniform(0.15, 0.85, 3)  # p's local coordinates
    return p - R @ u, R, d


def _random_chain(rng, n_corners, p_fixed=0.25, all_free_ok=True):
    """Corners along a random walk; the free ones each in the intersection of two random
    oriented boxes around their starting point (so that start is feasible); first and last
    fixed unless the draw says otherwise; fixed corners in the middle too."""
    P = np.cumsum(rng.normal(0.0, 40.0, (n_corners, 3)), axis=0)
    free = rng.uniform(size=n_corners) > p_fixed
    if not (all_free_ok and rng.uniform() < 0.1):
        free[0] = free[-1] = False
    if not free.any():
        free[n_corners // 2] = True
    hs = []
    for k in range(n_corners):
        if not free[k]:
            hs.append(None)
            continue
        (A1, b1), (A2, b2) = (box_halfspaces(*_box_around(rng, P[k]), inset=0.01) for _ in range(2))
        hs.append((np.vstack([A1, A2]), np.r_[b1, b2]))
    return P, free, hs


def _inside(res, free, hs):
    return all(np.max(hs[k][0] @ res.points[k] - hs[k][1]) <= 0.0 for k in np.flatnonzero(free))


def _close(a, b, nf):
    """Equal optima: 1e-9 relative plus what the TIGHTEN_MM inset of the faces can cost."""
    return abs(a - b) <= 1e-9 * max(a, b) + 4.0 * TIGHTEN_MM * nf


@pytest.mark.parametrize("seed", range(40))
def test_random_chains_match_clarabel(seed):
    rng = np.random.default_rng([17, seed])
    n = 3 + seed if seed < 38 else 42  # 1 to 40 free corners
    P, free, hs = _random_chain(rng, n)
    ref = shortest_polyline(P, free, hs, solver="clarabel")
    got = shortest_polyline(P, free, hs, solver="compiled")
    assert ref.refined, ref.status
    assert got.refined and got.status.startswith("Solved"), got.status
    assert _close(got.length, ref.length, int(free.sum())), (got.length, ref.length)
    assert _inside(got, free, hs)
    assert np.array_equal(got.points[~free], P[~free])  # fixed corners stay where they are
    # auto = compiled when numba is there: the same answer.
    auto = shortest_polyline(P, free, hs)
    assert auto.status == got.status and np.array_equal(auto.points, got.points)


@pytest.mark.parametrize("seed", range(12))
def test_infeasible_starts_give_the_optimum(seed):
    """The repair's call: starting corners outside their regions, ``start_feasible=False``; the
    solver never reads them (its own start), so the optimum is the same as from inside."""
    rng = np.random.default_rng([18, seed])
    P, free, hs = _random_chain(rng, 4 + 3 * seed)
    ref = shortest_polyline(P, free, hs, solver="clarabel")
    far = P.copy()
    far[free] += rng.normal(0.0, 300.0, (int(free.sum()), 3))
    got = shortest_polyline(far, free, hs, start_feasible=False, solver="compiled")
    assert got.refined, got.status
    assert _close(got.length, ref.length, int(free.sum()))
    assert _inside(got, free, hs)


@pytest.mark.parametrize("n_free", [1, 2, 5, 17, 40])
def test_straight_line_through_the_regions(n_free):
    """Degenerate: every region contains the straight line start -> goal, so the optimum (the
    distance) is exact and the corners can sit anywhere on the line (non-unique)."""
    rng = np.random.default_rng(n_free)
    a, b = rng.uniform(-300, 300, 3), rng.uniform(-300, 300, 3)
    ts = np.sort(rng.uniform(0.05, 0.95, n_free))
    line = a + ts[:, None] * (b - a)
    P = np.vstack([a, line + rng.normal(0, 2.0, line.shape), b])
    free = np.r_[False, np.ones(n_free, bool), False]
    hs = [None]
    for k in range(n_free):
        (A1, b1), (A2, b2) = (box_halfspaces(*_box_around(rng, line[k], 60, 120), inset=0.01)
                              for _ in range(2))
        A, bb = np.vstack([A1, A2]), np.r_[b1, b2]
        P[k + 1] = line[k]  # feasible start (the noisy point may be outside)
        hs.append((A, bb))
    hs.append(None)
    exact = float(np.linalg.norm(b - a))
    for solver in ("compiled", "clarabel"):
        res = shortest_polyline(P, free, hs, solver=solver)
        assert res.refined, res.status
        assert res.length == pytest.approx(exact, rel=1e-9, abs=4 * TIGHTEN_MM * n_free)
        assert _inside(res, free, hs)


@pytest.mark.parametrize("seed", range(8))
def test_corners_forced_onto_faces(seed):
    """Small regions well off the line start -> goal: the optimum pulls each corner onto a face,
    edge or vertex of its region (many active half-spaces, the hard end of interior point)."""
    rng = np.random.default_rng([19, seed])
    m = 1 + 3 * seed
    a, b = np.array([-400.0, 0, 0]), np.array([400.0, 0, 0])
    centres = np.linspace(a, b, m + 2)[1:-1] + rng.normal(0, 60.0, (m, 3))
    P = np.vstack([a, centres, b])
    free = np.r_[False, np.ones(m, bool), False]
    hs = [None] + [box_halfspaces(*_box_around(rng, c, 5.0, 20.0), inset=0.0) for c in centres] + [None]
    ref = shortest_polyline(P, free, hs, solver="clarabel")
    got = shortest_polyline(P, free, hs, solver="compiled")
    assert got.refined and ref.refined
    assert _close(got.length, ref.length, m)
    assert _inside(got, free, hs)
    A = [hs[k][0] for k in range(1, m + 1)]
    active = [np.sum(A[j] @ got.points[j + 1] - hs[j + 1][1] > -1e-3) for j in range(m)]
    assert max(active) >= 1  # some corner does sit on its boundary


@pytest.mark.parametrize("seed", range(6))
def test_one_free_corner_against_slsqp_and_a_grid(seed):
    """Independent of both interior-point codes: one free corner in one oriented box between two
    fixed points. SLSQP from several starts must not beat it, and neither may any point of a
    fine grid over the box (both only give upper bounds on the optimum; the solver's value
    must be below them and within the TIGHTEN_MM inset of SLSQP's)."""
    rng = np.random.default_rng([20, seed])
    o, R, d = _box_around(rng, np.zeros(3), 20, 60)
    A, bb = box_halfspaces(o, R, d)
    p0, p2 = rng.uniform(-150, 150, 3), rng.uniform(-150, 150, 3)
    P = np.array([p0, o + R @ (d / 2), p2])
    res = shortest_polyline(P, [False, True, False], [None, (A, bb), None], solver="compiled")
    assert res.refined

    def f(u):  # u: the corner's box coordinates
        x = o + R @ u
        return np.linalg.norm(x - p0) + np.linalg.norm(p2 - x)

    best = np.inf
    for s in range(5):
        u0 = d * rng.uniform(0, 1, 3) if s else d / 2
        r = minimize(f, u0, bounds=[(0, di) for di in d], method="SLSQP",
                     options={"ftol": 1e-14, "maxiter": 500})
        best = min(best, float(r.fun))
    g = [np.linspace(0, di, 61) for di in d]
    U = np.stack(np.meshgrid(*g, indexing="ij"), axis=-1).reshape(-1, 3)
    X = o + U @ R.T
    grid = float((np.linalg.norm(X - p0, axis=1) + np.linalg.norm(p2 - X, axis=1)).min())
    assert res.length <= best + 1e-9 + 4 * TIGHTEN_MM
    assert res.length <= grid + 1e-9 + 4 * TIGHTEN_MM
    assert res.length == pytest.approx(best, abs=4 * TIGHTEN_MM + 1e-7)  # (the inset faces)


def _dense(A, off, m, h, nt):
    G = np.zeros((m * h + 4 * nt, 3 * m + nt))
    for j in range(m):
        G[j * h:(j + 1) * h, 3 * j:3 * j + 3] = A[j]
    for k in range(nt):
        u, r = k + off, m * h + 4 * k
        G[r, 3 * m + k] = -1
        if u + 1 < m:
            G[r + 1:r + 4, 3 * (u + 1):3 * (u + 1) + 3] = -np.eye(3)
        if u >= 0:
            G[r + 1:r + 4, 3 * u:3 * u + 3] = np.eye(3)
    return G


@pytest.mark.parametrize("ends", [(True, True), (True, False), (False, True), (False, False)])
def test_block_tridiagonal_newton_solve_matches_dense(ends):
    """The scaled Newton system [0 G~^T; G~ -I] with G~ = W^-1 G, solved by the block Thomas
    factorisation, against numpy's dense solve (random Nesterov-Todd scalings)."""
    chain_socp.warm()
    F = chain_socp._PARTS
    rng = np.random.default_rng(sum(ends))
    m, h = 6, 12
    has_l, has_r = ends
    off = -1 if has_l else 0
    nt = m - 1 + has_l + has_r
    A = rng.normal(size=(m, h, 3))
    wlin = rng.uniform(0.1, 3.0, (m, h))
    w1 = rng.normal(0, 3.0, (nt, 3))
    wbar = np.c_[np.sqrt(1 + (w1 ** 2).sum(1)), w1]
    eta = rng.uniform(0.3, 3.0, nt)
    G = _dense(A, off, m, h, nt)
    Winv = np.zeros((m * h + 4 * nt,) * 2)
    Winv[:m * h, :m * h] = np.diag(1.0 / wlin.ravel())
    J = np.diag([1.0, -1, -1, -1])
    for k in range(nt):
        w = wbar[k]
        Wb = np.block([[w[:1, None], w[None, 1:]], [w[1:, None], np.eye(3) + np.outer(w[1:], w[1:]) / (1 + w[0])]])
        Winv[m * h + 4 * k:m * h + 4 * k + 4, m * h + 4 * k:m * h + 4 * k + 4] = J @ Wb @ J / eta[k]
    Gs = Winv @ G
    D, B, L, C = (np.empty((m, 3, 3)) for _ in range(4))
    assert F["factor"](A, 1.0 / wlin ** 2, wbar, eta, off, D, B, L, C, np.empty(6))
    bx, bz = rng.normal(size=3 * m + nt), rng.normal(size=m * h + 4 * nt)
    K = np.block([[np.zeros((3 * m + nt,) * 2), Gs.T], [Gs, -np.eye(m * h + 4 * nt)]])
    want = np.linalg.solve(K, np.r_[bx, bz])
    dx, dt, dzl, dzc = np.empty((m, 3)), np.empty(nt), np.empty((m, h)), np.empty((nt, 4))
    F["kkt"](A, 1.0 / wlin, wbar, eta, L, C, off, bx[:3 * m].reshape(m, 3).copy(), bx[3 * m:].copy(),
             bz[:m * h].reshape(m, h).copy(), bz[m * h:].reshape(nt, 4).copy(), dx, dt, dzl, dzc,
             np.empty((m, h)), np.empty((nt, 4)), np.empty(nt), np.empty(6))
    got = np.r_[dx.ravel(), dt, dzl.ravel(), dzc.ravel()]
    assert np.abs(got - want).max() <= 1e-9 * (1 + np.abs(want).max())


def test_iterations_and_status_codes():
    """The kernel reports its iterations (a handful to a few dozen, not the hundreds of a primal
    barrier), a cap it cannot meet, and infeasible regions as failures."""
    rng = np.random.default_rng(5)
    P, free, hs = _random_chain(rng, 12, all_free_ok=False)
    fk = np.flatnonzero(free)
    HA = np.stack([hs[k][0] for k in fk])
    Hb = np.stack([hs[k][1] for k in fk])
    X, status, info = chain_socp.solve_chain(P, free, HA, Hb, 1e-10)
    assert status == chain_socp.SOLVED and 5 <= info[1] <= 40, info
    assert info[3] == len(np.flatnonzero(np.diff(np.r_[0, free.astype(int)]) == 1))  # runs
    _, status, info = chain_socp.solve_chain(P, free, HA, Hb, 1e-10, max_iter=2)
    assert status == chain_socp.MAX_ITER_REACHED and info[1] == 2
    # x <= 0 and x >= 1: no point; the kernel must not claim a solution.
    A = np.array([[[1.0, 0, 0], [-1.0, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]]])
    b = np.array([[0.0, -1.0, 1, 1, 1, 1]])
    Pq = np.array([[0.0, 0, 0], [0.5, 0, 0], [1, 0, 0]])
    _, status, _ = chain_socp.solve_chain(Pq, np.array([False, True, False]), A, b, 1e-10)
    assert status != chain_socp.SOLVED


def test_kernel_failure_falls_back_to_clarabel(monkeypatch):
    rng = np.random.default_rng(6)
    P, free, hs = _random_chain(rng, 8, all_free_ok=False)
    ref = shortest_polyline(P, free, hs, solver="clarabel")

    def gives_up(P0, free, HA, Hb, tol, tighten, max_iter=chain_socp.MAX_ITER):
        return np.zeros((len(P0), 3)), chain_socp.MAX_ITER_REACHED, 0.0, 0.0, -np.inf, -1

    monkeypatch.setattr(chain_socp, "solve_polyline", gives_up)
    res = shortest_polyline(P, free, hs)
    assert res.refined and "Clarabel used" in res.status and "max iterations" in res.status
    assert res.length == ref.length
    forced = shortest_polyline(P, free, hs, solver="compiled")
    assert not forced.refined and forced.status.startswith("fallback: compiled solver")
    with pytest.raises(ValueError):
        shortest_polyline(P, free, hs, solver="cvxopt")


def test_warm_and_loaded():
    assert chain_socp.warm() and chain_socp.loaded()


def test_solve_polyline_matches_numpy_around_solve_chain():
    """The one-call path (centring, solve, corners put back, lengths, violation of the
    untightened half-spaces) against the same steps done in numpy around ``solve_chain``."""
    rng = np.random.default_rng(11)
    for trial in range(4):
        P, free, hs = _random_chain(rng, 9, all_free_ok=trial % 2 == 0)
        fk = np.flatnonzero(free)
        HA = np.stack([hs[k][0] for k in fk])
        Hb = np.stack([hs[k][1] for k in fk])
        out, status, l0, l1, worst, kw = chain_socp.solve_polyline(P, free, HA, Hb, 1e-10, 1e-6)
        shift = P.mean(axis=0)
        X, st2, _ = chain_socp.solve_chain(P - shift, free, HA, Hb, 1e-10, shift=shift, tighten=1e-6)
        assert status == st2 == chain_socp.SOLVED
        want = P.copy()
        want[free] = X + shift
        assert np.abs(out - want).max() <= 1e-12 * (1 + np.abs(P).max())
        assert np.array_equal(out[~free], P[~free])
        seg = lambda Q: np.linalg.norm(np.diff(Q, axis=0), axis=1).sum()  # noqa: E731
        assert abs(l0 - seg(P)) <= 1e-12 * seg(P) and abs(l1 - seg(want)) <= 1e-12 * seg(want)
        viol = np.einsum("fhc,fc->fh", HA, want[fk]) - Hb
        assert abs(worst - viol.max()) <= 1e-9 and kw == fk[np.argmax(viol.max(axis=1))]
        assert worst < 0.0  # the tightened solve keeps every corner strictly inside


def test_start_length_is_numpys_graph_length_up_to_129_corners():
    """The router takes a path's graph length from the kernel's start length
    (``crossing.shortest_polyline_and_start``) up to 129 corners: it must be the float
    ``np.linalg.norm(np.diff(P, axis=0), axis=1).sum()`` gives (numpy's pairwise sum: 8
    partial sums up to 128 terms), bit for bit, at every length and scale."""
    if not chain_socp.kernel_available():
        pytest.skip("numba is not installed")
    from planner.routing.crossing import shortest_polyline_and_start

    rng = np.random.default_rng(129)
    A = np.vstack([np.eye(3), -np.eye(3)])[None].copy()
    for n in list(range(2, 130)) * 6:
        P = np.ascontiguousarray(rng.normal(0.0, rng.uniform(1.0, 500.0), (n, 3))
                                 * rng.uniform(0.01, 10.0))
        free = np.zeros(n, dtype=bool)
        free[n // 2] = True
        b = np.abs(P[n // 2]).max() * 10.0 + np.ones((1, 6))  # a box well around the corner
        res, start_len = shortest_polyline_and_start(P, free, (A, b))
        assert start_len is not None, res.status
        assert start_len == _length(P), n
        assert res.length <= start_len
