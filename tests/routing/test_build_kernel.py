"""The compiled build (planner.routing.build_kernel, planner.model.pairs_kernel) against the
numpy build it replaces (router._nudge_many, _intersection_points, _in_shrunk_pairs,
_memberships; geometry.aabb_overlap_pairs + boxes_intersect): the same intersecting pairs and
the same graph — node names, kinds, positions bit for bit, memberships, edges, transfers — on
random oriented sets (rotated, axis-aligned with touching faces, dense), the peer problems and
the example cells."""
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

from benchmarks import peer_problems as pp
from planner.model import pairs_kernel
from planner.model.random_sets import random_workspace_set
from planner.model.workspace import Workspace, WorkspaceSet
from planner.routing import build_kernel
from planner.routing import router as routing
from planner.rules.validation import load_cell

ROOT = Path(__file__).resolve().parents[2]
INSET = 0.01

RANDOM = [  # (seed, n, generator options)
    (1, 16, {}),
    (2, 120, {}),
    (3, 150, {"axis_aligned": True, "intersect_prob": 0.7}),
    (4, 60, {"intersect_prob": 1.0, "size_mm": (5.0, 250.0)}),
    (5, 80, {"rotated": False, "intersect_prob": 0.9, "spacing_mm": 120.0}),
    (6, 300, {"intersect_prob": 0.6, "spacing_mm": 200.0}),
    (7, 40, {"axis_aligned": True, "intersect_prob": 1.0, "spacing_mm": 60.0}),
]


@pytest.fixture(scope="module")
def kernels():
    """Both kernels loaded (numba is a dependency: failing to load them is a failure)."""
    assert pairs_kernel.warm() and build_kernel.warm()
    return pairs_kernel._KERNEL, build_kernel._KERNEL


def _fresh(w: WorkspaceSet) -> WorkspaceSet:
    return WorkspaceSet(w.workspaces, w.convention, w.source)


def _build(w: WorkspaceSet, kernels, compiled: bool, active=None) -> routing.RouteGraph:
    """The route graph of a fresh copy of w, by the kernels or by the numpy reference."""
    pairs_kernel._KERNEL, build_kernel._KERNEL = kernels if compiled else (None, None)
    try:
        assert build_kernel.worth_it(len(w)) == compiled
        w = _fresh(w)
        mask = np.ones(len(w), dtype=bool) if active is None else active
        return routing._build_route_graph(w, mask, INSET)
    finally:
        pairs_kernel._KERNEL, build_kernel._KERNEL = kernels


def _assert_same(a: routing.RouteGraph, b: routing.RouteGraph) -> None:
    for x, y in zip(a.wset.intersecting_positions, b.wset.intersecting_positions):
        assert np.array_equal(x, y)
    A, B = a.A, b.A
    assert A.names == B.names and A.kinds == B.kinds
    assert A.pos.tobytes() == B.pos.tobytes(), float(np.abs(A.pos - B.pos).max())
    assert A.node_ws == B.node_ws
    for f in ("nw_ptr", "nw_slot", "nw_pos", "ws_keys", "ws_ptr", "ws_nodes", "leave", "arrive",
              "t_ptr", "t_dst"):
        x, y = getattr(A, f), getattr(B, f)
        assert x.dtype == y.dtype and np.array_equal(x, y), f
    assert A.transfer_ws == B.transfer_ws and A.index == B.index
    for x, y in zip(A.edges(), B.edges()):
        assert np.array_equal(x, y)
    assert a.transfers == b.transfers
    for f in ("data", "indices", "indptr"):
        x, y = getattr(a.reach, f), getattr(b.reach, f)
        assert x.dtype == y.dtype and np.array_equal(x, y), f
    for f in ("link_src", "link_dst", "link_exit", "link_entry", "link_r_src", "link_r_dst"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f


@pytest.mark.parametrize("seed,n,kw", RANDOM)
def test_same_graph_on_random_sets(kernels, seed, n, kw):
    w = random_workspace_set(np.random.default_rng(seed), n, **kw)
    ref = _build(w, kernels, False)
    assert len(ref.wset.intersecting_positions[0]) > 0 and len(ref.transfers) > 0
    assert (~ref.A.leave).any() and (~ref.A.arrive).any()  # sealed exits/entries pruned
    _assert_same(ref, _build(w, kernels, True))


@pytest.mark.parametrize("seed", [11, 12])
def test_same_graph_with_inactive_boxes(kernels, seed):
    w = random_workspace_set(np.random.default_rng(seed), 60, intersect_prob=0.8)
    active = np.random.default_rng(seed).random(len(w)) < 0.7
    _assert_same(_build(w, kernels, False, active), _build(w, kernels, True, active))


@pytest.mark.parametrize("n", [8, 16, 64, 256, 1000])
def test_same_graph_on_peer_problems(kernels, n):
    for seed in range(5):
        w = pp.make_problem(n, seed).wset
        _assert_same(_build(w, kernels, False), _build(w, kernels, True))


@pytest.mark.parametrize("name", ["intersecting_cell.toml", "ur5_cell.toml", "ur10_cell.toml",
                                  "panda_cell.toml", "ur5_cell_blocked.toml",
                                  "ur5_camera_above_transfer.toml"])
def test_same_graph_on_example_cells(kernels, name):
    w = load_cell(ROOT / "configs" / name).workspaces
    _assert_same(_build(w, kernels, False), _build(w, kernels, True))


def test_fallback_points_exercised(kernels):
    """The vertex-mean fallback (``_clipped``: BLAS's fused multiply-adds) is compared too:
    on rotated boxes, pairs whose centre segment misses the shrunk intersection."""
    w = random_workspace_set(np.random.default_rng(4), 60, intersect_prob=1.0,
                             size_mm=(5.0, 250.0))
    pa, pb = w.intersecting_positions
    o, R, d = w.origins, w.rotations, w.dims
    lo = np.minimum(INSET, d / 2)
    _, found = routing._centre_segment_points(o[pa], R[pa], lo[pa], (d - lo)[pa],
                                              o[pb], R[pb], lo[pb], (d - lo)[pb])
    assert (~found).sum() >= 3
    x_ref, ok_ref = routing._intersection_points(w, pa, pb, INSET)
    x, ok = build_kernel.crossing_points(o, R, d, pa, pb, INSET)
    assert np.array_equal(ok, ok_ref)
    assert x[ok].tobytes() == x_ref[ok].tobytes()


@pytest.mark.parametrize("numbering", ["in order", "shuffled"])
def test_pairs_touching_and_near_threshold(kernels, numbering):
    """Boxes that touch (faces, edges, corners; rotated copies) and are a hair apart: the
    kernel's undecided pairs go to boxes_intersect, so the pairs are the numpy path's (also
    when numbers and positions are in different orders: boxes_intersect is asked in the
    numpy path's order)."""
    rng = np.random.default_rng(3)
    num = np.arange(1, 61) if numbering == "in order" else rng.permutation(np.arange(1, 61))
    boxes = []
    for i in range(60):
        x, y, z = (rng.integers(0, 4, 3) * 100.0).tolist()
        gap = float(rng.choice([0.0, 0.0, 1e-12, 1e-7, -1e-12]))
        yaw = float(rng.choice([0.0, 90.0, 45.0, 1e-10, 30.0]))
        boxes.append(Workspace(int(num[i]), (x + gap, y, z, yaw, 0.0, 0.0), (100.0, 100.0, 100.0),
                               5.0))
    w = WorkspaceSet(tuple(boxes))
    ref, got = _fresh(w), _fresh(w)
    k = pairs_kernel._KERNEL
    pairs_kernel._KERNEL = None
    try:
        want = ref.intersecting_positions
    finally:
        pairs_kernel._KERNEL = k
    o, R, d = w.origins, w.rotations, w.dims
    _, _, verdict = pairs_kernel.set_pairs(o, R, d, w.numbers)
    assert (verdict == 2).sum() > 0  # the hand-over to numpy is exercised
    for x, y in zip(want, got.intersecting_positions):
        assert np.array_equal(x, y)


def test_routes_unchanged_on_peer_problems(kernels):
    """Routes from the compiled build are the numpy build's (same corners, same length)."""
    opts = routing.RouteOptions(k=3, max_workspaces=None, orientation="keep")
    for n in (16, 64):
        for seed in range(3):
            p = pp.make_problem(n, seed)
            out = []
            for compiled in (False, True):
                pairs_kernel._KERNEL, build_kernel._KERNEL = kernels if compiled else (None, None)
                try:
                    w = _fresh(p.wset)
                    route = routing.plan_route(w, p.pose(p.start), p.pose(p.goal), opts)
                finally:
                    pairs_kernel._KERNEL, build_kernel._KERNEL = kernels
                out.append((route.length_mm, [m.end for m in route.moves]))
            assert out[0][0] == out[1][0]
            assert all(np.array_equal(a, b) for a, b in zip(out[0][1], out[1][1]))


def test_small_sets_stay_numpy_in_a_fresh_process():
    """A one-off build of a 16-box set does not import numba (its start-up is the cost)."""
    code = ("import sys; from benchmarks import peer_problems as pp; "
            "from planner.routing import router as r; "
            "w = pp.make_problem(16, 0).wset; "
            "rg = r.route_graph(w, r.RouteOptions(max_workspaces=None)); "
            "assert len(rg.A.names) > 0; print('numba' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"


@pytest.mark.parametrize("m,k", [(1, 0), (2, 1), (16, 80), (300, 5000)])
def test_reach_csr_is_scipys_coo_conversion(kernels, m, k):
    rng = np.random.default_rng(m)
    src, dst = rng.integers(0, m, k), rng.integers(0, m, k)
    ref = sp.csr_matrix((np.ones(k, dtype=np.float64), (src, dst)), shape=(m, m))
    got = sp.csr_matrix(build_kernel.reach_csr(src, dst, m), shape=(m, m))
    for a in ("data", "indices", "indptr"):
        x, y = getattr(ref, a), getattr(got, a)
        assert x.dtype == y.dtype and np.array_equal(x, y), a


def test_same_graph_when_numbers_are_not_in_position_order(kernels):
    """Pairs are ordered by workspace numbers, not positions: a set listed in reverse order
    and renumbered at random still gets the numpy build's graph."""
    w = random_workspace_set(np.random.default_rng(21), 50, intersect_prob=0.8)
    perm = np.random.default_rng(22).permutation(np.arange(100, 150)).tolist()
    new = dict(zip(w.numbers, perm))
    boxes = tuple(replace(ws, number=new[ws.number],
                          entry_points=tuple(replace(p, ws_num=new[p.ws_num]) for p in ws.entry_points),
                          exit_points=tuple(replace(p, ws_num=new[p.ws_num]) for p in ws.exit_points))
                  for ws in reversed(w.workspaces))
    w2 = WorkspaceSet(boxes, w.convention)
    ref = _build(w2, kernels, False)
    assert len(ref.transfers) > 0 and len(ref.wset.intersecting_positions[0]) > 0
    _assert_same(ref, _build(w2, kernels, True))


@pytest.mark.parametrize("n", [1, 2, 3])
def test_same_graph_on_tiny_sets_and_none_active(kernels, n):
    w = random_workspace_set(np.random.default_rng(n), n)
    _assert_same(_build(w, kernels, False), _build(w, kernels, True))
    none = np.zeros(n, dtype=bool)
    a, b = _build(w, kernels, False, none), _build(w, kernels, True, none)
    assert a.A.n_nodes == 0
    _assert_same(a, b)


@pytest.mark.parametrize("n,kw", [(1500, {}), (2500, {"intersect_prob": 0.5})])
def test_same_pairs_both_candidate_paths(kernels, n, kw):
    """Below SWEEP_MAX the kernel's sweep gives the candidates, above it the k-d tree: the
    pairs are numpy's either way."""
    w = random_workspace_set(np.random.default_rng(n), n, **kw)
    pairs_kernel._KERNEL = None
    try:
        want = _fresh(w).intersecting_positions
    finally:
        pairs_kernel._KERNEL = kernels[0]
    assert (n <= pairs_kernel.SWEEP_MAX) == (n == 1500) and len(want[0]) > n / 4
    for x, y in zip(want, _fresh(w).intersecting_positions):
        assert np.array_equal(x, y)
