"""The emitted form of a solved route in one compiled call: rounding, moves, collinear merge.

``router._emit`` turns a solved corner chain into the moves the program writes. Per corner and
per move that was a Python loop of small steps (a rounding call, a list per move, a merge test
per crossing), most of a small query's fixed cost. Here it is one pass:

1. every pose but the start (row 0: the robot is there, it stays exact) is rounded to
   ``DECIMALS`` as numpy's ``np.round`` does (``rint(x * 10**d) / 10**d``, then ``+ 0.0``: no
   negative zero), all six columns;
2. segment k (corner k -> k + 1) becomes a move: a transfer stays one; an inside segment
   followed by an inside segment in another workspace is a "crossing" move (w, next w);
3. a crossing move followed by an inside move in its second workspace is merged with it when
   the middle corner lies within 1e-3 mm of the straight line (one straight move through the
   intersection) and that straight move is legal for the active workspaces — a verdict of
   ``legality.straight_verdicts``, the checker's own test, which compiled code cannot call
   without freezing a copy of it into this kernel's cache: the kernel stops and asks for it
   (``emit_moves`` fills it in and calls again; a route asks at most a few times, mostly
   never);
4. moves that do not move (start pose == end pose) are dropped.

The query's other per-point loops are here too: ``containing``, the containment test of its
start, goal and rounded goal (``WorkspaceSet.contains``'s test on the set's packed boxes, in
one call), and ``in_shrunk``, the shrunk boxes that still hold the solved corners the
alternation moves (``query.inside_shrunk``'s test for all of them in one call).

The re-check of the emitted moves stays outside, in the router: one ``straight_verdicts`` call
for the whole route, an independent test of what was built here.

``emit_moves_reference`` is the same procedure in plain Python (the router's former code, its
distances written as the kernel's: square roots of sums of squares where ``math.hypot`` was —
at most the last bit of a distance compared with the 1e-3 mm tolerance), the reference the
tests compare the kernel with (random chains and the peer problems). numba is
loaded lazily through ``planner.model.jit`` (``cache=True``); without it the reference
answers. Units: mm and degrees.
"""
from __future__ import annotations

import math
from typing import Callable

import numpy as np

from planner.model import jit
from planner.model.conventions import DECIMALS

__all__ = ["CROSSING", "INSIDE", "TRANSFER", "containing", "emit_moves", "in_shrunk", "emit_moves_reference", "loaded",
           "warm"]

#: Move kinds in the kernel's output (segments use INSIDE and TRANSFER only).
INSIDE, TRANSFER, CROSSING = 0, 1, 2
#: mm: a middle corner this close to the straight line is collinear (merge test).
COLLINEAR_MM = 1e-3

#: (numba compiles module-level numbers into the kernel as constants)
_SCALE = 10.0 ** DECIMALS
_KERNEL = None
_CONTAINS = None
_IN_SHRUNK = None
#: Boxes per point that ``containing`` makes room for at first.
_CONTAIN_CAP = 16


def _emit(P, start, goal, ypr, seg, known, E, moves, pos_of, lo, used):  # pragma: no cover
    """E (n, 6): the rounded poses (``emit_moves``: which they are); moves (n - 1, 5) int64 rows (kind, w0, w1, i0, i1), the
    move from E[i0] to E[i1] (w1 = -1 for an inside move);
    used[pos_of[w - lo]] set for every workspace w of a move (``used`` all False on entry).
    Returns the number of moves, or
    -(1 + a * n + b) when the merge needs the verdict of the straight move E[a] -> E[b]
    (``known[a, b]``: -1 unknown, 0 illegal, 1 legal)."""
    n = P.shape[0]
    one = ypr.shape[0] == 1
    for c in range(6):
        E[0, c] = start[c]
    for i in range(1, n):
        for c in range(3):
            x = goal[c] if i == n - 1 else P[i, c]
            E[i, c] = np.rint(x * _SCALE) / _SCALE + 0.0
            y = ypr[0, c] if one else ypr[i, c]
            E[i, 3 + c] = np.rint(y * _SCALE) / _SCALE + 0.0
    s = n - 1
    for k in range(s):
        kind, w0, w1 = seg[k, 0], seg[k, 1], seg[k, 2]
        if kind == 0:
            w1 = -1
            if k + 1 < s and seg[k + 1, 0] == 0 and seg[k + 1, 1] != w0:
                kind, w1 = 2, seg[k + 1, 1]
        moves[k, 0] = kind
        moves[k, 1] = w0
        moves[k, 2] = w1
        moves[k, 3] = k
        moves[k, 4] = k + 1
    cnt = s
    i = 0
    while i + 1 < cnt:
        if moves[i, 0] == 2 and moves[i + 1, 0] == 0 and moves[i + 1, 1] == moves[i, 2]:
            a, m1, b = moves[i, 3], moves[i, 4], moves[i + 1, 4]
            dx, dy, dz = E[b, 0] - E[a, 0], E[b, 1] - E[a, 1], E[b, 2] - E[a, 2]
            L = math.sqrt(dx * dx + dy * dy + dz * dz)
            if L > 0:
                t = ((E[m1, 0] - E[a, 0]) * dx + (E[m1, 1] - E[a, 1]) * dy
                     + (E[m1, 2] - E[a, 2]) * dz) / (L * L)
                t = min(max(t, 0.0), 1.0)
                ox = E[a, 0] + t * dx - E[m1, 0]
                oy = E[a, 1] + t * dy - E[m1, 1]
                oz = E[a, 2] + t * dz - E[m1, 2]
                if math.sqrt(ox * ox + oy * oy + oz * oz) <= COLLINEAR_MM:
                    v = known[a, b]
                    if v < 0:
                        return -(1 + a * n + b)
                    if v == 1:
                        moves[i, 4] = b
                        for j in range(i + 1, cnt - 1):
                            for c in range(5):
                                moves[j, c] = moves[j + 1, c]
                        cnt -= 1
                        continue
        i += 1
    out = 0
    for j in range(cnt):
        a, b = moves[j, 3], moves[j, 4]
        same = True
        for c in range(6):
            if E[a, c] != E[b, c]:
                same = False
                break
        if not same:
            for c in range(5):
                moves[out, c] = moves[j, c]
            used[pos_of[moves[j, 1] - lo]] = True
            if moves[j, 0] != 0:  # (a crossing or a transfer: two workspaces)
                used[pos_of[moves[j, 2] - lo]] = True
            out += 1
    return out


def _contains(pts, box, active, idx):  # pragma: no cover - compiled
    """idx[i, :c_i]: positions of the active boxes holding point i (packed boxes, grown by
    their eps: ``legality_kernel.pack_boxes``, whose rows are read by number — AXES 0, OFF 9,
    HI 12, LO 15, CENTRE 16, RADIUS 19, pinned by a test), in position order; only the first
    idx.shape[1] are written. Returns c (n,) int64, all of them counted."""
    n = pts.shape[0]
    m = box.shape[1]
    cap = idx.shape[1]
    cnt = np.zeros(n, dtype=np.int64)
    for i in range(n):
        x, y, z = pts[i, 0], pts[i, 1], pts[i, 2]
        c = 0
        for j in range(m):
            if not active[j]:
                continue
            # The box's bounding sphere (with a rounding margin) first: a box whose sphere
            # does not hold the point cannot hold it.
            wx, wy, wz = x - box[16, j], y - box[17, j], z - box[18, j]
            if wx * wx + wy * wy + wz * wz > box[19, j] * box[19, j]:
                continue
            ok = True
            for ax in range(3):
                # u = p . R[:, ax] - o . R[:, ax]: ``geo.points_in_boxes``'s expression
                u = (x * box[3 * ax, j] + y * box[3 * ax + 1, j] + z * box[3 * ax + 2, j]) \
                    - box[9 + ax, j]
                if not (u >= box[15, j] and u <= box[12 + ax, j]):
                    ok = False
                    break
            if ok:
                if c < cap:
                    idx[i, c] = j
                c += 1
        cnt[i] = c
    return cnt


def _in_shrunk(X, ptr, pos, o, R, d, inset, keep):  # pragma: no cover - compiled
    """keep[t] for t in ptr[i] .. ptr[i + 1] - 1: is point X[i] in box pos[t] shrunk by inset
    (at most half of each side), 1e-9 mm slack? ``query.inside_shrunk``'s arithmetic, term
    by term."""
    for i in range(X.shape[0]):
        x0, x1, x2 = X[i, 0], X[i, 1], X[i, 2]
        for t in range(ptr[i], ptr[i + 1]):
            b = pos[t]
            d0, d1, d2 = x0 - o[b, 0], x1 - o[b, 1], x2 - o[b, 2]
            ok = True
            for c in range(3):
                u = d0 * R[b, 0, c] + d1 * R[b, 1, c] + d2 * R[b, 2, c]
                lo = min(inset, d[b, c] / 2)
                if not (lo - 1e-9 <= u <= d[b, c] - lo + 1e-9):
                    ok = False
                    break
            keep[t] = ok


def _load():
    """Load (numba's cache) or compile the kernels; None when numba cannot be imported."""
    if not jit.compile_globals(globals(), ("_emit", "_contains", "_in_shrunk")):
        return None
    # One tiny call loads the machine code now rather than in the first query.
    _emit(np.zeros((2, 3)), np.zeros(6), np.zeros(6), np.zeros((1, 3)),
          np.zeros((1, 3), dtype=np.int64), np.full((2, 2), -1, dtype=np.int8),
          np.empty((2, 6)), np.empty((1, 5), dtype=np.int64), np.zeros(1, dtype=np.int64), 0,
          np.zeros(1, dtype=np.bool_))
    _contains(np.zeros((1, 3)), np.zeros((21, 1)), np.ones(1, dtype=np.bool_),
              np.empty((1, 1), dtype=np.int64))
    one = np.zeros((1, 3))
    _in_shrunk(one, np.array([0, 1]), np.zeros(1, dtype=np.int64), one, np.eye(3)[None],
               np.ones((1, 3)), 0.01, np.zeros(1, dtype=np.bool_))
    return {"_CONTAINS": _contains, "_IN_SHRUNK": _in_shrunk, "_KERNEL": _emit}


_K = jit.Kernel(globals(), _load)
_build, loaded, warm = _K.get, _K.loaded, _K.warm


def containing(pts: np.ndarray, boxes: np.ndarray, active: np.ndarray):
    """Positions of the active boxes holding each point, or None when the kernel is not
    loaded: pts (n, 3+) float mm, boxes ``legality_kernel.pack_boxes`` of the set (closed
    boxes grown by their eps, ``WorkspaceSet.contains``'s test), active bool (m,). Returns
    (idx (n, >= max counts) int64, counts: a list of n ints): point i is in boxes
    idx[i, :counts[i]], in position order."""
    kern = _CONTAINS
    if kern is None:
        return None
    pts = np.ascontiguousarray(pts, dtype=np.float64)
    active = np.ascontiguousarray(active, dtype=np.bool_)
    # Room for a few boxes per point (a point is in one to three, mostly), not m of them
    # (a whole-set buffer per query); a point in more is counted, and the call repeated.
    idx = np.empty((len(pts), min(_CONTAIN_CAP, boxes.shape[1])), dtype=np.int64)
    cnt = kern(pts, boxes, active, idx).tolist()
    if cnt and max(cnt) > idx.shape[1]:
        idx = np.empty((len(pts), max(cnt)), dtype=np.int64)
        cnt = kern(pts, boxes, active, idx).tolist()
    return idx, cnt


def in_shrunk(X: np.ndarray, ptr: np.ndarray, pos: np.ndarray, o, R, d, inset: float):
    """keep bool (ptr[-1],), or None when the kernel is not loaded: for each point X[i] (k, 3)
    mm and each box position pos[t], t in ptr[i] .. ptr[i + 1] - 1, whether the box (o (m, 3),
    R (m, 3, 3) columns = local axes, d (m, 3) mm) shrunk by ``inset`` mm holds the point —
    ``query.inside_shrunk`` for many points in one call."""
    kern = _IN_SHRUNK
    if kern is None:
        return None
    keep = np.empty(len(pos), dtype=np.bool_)
    kern(X, ptr, pos, o, R, d, float(inset), keep)
    return keep


def emit_moves(P: np.ndarray, start: np.ndarray, goal: np.ndarray, ypr: np.ndarray,
               seg: np.ndarray, legal: Callable[[np.ndarray, np.ndarray], bool],
               pos_of: np.ndarray, lo: int, m: int):
    """The emitted route of a solved chain (module docstring).

    The poses: row 0 the start (6,) (kept exact), row i >= 1 the corner P[i] (n, 3) mm — the
    last one at the goal's position goal[:3] — with the orientation ypr[i] (deg; ypr (n, 3)),
    or ypr[0] on every row when ypr is (1, 3); all rounded but the start.
    seg (n - 1, 3) int64: per segment (INSIDE or TRANSFER, w0, w1) — the inside segment's
    workspace twice, or a transfer's (src, dst); ``legal(p0, p1)`` ((3,) mm each): is that
    straight move legal (the merge's test); pos_of int64: the position in the set of each
    workspace number w at ``pos_of[w - lo]``; m: the number of boxes in the set.
    Returns (E (n, 6) the rounded poses, moves (q, 5) int64 rows (kind, w0, w1, i0, i1): a move
    from E[i0] to E[i1], kind INSIDE / TRANSFER / CROSSING, w1 = -1 for an inside move; the
    move covers segments i0 .. i1 - 1), used bool (m,): the positions of the moves'
    workspaces. The compiled kernel once loaded, else the reference."""
    kern = _KERNEL
    if kern is None:
        return emit_moves_reference(P, start, goal, ypr, seg, legal, pos_of, lo, m)
    c = np.ascontiguousarray
    P, start, goal, ypr = c(P, dtype=np.float64), c(start, dtype=np.float64), \
        c(goal, dtype=np.float64), c(ypr, dtype=np.float64)
    seg = c(seg, dtype=np.int64).reshape(-1, 3)
    n = len(P)
    E = np.empty((n, 6))
    moves = np.empty((max(n - 1, 0), 5), dtype=np.int64)
    known = np.empty((n, n), dtype=np.int8)
    known.fill(-1)
    while True:
        used = np.zeros(m, dtype=np.bool_)
        r = kern(P, start, goal, ypr, seg, known, E, moves, pos_of, lo, used)
        if r >= 0:
            return E, moves[:r], used
        a, b = divmod(-r - 1, n)
        known[a, b] = 1 if legal(E[a, :3], E[b, :3]) else 0


def emit_moves_reference(P: np.ndarray, start: np.ndarray, goal: np.ndarray, ypr: np.ndarray,
                         seg: np.ndarray, legal: Callable[[np.ndarray, np.ndarray], bool],
                         pos_of: np.ndarray, lo: int, m: int):
    """``emit_moves`` in plain Python and numpy (the tests' reference): the same arguments and
    the same result."""
    P = np.asarray(P, dtype=np.float64).reshape(-1, 3)
    poses = np.empty((len(P), 6))
    poses[:, :3] = P
    poses[:, 3:] = ypr
    poses[0] = start
    if len(P) > 1:
        poses[-1, :3] = np.asarray(goal)[:3]
    E = poses.copy()
    E[1:] = np.round(poses[1:], DECIMALS) + 0.0
    segs = [tuple(int(x) for x in r) for r in np.asarray(seg, dtype=np.int64).reshape(-1, 3)]
    moves = []
    for k, (kind, w0, w1) in enumerate(segs):
        if kind == INSIDE:
            w1 = -1
            if k + 1 < len(segs) and segs[k + 1][0] == INSIDE and segs[k + 1][1] != w0:
                kind, w1 = CROSSING, segs[k + 1][1]
        moves.append([kind, w0, w1, k, k + 1])
    P = E[:, :3].tolist()
    i = 0
    while i + 1 < len(moves):
        a, b = moves[i], moves[i + 1]
        if a[0] == CROSSING and b[0] == INSIDE and b[1] == a[2]:
            p0, p1, p2 = P[a[3]], P[a[4]], P[b[4]]
            d = [p2[c] - p0[c] for c in range(3)]
            L = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
            if L > 0:
                t = ((p1[0] - p0[0]) * d[0] + (p1[1] - p0[1]) * d[1]
                     + (p1[2] - p0[2]) * d[2]) / (L * L)
                t = min(max(t, 0.0), 1.0)
                o = [p0[c] + t * d[c] - p1[c] for c in range(3)]
                if math.sqrt(o[0] * o[0] + o[1] * o[1] + o[2] * o[2]) <= COLLINEAR_MM \
                        and legal(E[a[3], :3], E[b[4], :3]):
                    a[4] = b[4]
                    del moves[i + 1]
                    continue
        i += 1
    rows = E.tolist()
    mv = np.array([m for m in moves if rows[m[3]] != rows[m[4]]], dtype=np.int64).reshape(-1, 5)
    used = np.zeros(m, dtype=bool)
    ws = [w for c, w0, w1, _, _ in mv.tolist() for w in ((w0,) if c == INSIDE else (w0, w1))]
    used[np.asarray(pos_of)[np.array(ws, dtype=np.int64) - lo]] = True
    return E, mv, used
