"""Pure numpy geometry of oriented cuboids, in mm and degrees.

Two layers, as in spatialmath: functions on ndarrays here, a thin object API in ``workspace``.
A cuboid ("box") is given by its origin corner ``o`` (3,), its rotation ``R`` (3, 3) whose
columns are the box's local x, y, z axes in world coordinates, and its size ``d`` (3,) =
(W, L, H). The box is the closed set ``{o + R @ u : 0 <= u <= d}`` (the spec's corner origin).

Batched forms take ``o (m, 3)``, ``R (m, 3, 3)``, ``d (m, 3)``.
"""
from __future__ import annotations

import warnings

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

__all__ = [
    "EULER_CONVENTIONS",
    "DEFAULT_CONVENTION",
    "rotation_from_euler",
    "euler_from_rotation",
    "world_to_local",
    "local_to_world",
    "points_in_boxes",
    "clip_segments",
    "intervals_cover",
    "boxes_intersect",
    "ball_box_hit",
    "box_corners",
    "distance_to_surface",
    "boxes_aabb",
    "aabb_overlap_pairs",
]

#: Name -> (scipy sequence, order in which yaw, pitch, roll are handed to it).
#: "zyx": R = Rz(yaw) @ Ry(pitch) @ Rx(roll)  (intrinsic z-y'-x'', the usual robot yaw-pitch-roll)
#: "xyz": R = Rx(roll) @ Ry(pitch) @ Rz(yaw)  (intrinsic x-y'-z'', the other common order)
EULER_CONVENTIONS: dict[str, tuple[str, tuple[int, int, int]]] = {
    "zyx": ("ZYX", (0, 1, 2)),
    "xyz": ("XYZ", (2, 1, 0)),
}
DEFAULT_CONVENTION = "zyx"


def _check_convention(convention: str) -> tuple[str, tuple[int, int, int]]:
    try:
        return EULER_CONVENTIONS[convention]
    except KeyError:
        raise ValueError(f"unknown Euler convention {convention!r}; "
                         f"expected one of {sorted(EULER_CONVENTIONS)}") from None


def rotation_from_euler(ypr, convention: str = DEFAULT_CONVENTION) -> np.ndarray:
    """Rotation matrix from (yaw, pitch, roll) in degrees.

    ypr : (3,) or (n, 3) float, degrees. Returns (3, 3) or (n, 3, 3).
    """
    seq, order = _check_convention(convention)
    ypr = np.asarray(ypr, dtype=float)
    angles = ypr[..., list(order)]
    return Rotation.from_euler(seq, angles, degrees=True).as_matrix()


def euler_from_rotation(R, convention: str = DEFAULT_CONVENTION) -> np.ndarray:
    """(yaw, pitch, roll) in degrees from a rotation matrix (3, 3) or (n, 3, 3).

    At gimbal lock (pitch = +-90 deg) the split between yaw and roll is arbitrary; scipy picks
    one and the matrix round-trips, which is all a pose needs.
    """
    seq, order = _check_convention(convention)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # scipy's gimbal-lock warning
        angles = Rotation.from_matrix(np.asarray(R, dtype=float)).as_euler(seq, degrees=True)
    out = np.empty_like(angles)
    out[..., list(order)] = angles
    return out


def world_to_local(p, o, R) -> np.ndarray:
    """Points in one box's frame. p (..., 3), o (3,), R (3, 3) -> (..., 3)."""
    return (np.asarray(p, dtype=float) - o) @ R


def local_to_world(u, o, R) -> np.ndarray:
    """Inverse of ``world_to_local``."""
    return np.asarray(u, dtype=float) @ R.T + o


def points_in_boxes(p, o, R, d, eps: float | np.ndarray = 0.0, oR=None) -> np.ndarray:
    """Which points are inside which boxes (closed, grown by ``eps`` mm).

    p (n, 3); o (m, 3); R (m, 3, 3); d (m, 3). Returns bool (n, m). ``oR`` (m, 3): the
    origins in their box frames, ``o . R``, when the caller keeps them (a frozen set does).
    """
    p = np.atleast_2d(np.asarray(p, dtype=float))
    if oR is None:
        oR = np.einsum("mk,mkj->mj", o, R)
    u = np.einsum("nk,mkj->nmj", p, R) - oR[None]
    eps = np.asarray(eps, dtype=float).reshape(-1, 1) if np.ndim(eps) else eps
    return np.all((u >= -eps) & (u <= d[None] + eps), axis=-1)


def clip_segments(p0, p1, o, R, d, eps: float | np.ndarray = 0.0):
    """Parameter interval of each segment inside each box (slab test in the box frame).

    p0, p1 (n, 3) segment ends; o (m, 3), R (m, 3, 3), d (m, 3) boxes; ``eps`` grows each box
    by that many mm (scalar or (m,)). Returns ``t_in, t_out`` (n, m): the segment
    ``p0 + t (p1 - p0)``, ``t`` in [0, 1], is inside box j exactly for ``t_in <= t <= t_out``;
    an empty intersection has ``t_in > t_out``.
    """
    p0 = np.atleast_2d(np.asarray(p0, dtype=float))
    p1 = np.atleast_2d(np.asarray(p1, dtype=float))
    eps = np.asarray(eps, dtype=float)
    eps = eps[:, None] if eps.ndim == 1 else eps
    lo = -eps + np.zeros_like(d)  # (m, 3)
    hi = d + eps
    # Segment start and direction in every box frame: (n, m, 3).
    a = np.einsum("nk,mkj->nmj", p0, R) - np.einsum("mk,mkj->mj", o, R)[None]
    v = np.einsum("nk,mkj->nmj", p1 - p0, R)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        inv = 1.0 / v  # a tiny component gives +-inf: the slab bound is then +-inf, as it should
        t1 = (lo[None] - a) * inv
        t2 = (hi[None] - a) * inv
    tmin = np.minimum(t1, t2)
    tmax = np.maximum(t1, t2)
    # A direction component of exactly zero: the slab is all-or-nothing.
    parallel = v == 0.0
    inside = (a >= lo[None]) & (a <= hi[None])
    tmin = np.where(parallel, np.where(inside, -np.inf, np.inf), tmin)
    tmax = np.where(parallel, np.where(inside, np.inf, -np.inf), tmax)
    t_in = np.maximum(tmin.max(axis=-1), 0.0)
    t_out = np.minimum(tmax.min(axis=-1), 1.0)
    return t_in, t_out


def intervals_cover(t_in, t_out, gap: float = 0.0) -> np.ndarray:
    """Whether the union of intervals ``[t_in[:, j], t_out[:, j]]`` covers [0, 1], per row.

    t_in, t_out (n, m); empty intervals have t_in > t_out. ``gap`` is the largest uncovered
    stretch (in parameter units) still counted as covered (0: exact). Returns bool (n,).
    The loop is over the m boxes (at most a few dozen), vectorised over the n segments.
    """
    t_in = np.asarray(t_in, dtype=float)
    t_out = np.asarray(t_out, dtype=float)
    n, m = t_in.shape
    empty = t_in > t_out
    start = np.where(empty, np.inf, t_in)
    order = np.argsort(start, axis=1)
    s = np.take_along_axis(start, order, axis=1)
    e = np.take_along_axis(np.where(empty, -np.inf, t_out), order, axis=1)
    reach = np.zeros(n)
    ok = np.ones(n, dtype=bool)
    for j in range(m):
        # Sorted by start: an interval starting beyond the reach leaves a hole for good.
        ok &= ~((s[:, j] > reach + gap) & (reach < 1.0) & np.isfinite(s[:, j]))
        reach = np.where(ok & (s[:, j] <= reach + gap), np.maximum(reach, e[:, j]), reach)
    return ok & (reach >= 1.0 - gap)


def box_corners(o, R, d) -> np.ndarray:
    """The 8 corners of one box, (8, 3), world frame."""
    u = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], dtype=float) * d
    return local_to_world(u, o, R)


def boxes_intersect(oa, Ra, da, ob, Rb, db, eps: float = 0.0) -> np.ndarray:
    """Separating-axis test for pairs of oriented boxes (closed; touching counts).

    Each argument is batched over k pairs: o (k, 3), R (k, 3, 3), d (k, 3). Returns bool (k,).
    ``eps`` (mm) grows both boxes, so near-touching pairs count as intersecting.
    The 15 candidate axes are the 3 + 3 face normals and the 9 edge cross products (an axis
    whose cross product is shorter than 1e-9 — parallel edges — is not an axis).

    The answer is that of ``_boxes_intersect_world`` (the test in world coordinates) for every
    pair: here the same test runs in box A's frame with batched matrix products (~20x faster
    than the world-frame einsums), and a pair whose margin on some axis is within rounding
    reach of 0 — touching faces, an axis at the parallel-edge threshold — is decided by the
    world-frame test itself. Rounding differences between the two frames are ~1e-15 of the
    coordinates (more for short cross products, hence the 1/norm term); the band is 1e-9.
    """
    oa, Ra, da, ob, Rb, db = (np.asarray(x, dtype=float) for x in (oa, Ra, da, ob, Rb, db))
    oa, ob, da, db = (x.reshape(-1, 3) for x in (oa, ob, da, db))
    Ra, Rb = Ra.reshape(-1, 3, 3), Rb.reshape(-1, 3, 3)
    k = len(oa)
    if k == 0:
        return np.zeros(0, dtype=bool)
    ha, hb = da / 2.0, db / 2.0
    RaT = np.swapaxes(Ra, 1, 2)
    ca = oa + (Ra @ ha[:, :, None])[:, :, 0]
    cb = ob + (Rb @ hb[:, :, None])[:, :, 0]
    C = RaT @ Rb  # column j: B's axis j in A's frame, (k, 3, 3)
    t = (RaT @ (cb - ca)[:, :, None])[:, :, 0]  # centre offset in A's frame
    L = np.zeros((k, 15, 3))
    L[:, 0, 0] = L[:, 1, 1] = L[:, 2, 2] = 1.0  # A's face normals
    L[:, 3:6, :] = np.swapaxes(C, 1, 2)  # B's face normals
    for j in range(3):  # e_i x c_j for i = 0, 1, 2
        c0, c1, c2 = C[:, 0, j], C[:, 1, j], C[:, 2, j]
        r = 6 + j
        L[:, r, 1], L[:, r, 2] = -c2, c1
        L[:, r + 3, 0], L[:, r + 3, 2] = c2, -c0
        L[:, r + 6, 0], L[:, r + 6, 1] = -c1, c0
    norm = np.sqrt(L[..., 0] ** 2 + L[..., 1] ** 2 + L[..., 2] ** 2)  # (k, 15)
    valid = norm > 1e-9
    Ln = L / np.where(valid, norm, 1.0)[..., None]
    ra = (np.abs(Ln) @ ha[:, :, None])[:, :, 0]
    rb = (np.abs(Ln @ C) @ hb[:, :, None])[:, :, 0]
    dist = np.abs((Ln @ t[:, :, None])[:, :, 0])
    margin = dist - (ra + rb + 2.0 * eps)  # > 0: separated along that axis
    scale = (np.abs(t).sum(axis=1) + ha.sum(axis=1) + hb.sum(axis=1) + abs(eps) + 1.0)[:, None]
    band = 1e-9 * scale * (1.0 + 1e-6 / np.maximum(norm, 1e-300))
    near_threshold = (norm > 0.5e-9) & (norm < 2e-9)
    clear_sep = (valid & ~near_threshold & (margin > band)).any(axis=1)
    unsure = ~clear_sep & ((valid | near_threshold) & (np.abs(margin) <= band)
                           | near_threshold).any(axis=1)
    out = ~clear_sep
    if unsure.any():
        u = np.flatnonzero(unsure)
        out[u] = _boxes_intersect_world(oa[u], Ra[u], da[u], ob[u], Rb[u], db[u], eps)
    return out


def _boxes_intersect_world(oa, Ra, da, ob, Rb, db, eps: float = 0.0) -> np.ndarray:
    """The separating-axis test in world coordinates: the definition ``boxes_intersect``
    reproduces (closed; touching counts), and the decider of its near-touching pairs.

    Each argument is batched over k pairs: o (k, 3), R (k, 3, 3), d (k, 3). Returns bool (k,).
    ``eps`` (mm) grows both boxes, so near-touching pairs count as intersecting.
    The 15 candidate axes are the 3 + 3 face normals and the 9 edge cross products.
    """
    oa, Ra, da, ob, Rb, db = (np.asarray(x, dtype=float) for x in (oa, Ra, da, ob, Rb, db))
    ha, hb = da / 2.0, db / 2.0
    ca = oa + np.einsum("kij,kj->ki", Ra, ha)
    cb = ob + np.einsum("kij,kj->ki", Rb, hb)
    axes = [Ra[:, :, i] for i in range(3)] + [Rb[:, :, i] for i in range(3)]
    for i in range(3):
        for j in range(3):
            axes.append(np.cross(Ra[:, :, i], Rb[:, :, j]))
    A = np.stack(axes, axis=1)  # (k, 15, 3)
    norm = np.linalg.norm(A, axis=-1)
    valid = norm > 1e-9  # parallel edges give a zero cross product: not an axis
    A = A / np.where(valid, norm, 1.0)[..., None]
    # Projected radius of a box on an axis: sum_i h_i |axis . R[:, i]|.
    ra = np.einsum("kai,ki->ka", np.abs(np.einsum("kaj,kji->kai", A, Ra)), ha)
    rb = np.einsum("kai,ki->ka", np.abs(np.einsum("kaj,kji->kai", A, Rb)), hb)
    dist = np.abs(np.einsum("kaj,kj->ka", A, cb - ca))
    separated = valid & (dist > ra + rb + 2.0 * eps)
    return ~separated.any(axis=1)


def ball_box_hit(p, c, r, o, R, d, eps: float = 0.0) -> np.ndarray:
    """Rule 11: is the TCP ``p`` "at" the point ``c`` — closer than ``r`` and inside the point's
    box (the half-sphere; near an edge, the ball cut by the box)?

    p (n, 3); c (3,); r float mm; one box o (3,), R (3, 3), d (3,). Returns bool (n,).
    """
    p = np.atleast_2d(np.asarray(p, dtype=float))
    near = np.linalg.norm(p - c, axis=-1) < r
    return near & points_in_boxes(p, o[None], R[None], d[None], eps)[:, 0]


def distance_to_surface(u, d) -> np.ndarray:
    """Distance of local points u (..., 3) to the surface of the box [0, d] (0 on the surface)."""
    u = np.asarray(u, dtype=float)
    outside = np.maximum(np.maximum(-u, u - d), 0.0)
    dist_out = np.linalg.norm(outside, axis=-1)
    dist_in = np.minimum(u, d - u).min(axis=-1)
    return np.where(dist_out > 0, dist_out, np.abs(dist_in))


def boxes_aabb(o, R, d) -> tuple[np.ndarray, np.ndarray]:
    """World axis-aligned bounding boxes of oriented boxes: o (m, 3), R (m, 3, 3), d (m, 3) mm
    -> ``lo, hi`` (m, 3) mm. Exact for the box (the extreme corners per axis)."""
    o, R, d = (np.asarray(x, dtype=float) for x in (o, R, d))
    span = R * d[:, None, :]  # column j = edge vector along local axis j, (m, 3, 3)
    lo = o + np.minimum(span, 0.0).sum(axis=2)
    hi = o + np.maximum(span, 0.0).sum(axis=2)
    return lo, hi


def aabb_overlap_pairs(lo, hi, eps: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs ``(a, b)``, a < b, of axis-aligned boxes that overlap (closed, grown by eps mm).

    lo, hi (m, 3). Returns int arrays (k,), sorted by (a, b).

    Broad phase on a k-d tree of the box centres (Chebyshev metric): two boxes can overlap only
    when their centres are within the sum of their largest half-extents ``key``. The boxes of
    ordinary size (key <= 2x the median) are paired by one ``query_pairs`` at twice their
    largest key; each larger box asks the tree for the boxes within twice its own key that are
    not larger than it (so each pair is found once, by its larger box, and one huge box does
    not make every small one search far). Then the exact closed-interval test on every axis.
    O(m log m + candidates): at 10,000 sparse boxes tens of ms, where the sweep on one axis
    it replaced compared every box with hundreds of others. A prefilter for the exact SAT test
    of ``boxes_intersect``; tested against the all-pairs test (tests/model/test_geometry.py).
    """
    lo = np.asarray(lo, dtype=float).reshape(-1, 3)
    hi = np.asarray(hi, dtype=float).reshape(-1, 3)
    m = len(lo)
    empty = np.zeros(0, dtype=np.int64)
    if m < 2:
        return empty, empty
    centre = (lo + hi) / 2.0
    key = ((hi - lo) / 2.0).max(axis=1) + eps

    def reach(k):
        # Twice the key, erring on the large side by far more than the rounding of centre and
        # half-extent (~1e-16 relative): a candidate too many costs one exact test, one too
        # few would lose a pair.
        return 2.0 * k * (1.0 + 1e-9) + 1e-9 * (np.abs(centre).max() + key.max())

    tree = cKDTree(centre)
    big = key > 2.0 * np.median(key)
    small = np.flatnonzero(~big)
    parts = []
    if len(small) > 1:
        sub = small if len(small) < m else None
        t = tree if sub is None else cKDTree(centre[small])
        pq = t.query_pairs(float(reach(key[small].max())), p=np.inf, output_type="ndarray")
        parts.append(pq if sub is None else sub[pq])
    for i in np.flatnonzero(big):
        jj = np.asarray(tree.query_ball_point(centre[i], float(reach(key[i])), p=np.inf),
                        dtype=np.int64)
        # Only partners smaller than i (ties: by index), so a pair of big boxes comes once.
        jj = jj[(key[jj] < key[i]) | ((key[jj] == key[i]) & (jj < i))]
        parts.append(np.column_stack([np.full(len(jj), i, dtype=np.int64), jj]))
    cand = np.concatenate(parts).reshape(-1, 2).astype(np.int64) if parts else np.zeros((0, 2), np.int64)
    ii, jj = cand[:, 0], cand[:, 1]
    ok = np.all((lo[jj] <= hi[ii] + 2.0 * eps) & (lo[ii] <= hi[jj] + 2.0 * eps), axis=1)
    a, b = np.minimum(ii[ok], jj[ok]), np.maximum(ii[ok], jj[ok])
    order = np.lexsort((b, a))
    return a[order], b[order]
