"""The compiled straight-move verdict shared by the checker and the router (rule 13).

Same decisions as the numpy reference in ``planner.rules.legality`` (``geo.clip_segments`` then
``geo.intervals_cover`` for "inside the union", ``transfer_links`` for exit -> entry paths):
per segment, clip it against each active box by the slab test in the box frame, keep the
non-empty parameter intervals sorted by start and check that they cover [0, 1] without a hole;
a segment that is not inside is then matched against the active links (start in the exit
point's tolerance half-sphere, end in the entry point's). One compiled call answers the whole
verdict of a batch: no numpy temporaries, one thread, no allocation per segment.

Three shortcuts, none of which can change a verdict (tests/rules/test_legality.py compares
with the reference on random and hard inputs, 0 differences):

* a box whose bounding sphere (half-diagonal of the grown box, plus a rounding margin of 1e-9
  of the coordinates' size) is farther from the segment than its radius is skipped — it could
  only contribute an empty interval, which never changes a cover (the cull runs first for all
  boxes, in a loop without branches over the box-major packed rows, which the compiler
  vectorises: 1.3-1.4x faster per segment than culling box by box inside the clip loop);
* a box whose interval is the whole [0, 1] ends the box loop: the segment is inside;
* the slab loop stops at the first empty axis.

Compiled by numba with ``cache=True``: the first call after an install compiles once (a few
seconds) and writes the machine code to numba's cache — next to this file, or, when the
install is read-only, to numba's user-wide cache directory (``~/.cache/numba`` or
``NUMBA_CACHE_DIR``; numba's own fallback, tested in ``tests/rules/test_legality.py``). Later
processes load it in about a second. numba is imported lazily, so importing the rules layer
(and every CLI command that never checks a move) does not pay for it. No ``fastmath``: it
would allow reassociation and assume no NaN/inf, either of which could flip a verdict on a
face. ``parallel=False``: the callers make many small calls on a shared machine.

Units: mm. Inputs: segments p0, p1 (n, 3); the m boxes packed in one (21, m) array
(``pack_boxes``: R^T, o . R, d + eps, -eps, centre, culling radius, tolerance radius), the L
links in one (L, 8) array (``pack_links``: src and dst box positions, exit and entry points),
``active`` bool (m,). Output int64 (2, n): kind, link.
"""
from __future__ import annotations

import numpy as np

from planner.model import jit

__all__ = ["MIN_WORK_TO_LOAD", "kernel_available", "loaded", "pack_boxes", "pack_links",
           "segments_inside_compiled", "straight_verdicts_compiled", "warm", "worth_it"]

_KERNEL = None

#: Relative rounding margin of the bounding-sphere cull (mm per mm of coordinate size). The
#: distance computation errs by a few ulps of the coordinates (~1e-16 relative); 1e-9 is far
#: beyond that and still culls every box not within a hair of the segment.
CULL_MARGIN = 1e-9


#: Rows of the packed box array (``pack_boxes``), one column per box.
AXES, OFF, HI, LO, CENTRE, RADIUS, TOL, BOX_COLS = 0, 9, 12, 15, 16, 19, 20, 21
#: Columns of the packed link array (``pack_links``), one row per link.
L_SRC, L_DST, L_EX, L_EN, LINK_COLS = 0, 1, 2, 5, 8


def pack_boxes(o, R, d, eps, tol=None) -> np.ndarray:
    """One (21, m) float64 C-contiguous array for boxes o (m, 3), R (m, 3, 3) (columns =
    local axes), d (m, 3), eps (m,), tol (m,) mm: rows AXES.. (R^T row-major), OFF (o . R),
    HI (d + eps), LO (-eps), CENTRE, RADIUS (culling radius), TOL; one column per box. One
    array, so that a call hands numba few arguments (its dispatch costs ~0.3 us per argument);
    box-major columns, so that the cull reads each quantity of all boxes contiguously."""
    o = np.asarray(o, dtype=np.float64).reshape(-1, 3)
    R = np.asarray(R, dtype=np.float64).reshape(-1, 3, 3)
    d = np.asarray(d, dtype=np.float64).reshape(-1, 3)
    m = len(o)
    eps = np.broadcast_to(np.asarray(eps, dtype=np.float64), (m,))
    out = np.zeros((m, BOX_COLS))
    out[:, AXES:AXES + 9] = np.swapaxes(R, 1, 2).reshape(m, 9)
    # The same expression as the reference's offset (geo.clip_segments), so the box-frame
    # coordinates are the same numbers.
    out[:, OFF:OFF + 3] = np.einsum("mk,mkj->mj", o, R)
    out[:, HI:HI + 3] = d + eps[:, None]
    out[:, LO] = -eps
    half = d / 2.0
    centre = o + np.einsum("mij,mj->mi", R, half)
    out[:, CENTRE:CENTRE + 3] = centre
    r = np.linalg.norm(half + eps[:, None], axis=1)
    scale = np.abs(centre).max(axis=1) + r if m else np.zeros(0)
    out[:, RADIUS] = r + CULL_MARGIN * scale
    if tol is not None:
        out[:, TOL] = np.asarray(tol, dtype=np.float64)
    return np.ascontiguousarray(out.T)


def pack_links(src, dst, ex, en) -> np.ndarray:
    """One (L, 8) float64 array: src and dst box positions (exact small integers as floats),
    exit and entry points (world mm)."""
    out = np.zeros((len(src), LINK_COLS))
    out[:, L_SRC] = src
    out[:, L_DST] = dst
    out[:, L_EX:L_EX + 3] = np.asarray(ex, dtype=np.float64).reshape(-1, 3)
    out[:, L_EN:L_EN + 3] = np.asarray(en, dtype=np.float64).reshape(-1, 3)
    return out


def _verdicts(p0, p1, box, active, links, out):  # pragma: no cover - compiled
    """out[0, k] = 1 inside, 2 transfer (out[1, k] its link), 0 refused. Returns False (and
    stops) at the first non-finite coordinate: the caller then uses the reference."""
    n = p0.shape[0]
    m = box.shape[1]
    n_links = links.shape[0]
    s_buf = np.empty(m)
    e_buf = np.empty(m)
    near = np.empty(m, dtype=np.bool_)
    for k in range(n):
        x0, y0, z0 = p0[k, 0], p0[k, 1], p0[k, 2]
        x1, y1, z1 = p1[k, 0], p1[k, 1], p1[k, 2]
        if not (np.isfinite(x0) and np.isfinite(y0) and np.isfinite(z0)
                and np.isfinite(x1) and np.isfinite(y1) and np.isfinite(z1)):
            return False
        dx, dy, dz = x1 - x0, y1 - y0, z1 - z0
        len2 = dx * dx + dy * dy + dz * dz
        inv_len2 = 1.0 / len2 if len2 > 0.0 else 0.0
        size = max(abs(x0), abs(y0), abs(z0), abs(x1), abs(y1), abs(z1))
        margin = 1e-9 * size
        cnt = 0
        whole = False
        # Bounding-sphere cull of every box first, in a loop without branches over the
        # boxes' contiguous centre and radius rows (the compiler vectorises it): squared
        # distance from the centre to the segment against the radius.
        for j in range(m):
            wx = box[16, j] - x0
            wy = box[17, j] - y0
            wz = box[18, j] - z0
            t = min(max((wx * dx + wy * dy + wz * dz) * inv_len2, 0.0), 1.0)
            qx = wx - t * dx
            qy = wy - t * dy
            qz = wz - t * dz
            rr = box[19, j] + margin
            near[j] = active[j] and not (qx * qx + qy * qy + qz * qz > rr * rr)
        for j in range(m):
            if not near[j]:
                continue
            t_in = 0.0
            t_out = 1.0
            empty = False
            for ax in range(3):
                # a = (p0 - o) . R[:, ax], v = (p1 - p0) . R[:, ax]  (box frame), the
                # reference's expressions term by term.
                ux, uy, uz = box[3 * ax, j], box[3 * ax + 1, j], box[3 * ax + 2, j]
                a = (x0 * ux + y0 * uy + z0 * uz) - box[9 + ax, j]
                v = dx * ux + dy * uy + dz * uz
                b_lo = box[15, j]
                b_hi = box[12 + ax, j]
                if v == 0.0:
                    # Parallel to the slab: all or nothing.
                    if a < b_lo or a > b_hi:
                        empty = True
                        break
                    continue
                inv = 1.0 / v
                t1 = (b_lo - a) * inv
                t2 = (b_hi - a) * inv
                if t1 > t2:
                    t1, t2 = t2, t1
                if t1 > t_in:  # noqa: PLR1730 - explicit compares, as the reference orders them
                    t_in = t1
                if t2 < t_out:  # noqa: PLR1730
                    t_out = t2
                if t_in > t_out:
                    empty = True
                    break
            if empty:
                continue
            if t_in <= 0.0 and t_out >= 1.0:
                whole = True  # one box holds the whole segment
                break
            # Insertion into the sorted buffer (a handful of intervals per segment).
            i = cnt
            while i > 0 and s_buf[i - 1] > t_in:
                s_buf[i] = s_buf[i - 1]
                e_buf[i] = e_buf[i - 1]
                i -= 1
            s_buf[i] = t_in
            e_buf[i] = t_out
            cnt += 1
        ok = whole
        if not whole:
            reach = 0.0
            ok = True
            for i in range(cnt):
                if s_buf[i] > reach:
                    ok = False  # sorted by start: a hole that no later interval can fill
                    break
                if e_buf[i] > reach:  # noqa: PLR1730
                    reach = e_buf[i]
                if reach >= 1.0:
                    break
            ok = ok and reach >= 1.0
        out[1, k] = -1
        if ok:
            out[0, k] = 1
            continue
        out[0, k] = 0
        for q in range(n_links):
            js = int(links[q, 0])
            jd = int(links[q, 1])
            if not (active[js] and active[jd]):
                continue
            found = True
            for end in range(2):
                if end == 0:
                    px, py, pz, jb = x0, y0, z0, js
                    cx, cy, cz = links[q, 2], links[q, 3], links[q, 4]
                else:
                    px, py, pz, jb = x1, y1, z1, jd
                    cx, cy, cz = links[q, 5], links[q, 6], links[q, 7]
                ex_, ey_, ez_ = px - cx, py - cy, pz - cz
                if not (np.sqrt(ex_ * ex_ + ey_ * ey_ + ez_ * ez_) < box[20, jb]):
                    found = False
                    break
                for ax in range(3):
                    u = (px * box[3 * ax, jb] + py * box[3 * ax + 1, jb]
                         + pz * box[3 * ax + 2, jb]) - box[9 + ax, jb]
                    if not (u >= box[15, jb] and u <= box[12 + ax, jb]):
                        found = False
                        break
                if not found:
                    break
            if found:
                out[0, k] = 2
                out[1, k] = q
                break
    return True


def _load():
    """Compile (or load from the cache) the kernel (``planner.model.jit``); None when numba
    cannot be imported."""
    if not jit.compile_globals(globals(), ("_verdicts",)):
        return None
    # One tiny call loads the cached machine code (or compiles it, once after an install),
    # so the cost lands here and not in the first real query.
    one = np.zeros((1, 3))
    _verdicts(one, one, pack_boxes(one, np.eye(3)[None], np.ones((1, 3)), np.zeros(1)),
              np.ones(1, dtype=np.bool_), np.zeros((0, LINK_COLS)),
              np.zeros((2, 1), dtype=np.int64))
    return {"_KERNEL": _verdicts}


#: Segment x box pairs from which a call loads the kernel even in a fresh process. Loading numba
#: and the cached machine code costs ~1 s once per process (numba's own start-up, not a
#: compile); below this much work the numpy reference is faster than that start-up, so a
#: one-off CLI check does not pay it. Once loaded (by a large call or ``warm()``), every call
#: uses the kernel. Either way the verdicts are the same (tests/rules/test_legality.py).
MIN_WORK_TO_LOAD = 200_000

_K = jit.Kernel(globals(), _load, min_work=MIN_WORK_TO_LOAD)
#: ``worth_it(work)``: use the kernel for ``work`` segment x box pairs? ``kernel_available()``:
#: can it be used (numba importable; loads it now)?
_build, loaded, warm, worth_it = _K.get, _K.loaded, _K.warm, _K.worth_it
kernel_available = warm


_NO_LINKS = np.zeros((0, LINK_COLS))


def straight_verdicts_compiled(p0, p1, boxes: np.ndarray, active, links=_NO_LINKS):
    """int64 (2, n): row 0 the kind (0 refused, 1 inside, 2 transfer), row 1 the link index
    (-1 unless a transfer), for segments p0 -> p1 (n, 3) float64 C-contiguous; or None when a
    coordinate is not finite (the caller then uses the reference).

    ``boxes`` from ``pack_boxes``, ``active`` bool (m,) contiguous, ``links`` from
    ``pack_links``. Raises RuntimeError when numba is unavailable.
    """
    kern = _KERNEL if _KERNEL is not None else _build()
    if kern is None:
        raise RuntimeError("numba is not available")
    out = np.zeros((2, p0.shape[0]), dtype=np.int64)
    if not kern(p0, p1, boxes, active, links, out):
        return None
    return out


def segments_inside_compiled(p0, p1, o, R, d, eps) -> np.ndarray:
    """bool (n,): does each segment p0[k] -> p1[k] stay inside the union of the boxes?

    Boxes unpacked (o (m, 3), R (m, 3, 3), d (m, 3), eps (m,) mm), all active, no links; for
    tests and one-off callers (``legality`` keeps the packed arrays per set). Non-finite
    coordinates raise ValueError. Raises RuntimeError when numba is unavailable.
    """
    c = np.ascontiguousarray
    p0 = c(np.asarray(p0, dtype=np.float64).reshape(-1, 3))
    p1 = c(np.asarray(p1, dtype=np.float64).reshape(-1, 3))
    boxes = pack_boxes(o, R, d, eps)
    res = straight_verdicts_compiled(p0, p1, boxes, np.ones(boxes.shape[1], dtype=np.bool_))
    if res is None:
        raise ValueError("segments_inside_compiled: non-finite coordinates")
    return res[0] == 1
