"""An independent dense-sampling oracle for straight-move legality, written from the spec alone.

It does not import planner.model.geometry or planner.rules.legality: its own rotation (explicit matrix
products from yaw, pitch, roll), its own point-in-cuboid, its own tolerance half-sphere.

Straight move p0 -> p1 is legal (rule 13) when every point of it is inside some box, or it
starts in the half-sphere of an exit point of box i towards j and ends in the half-sphere of the
entry point of box j from i (rule 11). The segment is sampled every ``step_mm``; the depth of a
point inside the union (max over boxes of its distance to the nearest face, negative outside) is
1-Lipschitz, so a sample at depth >= h covers the segment within h of it. Intervals that no
sample covers are halved until decided or shorter than ``margin_mm``; those are ties on a
boundary and are reported as "boundary", not guessed.
"""
from __future__ import annotations

import math

import numpy as np


def rot_x(a):
    c, s = math.cos(math.radians(a)), math.sin(math.radians(a))
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=float)


def rot_y(a):
    c, s = math.cos(math.radians(a)), math.sin(math.radians(a))
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=float)


def rot_z(a):
    c, s = math.cos(math.radians(a)), math.sin(math.radians(a))
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=float)


def rotation(yaw, pitch, roll, convention="zyx"):
    if convention == "zyx":
        return rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)
    if convention == "xyz":
        return rot_x(roll) @ rot_y(pitch) @ rot_z(yaw)
    raise ValueError(convention)


class Box:
    """origin (x, y, z, yaw, pitch, roll), dims (W, L, H): the set o + R u, 0 <= u <= d."""

    def __init__(self, origin, dims, convention="zyx"):
        self.o = np.array(origin[:3], dtype=float)
        self.R = rotation(*origin[3:6], convention=convention)
        self.d = np.array(dims, dtype=float)

    def local(self, p):
        return (np.asarray(p, dtype=float) - self.o) @ self.R  # R^T (p - o), row-wise

    def world(self, u):
        return self.o + self.R @ np.asarray(u, dtype=float)

    def depth(self, p):
        """Signed distance-like depth: min over the 6 faces (> 0 inside, < 0 outside). (n,)"""
        u = self.local(np.atleast_2d(p))
        return np.minimum(u, self.d - u).min(axis=-1)


def union_depth(boxes, P):
    return np.max([b.depth(P) for b in boxes], axis=0)


def in_half_sphere(box, centre, radius, p, margin):
    """True / False / "boundary" for the rule-11 half-sphere (ball of radius R inside the box)."""
    dist = float(np.linalg.norm(np.asarray(p, dtype=float) - centre))
    dep = float(box.depth(p)[0])
    if dist < radius - margin and dep >= -margin * 0.01:
        return True
    if dist > radius + margin or dep < -margin:
        return False
    return "boundary"


def oracle_straight_legal(boxes, links, p0, p1, step_mm=0.5, margin_mm=1e-3):
    """links: iterable of (exit_box, exit_point_world, exit_R, entry_box, entry_point_world, entry_R).

    Returns True, False or "boundary".
    """
    p0, p1 = np.asarray(p0, dtype=float)[:3], np.asarray(p1, dtype=float)[:3]
    tie = False
    for ebox, ex, er, nbox, en, nr in links:
        a = in_half_sphere(ebox, ex, er, p0, margin_mm)
        b = in_half_sphere(nbox, en, nr, p1, margin_mm)
        if a is True and b is True:
            return True
        if a is not False and b is not False:
            tie = True
    inside = _segment_inside(boxes, p0, p1, step_mm, margin_mm)
    if inside is True:
        return True
    if inside == "boundary" or tie:
        return "boundary"
    return False


def _segment_inside(boxes, p0, p1, step_mm, margin_mm):
    if not boxes:
        return False
    L = float(np.linalg.norm(p1 - p0))
    if L < margin_mm:
        d = float(union_depth(boxes, p0[None])[0])
        return True if d > margin_mm else (False if d < -margin_mm else "boundary")
    n = max(1, math.ceil(L / step_mm))
    t = np.linspace(0.0, 1.0, n + 1)
    undecided = False
    # Work list of intervals [ta, tb]; a sample covers length depth in each direction.
    ta, tb = t[:-1], t[1:]
    for _ in range(60):
        mids = (ta + tb) / 2
        ends = np.concatenate([ta, tb, mids])
        dep = union_depth(boxes, p0 + ends[:, None] * (p1 - p0))
        if (dep < -margin_mm).any():
            return False
        k = len(ta)
        da, db, dm = dep[:k], dep[k:2 * k], dep[2 * k:]
        half = (tb - ta) * L / 2
        # Covered when the endpoints' and the midpoint's balls overlap across the interval.
        covered = (np.maximum(da, 0) + np.maximum(dm, 0) >= half) & \
                  (np.maximum(dm, 0) + np.maximum(db, 0) >= half)
        covered |= (da >= 2 * half) | (db >= 2 * half)
        todo = ~covered
        if not todo.any():
            return "boundary" if undecided else True
        tiny = todo & (half * 2 < margin_mm)
        if tiny.any():
            undecided = True
            todo &= ~tiny
            if not todo.any():
                return "boundary"
        ta, tb = ta[todo], tb[todo]
        ta, tb = np.concatenate([ta, (ta + tb) / 2]), np.concatenate([(ta + tb) / 2, tb])
    return "boundary"
