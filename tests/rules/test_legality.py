"""legality: the exact straight-move check agrees with the independent dense-sampling oracle."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from oracle import Box, oracle_straight_legal

from planner.model.workspace import LinkPoint, Workspace, WorkspaceSet
from planner.rules.legality import KIND_TRANSFER, straight_verdicts


def _cell(params, links=(), convention="zyx"):
    """params: list of (origin6, dims3); links: (src, dst, exit_local, entry_local) by number."""
    exits = {i + 1: [] for i in range(len(params))}
    entries = {i + 1: [] for i in range(len(params))}
    for s, d, ex, en in links:
        exits[s].append(LinkPoint("exit", d, tuple(ex)))
        entries[d].append(LinkPoint("entry", s, tuple(en)))
    ws = tuple(Workspace(i + 1, tuple(o), tuple(dm), 5.0, tuple(entries[i + 1]), tuple(exits[i + 1]))
               for i, (o, dm) in enumerate(params))
    wset = WorkspaceSet(ws, convention)
    boxes = [Box(o, dm, convention) for o, dm in params]
    olinks = []
    for s, d, ex, en in links:
        olinks.append((boxes[s - 1], boxes[s - 1].world(ex), 5.0,
                       boxes[d - 1], boxes[d - 1].world(en), 5.0))
    return wset, boxes, olinks


def _compare(wset, boxes, olinks, P0, P1):
    exact = straight_verdicts(wset, P0, P1).legal
    agree = ties = 0
    for k in range(len(P0)):
        o = oracle_straight_legal(boxes, olinks, P0[k], P1[k])
        if o == "boundary":
            ties += 1
            continue
        assert bool(exact[k]) == o, (P0[k], P1[k], exact[k], o)
        agree += 1
    return agree, ties


angle = st.sampled_from([0.0, 90.0, -90.0, 180.0, 45.0]) | st.floats(-180, 180)
size = st.floats(0.5, 150) | st.sampled_from([0.5, 1.0, 2.0])  # thin ones too


@st.composite
def cells(draw):
    m = draw(st.integers(1, 4))
    params = []
    for i in range(m):
        if i and draw(st.booleans()):
            # Touching faces: the same frame, shifted by one dimension along a local axis.
            o, d = params[draw(st.integers(0, i - 1))]
            b = Box(o, d)
            axis = draw(st.integers(0, 2))
            shift = np.zeros(3)
            shift[axis] = d[axis]
            corner = b.world(shift)
            params.append((tuple(corner) + tuple(o[3:]), tuple(draw(size) for _ in range(3))))
        else:
            o = tuple(draw(st.floats(-100, 100)) for _ in range(3)) + tuple(draw(angle) for _ in range(3))
            params.append((o, tuple(draw(size) for _ in range(3))))
    return params


def _segments(rng, boxes, n):
    P = []
    for _ in range(2 * n):
        if rng.random() < 0.7:
            b = boxes[rng.integers(len(boxes))]
            P.append(b.world(rng.random(3) * b.d))  # a point inside a box
        else:
            P.append(rng.uniform(-200, 300, 3))
    P = np.array(P)
    return P[:n], P[n:]


@settings(max_examples=60)
@given(params=cells(), seed=st.integers(0, 2**31 - 1), convention=st.sampled_from(["zyx", "xyz"]))
def test_exact_agrees_with_oracle_on_random_cells(params, seed, convention):
    wset, boxes, olinks = _cell(params, convention=convention)
    rng = np.random.default_rng(seed)
    P0, P1 = _segments(rng, boxes, 40)
    _compare(wset, boxes, olinks, P0, P1)


def test_thousands_of_segments_seeded():
    rng = np.random.default_rng(7)
    params = [((0, 0, 0, 30, 10, -20), (120, 80, 60)), ((60, 40, 10, -45, 0, 90), (100, 30, 2)),
              ((-50, -50, -20, 0, 0, 0), (60, 60, 60))]
    b0 = Box(*params[0])
    params.append((tuple(b0.world([120, 0, 0])) + (30, 10, -20), (40, 80, 60)))  # touching face
    wset, boxes, olinks = _cell(params)
    P0, P1 = _segments(rng, boxes, 3000)
    agree, ties = _compare(wset, boxes, olinks, P0, P1)
    # Ties are the segments that cross the shared face (depth 0 there): reported, skipped.
    assert agree > 2700 and ties < 300
    legal = straight_verdicts(wset, P0, P1).legal
    assert 300 < legal.sum() < 2700  # both verdicts well represented


def test_crossing_a_shared_face_is_legal():
    params = [((0, 0, 0, 0, 0, 0), (10, 10, 10)), ((10, 0, 0, 0, 0, 0), (10, 10, 10))]
    wset, boxes, olinks = _cell(params)
    v = straight_verdicts(wset, [[5, 5, 5]], [[15, 5, 5]])
    assert v.legal[0]
    # The oracle never calls it illegal (it proves it, or reports the tie on the face).
    assert oracle_straight_legal(boxes, olinks, [5, 5, 5], [15, 5, 5]) in (True, "boundary")
    assert oracle_straight_legal(boxes, olinks, [5, 5, 5], [15.3, 5, 5.1]) in (True, "boundary")


@settings(max_examples=60)
@given(yaw=angle, jitter=st.tuples(*[st.floats(-1, 1)] * 6), far=st.floats(50, 400))
def test_transfers_agree_with_oracle(yaw, jitter, far):
    # Box 1 exits towards box 2 far away; the transfer goes through empty space.
    params = [((0, 0, 0, yaw, 0, 0), (100, 100, 100)), ((100 + far, 0, 0, yaw, 0, 0), (100, 100, 100))]
    b1 = Box(*params[0])
    b2 = Box(params[1][0], params[1][1])
    wset, boxes, olinks = _cell(params, [(1, 2, (100, 50, 50), (0, 50, 50))])
    ex, en = b1.world([100, 50, 50]), b2.world([0, 50, 50])
    j = np.array(jitter) * 4.0
    # Points pulled inwards so they are inside their boxes (the half-sphere).
    p0 = b1.world(b1.local(ex + j[:3]) - np.array([abs(j[0]) + 0.01, 0, 0]))
    p1 = b2.world(b2.local(en + j[3:]) + np.array([abs(j[3]) + 0.01, 0, 0]))
    v = straight_verdicts(wset, p0[None], p1[None])
    o = oracle_straight_legal(boxes, olinks, p0, p1)
    if o != "boundary":
        assert bool(v.legal[0]) == o
    if o is True:
        assert v.kind[0] == KIND_TRANSFER
    # The reverse direction is no path (2 -> 1 has no link).
    assert not straight_verdicts(wset, p1[None], p0[None]).legal[0]
    assert oracle_straight_legal(boxes, olinks, p1, p0) in (False, "boundary")


def test_transfer_outside_tolerance_refused():
    params = [((0, 0, 0, 0, 0, 0), (100, 100, 100)), ((300, 0, 0, 0, 0, 0), (100, 100, 100))]
    wset, boxes, olinks = _cell(params, [(1, 2, (100, 50, 50), (0, 50, 50))])
    ok = straight_verdicts(wset, [[97, 50, 50]], [[303, 50, 50]])
    assert ok.legal[0] and ok.kind[0] == KIND_TRANSFER
    bad = straight_verdicts(wset, [[94, 50, 50]], [[303, 50, 50]])  # 6 mm > R = 5
    assert not bad.legal[0]
    assert oracle_straight_legal(boxes, olinks, [94, 50, 50], [303, 50, 50]) is False
    # The half-sphere: a point outside box 1, even if within R of the exit point, is not "at" it.
    out = straight_verdicts(wset, [[102, 50, 50]], [[303, 50, 50]])
    assert not out.legal[0]
    assert oracle_straight_legal(boxes, olinks, [102, 50, 50], [303, 50, 50]) is False


def test_oracle_rotation_matches_both_conventions():
    from oracle import rotation

    from planner.model.geometry import rotation_from_euler
    rng = np.random.default_rng(3)
    for _ in range(50):
        ypr = rng.uniform(-180, 180, 3)
        for conv in ("zyx", "xyz"):
            assert np.allclose(rotation(*ypr, convention=conv), rotation_from_euler(ypr, conv))


# ---------------------------------------------------------------------------------------------
# The compiled kernel (planner.rules.legality_kernel) against the numpy reference
# ---------------------------------------------------------------------------------------------

def _kernel_vs_reference(wset, P0, P1):
    from planner.rules import legality_kernel
    from planner.rules.legality import segments_inside_reference

    assert legality_kernel.warm(), "numba must import: it is a dependency"
    fast = legality_kernel.segments_inside_compiled(P0, P1, wset.origins, wset.rotations,
                                                    wset.dims, wset.surface_eps)
    ref = segments_inside_reference(wset, P0, P1)
    return fast, ref


def _hard_segments(rng, wset, n):
    """Segments that make the slab test work: ends inside, on faces, on edges and vertices
    of the boxes, far outside, zero-length, and axis-parallel in a box's frame."""
    m = len(wset)
    i = rng.integers(0, m, size=(n, 2))
    u = rng.random((n, 2, 3)) * wset.dims[i]
    snap = rng.random((n, 2, 3)) < 0.3  # a coordinate on a face (0 or d)
    u = np.where(snap, np.round(rng.random((n, 2, 3))) * wset.dims[i], u)
    pts = np.einsum("nskj,nsj->nsk", wset.rotations[i], u) + wset.origins[i]
    far = rng.random((n, 2)) < 0.15
    pts[far] = rng.uniform(-600, 600, (int(far.sum()), 3))
    p0, p1 = pts[:, 0].copy(), pts[:, 1].copy()
    same = rng.random(n) < 0.03
    p1[same] = p0[same]
    # Parallel to a local axis of the start box: only one local coordinate changes.
    par = rng.random(n) < 0.2
    j = i[par, 0]
    ax = rng.integers(0, 3, int(par.sum()))
    step = np.zeros((int(par.sum()), 3))
    step[np.arange(len(ax)), ax] = rng.uniform(-300, 300, len(ax))
    p1[par] = p0[par] + np.einsum("nkj,nj->nk", wset.rotations[j], step)
    return p0, p1


@pytest.mark.parametrize("seed", range(12))
def test_legality_kernel_same_verdicts_as_numpy_reference(seed):
    """0 differing verdicts on random cells (rotated, axis-aligned, thin, 1 to 64 boxes)."""
    from planner.model.random_sets import random_workspace_set

    rng = np.random.default_rng(seed)
    n_boxes = [1, 3, 16, 64][seed % 4]
    wset = random_workspace_set(rng, n_boxes, rotated=seed % 3 != 0, axis_aligned=seed % 3 == 0,
                                intersect_prob=0.6, size_mm=(2.0, 250.0) if seed % 2 else (60.0, 250.0))
    P0, P1 = _hard_segments(rng, wset, 4000)
    fast, ref = _kernel_vs_reference(wset, P0, P1)
    assert (fast != ref).sum() == 0
    assert 0 < ref.sum() < len(ref)  # both verdicts present


@settings(max_examples=40)
@given(params=cells(), seed=st.integers(0, 2**31 - 1))
def test_legality_kernel_agrees_with_oracle_and_reference(params, seed):
    """Hypothesis cells (touching faces, thin boxes): kernel == reference, and the public
    entry point (which uses the kernel once loaded) still agrees with the sampling oracle."""
    wset, boxes, olinks = _cell(params)
    rng = np.random.default_rng(seed)
    P0, P1 = _segments(rng, boxes, 40)
    fast, ref = _kernel_vs_reference(wset, P0, P1)
    assert np.array_equal(fast, ref)
    _compare(wset, boxes, olinks, P0, P1)


def test_legality_kernel_loads_from_a_read_only_install(tmp_path):
    """A read-only copy of the package with NUMBA_CACHE_DIR set (what a read-only install
    does): a fresh process compiles the kernel into that directory, writes nothing into the
    package, and a second fresh process loads it from the cache instead of compiling. (Without
    NUMBA_CACHE_DIR, numba itself falls back to its user-wide cache when the package directory
    is not writable; as root the chmod below does not stop writes, so that branch is numba's.)"""
    import os
    import shutil
    import stat
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    pkg = tmp_path / "ro" / "planner"
    shutil.copytree(root / "planner", pkg, ignore=shutil.ignore_patterns("__pycache__"))
    for p in [pkg.parent, *pkg.rglob("*")] + [pkg]:
        mode = p.stat().st_mode
        p.chmod(mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))
    cache = tmp_path / "user-cache"
    env = {**os.environ, "PYTHONPATH": str(pkg.parent), "NUMBA_CACHE_DIR": str(cache),
           "NUMBA_DEBUG_CACHE": "1", "PYTHONDONTWRITEBYTECODE": "1"}
    code = ("import numpy as np; from planner.rules import legality_kernel as k; "
            "assert k.warm(); print(k.__file__)")
    try:
        outs = [subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                               text=True, timeout=300, cwd=tmp_path, check=False) for _ in range(2)]
    finally:
        for p in [pkg.parent, pkg, *pkg.rglob("*")]:
            p.chmod(p.stat().st_mode | stat.S_IWUSR)
    for o in outs:
        assert o.returncode == 0, o.stderr
        assert str(pkg) in o.stdout
    assert not list(pkg.rglob("*.nbi"))  # nothing written into the read-only tree
    assert list(cache.rglob("*.nbi"))
    assert "data saved" in outs[0].stdout + outs[0].stderr
    assert "data loaded" in outs[1].stdout + outs[1].stderr


def _transfer_segments(rng, wset, n):
    """Segments from near an exit point to near its entry point: inside the tolerance, just
    outside it (r (1 + 1e-6)), just inside (r (1 - 1e-6)), on the box face, and off the box
    (the half-sphere's outer half), mixed with ends at other links' points."""
    links = wset.links
    k = rng.integers(0, len(links), n)
    ex = np.array([links[i].exit_world for i in k])
    en = np.array([links[i].entry_world for i in k])
    r_src = np.array([wset[links[i].src].tolerance for i in k])
    r_dst = np.array([wset[links[i].dst].tolerance for i in k])

    def around(c, r):
        d = rng.normal(size=(n, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        scale = rng.choice([0.0, 0.3, 0.9, 1.0 - 1e-6, 1.0 + 1e-6, 2.0], n)
        return c + d * (scale * r)[:, None]

    p0, p1 = around(ex, r_src), around(en, r_dst)
    swap = rng.random(n) < 0.1  # the wrong direction: entry -> exit
    p0[swap], p1[swap] = p1[swap].copy(), p0[swap].copy()
    return p0, p1


@pytest.mark.parametrize("seed", range(8))
def test_legality_kernel_straight_verdicts_equal_reference_with_links(seed):
    """The one compiled call (inside + transfer link) gives the reference's kind and link for
    every segment: all active, a random bool mask, and a list of numbers (rules 3, 11, 13)."""
    from planner.model.random_sets import random_workspace_set
    from planner.rules import legality, legality_kernel

    assert legality_kernel.warm()
    rng = np.random.default_rng(100 + seed)
    n_boxes = [2, 5, 16, 40][seed % 4]
    wset = random_workspace_set(rng, n_boxes, rotated=seed % 2 == 0, axis_aligned=seed % 2 == 1,
                                link_prob=0.8, intersect_prob=0.5, neighbours=4)
    assert wset.links
    h0, h1 = _hard_segments(rng, wset, 1500)
    t0, t1 = _transfer_segments(rng, wset, 1500)
    P0, P1 = np.vstack([h0, t0]), np.vstack([h1, t1])
    mask = rng.random(len(wset)) < 0.7
    numbers = [n for n, on in zip(wset.numbers, mask) if on]
    kinds = set()
    for active in (None, mask, numbers):
        fast = legality.straight_verdicts(wset, P0, P1, active)
        ref = legality.straight_verdicts_reference(wset, P0, P1, active)
        assert np.array_equal(fast.kind, ref.kind)
        assert np.array_equal(fast.link, ref.link)
        kinds |= set(ref.kind.tolist())
    assert kinds == {legality.KIND_REFUSED, legality.KIND_INSIDE, legality.KIND_TRANSFER}


def test_legality_kernel_non_finite_input_answers_as_reference():
    """A NaN or inf coordinate: the kernel declines and the reference answers (no exception,
    the reference's verdict)."""
    from planner.model.random_sets import random_workspace_set
    from planner.rules import legality, legality_kernel

    assert legality_kernel.warm()
    rng = np.random.default_rng(3)
    wset = random_workspace_set(rng, 6)
    P0, P1 = _hard_segments(rng, wset, 50)
    P0[7, 1] = np.nan
    P1[9, 2] = np.inf
    fast = legality.straight_verdicts(wset, P0, P1)
    ref = legality.straight_verdicts_reference(wset, P0, P1)
    assert np.array_equal(fast.kind, ref.kind) and np.array_equal(fast.link, ref.link)
    assert not fast.legal[7] and not fast.legal[9]
    assert np.array_equal(legality.segments_inside(wset, P0, P1),
                          legality.segments_inside_reference(wset, P0, P1))


def test_active_mask_accepts_every_form_of_numbers():
    """Rule 3: None, a bool mask, and numbers given as list, tuple, set, generator or array
    (unknown numbers ignored) all give the same mask."""
    from planner.model.random_sets import random_workspace_set
    from planner.rules.legality import active_mask

    wset = random_workspace_set(np.random.default_rng(0), 7)
    want = np.array([n in (2, 5, 7) for n in wset.numbers])
    for form in ([2, 5, 7, 99], (7, 2, 5), {2, 5, 7}, (n for n in (5, 2, 7)),
                 np.array([2, 5, 7]), want):
        assert np.array_equal(active_mask(wset, form), want)
    assert active_mask(wset, None).all() and active_mask(wset, []).sum() == 0


def test_segments_inside_broadcasts_one_end_like_the_reference():
    """One start for many ends (shapes (1, 3) and (n, 3)): the kernel path broadcasts as the
    numpy reference does instead of reading past the shorter array."""
    from planner.model.random_sets import random_workspace_set
    from planner.rules import legality, legality_kernel

    assert legality_kernel.warm()
    rng = np.random.default_rng(12)
    wset = random_workspace_set(rng, 8)
    _, P1 = _hard_segments(rng, wset, 300)
    start = wset.centre(1)[None]
    fast = legality.segments_inside(wset, start, P1)
    assert np.array_equal(fast, legality.segments_inside_reference(wset, start, P1))
    assert 0 < fast.sum() < len(P1)
