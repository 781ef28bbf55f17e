"""The compiled "segment inside the union of boxes" test shared by the checker and the router.

Same decision as the numpy reference in ``planner.rules.legality`` (``geo.clip_segments`` then
``geo.intervals_cover``): per segment, clip it against each box by the slab test in the box
frame, keep the non-empty parameter intervals, sort them by start and check that they cover
[0, 1] without a hole. The numpy version builds ~20 (n, m, 3) temporaries and is memory-bound;
this one keeps a segment's intervals in a small buffer (one thread, no allocation per segment
beyond the output).

Compiled by numba with ``cache=True``: the first call after an install compiles once (a few
seconds) and writes the machine code to numba's cache — next to this file, or, when the
install is read-only, to numba's user-wide cache directory (``~/.cache/numba`` or
``NUMBA_CACHE_DIR``; numba's own fallback, tested in ``tests/rules/test_legality.py``). Later
processes load it in milliseconds. numba is imported lazily, so importing the rules layer (and
every CLI command that never checks a move) does not pay for it.

Units: mm. Shapes: p0, p1 (n, 3); o (m, 3), R (m, 3, 3) columns = local axes, d (m, 3),
eps (m,) how far each box is grown. Output bool (n,).
"""
from __future__ import annotations

import numpy as np

__all__ = ["MIN_WORK_TO_LOAD", "kernel_available", "segments_inside_compiled", "warm", "worth_it"]

_KERNEL = None
_FAILED = False


def _build():
    """Compile (or load from the cache) the kernel; None when numba cannot be imported."""
    global _KERNEL, _FAILED
    if _KERNEL is not None or _FAILED:
        return _KERNEL
    try:
        import numba
    except ImportError:  # numba is a dependency; without it the numpy reference is used
        _FAILED = True
        return None

    @numba.njit(cache=True, nogil=True)
    def _inside(p0, p1, o, R, d, eps, out):  # pragma: no cover - compiled
        n = p0.shape[0]
        m = o.shape[0]
        s_buf = np.empty(m)
        e_buf = np.empty(m)
        for k in range(n):
            cnt = 0
            for j in range(m):
                t_in = 0.0
                t_out = 1.0
                empty = False
                for ax in range(3):
                    # a = (p0 - o) . R[:, ax], v = (p1 - p0) . R[:, ax]  (box frame)
                    a = (p0[k, 0] * R[j, 0, ax] + p0[k, 1] * R[j, 1, ax] + p0[k, 2] * R[j, 2, ax]) \
                        - (o[j, 0] * R[j, 0, ax] + o[j, 1] * R[j, 1, ax] + o[j, 2] * R[j, 2, ax])
                    v = (p1[k, 0] - p0[k, 0]) * R[j, 0, ax] + (p1[k, 1] - p0[k, 1]) * R[j, 1, ax] \
                        + (p1[k, 2] - p0[k, 2]) * R[j, 2, ax]
                    lo = -eps[j]
                    hi = d[j, ax] + eps[j]
                    if v == 0.0:
                        # Parallel to the slab: all or nothing.
                        if a < lo or a > hi:
                            empty = True
                            break
                        continue
                    inv = 1.0 / v
                    t1 = (lo - a) * inv
                    t2 = (hi - a) * inv
                    if t1 > t2:
                        t1, t2 = t2, t1
                    if t1 > t_in:
                        t_in = t1
                    if t2 < t_out:
                        t_out = t2
                    if t_in > t_out:
                        empty = True
                        break
                if empty:
                    continue
                # Insertion into the sorted buffer (a handful of intervals per segment).
                i = cnt
                while i > 0 and s_buf[i - 1] > t_in:
                    s_buf[i] = s_buf[i - 1]
                    e_buf[i] = e_buf[i - 1]
                    i -= 1
                s_buf[i] = t_in
                e_buf[i] = t_out
                cnt += 1
            reach = 0.0
            ok = True
            for i in range(cnt):
                if s_buf[i] > reach:
                    ok = False  # sorted by start: a hole that no later interval can fill
                    break
                if e_buf[i] > reach:
                    reach = e_buf[i]
                if reach >= 1.0:
                    break
            out[k] = ok and reach >= 1.0
        return out

    # One tiny call loads the cached machine code (or compiles it, once after an install), so
    # the cost lands here and not in the first real query.
    one = np.zeros((1, 3))
    _inside(one, one, one, np.eye(3)[None], np.ones((1, 3)), np.zeros(1), np.zeros(1, dtype=np.bool_))
    _KERNEL = _inside
    return _KERNEL


#: Segment x box pairs from which a call loads the kernel even in a fresh process. Loading numba
#: and the cached machine code costs ~1 s once per process (numba's own start-up, not a
#: compile); below this much work the numpy reference is faster than that start-up, so a
#: one-off CLI check does not pay it. Once loaded (by a large call or ``warm()``), every call
#: uses the kernel. Either way the verdicts are the same (tests/rules/test_legality.py).
MIN_WORK_TO_LOAD = 200_000


def worth_it(work: int) -> bool:
    """Use the kernel for ``work`` segment x box pairs? True when it is loaded already, or when
    the work pays for loading it (and numba is importable)."""
    if _KERNEL is not None:
        return True
    if _FAILED or work < MIN_WORK_TO_LOAD:
        return False
    return _build() is not None


def warm() -> bool:
    """Load (or compile, the first time after an install) the kernel now; for long-running
    processes (batch workers, benchmarks) that will make many small calls. True if loaded."""
    return _build() is not None


def kernel_available() -> bool:
    """Whether the compiled kernel can be used (numba importable); compiles it on first call."""
    return _build() is not None


def segments_inside_compiled(p0, p1, o, R, d, eps) -> np.ndarray:
    """bool (n,): does each segment p0[k] -> p1[k] stay inside the union of the boxes?

    See the module docstring for shapes. Raises RuntimeError when numba is unavailable (the
    caller, ``legality.segments_inside``, then uses the numpy reference).
    """
    kern = _build()
    if kern is None:
        raise RuntimeError("numba is not available")
    out = np.zeros(len(p0), dtype=np.bool_)
    if not len(p0) or not len(o):
        return out
    c = np.ascontiguousarray  # no copy when already float64 and C-ordered
    return kern(c(p0, dtype=np.float64), c(p1, dtype=np.float64), c(o, dtype=np.float64),
                c(R, dtype=np.float64), c(d, dtype=np.float64), c(eps, dtype=np.float64), out)
