"""Run ``graphs.astar.astar_members``: compiled by numba on large graphs, interpreted on small ones.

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

import math

import numpy as np

from graphs.astar import astar_members_h, dist_to_goal, repair_h
from planner.model import jit

__all__ = ["CUT_AFTER", "Columns", "MIN_EDGES_TO_LOAD", "as_lists", "columns", "compiled_for",
           "first_and_h", "moved_h", "search", "search_ready", "to_goal", "warm",
           "work_arrays"]

#: Graph size (memberships) from which a search loads the compiled kernel even in a fresh
#: process (~10,000 random boxes).
MIN_EDGES_TO_LOAD = 100_000

#: Expansions after which a search with the exact heuristic first tests whether the goal is
#: cut off (``search(cut_after=)``): such searches end after a few dozen expansions when a
#: path exists (the peer problems: median ~20), so a test this late is rarely paid for nothing.
CUT_AFTER = 64

_KERNEL = None
_TO_GOAL = None
_REPAIR = None
_FAILED = False


def _load():
    # The search and its packed entry point (``_search_packed``, which calls the compiled
    # ``_astar``): the shared loader, callees first.
    if not jit.compile_globals(globals(), ("_astar", "_search_packed")):
        return None  # a dependency; without it the interpreted search is used (for good)
    import numba

    return {"_TO_GOAL": numba.njit(cache=True, nogil=True)(dist_to_goal),
            "_REPAIR": numba.njit(cache=True, nogil=True)(repair_h), "_KERNEL": _astar}


def _smoke():
    """Tiny searches load the cached machine code (or compile it, once after an install)."""
    from graphs.arrays import point_arrays

    A = point_arrays(["a"], [(0.0, 0.0, 0.0)], [(1,)], ["point"])
    args = (A, np.zeros((3, 3)), None, None, np.zeros(3, dtype=bool), np.zeros(1, dtype=np.int64),
            np.ones(1, dtype=bool), False)
    search(*args, compiled=True)
    h = to_goal(A, args[1], args[6], compiled=True)
    search(*args, hg=h, compiled=True)
    moved_h(A, args[1], None, None, args[6], h, [0], compiled=True)


_K = jit.Kernel(globals(), _load, smoke=_smoke, min_work=MIN_EDGES_TO_LOAD, sticky=True)
#: ``warm()``: for long-running processes (benchmarks, batch workers) that answer many queries
_build, warm = _K.get, _K.warm


#: The search the packed entry point calls: ``astar_members_h``, replaced by its compiled
#: version on loading (``_load``).
_astar = astar_members_h

#: Order of the static int64 arrays of a graph in ``_packed`` (one argument for all).
_STATIC = ("nw_ptr", "nw_slot", "ws_ptr", "ws_nodes", "t_ptr", "t_dst")


def _search_packed(I, off, flags, nw_ok, wn_ok, xyz, hidden_keys, blocked_n, s_nbr, g_in, direct, n,
                   dist, wi, wb, touched, hg, use_hg, cut_after, mv):
    """``astar_members_h`` with few arguments (numba's dispatch costs ~0.3 µs per argument on
    every search, ~30 of them unpacked) and the work arrays reset here, only the entries the
    previous search changed (``touched``; all of them when ``touched[0] < 0``): the number of nodes on the path (0: none), whose ids (start ->
    goal) are then ``wi[2, :count]`` (an array made here would cost its boxing per search).

    I, off : the graph's int64 arrays (``_STATIC``, then r_ptr, r_src) concatenated and the
        (9,) offsets of each; flags : (2, n) bool, leave and arrive; nw_ok, wn_ok : (M,)
        bool (two arguments: stacking them would copy 2M bools per search); xyz : (3, n + 2) float mm, rows px, py, pz; dist : (n + 2,) float;
        wi : (3, n + 2) int64, rows parent, stack, path; wb : (2, n + 2) bool, rows closed, seen;
        touched : (n + 3,) int64; the rest as in ``astar_members_h``."""
    parent = wi[0]
    closed = wb[0]
    nt = touched[0]
    if nt < 0:  # (fresh work arrays: any contents)
        for i in range(n + 2):
            dist[i] = np.inf
            parent[i] = -1
            closed[i] = False
    else:  # (a search with exact h touches a few dozen of thousands of nodes)
        for j in range(1, nt + 1):
            i = touched[j]
            dist[i] = np.inf
            parent[i] = -1
            closed[i] = False
    touched[0] = 0
    count = _astar(I[off[0]:off[1]], I[off[1]:off[2]], nw_ok, I[off[2]:off[3]],
                   I[off[3]:off[4]], wn_ok, flags[0], flags[1], I[off[4]:off[5]],
                   I[off[5]:off[6]], xyz[0], xyz[1], xyz[2], hidden_keys, blocked_n, s_nbr,
                   g_in, direct, n, dist, parent, closed, hg, use_hg, I[off[6]:off[7]],
                   I[off[7]:off[8]], cut_after, wb[1], wi[1], touched, mv)
    path = wi[2]
    v = n + 1
    for i in range(count - 1, -1, -1):
        path[i] = v
        v = parent[v]
    return count


def _packed(A) -> tuple:
    """(I, off, flags): ``A``'s static arrays for ``_search_packed``, made once per graph and
    cached on it."""
    hit = A._cache.get("packed")
    if hit is None:
        parts = [getattr(A, k) for k in _STATIC] + list(_reverse_transfers(A))
        off = np.zeros(len(parts) + 1, dtype=np.int64)
        np.cumsum([len(a) for a in parts], out=off[1:])
        I = np.concatenate([np.asarray(a, dtype=np.int64) for a in parts]) if off[-1] else \
            np.zeros(0, dtype=np.int64)
        flags = np.ascontiguousarray(np.stack([A.leave, A.arrive]), dtype=np.bool_)
        hit = (I, off, flags)
        A._cache["packed"] = hit
    return hit


class Columns(tuple):
    """(px, py, pz): rows of one (3, n + 2) float64 array ``xyz`` (mm), which the compiled
    search takes as one argument; what ``columns`` makes and a query keeps between searches."""
    xyz: np.ndarray


def columns(xyz: np.ndarray) -> Columns:
    """``Columns`` of a C-contiguous (3, n + 2) float64 array (its rows are views)."""
    out = Columns((xyz[0], xyz[1], xyz[2]))
    out.xyz = xyz
    return out


def _runtime(A, compiled):
    if compiled is None:
        return _K.worth_it(A.n_memberships)
    if compiled and _build() is None:
        raise RuntimeError("numba is not available")
    return compiled


def compiled_for(A) -> bool:
    """Will ``search`` / ``to_goal`` on ``A`` run compiled (by default)? Loads the kernel when
    the graph is large enough to pay for it (``MIN_EDGES_TO_LOAD``)."""
    return _runtime(A, None)


def _reverse_transfers(A):
    """The transfers into each node as CSR (r_ptr (n + 1,), r_src (T,)), cached on ``A``."""
    hit = A._cache.get("reverse_transfers")
    if hit is None:
        n = A.n_nodes
        src = np.repeat(np.arange(n, dtype=np.int64), np.diff(A.t_ptr))
        order = np.argsort(A.t_dst, kind="stable")
        r_ptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.bincount(A.t_dst, minlength=n)[:n], out=r_ptr[1:])
        hit = (r_ptr, np.ascontiguousarray(src[order], dtype=np.int64))
        A._cache["reverse_transfers"] = hit
    return hit


def _columns(P) -> tuple:
    """(px, py, pz) contiguous float64 columns of P: (n + 2, 3) mm, or those columns already
    (a query keeps them between its searches: one copy per query, not three per search)."""
    if isinstance(P, tuple):
        return P
    return columns(np.ascontiguousarray(np.asarray(P, dtype=np.float64).T))


def _xyz(P) -> np.ndarray:
    """(3, n + 2) float64 C-contiguous mm: P as in ``search``."""
    if isinstance(P, Columns):
        return P.xyz
    if isinstance(P, tuple):
        return np.ascontiguousarray(np.stack(P), dtype=np.float64)
    return np.ascontiguousarray(np.asarray(P, dtype=np.float64).T)


#: Stand-ins for "no heuristic array" / "no hidden keys": the kernel only reads them, so one
#: each serves every search (left writable: numba would compile a read-only array as another
#: signature).
_NO_HG = np.zeros(1)
_NO_KEYS = np.zeros(0, dtype=np.int64)
_NO_MV = np.zeros((5, 0))


def _ones(A) -> np.ndarray:
    """(M,) True: every membership counts; cached on ``A`` (the searches only read it; not
    flagged read-only, which numba would compile as another signature)."""
    hit = A._cache.get("ones_m")
    if hit is None:
        hit = np.ones(A.n_memberships, dtype=np.bool_)
        A._cache["ones_m"] = hit
    return hit


def to_goal(A, P, g_in, *, radius: float = math.inf, lists=None,
            compiled: bool | None = None) -> np.ndarray:
    """(n + 2,) mm: each node's shortest length to the goal (node n + 1) over ``A`` with every
    membership counting (``graphs.astar.dist_to_goal``); inf where none; the start's entry
    (n) is 0, so the array is an admissible, consistent heuristic for ``search(hg=...)`` on
    this graph with any edges or nodes hidden. P, g_in as in ``search``.
    ``radius`` (mm): exact only up to it, the nodes farther get a lower bound
    (``dist_to_goal``): the same heuristic properties, a fraction of the work when the
    searches that use it end within the radius."""
    return _backward(A, P, g_in, float(radius), None, False, 0.0, lists, compiled)[0]


def first_and_h(A, P, g_in, s_nbr, direct: bool, factor: float, *, lists=None,
                compiled: bool | None = None) -> tuple[list[int], np.ndarray, float]:
    """The first search of a query and the heuristic of its later ones in one backward search
    (``dist_to_goal`` with the start's edges): (node ids of a shortest start -> goal path with
    nothing hidden, [] if none; ``to_goal``'s array for ``radius = factor`` times that path's
    length; that radius, inf if there is no path). The nodes the backward search settles
    before the start include the nodes of every route that short, which the forward search
    (``search``) would expand again; ``s_nbr``, ``direct`` as in ``search``.
    """
    n = A.n_nodes
    s_in = np.zeros(n + 2, dtype=np.bool_)
    s_in[s_nbr] = True
    h, parent, L = _backward(A, P, g_in, math.inf, s_in, bool(direct), float(factor), lists,
                             compiled)
    if L == math.inf:
        return [], h, math.inf
    get = parent.item if isinstance(parent, np.ndarray) else parent.__getitem__
    path = [n]
    v = get(n)
    while v != n + 1:
        path.append(v)
        v = get(v)
    path.append(n + 1)
    return path, h, factor * L


def _backward(A, P, g_in, radius, s_in, direct, factor, lists, compiled):
    """``dist_to_goal`` on ``A``: (heuristic array with the start's entry 0, parent, the start's
    length to the goal — inf without ``s_in``/``direct`` or without a path)."""
    n = A.n_nodes
    out = np.full(n + 2, np.inf)
    closed = np.zeros(n + 2, dtype=np.bool_)
    parent = np.full(n + 2, -1, dtype=np.int64)
    if s_in is None:
        s_in = _no_start(n)
    px, py, pz = _columns(P)
    r_ptr, r_src = _reverse_transfers(A)
    if _runtime(A, compiled):
        _TO_GOAL(A.nw_ptr, A.nw_slot, A.ws_ptr, A.ws_nodes, A.leave, A.arrive, r_ptr, r_src,
                 px, py, pz, np.ascontiguousarray(g_in, dtype=np.bool_), n, out, closed,
                 radius, s_in, direct, parent, factor)
    else:
        L = lists if lists is not None else as_lists(A)
        res = out.tolist()
        parent = parent.tolist()
        dist_to_goal(L["nw_ptr"], L["nw_slot"], L["ws_ptr"], L["ws_nodes"], L["leave"],
                     L["arrive"], r_ptr.tolist(), r_src.tolist(), px.tolist(), py.tolist(),
                     pz.tolist(), np.asarray(g_in).tolist(), n, res, closed.tolist(),
                     radius, s_in.tolist(), direct, parent, factor)
        out = np.asarray(res, dtype=np.float64)
    length = float(out[n])
    out[n] = 0.0
    return out, parent, length


def moved_h(A, P, nw_ok, wn_ok, g_in, hg, moved_ids, *, lists=None,
            compiled: bool | None = None) -> tuple:
    """The heuristic for ``search(hg=, moved=)`` after the points ``moved_ids`` moved
    (``graphs.astar.repair_h``): (hg' (n + 2,) mm, a repaired copy of ``hg``; (5, K) mm, rows
    mx, my, mz, c, s: the moved points' positions and constants). ``hg``: ``to_goal`` (or
    ``first_and_h``) of ``A`` before the moves, nothing hidden; P (current positions), nw_ok,
    wn_ok (None: every membership), g_in: the moved graph's, as in ``search``."""
    n = A.n_nodes
    ids = np.asarray(moved_ids, dtype=np.int64)
    h = np.array(hg, dtype=np.float64)
    c = np.empty(len(ids))
    sig = np.empty(len(ids))
    px, py, pz = _columns(P)
    r_ptr, r_src = _reverse_transfers(A)
    M = A.n_memberships
    nw_ok = _ones(A) if nw_ok is None else nw_ok
    wn_ok = _ones(A) if wn_ok is None else wn_ok
    if M == 0:
        nw_ok = wn_ok = np.ones(0, dtype=np.bool_)
    if _runtime(A, compiled):
        _REPAIR(A.nw_ptr, A.nw_slot, np.ascontiguousarray(nw_ok, dtype=np.bool_), A.ws_ptr,
                A.ws_nodes, np.ascontiguousarray(wn_ok, dtype=np.bool_), A.leave, A.arrive,
                A.t_ptr, A.t_dst, r_ptr, r_src, px, py, pz,
                np.ascontiguousarray(g_in, dtype=np.bool_), n, h, ids, c, sig)
    else:
        L = lists if lists is not None else as_lists(A)
        hl, cl, sl = h.tolist(), c.tolist(), sig.tolist()
        repair_h(L["nw_ptr"], L["nw_slot"], np.asarray(nw_ok).tolist(), L["ws_ptr"],
                 L["ws_nodes"], np.asarray(wn_ok).tolist(), L["leave"], L["arrive"], L["t_ptr"],
                 L["t_dst"], r_ptr.tolist(), r_src.tolist(), px.tolist(), py.tolist(),
                 pz.tolist(), np.asarray(g_in).tolist(), n, hl, ids.tolist(), cl, sl)
        h = np.asarray(hl, dtype=np.float64)
        c = np.asarray(cl, dtype=np.float64)
        sig = np.asarray(sl, dtype=np.float64)
    return h, np.stack([px[ids], py[ids], pz[ids], c, sig])


def _no_start(n: int) -> np.ndarray:
    """(n + 2,) False: no start edges (``to_goal``); only read by the kernel."""
    return np.zeros(n + 2, dtype=np.bool_)


def search(A, P, nw_ok, wn_ok, blocked_n, s_nbr, g_in, direct: bool, hidden_keys=None, *,
           lists=None, compiled: bool | None = None, hg=None, work=None,
           cut_after: int = 0, moved=None) -> list[int]:
    """Node ids of the shortest start -> goal path (start = n, goal = n + 1), [] if none.

    A : ``graphs.arrays.PointArrays`` (its pruning masks decide the inside edges)
    P : (n + 2, 3) float mm, or its three columns as a tuple of (n + 2,) float64; nw_ok, wn_ok : (M,) bool or None (every membership counts);
    hidden_keys : sorted int64 keys ``u * (n + 2) + v`` of hidden edges, or None; the other
    arguments as in ``graphs.astar.astar_members``.
    lists : optional dict of ``A``'s arrays as Python lists (cached by the caller) for the
        interpreted runtime. compiled : force a runtime (tests); default chooses (module doc).
    hg : optional (n + 2,) heuristic from ``to_goal`` on ``A`` (or a graph containing this
        search's), instead of the straight distance to the goal: same lengths, fewer nodes.
    work : optional work arrays to reuse (``work_arrays``); reset here at C speed, so a
        caller making many searches on one graph does not allocate them per search. Their
        contents after the call are this search's and are overwritten by the next.
    cut_after : test after this many expansions (and 4, 16 ... times as many) whether the
        goal is cut off (``graphs.astar.astar_members_h``); 0: never. The same path or the
        same "none", found sooner when hidden nodes or edges leave the goal a small side.
        Worth it for searches expected to be short (``hg`` given): the first search of a
        query would pay the test on its long expansions for nothing.
    moved : with ``hg`` only: (5, K) float64 mm, rows mx, my, mz, mc, ms, from ``moved_h``
        (which also gives ``hg``): the new positions of K moved points and their constants
        (``graphs.astar``, "Moved points").
    """
    n = A.n_nodes
    M = A.n_memberships
    compiled = _runtime(A, compiled)
    use_hg = hg is not None
    hg = _NO_HG if hg is None else np.ascontiguousarray(hg, dtype=np.float64)
    hidden_keys = _NO_KEYS if hidden_keys is None else hidden_keys
    mv = _NO_MV if moved is None or not use_hg else np.ascontiguousarray(moved, dtype=np.float64)
    if work is None:
        work = work_arrays(A)
    c = np.ascontiguousarray
    if compiled:
        return search_ready(A, _xyz(P), None if nw_ok is None else c(nw_ok, dtype=np.bool_),
                            None if wn_ok is None else c(wn_ok, dtype=np.bool_),
                            c(blocked_n, dtype=np.bool_), c(s_nbr, dtype=np.int64),
                            c(g_in, dtype=np.bool_), bool(direct),
                            c(hidden_keys, dtype=np.int64), hg if use_hg else None,
                            int(cut_after), mv, work).tolist()
    if nw_ok is None:
        nw_ok = _ones(A) if M else np.ones(0, dtype=np.bool_)
    if wn_ok is None:
        wn_ok = _ones(A) if M else np.ones(0, dtype=np.bool_)
    dist, parent, closed, seen, stack = work[:5]
    # (the interpreted search works on lists: the arrays are only reset, which keeps any
    # ``touched`` list of a compiled search valid)
    dist.fill(np.inf)
    parent.fill(-1)
    closed.fill(False)
    r_ptr, r_src = _reverse_transfers(A)
    px, py, pz = _columns(P)
    L = lists if lists is not None else as_lists(A)
    par = parent.tolist()
    count = astar_members_h(L["nw_ptr"], L["nw_slot"], np.asarray(nw_ok).tolist(), L["ws_ptr"],
                            L["ws_nodes"], np.asarray(wn_ok).tolist(), L["leave"], L["arrive"],
                            L["t_ptr"], L["t_dst"], px.tolist(), py.tolist(),
                            pz.tolist(), np.asarray(hidden_keys).tolist(),
                            np.asarray(blocked_n).tolist(), np.asarray(s_nbr).tolist(),
                            np.asarray(g_in).tolist(), bool(direct), n, dist.tolist(), par,
                            closed.tolist(), hg.tolist(), use_hg, r_ptr.tolist(),
                            r_src.tolist(), int(cut_after), seen.tolist(), stack.tolist(),
                            [0] * (n + 3), mv.tolist())
    if not count:
        return []
    # Backwards from the goal; ``count`` nodes.
    path = [0] * count
    v = n + 1
    for i in range(count - 1, -1, -1):
        path[i] = v
        v = par[v]
    return path


def search_ready(A, xyz, nw_ok, wn_ok, blocked_n, s_nbr, g_in, direct: bool, hidden_keys,
                 hg, cut_after: int, mv, work) -> np.ndarray:
    """``search`` in the compiled runtime with its arguments converted already (a query's
    searches make them in these types: the conversions cost more than the call's dispatch):
    xyz (3, n + 2) float64 C-contiguous mm; nw_ok, wn_ok (M,) bool or None; blocked_n,
    g_in (n + 2,) bool; s_nbr int64; hidden_keys sorted int64 or None; hg (n + 2,) float64
    or None; mv (5, K) float64 (``moved_h``) or None; work from ``work_arrays``; all
    contiguous. The node ids of the path, [] if none: a view of ``work``, valid until its
    next search. Only once the kernel is loaded (``compiled_for``)."""
    I, off, flags = _packed(A)
    if nw_ok is None:
        nw_ok = _ones(A)
    if wn_ok is None:
        wn_ok = _ones(A)
    use_hg = hg is not None
    count = _search_packed(I, off, flags, nw_ok, wn_ok, xyz,
                           _NO_KEYS if hidden_keys is None else hidden_keys, blocked_n, s_nbr,
                           g_in, direct, A.n_nodes, work[0], work[5], work[6], work[7],
                           hg if use_hg else _NO_HG, use_hg, cut_after,
                           mv if mv is not None and use_hg else _NO_MV)
    return work[5][2, :count]


def work_arrays(A) -> tuple:
    """(dist, parent, closed, seen, stack, wi, wb, touched): (n + 2,) float64, int64, bool,
    bool, int64 work arrays for ``search(work=)`` on ``A`` (or any arrays with as many nodes);
    parent and stack are rows 0, 1 of wi (3, n + 2) int64 (row 2: the path found), closed and
    seen those of wb (2, n + 2) bool (the compiled search takes each as one argument);
    touched (n + 3,) int64: the nodes the last compiled search changed (``_search_packed``),
    ``touched[0] = -1`` until the first resets everything."""
    m = A.n_nodes + 2
    wi = np.empty((3, m), dtype=np.int64)
    wb = np.empty((2, m), dtype=np.bool_)
    touched = np.empty(m + 1, dtype=np.int64)
    touched[0] = -1
    return (np.empty(m), wi[0], wb[0], wb[1], wi[1], wi, wb, touched)


def as_lists(A) -> dict:
    """``A``'s arrays as Python lists, for the interpreted runtime (fast scalar indexing)."""
    return {k: getattr(A, k).tolist() for k in ("nw_ptr", "nw_slot", "ws_ptr", "ws_nodes",
                                                  "leave", "arrive", "t_ptr", "t_dst")}
