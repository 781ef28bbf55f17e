"""The compiled emit (``planner.routing.emit_kernel``) against its plain-Python reference.

Random chains (rounding ties and negative zeros, zero-length moves, collinear crossings whose
merge is legal or refused) must give the same rounded poses, moves and end points; on the peer
problems the router's routes must be the same with the kernel and with the reference."""
import numpy as np
import pytest

from benchmarks import peer_problems as pp
from planner.routing import emit_kernel as ek
from planner.routing import router as routing

ek.warm()  # (without numba emit_moves is the reference: the comparisons still hold)

#: Workspace numbers 0..5 -> positions (shuffled) in a set of 6 boxes.
POS, LO = np.array([5, 3, 1, 0, 2, 4], dtype=np.int64), 0


def _random_chain(rng, n):
    """Poses (n, 6) and segments (n - 1, 3): corners on a 0.0005 mm grid (rounding ties),
    some repeated (zero moves), some on the line of their neighbours (merge candidates)."""
    P = np.round(rng.uniform(-50, 50, size=(n, 3)) / 5e-4) * 5e-4
    for k in range(1, n - 1):
        r = rng.random()
        if r < 0.25:  # collinear, within the 1e-3 mm test or just outside it
            t = rng.uniform(0.1, 0.9)
            P[k] = P[k - 1] + t * (P[k + 1] - P[k - 1]) + rng.choice([0.0, 4e-4, 3e-3]) * rng.normal(size=3)
        elif r < 0.35:
            P[k] = P[k - 1]
    ypr = np.where(rng.random((n, 3)) < 0.2, -0.0, rng.uniform(-180, 180, size=(n, 3)))
    poses = np.hstack([P, ypr])
    if rng.random() < 0.5:
        poses[:, 3:] = poses[0, 3:]
    seg = []
    w = int(rng.integers(1, 5))
    for _ in range(n - 1):
        if rng.random() < 0.15:
            dst = int(rng.integers(1, 5))
            seg.append((ek.TRANSFER, w, dst))
            w = dst
        else:
            if rng.random() < 0.5:
                w = int(rng.integers(1, 5))
            seg.append((ek.INSIDE, w, w))
    return poses, np.array(seg, dtype=np.int64).reshape(-1, 3)


@pytest.mark.parametrize("seed", range(6))
def test_kernel_matches_reference_on_random_chains(seed):
    rng = np.random.default_rng(seed)
    merged = asked = 0
    for _ in range(150):
        n = int(rng.integers(1, 9))
        poses, seg = _random_chain(rng, n)
        salt = int(rng.integers(0, 3))
        calls = []

        def legal(p0, p1):  # a deterministic verdict of the two end points
            calls.append(1)
            return (int(abs(p0.sum() + p1.sum()) * 1000) + salt) % 3 != 0

        args = (poses[:, :3], poses[0], poses[-1], poses[:, 3:] if rng.random() < 0.5
                else poses[:1, 3:], seg, legal, POS, LO, 6)
        got = ek.emit_moves(*args)
        asked += len(calls)
        want = ek.emit_moves_reference(*args)
        for g, w in zip(got, want):
            assert g.shape == w.shape and np.array_equal(g, w)
            assert np.array_equal(np.signbit(g), np.signbit(w))  # no stray negative zero
        assert np.all(got[1][:, 3] < got[1][:, 4])
        ws = {w for c, w0, w1, _, _ in got[1].tolist() for w in ((w0,) if c == ek.INSIDE else (w0, w1))}
        assert np.flatnonzero(got[2]).tolist() == sorted(POS[w - LO] for w in ws)
        merged += int(np.sum(got[1][:, 4] - got[1][:, 3] > 1))
    assert merged > 0 and asked > 0  # the merge path was exercised


def test_rounding_is_numpy_round():
    rng = np.random.default_rng(7)
    x = np.concatenate([rng.uniform(-1e4, 1e4, 5000), (np.arange(-2000, 2000) + 0.5) / 1000,
                        [-0.0, -1e-9, 1e-9, -0.0004, 0.0005, -0.0005]])
    poses = np.zeros((len(x) // 6 + 2, 6))
    poses.reshape(-1)[6:6 + len(x)] = x
    E, *_ = ek.emit_moves(poses[:, :3], poses[0], poses[-1], poses[:, 3:],
                          np.zeros((len(poses) - 1, 3), dtype=np.int64), lambda a, b: True,
                          POS, LO, 6)
    want = np.round(poses[1:], 3) + 0.0
    assert np.array_equal(E[1:], want) and not np.signbit(E[1:][E[1:] == 0]).any()
    assert np.array_equal(E[0], poses[0])


def test_a_refused_merge_keeps_both_moves():
    # start in 1, corner in 1 & 2 on the straight line, goal in 2: one crossing move when the
    # straight move is legal, two moves when it is refused.
    poses = np.zeros((3, 6))
    poses[:, 0] = [0.0, 1.0, 2.0]
    seg = np.array([[ek.INSIDE, 1, 1], [ek.INSIDE, 2, 2]], dtype=np.int64)
    for emit in (ek.emit_moves, ek.emit_moves_reference):
        _, mv, used = emit(poses[:, :3], poses[0], poses[-1], poses[:1, 3:], seg,
                           lambda a, b: True, POS, LO, 6)
        assert mv.tolist() == [[ek.CROSSING, 1, 2, 0, 2]]
        assert np.flatnonzero(used).tolist() == [1, 3]
        _, mv, used = emit(poses[:, :3], poses[0], poses[-1], poses[:1, 3:], seg,
                           lambda a, b: False, POS, LO, 6)
        assert mv.tolist() == [[ek.CROSSING, 1, 2, 0, 1], [ek.INSIDE, 2, -1, 1, 2]]


@pytest.mark.parametrize("orientation", ["keep", "interpolate"])
@pytest.mark.parametrize("n", [16, 64])
def test_peer_routes_are_the_same_with_the_reference(n, orientation, monkeypatch):
    opts = routing.RouteOptions(k=3, max_workspaces=None, orientation=orientation)
    probs = [pp.make_problem(n, s) for s in range(3)]
    fast = [routing.plan_routes(p.wset, p.pose(p.start), p.pose(p.goal), opts) for p in probs]
    monkeypatch.setattr(ek, "_KERNEL", None)
    slow = [routing.plan_routes(p.wset, p.pose(p.start), p.pose(p.goal), opts) for p in probs]
    for a, b in zip(fast, slow):
        assert a == b and [r.path_nodes for r in a] == [r.path_nodes for r in b]


def test_containing_reads_the_packed_layout_it_was_written_for():
    # ``_contains`` indexes ``legality_kernel.pack_boxes``'s rows by number (compiled code, and
    # numba's cache would not see a change of those constants): a new layout must fail here.
    from planner.rules import legality_kernel as lk

    assert (lk.AXES, lk.OFF, lk.HI, lk.LO, lk.CENTRE, lk.RADIUS) == (0, 9, 12, 15, 16, 19)


@pytest.mark.parametrize("n", [30, 300])
def test_containing_is_the_model_test(n):
    """The compiled containment of a query's points names the same boxes as
    ``WorkspaceSet.contains`` (closed boxes grown by eps): random points, box corners (on
    three faces), face centres, centres; some boxes inactive."""
    from planner.model.random_sets import random_workspace_set
    from planner.rules import legality_kernel

    rng = np.random.default_rng(n)
    wset = random_workspace_set(rng, n)
    boxes = legality_kernel.pack_boxes(wset.origins, wset.rotations, wset.dims, wset.surface_eps)
    active = rng.random(n) < 0.8
    lo, hi = wset.origins.min(axis=0), wset.origins.max(axis=0)
    face = wset.origins + np.einsum("mij,mj->mi", wset.rotations, wset.dims * [0.5, 0.5, 1.0])
    pts = np.vstack([rng.uniform(lo, hi, size=(200, 3)), wset.origins, face,
                     [wset.centre(w.number) for w in wset]])
    got = ek.containing(pts, boxes, active)
    want = wset.contains(pts) & active
    idx, cnt = got
    assert [sorted(r[:c]) for r, c in zip(idx.tolist(), cnt)] == \
        [np.flatnonzero(r).tolist() for r in want]
    assert sum(cnt) >= n  # (the corners, face and centre points of the active boxes)


def test_containing_a_point_in_many_boxes():
    # 40 boxes holding the origin (more than the first buffer's room): all named, in order.
    from planner.model import geometry as geo
    from planner.rules import legality_kernel

    rng = np.random.default_rng(3)
    m = 40
    R = np.array([geo.rotation_from_euler(rng.uniform(-180, 180, 3)) for _ in range(m)])
    d = rng.uniform(10, 20, size=(m, 3))
    o = -np.einsum("mij,mj->mi", R, d / 2)  # centred on the origin
    boxes = legality_kernel.pack_boxes(o, R, d, np.zeros(m))
    idx, cnt = ek.containing(np.zeros((2, 3)) + [[0, 0, 0], [100, 0, 0]], boxes,
                             np.ones(m, dtype=bool))
    assert cnt == [m, 0] and idx[0, :m].tolist() == list(range(m))


@pytest.mark.parametrize("seed", [0, 1])
def test_inside_shrunk_many_is_inside_shrunk(seed):
    """The compiled shrunk-box test of many corners names the same workspaces as
    ``query.inside_shrunk`` one corner at a time: crossing points of a graph, moved to just
    inside and just outside their boxes' shrunk faces (the 1e-9 mm slack), and random points."""
    from planner.model.random_sets import random_workspace_set
    from planner.routing.query import inside_shrunk, inside_shrunk_many

    rng = np.random.default_rng(seed)
    wset = random_workspace_set(rng, 40)
    rg = routing.route_graph(wset, routing.RouteOptions(max_workspaces=None))
    A = rg.A
    ids = [i for i in range(A.n_nodes) if A.kinds[i] == "crossing"][:60]
    pts, wss = [], []
    for i in ids:
        ws = A.node_ws[i]
        b = wset.position_of(ws[0])
        o, R, d = wset.origins[b], wset.rotations[b], wset.dims[b]
        lo = min(rg.inset, float(d.min()) / 2)
        for off in (0.0, 5e-10, 2e-9, -5e-10, -2e-9):  # on the shrunk face, within the slack, out
            u = np.clip(R.T @ (A.pos[i] - o), lo, d - lo)
            u[int(rng.integers(0, 3))] = lo - off
            pts.append((o + R @ u).tolist())
            wss.append(ws)
        pts.append(rng.uniform(wset.origins.min(0), wset.origins.max(0)).tolist())
        wss.append(tuple(int(w) for w in rng.choice(wset.numbers, 3, replace=False)))
    got = inside_shrunk_many(wset, pts, wss, rg.inset)
    want = [inside_shrunk(wset, p, ws, rg.inset) for p, ws in zip(pts, wss)]
    assert got == want
    assert sum(map(len, got)) > len(ids)  # most corners stay in some box
    assert any(len(g) < len(w) for g, w in zip(got, wss))  # and some leave one


def test_an_illegal_emitted_move_is_an_internal_error(monkeypatch):
    """The re-check of the emitted moves is real: an emit that moves a corner 500 mm off
    (outside every box) must raise RouteInternalError, never return a route."""
    prob = pp.make_problem(16, 0)
    opts = routing.RouteOptions(k=1, max_workspaces=None, orientation="keep")
    s, g = prob.pose(prob.start), prob.pose(prob.goal)
    good = routing.plan_route(prob.wset, s, g, opts)
    assert len(good.moves) >= 2
    real = ek.emit_moves

    def broken(*a, **kw):
        E, mv, used = real(*a, **kw)
        E = E.copy()
        E[mv[0, 4], :3] += 500.0  # the end of the first move (a corner, not the goal)
        return E, mv, used

    monkeypatch.setattr(ek, "emit_moves", broken)
    with pytest.raises(routing.RouteInternalError, match="illegal move"):
        routing.plan_route(prob.wset, s, g, opts)
