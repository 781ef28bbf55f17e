"""The alternatives' lower bound and path lengths in one compiled call per path.

``router._lower_bound`` ranks the corridor alternatives (more than k of them: the k smallest
bounds are solved) and screens each alternative before its solve (``best_only``); the
k-alternatives' search compares paths by ``QueryGraph.length``. Both were Python loops over a
path's nodes (a position tuple per node, a ``math.dist`` per stretch, four box distances per free
corner), ~20 µs a call at 1,000 boxes, called ~7 times (bound) and ~20 times (length) per query.

Both must give the SAME floats as the Python versions (``router._lower_bound_of``,
``QueryGraph.length``'s former body): the bound decides which alternatives are solved, the length
which alternatives are kept. So:

* ``_dist`` is CPython 3.11's ``math.dist`` (``Modules/mathmodule.c``, ``vector_norm``: the
  Veltkamp split, three compensation sums, one correction step) line by line; a difference whose
  largest component is subnormal (never between mm coordinates that differ at all) returns NaN
  and the caller answers with the Python version;
* the box distance is ``_lower_bound_of``'s ``to_box`` in its order of operations (per axis:
  the dot with the box's axis minus that axis' dot with the origin, the clamp, the sum of
  squares from 0.0, one square root), over the table ``box_rows`` builds with numpy's
  elementwise products and sums in the same order as ``router._box_columns``;
* sums run left to right from 0.0, as Python 3.11's ``sum`` of floats does (3.12 compensates:
  the tests compare with the Python versions, so a change would show there);
* ``max(a, b)`` is Python's: a unless b > a.

No ``fastmath`` (``planner.model.jit``): a contracted multiply-add would change the last bits.
Loaded lazily through ``planner.model.jit`` (``cache=True``); without numba the callers keep the
Python versions. Units: mm.
"""
from __future__ import annotations

import math

import numpy as np

from planner.model import jit

__all__ = ["box_rows", "loaded", "lower_bound", "path_length", "warm"]

#: Veltkamp's splitter for doubles, 2**27 + 1 (CPython's T27)
_T27 = 134217729.0

_KERNEL = None


def _dist(ax, ay, az, bx, by, bz):  # pragma: no cover - compiled (tested against math.dist)
    """``math.dist((ax, ay, az), (bx, by, bz))`` of CPython 3.11, NaN for a subnormal maximum."""
    v0 = abs(ax - bx)
    v1 = abs(ay - by)
    v2 = abs(az - bz)
    mx = 0.0
    if v0 > mx:
        mx = v0
    if v1 > mx:
        mx = v1
    if v2 > mx:
        mx = v2
    if math.isinf(mx):
        return mx
    if math.isnan(v0) or math.isnan(v1) or math.isnan(v2):
        return math.nan
    if mx == 0.0:
        return mx
    max_e = math.frexp(mx)[1]
    if max_e < -1021:  # subnormal largest component: CPython's own path, not reproduced here
        return math.nan
    scale = math.ldexp(1.0, -max_e)
    csum = 1.0
    frac1 = 0.0
    frac2 = 0.0
    frac3 = 0.0
    for i in range(3):
        x = v0 if i == 0 else (v1 if i == 1 else v2)
        x *= scale
        t = x * _T27
        hi = t - (t - x)
        lo = x - hi
        x = hi * hi
        old = csum
        csum += x
        frac1 += (old - csum) + x
        x = 2.0 * hi * lo
        old = csum
        csum += x
        frac2 += (old - csum) + x
        frac3 += lo * lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2 + frac3))
    x = h
    t = x * _T27
    hi = t - (t - x)
    lo = x - hi
    x = -hi * hi
    old = csum
    csum += x
    frac1 += (old - csum) + x
    x = -2.0 * hi * lo
    old = csum
    csum += x
    frac2 += (old - csum) + x
    x = -lo * lo
    old = csum
    csum += x
    frac3 += (old - csum) + x
    x = csum - 1.0 + (frac1 + frac2 + frac3)
    return (h + x / (2.0 * h)) / scale


def _to_box(x0, x1, x2, rows, b):  # pragma: no cover - compiled
    """Distance (mm) from (x0, x1, x2) to box ``b`` (a row of ``box_rows``): ``to_box``'s floats."""
    u = (rows[b, 0] * x0 + rows[b, 1] * x1 + rows[b, 2] * x2) - rows[b, 9]
    e = u if u < 0.0 else (u - rows[b, 12] if u > rows[b, 12] else 0.0)
    s = 0.0 + e * e
    u = (rows[b, 3] * x0 + rows[b, 4] * x1 + rows[b, 5] * x2) - rows[b, 10]
    e = u if u < 0.0 else (u - rows[b, 13] if u > rows[b, 13] else 0.0)
    s += e * e
    u = (rows[b, 6] * x0 + rows[b, 7] * x1 + rows[b, 8] * x2) - rows[b, 11]
    e = u if u < 0.0 else (u - rows[b, 14] if u > rows[b, 14] else 0.0)
    s += e * e
    return math.sqrt(s)


def _length(ids, px, py, pz):  # pragma: no cover - compiled
    s = 0.0
    for k in range(len(ids) - 1):
        i, j = ids[k], ids[k + 1]
        s += _dist(px[i], py[i], pz[i], px[j], py[j], pz[j])
    return s


def _py_max(a, b):  # pragma: no cover - compiled
    return b if b > a else a


def _bound(ids, ends, cross, px, py, pz, rows, pos_of, lo):  # pragma: no cover - compiled
    """``router._lower_bound_of`` (its docstring) for node ids (m,) int64 whose first and last
    are fixed corners; ends (2 (m - 1),) int64: each segment's first workspace number, then each
    segment's last, pos_of[w - lo] its box's row; cross (n + 2,) bool: the free (crossing) nodes."""
    m = len(ids)
    if cross[ids[0]] or cross[ids[m - 1]]:
        return math.nan  # (not a route from a fixed corner to one: the caller's Python answers)
    total = 0.0
    prev = 0
    nfree = 0
    for k in range(1, m):
        if not cross[ids[k]]:
            i, j = ids[prev], ids[k]
            total += _dist(px[i], py[i], pz[i], px[j], py[j], pz[j])
            prev = k
        else:
            nfree += 1
    if nfree == 0:
        return total
    gains = 0.0
    ip = 0  # the stretch's fixed ends: path positions ip < k < ir
    k = 1
    while k < m:
        ir = k
        while cross[ids[ir]]:
            ir += 1
        if ir > k:  # free corners k .. ir - 1 between fixed ip and ir
            i, j = ids[ip], ids[ir]
            xp0, xp1, xp2 = px[i], py[i], pz[i]
            xr0, xr1, xr2 = px[j], py[j], pz[j]
            direct = _dist(xp0, xp1, xp2, xr0, xr1, xr2)
            g = 0.0
            for f in range(k, ir):
                a = pos_of[ends[m - 1 + f - 1] - lo]  # last workspace of the segment before
                b = pos_of[ends[f] - lo]  # first workspace of the segment after
                via = _py_max(_to_box(xp0, xp1, xp2, rows, a), _to_box(xp0, xp1, xp2, rows, b)) \
                    + _py_max(_to_box(xr0, xr1, xr2, rows, a), _to_box(xr0, xr1, xr2, rows, b))
                g = _py_max(g, via - direct)
            gains += g  # (Python sums every stretch's gain: + 0.0 changes no sum here)
        ip = ir
        k = ir + 1
    return total + gains


def _load():
    """Load (numba's cache) or compile the kernels; None when numba cannot be imported."""
    if not jit.compile_globals(globals(), ("_dist", "_to_box", "_py_max", "_length", "_bound"),
                               inline=("_py_max",)):
        return None
    z = np.zeros(2)
    ids = np.array([0, 1], dtype=np.int64)
    _length(ids, z, z, z)
    _bound(ids, np.zeros(2, dtype=np.int64), np.zeros(2, dtype=np.bool_), z, z, z,
           np.zeros((1, 15)), np.zeros(2, dtype=np.int64), 0)
    return {"_KERNEL": _bound}


_K = jit.Kernel(globals(), _load)
_build, loaded, warm = _K.get, _K.loaded, _K.warm


def box_rows(rotations: np.ndarray, origins: np.ndarray, dims: np.ndarray) -> np.ndarray:
    """(m, 15) float mm: per box its local axes (R's columns, 3 floats each), each axis' dot with
    the origin (r0c o0 + r1c o1, + r2c o2: ``router._box_columns``' order), the dims."""
    R, o = rotations, origins
    out = np.empty((len(R), 15))
    for c in range(3):
        out[:, 3 * c:3 * c + 3] = R[:, :, c]
        out[:, 9 + c] = (R[:, 0, c] * o[:, 0] + R[:, 1, c] * o[:, 1]) + R[:, 2, c] * o[:, 2]
    out[:, 12:] = dims
    return out


def path_length(ids: np.ndarray, px, py, pz):
    """Sum (mm) of ``math.dist`` between consecutive nodes ids (m,) int64 at columns px, py, pz
    (n + 2,) float mm; None when the kernel is not loaded or a distance is not reproduced."""
    if _KERNEL is None:
        return None
    out = _length(ids, px, py, pz)
    return None if out != out else out


def lower_bound(ids: np.ndarray, ends: np.ndarray, cross: np.ndarray, px, py, pz,
                rows: np.ndarray, pos_of: np.ndarray, lo: int):
    """``_bound`` (its docstring); None when the kernel is not loaded, the path does not start
    and end at fixed corners, or a distance is not reproduced (the caller computes it in
    Python)."""
    kern = _KERNEL
    if kern is None:
        return None
    out = kern(ids, ends, cross, px, py, pz, rows, pos_of, lo)
    return None if out != out else out
