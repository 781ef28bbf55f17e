"""Run ``graphs.astar.astar_csr``: compiled by numba on large graphs, interpreted on small ones.

Both runtimes execute the same source (``graphs/astar.py``), so they return the same path
(tested in ``tests/routing/test_fastsearch.py``). numba is imported lazily: loading it and the
cached machine code costs ~1 s once per process (numba's start-up), which a one-off
``wspc route`` on a 16-workspace cell would not earn back — the interpreted search takes well
under a millisecond there. The compiled one is used once loaded (``warm()``, or a graph with at
least ``MIN_EDGES_TO_LOAD`` edges, where a single interpreted search costs about that much).
Compiled with ``cache=True``: the machine code is written once after an install (numba's cache,
next to ``graphs/astar.py`` or in numba's user-wide cache directory) and loaded afterwards.
"""
from __future__ import annotations

import numpy as np

from graphs.astar import astar_csr

__all__ = ["search", "warm", "MIN_EDGES_TO_LOAD"]

#: Graph size (edges) from which a search loads the compiled kernel even in a fresh process.
MIN_EDGES_TO_LOAD = 300_000

_KERNEL = None
_FAILED = False


def _build():
    global _KERNEL, _FAILED
    if _KERNEL is not None or _FAILED:
        return _KERNEL
    try:
        import numba
    except ImportError:  # a dependency; without it the interpreted search is used
        _FAILED = True
        return None
    kern = numba.njit(cache=True, nogil=True)(astar_csr)
    z = np.zeros(1, dtype=np.int64)
    f = np.zeros(3)
    kern(np.zeros(2, dtype=np.int64), z[:0], f, f, f, np.zeros(0, dtype=np.bool_),
         np.zeros(3, dtype=np.bool_), z[:0], np.zeros(1, dtype=np.bool_), True, 1,
         np.full(3, np.inf), np.full(3, -1, dtype=np.int64), np.zeros(3, dtype=np.bool_))
    _KERNEL = kern
    return kern


def warm() -> bool:
    """Load (or compile, once after an install) the compiled search now; True if available.
    For long-running processes (benchmarks, batch workers) that answer many queries."""
    return _build() is not None


def search(indptr, indices, P, blocked_e, blocked_n, s_nbr, g_in, direct: bool, *,
           lists=None, compiled: bool | None = None) -> list[int]:
    """Node ids of the shortest start -> goal path (start = n, goal = n + 1), [] if none.

    P : (n + 2, 3) float mm; the other arguments as in ``graphs.astar.astar_csr``.
    lists : optional (indptr, indices) as Python lists (cached by the caller) for the
        interpreted runtime. compiled : force a runtime (tests); default chooses (module doc).
    """
    n = len(indptr) - 1
    if compiled is None:
        compiled = _KERNEL is not None or (len(indices) >= MIN_EDGES_TO_LOAD and _build() is not None)
    dist = np.full(n + 2, np.inf)
    parent = np.full(n + 2, -1, dtype=np.int64)
    closed = np.zeros(n + 2, dtype=np.bool_)
    P = np.ascontiguousarray(P, dtype=np.float64)
    if compiled:
        kern = _build()
        if kern is None:
            raise RuntimeError("numba is not available")
        count = kern(indptr, indices, P[:, 0].copy(), P[:, 1].copy(), P[:, 2].copy(),
                     np.ascontiguousarray(blocked_e, dtype=np.bool_),
                     np.ascontiguousarray(blocked_n, dtype=np.bool_),
                     np.ascontiguousarray(s_nbr, dtype=np.int64),
                     np.ascontiguousarray(g_in, dtype=np.bool_), bool(direct), n,
                     dist, parent, closed)
        par = parent
    else:
        ip, ix = lists if lists is not None else (indptr.tolist(), indices.tolist())
        par = parent.tolist()
        count = astar_csr(ip, ix, P[:, 0].tolist(), P[:, 1].tolist(), P[:, 2].tolist(),
                          np.asarray(blocked_e).tolist(), np.asarray(blocked_n).tolist(),
                          np.asarray(s_nbr).tolist(), np.asarray(g_in).tolist(), bool(direct), n,
                          dist.tolist(), par, closed.tolist())
    if not count:
        return []
    path = [n + 1]
    while par[path[-1]] != -1:
        path.append(int(par[path[-1]]))
    path.reverse()
    return path
