"""The compiled candidate tests of the local repair (``planner.routing.repair_kernel``) against
their numpy references in ``router`` (and scipy's ``nnls``): the same values within 1e-12
relative on random cases and on every call the repair makes on recorded problems (the peer
benchmark's axis-aligned sets and random oriented sets), and the same routes with the kernels
switched off."""
import numpy as np
import pytest
from scipy.optimize import nnls

from benchmarks import peer_problems as pp
from benchmarks.routes import _queries
from planner.model.random_sets import random_workspace_set
from planner.routing import repair_kernel as rk
from planner.routing import router as routing
from planner.routing.route import NoRoute

if not rk.warm():  # numba is a dependency: its absence is a broken install, not a skip
    raise RuntimeError("numba is not importable: the repair kernels cannot be tested")


def _close(a, b, rel=1e-12):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape
    assert np.all(np.abs(a - b) <= rel * np.maximum(1.0, np.abs(b))), np.max(np.abs(a - b))


def _dual_matrix(rng, nN, nM):
    """A matrix and right-hand side shaped like the dual test's (``router._split_gain``): unit
    normals, some repeated (two boxes sharing a face direction), weighted stationarity rows."""
    normals = rng.normal(size=(nN + nM, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    if nN and nM and rng.random() < 0.5:
        normals[nN] = normals[0]  # one normal in both N and M
    if nN > 1 and rng.random() < 0.5:
        normals[1] = normals[0]  # a repeated column
    K = np.zeros((6, nN + nM))
    K[:3, :nN] = 1e3 * normals[:nN].T
    K[:3, nN:] = 1e3 * normals[nN:].T
    K[3:, nN:] = normals[nN:].T
    l1, l2 = rng.normal(size=3), rng.normal(size=3)
    l1, l2 = l1 / np.linalg.norm(l1), l2 / np.linalg.norm(l2)
    return K, np.concatenate((-1e3 * (l1 + l2), -l2))


@pytest.mark.parametrize("seed", range(4))
def test_nnls_residual_is_scipys(seed):
    rng = np.random.default_rng(seed)
    for _ in range(400):
        n = int(rng.integers(1, 12))
        A = rng.normal(size=(6, n)) * rng.choice([1e-3, 1.0, 1e3])
        if n > 1 and rng.random() < 0.3:
            A[:, -1] = A[:, 0]
        b = rng.normal(size=6)
        _close(rk.nnls_rnorm(A, b), nnls(A, b)[1])
        K, rhs = _dual_matrix(rng, int(rng.integers(0, 7)), int(rng.integers(1, 7)))
        _close(rk.nnls_rnorm(K, rhs), nnls(K, rhs)[1])


def test_nnls_solves_the_textbook_cases():
    """scipy's documented examples, and a case whose unconstrained optimum is feasible."""
    A = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    assert rk.nnls_rnorm(A, np.array([2.0, 1.0, 1.0])) == pytest.approx(0.7071067811865475, rel=1e-14)
    assert rk.nnls_rnorm(A, np.array([-1.0, -1.0, -1.0])) == pytest.approx(3 ** 0.5, rel=1e-14)
    assert rk.nnls_rnorm(np.eye(3), np.array([1.0, 2.0, 3.0])) == pytest.approx(0.0, abs=1e-15)


def _reference_gains(P, ks, ia, ib, ptr, cand, HA, Hb):
    out = np.empty(len(cand))
    bend = _reference_bends(P, ks)
    for j, k in enumerate(ks):
        for t in range(ptr[j], ptr[j + 1]):
            i = cand[t]
            if not bend[j] or (HA[i] @ P[k] - Hb[i]).max() > 1e-9:
                out[t] = -1.0
                continue
            A13, b13 = HA[[ia[j], i]].reshape(-1, 3), Hb[[ia[j], i]].reshape(-1)
            A23, b23 = HA[[i, ib[j]]].reshape(-1, 3), Hb[[i, ib[j]]].reshape(-1)
            out[t] = routing._split_gain(P[k], P[k - 1], P[k + 1], A13, b13, A23, b23)
    return out


def _reference_bends(P, ks):
    x, p0, p1 = P[ks], P[ks - 1], P[ks + 1]
    d0, d1 = np.linalg.norm(x - p0, axis=1), np.linalg.norm(p1 - x, axis=1)
    return (np.minimum(d0, d1) >= routing._MERGE_MM) & \
        (d0 + d1 - np.linalg.norm(p1 - p0, axis=1) > routing._KINK_MM)


def _reference_bounds(p, r, regions, mid, toward, rg):
    F = np.concatenate([np.swapaxes(rg.wset.rotations[mid], 1, 2)[:, None],
                        routing._frames_along(r - p, toward - p)[:, None]], axis=1)
    return routing._window_bound(rg, p, r, regions, F)


def _recorded_problems():
    """(wset, start, goal, options) of the peer problems at 16, 64 and 256 boxes (k = 3 and
    1) and of random oriented sets (k = 3)."""
    out = []
    for n in (16, 64, 256):
        for s in range(5):
            p = pp.make_problem(n, s)
            for k in (3, 1):
                out.append((p.wset, p.pose(p.start), p.pose(p.goal),
                            routing.RouteOptions(k=k, max_workspaces=None, orientation="keep")))
    for seed in range(6):
        rng = np.random.default_rng(seed)
        wset = random_workspace_set(rng, 30)
        queries, _ = _queries(wset, rng, 6)
        for s, g in queries:
            out.append((wset, s, g, routing.RouteOptions(k=3, max_workspaces=None)))
    return out


def _routes(problems):
    res = []
    for wset, s, g, opts in problems:
        try:
            r = routing.plan_route(wset, s, g, opts)
        except NoRoute:
            res.append(None)
            continue
        res.append((r.moves, r.length_mm, r.path_nodes))
    return res


class _Nodes:
    """The graph's node names as ``_crossing_name`` reads them (``G.nodes``)."""

    def __init__(self, rg):
        self.nodes = frozenset(rg.A.names)


def test_every_recorded_call_matches_the_reference(monkeypatch):
    """Every kernel call the repair makes on the recorded problems, re-done in numpy: the same
    bends, holding boxes and dual-test residuals and the same insertions chosen, the same
    window candidates (with and without vetoes) passing the same bounds."""
    calls = {"gains": 0, "dual": 0, "inserted": 0, "windows": 0, "kept": 0}
    gains = rk.insertion_gains
    windows = routing._window_candidates_compiled
    insertions, chains = routing._insertions, []

    def check_insertions(rg, G, path, segs, P, free, vetoed):
        out = insertions(rg, G, path, segs, P, free, vetoed)
        assert out == routing._insertions_numpy(rg, G, path, segs, P, free, vetoed)
        calls["inserted"] += len(out)
        return out

    def check_gains(P, ks, ia, ib, ptr, cand, HA, Hb, **kw):
        out = gains(P, ks, ia, ib, ptr, cand, HA, Hb, **kw)
        ref = _reference_gains(P, ks, ia, ib, ptr, cand, HA, Hb)
        assert np.array_equal(out < 0, ref < 0)
        _close(out, ref)
        calls["gains"] += 1
        calls["dual"] += int((ref >= 0).sum())
        return out

    def check_windows(rg, chain, vetoed):
        out = windows(rg, chain, vetoed)
        ref = routing._window_candidates_numpy(rg, _Nodes(rg), chain, vetoed)
        assert [c[:4] for c in out] == [c[:4] for c in ref]
        _close([c[4] for c in out], [c[4] for c in ref])
        calls["windows"] += 1
        calls["kept"] += len(out)
        chains.append((rg, chain))
        return out

    monkeypatch.setattr(routing, "_window_candidates_compiled", check_windows)
    monkeypatch.setattr(rk, "insertion_gains", check_gains)
    monkeypatch.setattr(routing, "_insertions", check_insertions)
    _routes(_recorded_problems())
    assert calls["gains"] > 40 and calls["dual"] > 40 and calls["inserted"] > 10
    # (few windows pass: the dual bound proves most cannot gain)
    assert calls["windows"] > 20 and calls["kept"] > 5
    # The same chains with vetoes (the queries above had none): every other candidate's
    # first or second move vetoed.
    vetoed_some = 0
    for rg, chain in list(chains):
        segs = chain[1]
        every = routing._window_candidates(rg, _Nodes(rg), chain, frozenset())
        hops = [[segs[c[0] - 1][2]] + c[2] + [segs[c[1] - 1][3]] for c in every]
        vetoed = frozenset((h[t % 2], h[t % 2 + 1]) for t, h in enumerate(hops) if t % 3)
        out = check_windows(rg, chain, vetoed)
        vetoed_some += len(out) < len(windows(rg, chain, frozenset()))
    assert vetoed_some > 2  # (few chains keep a window past the dual bound: 3 here)


def test_insertions_with_vetoes_match_the_reference(monkeypatch):
    """``_insertions``' check of a candidate against the graph's detour table (its crossing
    points, the names on the path, the vetoes) gives ``_via``'s answers: in every repair round
    of the recorded problems, with each chosen detour's first, middle or last edge vetoed in
    turn, the same insertions as the numpy reference (which asks ``_via``)."""
    insertions, changed = routing._insertions, [0]

    def check(rg, G, path, segs, P, free, vetoed):
        out = insertions(rg, G, path, segs, P, free, vetoed)
        for t in range(3):
            vet = set(vetoed)
            for k, c, n_ac, n_cb in out:
                hops = (segs[k - 1][2], n_ac, n_cb, segs[k][3])
                vet.add((hops[t], hops[t + 1]))
            vet = frozenset(vet)
            got = insertions(rg, G, path, segs, P, free, vet)
            assert got == routing._insertions_numpy(rg, G, path, segs, P, free, vet)
            changed[0] += got != out
        return out

    monkeypatch.setattr(routing, "_insertions", check)
    _routes(_recorded_problems()[:20])
    assert changed[0] > 5  # (the vetoes did change the answer: the branch was exercised)


def test_unconverged_dual_tests_fall_back_to_scipy(monkeypatch):
    """A NaN from the kernel (its least squares did not converge) is re-done by scipy's
    ``nnls``: with every holding box's residual NaN, the same insertions as in numpy."""
    gains, seen = rk.insertion_gains, []

    def unconverged(*a, **kw):
        out = gains(*a, **kw)
        out[out >= 0] = np.nan
        return out

    insertions = routing._insertions

    def check(rg, G, path, segs, P, free, vetoed):
        out = insertions(rg, G, path, segs, P, free, vetoed)
        assert out == routing._insertions_numpy(rg, G, path, segs, P, free, vetoed)
        seen.append(len(out))
        return out

    monkeypatch.setattr(rk, "insertion_gains", unconverged)
    monkeypatch.setattr(routing, "_insertions", check)
    _routes(_recorded_problems()[:20])
    assert sum(seen) > 3


@pytest.mark.parametrize("seed", range(3))
def test_window_bounds_random_frames(seed):
    """Random windows on a random oriented set, with the frame along the window degenerate
    (p = r, toward on the line p -> r) in a third of the cases each."""
    rng = np.random.default_rng(seed)
    wset = random_workspace_set(rng, 20)
    rg = routing.route_graph(wset, routing.RouteOptions(max_workspaces=None))
    q = 300
    p = rng.uniform(-500, 500, size=(q, 3))
    r = p + rng.normal(size=(q, 3)) * 200
    toward = p + rng.normal(size=(q, 3)) * 100
    r[::3] = p[::3]
    toward[1::3] = p[1::3] + 0.5 * (r[1::3] - p[1::3])
    m = len(wset.numbers)
    regions = rng.integers(0, m, size=(q, 2, 2))
    mid = rng.integers(0, m, size=q)
    _close(rk.window_bounds(p, r, regions, mid, toward, wset),
           _reference_bounds(p, r, regions, mid, toward, rg))


@pytest.mark.parametrize("oriented", [False, True])
def test_pair_regions_are_numpys(monkeypatch, oriented):
    """``router._pair_regions`` compiled and in numpy: the same arrays, bit for bit (copies
    and minima), with 6 rows when every pair shares its axes (the peer sets), else 12."""
    rng = np.random.default_rng(3)
    wset = random_workspace_set(rng, 20) if oriented else pp.make_problem(64, 1).wset
    rg = routing.route_graph(wset, routing.RouteOptions(max_workspaces=None))
    m = len(wset.numbers)
    cases = [rng.integers(0, m, size=(q, 2)) for q in (0, 1, 5, 40)]
    cases += [np.repeat(rng.integers(0, m, size=(7, 1)), 2, axis=1)]  # a box with itself
    got = [routing._pair_regions(rg, idx) for idx in cases]
    monkeypatch.setattr(rk, "_KERNEL", None)
    monkeypatch.setattr(rk, "_FAILED", True)
    for idx, (A, b) in zip(cases, got):
        rA, rb = routing._pair_regions(rg, idx)
        assert A.shape == rA.shape and b.shape == rb.shape
        assert np.array_equal(A, rA) and np.array_equal(b, rb)
    assert got[-1][0].shape[1] == 6
    assert got[3][0].shape[1] == (12 if oriented else 6)


def test_routes_are_the_same_without_the_kernels(monkeypatch):
    """The whole query with the kernels and with the numpy / scipy reference: the same moves."""
    problems = _recorded_problems()
    with_kernels = _routes(problems)
    monkeypatch.setattr(rk, "_KERNEL", None)
    monkeypatch.setattr(rk, "_FAILED", True)
    assert rk.insertion_gains(np.zeros((3, 3)), *([np.zeros(0, np.int64)] * 5), None, None,
                              kink=1e-6, merge=1e-4) is None
    assert _routes(problems) == with_kernels
    assert sum(r is not None for r in with_kernels) > 20
