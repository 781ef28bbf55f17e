"""geometry: Euler conventions, round trips, SAT against an independent edge-clipping oracle."""
import numpy as np
import pytest
from hypothesis import given, strategies as st

from planner.model import geometry as geo


def Rx(a):
    a = np.radians(a)
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def Ry(a):
    a = np.radians(a)
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def Rz(a):
    a = np.radians(a)
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


HAND = {"zyx": lambda y, p, r: Rz(y) @ Ry(p) @ Rx(r),
        "xyz": lambda y, p, r: Rx(r) @ Ry(p) @ Rz(y)}
angle = st.floats(-180, 180, allow_nan=False)


@pytest.mark.parametrize("conv", sorted(geo.EULER_CONVENTIONS))
@given(y=angle, p=angle, r=angle)
def test_rotation_matches_hand_built_product(conv, y, p, r):
    assert np.allclose(geo.rotation_from_euler([y, p, r], conv), HAND[conv](y, p, r), atol=1e-12)


@pytest.mark.parametrize("conv", sorted(geo.EULER_CONVENTIONS))
def test_box_corners_follow_the_convention(conv):
    # A 10 x 20 x 30 box at (1, 2, 3): its W edge runs along R's first column, etc.
    ypr = (30.0, 20.0, 10.0)
    R = HAND[conv](*ypr)
    o, d = np.array([1.0, 2.0, 3.0]), np.array([10.0, 20.0, 30.0])
    corners = geo.box_corners(o, geo.rotation_from_euler(ypr, conv), d)
    expected = [o + R @ (np.array([i, j, k]) * d) for i in (0, 1) for j in (0, 1) for k in (0, 1)]
    assert np.allclose(corners, expected)
    # and the two conventions give different boxes for the same angles
    other = "xyz" if conv == "zyx" else "zyx"
    assert not np.allclose(corners, geo.box_corners(o, geo.rotation_from_euler(ypr, other), d))


def test_yaw_only_is_the_same_in_both_conventions():
    for conv in geo.EULER_CONVENTIONS:
        assert np.allclose(geo.rotation_from_euler([90, 0, 0], conv) @ [1, 0, 0], [0, 1, 0])


def test_batched_rotation_shape():
    ypr = np.random.default_rng(0).uniform(-180, 180, (7, 3))
    R = geo.rotation_from_euler(ypr)
    assert R.shape == (7, 3, 3)
    assert np.allclose(R[3], geo.rotation_from_euler(ypr[3]))


def test_unknown_convention_is_refused():
    with pytest.raises(ValueError, match="unknown Euler convention"):
        geo.rotation_from_euler([0, 0, 0], "zxz")


@pytest.mark.parametrize("conv", sorted(geo.EULER_CONVENTIONS))
@given(y=angle, p=st.floats(-89.9, 89.9), r=angle)
def test_euler_round_trip(conv, y, p, r):
    R = geo.rotation_from_euler([y, p, r], conv)
    back = geo.euler_from_rotation(R, conv)
    assert np.allclose(geo.rotation_from_euler(back, conv), R, atol=1e-9)
    assert abs(back[1] - p) < 1e-6


@pytest.mark.parametrize("conv", sorted(geo.EULER_CONVENTIONS))
@pytest.mark.parametrize("pitch", [90.0, -90.0])
@pytest.mark.parametrize("yaw, roll", [(0, 0), (30, 10), (-120, 75), (180, -180)])
def test_euler_round_trip_at_gimbal_lock(conv, pitch, yaw, roll):
    R = geo.rotation_from_euler([yaw, pitch, roll], conv)
    back = geo.euler_from_rotation(R, conv)
    assert np.allclose(geo.rotation_from_euler(back, conv), R, atol=1e-9)
    assert abs(back[1] - pitch) < 1e-6


def test_world_local_round_trip():
    rng = np.random.default_rng(1)
    R = geo.rotation_from_euler(rng.uniform(-180, 180, 3))
    o = rng.uniform(-500, 500, 3)
    p = rng.uniform(-500, 500, (20, 3))
    assert np.allclose(geo.local_to_world(geo.world_to_local(p, o, R), o, R), p)


def test_distance_to_surface():
    d = np.array([10.0, 20.0, 30.0])
    assert geo.distance_to_surface([0, 5, 5], d) == 0
    assert geo.distance_to_surface([5, 5, 5], d) == 5  # inside: nearest face
    assert geo.distance_to_surface([-3, 5, 5], d) == 3
    assert np.isclose(geo.distance_to_surface([-3, -4, 5], d), 5)


# -- SAT against an independent oracle -----------------------------------------------------------
EDGES = [(a, b) for a in range(8) for b in range(a + 1, 8)
         if bin(a ^ b).count("1") == 1]  # corners index = 4i + 2j + k: edges differ in one bit


def _edges_meet(oa, Ra, da, ob, Rb, db, eps):
    """Does any edge of box a meet box b (grown by eps)? Clipping, not projection."""
    c = geo.box_corners(oa, Ra, da)
    p0 = np.array([c[i] for i, _ in EDGES])
    p1 = np.array([c[j] for _, j in EDGES])
    t_in, t_out = geo.clip_segments(p0, p1, ob[None], Rb[None], db[None], eps)
    return bool(np.any(t_in <= t_out))


def oracle_intersect(a, b, eps=0.0):
    """Two convex polytopes meet iff an edge of one meets the other (a vertex of their
    intersection is a vertex of one inside the other, or an edge of one crossing a face of the
    other)."""
    return _edges_meet(*a, *b, eps) or _edges_meet(*b, *a, eps)


def random_box(rng):
    o = rng.uniform(-100, 100, 3)
    R = geo.rotation_from_euler(rng.uniform(-180, 180, 3))
    d = rng.uniform(5, 120, 3)
    return o, R, d


@given(seed=st.integers(0, 2**32 - 1))
def test_sat_agrees_with_edge_clipping_oracle(seed):
    rng = np.random.default_rng(seed)
    a, b = random_box(rng), random_box(rng)
    sat = geo.boxes_intersect(*(x[None] for x in a), *(x[None] for x in b))[0]
    grown, shrunk = oracle_intersect(a, b, 1e-6), oracle_intersect(a, b, -1e-6)
    if grown == shrunk:  # not a within-1e-6 touching case
        assert sat == grown


def test_sat_batched_against_oracle_and_sampling():
    rng = np.random.default_rng(7)
    A = [random_box(rng) for _ in range(300)]
    B = [random_box(rng) for _ in range(300)]
    stack = lambda boxes, i: np.array([bx[i] for bx in boxes])  # noqa: E731
    sat = geo.boxes_intersect(stack(A, 0), stack(A, 1), stack(A, 2),
                              stack(B, 0), stack(B, 1), stack(B, 2))
    assert sat.any() and not sat.all()
    for k, (a, b) in enumerate(zip(A, B)):
        assert sat[k] == oracle_intersect(a, b)
        # sampling: a sampled point of a inside b proves an intersection
        u = rng.uniform(0, 1, (400, 3)) * a[2]
        p = geo.local_to_world(u, a[0], a[1])
        if geo.points_in_boxes(p, b[0][None], b[1][None], b[2][None]).any():
            assert sat[k]


def _aa(o, d):
    return np.array([o], float), np.eye(3)[None], np.array([d], float)


def test_touching_faces_count_as_intersecting():
    assert geo.boxes_intersect(*_aa((0, 0, 0), (1, 1, 1)), *_aa((1, 0, 0), (1, 1, 1)))[0]
    assert geo.boxes_intersect(*_aa((0, 0, 0), (1, 1, 1)), *_aa((1, 1, 1), (1, 1, 1)))[0]  # corner
    assert not geo.boxes_intersect(*_aa((0, 0, 0), (1, 1, 1)), *_aa((1.001, 0, 0), (1, 1, 1)))[0]
    # eps grows both boxes
    assert geo.boxes_intersect(*_aa((0, 0, 0), (1, 1, 1)), *_aa((1.001, 0, 0), (1, 1, 1)),
                               eps=0.001)[0]


def test_rotated_box_separated_only_by_an_edge_axis():
    # Two boxes rotated so that no face normal separates them, but an edge-edge axis does.
    Ra = geo.rotation_from_euler([45, 0, 0])[None]
    Rb = geo.rotation_from_euler([0, 45, 0])[None]
    d = np.array([[10.0, 10.0, 10.0]])
    oa = np.array([[0.0, 0.0, 0.0]])
    hit_near = geo.boxes_intersect(oa, Ra, d, oa + [[0, 0, 5]], Rb, d)[0]
    assert hit_near
    a = (oa[0], Ra[0], d[0])
    for dz in np.linspace(5, 30, 60):
        b = (oa[0] + [3, 9, dz], Rb[0], d[0])
        assert geo.boxes_intersect(*(x[None] for x in a), *(x[None] for x in b))[0] == \
            oracle_intersect(a, b)


def test_clip_segments_and_cover():
    o, R, d = np.zeros((1, 3)), np.eye(3)[None], np.array([[10.0, 10.0, 10.0]])
    t_in, t_out = geo.clip_segments([[-10, 5, 5]], [[20, 5, 5]], o, R, d)
    assert np.allclose([t_in[0, 0], t_out[0, 0]], [1 / 3, 2 / 3])
    assert not geo.intervals_cover(t_in, t_out)[0]
    t_in, t_out = geo.clip_segments([[1, 5, 5]], [[9, 5, 5]], o, R, d)
    assert geo.intervals_cover(t_in, t_out)[0]


# ---------------------------------------------------------------------------------------------
# Set scale (issue 17): the fast pair computations against brute force
# ---------------------------------------------------------------------------------------------

def _touching_pairs(rng, k, rotated):
    """k pairs of boxes: B in A's frame, shifted by exactly one dimension of A (or of B) along
    one local axis — faces touching — and slid sideways, half of them by more than the face."""
    from planner.model import geometry as geo

    ypr = rng.uniform(-180, 180, (k, 3)) if rotated else rng.choice([0.0, 90.0, -90.0, 180.0], (k, 3))
    R = geo.rotation_from_euler(ypr)
    da, db = rng.uniform(1, 200, (k, 3)).round(3), rng.uniform(1, 200, (k, 3)).round(3)
    oa = rng.uniform(-300, 300, (k, 3)).round(3)
    ax = rng.integers(0, 3, k)
    rows = np.arange(k)
    shift = rng.uniform(-1.5, 1.5, (k, 3)) * da
    up = rng.random(k) < 0.5
    shift[rows, ax] = np.where(up, da[rows, ax], -db[rows, ax])
    ob = oa + np.einsum("kij,kj->ki", R, shift)
    return oa, R, da, ob, R.copy(), db


@pytest.mark.parametrize("rotated", [False, True])
def test_boxes_intersect_equals_the_world_frame_test(rotated):
    """The A-frame SAT with its near-touching fallback gives the world-frame test's answer on
    every pair: random pairs, touching faces (same frame) and nearly parallel edges."""
    from planner.model import geometry as geo

    rng = np.random.default_rng(17 + rotated)
    k = 6000
    cases = [_touching_pairs(rng, k, rotated)]
    Ra = geo.rotation_from_euler(rng.uniform(-180, 180, (k, 3)) if rotated else np.zeros((k, 3)))
    Rb = geo.rotation_from_euler(rng.uniform(-180, 180, (k, 3)) if rotated else np.zeros((k, 3)))
    oa = rng.uniform(-200, 200, (k, 3))
    cases.append((oa, Ra, rng.uniform(1, 200, (k, 3)), oa + rng.uniform(-250, 250, (k, 3)), Rb,
                  rng.uniform(1, 200, (k, 3))))
    tilt = geo.rotation_from_euler(rng.normal(0, 1e-8, (k, 3)))
    cases.append((oa, Ra, rng.uniform(1, 200, (k, 3)), oa + rng.uniform(-250, 250, (k, 3)),
                  Ra @ tilt, rng.uniform(1, 200, (k, 3))))
    for case in cases:
        fast = geo.boxes_intersect(*case)
        world = geo._boxes_intersect_world(*case)
        assert np.array_equal(fast, world)
        assert 0 < fast.sum() < k
    # Grown by 1 um, every pair whose faces really touch (sideways overlap) meets.
    oa, R, da, ob, _, db = cases[0]
    side = np.einsum("kji,kj->ki", R, ob - oa)  # B's corner in A's frame
    touching = np.all((side < da - 1e-6) & (side > -db + 1e-6)
                      | (np.abs(side - da) < 1e-6) | (np.abs(side + db) < 1e-6), axis=1)
    assert touching.sum() > k // 10
    assert geo.boxes_intersect(*cases[0], eps=1e-3)[touching].all()


def test_aabb_overlap_pairs_equal_all_pairs():
    """The k-d tree broad phase finds exactly the overlapping pairs of the all-pairs test,
    touching boxes included, with boxes of very different sizes (one huge, some tiny)."""
    from planner.model import geometry as geo

    rng = np.random.default_rng(5)
    for trial in range(6):
        m = [2, 30, 300, 800, 50, 400][trial]
        lo = rng.uniform(0, 1500, (m, 3)).round(0 if trial % 2 else 3)
        size = rng.uniform(1, 200, (m, 3)).round(0 if trial % 2 else 3)
        if trial >= 3:
            size[0] = 1200.0  # one box far larger than the rest
            size[1:5] = 0.5
        hi = lo + size
        if trial % 2:  # touching on a face: integer coordinates, shared planes
            hi[m // 2:] = lo[m // 2:] + np.round(size[m // 2:])
        want = np.all((lo[:, None, :] <= hi[None, :, :]) & (lo[None, :, :] <= hi[:, None, :]), axis=2)
        a, b = np.nonzero(np.triu(want, 1))
        ga, gb = geo.aabb_overlap_pairs(lo, hi)
        assert np.array_equal(ga, a) and np.array_equal(gb, b)
        eps = 0.7
        grown = np.all((lo[:, None, :] <= hi[None, :, :] + 2 * eps)
                       & (lo[None, :, :] <= hi[:, None, :] + 2 * eps), axis=2)
        a, b = np.nonzero(np.triu(grown, 1))
        ga, gb = geo.aabb_overlap_pairs(lo, hi, eps)
        assert np.array_equal(ga, a) and np.array_equal(gb, b)
