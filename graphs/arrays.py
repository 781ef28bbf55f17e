"""The point graph as arrays (CSR), built with numpy: what the route search runs on.

Same nodes and edges as ``graphs.build.point_graph`` (which stays the networkx form, for
export, plots and tests), without a Python object per edge: on a large set the workspaces are
cliques of points (47k edges at 1,000 boxes, ~1M at 10,000) and creating networkx edges was
most of the build time.

Nodes are integers ``0 .. n-1`` (``names[i]`` is the networkx name). Edge ``e`` of node ``u`` is
``indices[e]`` for ``indptr[u] <= e < indptr[u + 1]``, targets sorted per row; ``transfer[e]``
says whether it is an exit -> entry edge (else an inside edge). No weights are stored: every
edge's weight is the straight distance between its ends (mm), which the search computes from
the positions — so a query that moves a point (the corner solve) needs no weight update.
An inside edge's workspaces are the workspaces both ends lie in (``edge_workspaces``).

``reverse`` gives the incoming edges: for node v, ``rev_src[rev_ptr[v]:rev_ptr[v + 1]]`` are
the sources and ``rev_eid`` the edge ids.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

__all__ = ["PointArrays", "point_arrays"]


@dataclass(frozen=True, eq=False)
class PointArrays:
    """A point graph in CSR form (module docstring). Read-only once built."""

    names: tuple                   # (n,) node names
    pos: np.ndarray                # (n, 3) float mm
    node_ws: tuple                 # (n,) sorted tuples of workspace numbers
    kinds: tuple                   # (n,) "exit" | "entry" | "crossing" | ...
    indptr: np.ndarray             # (n + 1,) int64
    indices: np.ndarray            # (E,) int64, sorted within each row
    transfer: np.ndarray           # (E,) bool
    transfer_ws: dict              # (u, v) index pair -> (src, dst) workspace numbers
    ws_keys: np.ndarray            # (W,) workspace numbers holding a node, sorted
    ws_ptr: np.ndarray             # (W + 1,) int64
    ws_nodes: np.ndarray           # members of ws_keys[k]: ws_nodes[ws_ptr[k]:ws_ptr[k + 1]]
    pruned: bool
    index: dict = field(repr=False, default=None)  # name -> node id
    _rev: list = field(repr=False, default_factory=list)

    @property
    def n_nodes(self) -> int:
        return len(self.names)

    @property
    def n_edges(self) -> int:
        return len(self.indices)

    def edge_id(self, u: int, v: int) -> int:
        """The id of edge u -> v, or -1."""
        lo, hi = int(self.indptr[u]), int(self.indptr[u + 1])
        k = lo + int(np.searchsorted(self.indices[lo:hi], v))
        return k if k < hi and int(self.indices[k]) == v else -1

    def members(self, w) -> np.ndarray:
        """Node ids lying in workspace w (empty if none)."""
        k = int(np.searchsorted(self.ws_keys, w))
        if k < len(self.ws_keys) and self.ws_keys[k] == w:
            return self.ws_nodes[self.ws_ptr[k]:self.ws_ptr[k + 1]]
        return self.ws_nodes[:0]

    def edge_workspaces(self, u: int, v: int) -> tuple:
        """Workspaces of edge u -> v: (src, dst) for a transfer, else those holding both ends."""
        t = self.transfer_ws.get((u, v))
        if t is not None:
            return t
        a = self.node_ws[u]
        b = set(self.node_ws[v])
        return tuple(w for w in a if w in b)

    def reverse(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(rev_ptr (n + 1,), rev_src (E,), rev_eid (E,)): incoming edges per node (cached)."""
        if not self._rev:
            src = np.repeat(np.arange(self.n_nodes, dtype=np.int64), np.diff(self.indptr))
            order = np.argsort(self.indices, kind="stable")
            ptr = np.searchsorted(self.indices[order], np.arange(self.n_nodes + 1))
            self._rev.append((ptr.astype(np.int64), src[order], order.astype(np.int64)))
        return self._rev[0]

    def edges(self):
        """(u (E,), v (E,)) node ids of every edge."""
        u = np.repeat(np.arange(self.n_nodes, dtype=np.int64), np.diff(self.indptr))
        return u, self.indices


def _sorted_unique(a: np.ndarray) -> np.ndarray:
    """np.unique by a sort (numpy 2's hash-based unique is slower on these int keys)."""
    a = np.sort(a)
    return a[np.r_[True, a[1:] != a[:-1]]] if len(a) else a


def ptr_of_nodes(node_ws: Sequence[tuple]) -> np.ndarray:
    """(n + 1,) offsets of each node's workspaces in the flattened memberships."""
    return np.r_[0, np.cumsum(np.fromiter(map(len, node_ws), dtype=np.int64, count=len(node_ws)))]


def _members(node_ws: Sequence[tuple], n: int):
    """Workspace -> node CSR: (keys, ptr, nodes)."""
    counts = np.fromiter(map(len, node_ws), dtype=np.int64, count=n)
    flat_ws = np.fromiter(itertools.chain.from_iterable(node_ws), dtype=np.int64,
                          count=int(counts.sum()))
    flat_n = np.repeat(np.arange(n, dtype=np.int64), counts)
    order = np.argsort(flat_ws, kind="stable")
    flat_ws, flat_n = flat_ws[order], flat_n[order]
    first = np.r_[True, flat_ws[1:] != flat_ws[:-1]] if len(flat_ws) else np.zeros(0, bool)
    keys = flat_ws[first]
    ptr = np.r_[np.flatnonzero(first), len(flat_ws)].astype(np.int64)
    return keys, ptr, flat_n


def point_arrays(names: Sequence, pos, node_ws: Sequence[tuple], kinds: Sequence[str],
                 transfers: Sequence[tuple] = (), *, prune: bool = True) -> PointArrays:
    """Build the CSR point graph.

    Parameters
    ----------
    names : (n,) node names; pos : (n, 3) mm; node_ws : (n,) sorted tuples of workspace numbers
    kinds : (n,) node kinds ("exit" and "entry" matter for pruning)
    transfers : iterable of (u, v, (src, dst)) with u, v node ids (exit -> entry)
    prune : drop the inside edges out of sealed exits / into sealed entries, exactly as
        ``graphs.build.point_graph`` (its Notes give the argument).

    Examples
    --------
    >>> A = point_arrays(["a", "b", "c"], [(0, 0, 0), (1, 0, 0), (5, 0, 0)],
    ...                  [(1,), (1, 2), (2,)], ["point"] * 3)
    >>> [(int(u), int(v)) for u, v in zip(*A.edges())]
    [(0, 1), (1, 0), (1, 2), (2, 1)]
    >>> A.edge_workspaces(1, 2)
    (2,)
    """
    names = tuple(names)
    n = len(names)
    P = np.asarray(pos, dtype=float).reshape(n, 3)
    node_ws = tuple(tuple(ws) for ws in node_ws)
    kinds = tuple(kinds)
    keys, ptr, flat = _members(node_ws, n)
    single = np.diff(ptr_of_nodes(node_ws)) == 1
    kind_arr = np.array(kinds, dtype=object) if n else np.zeros(0, dtype=object)
    if prune and n:
        leave = ~(single & (kind_arr == "exit"))
        arrive = ~(single & (kind_arr == "entry"))
    else:
        leave = arrive = np.ones(n, dtype=bool)
    # Every (source, destination) pair of each workspace's points, without a Python loop:
    # source entry i of group k is repeated once per destination of k.
    grp = np.repeat(np.arange(len(keys), dtype=np.int64), np.diff(ptr))
    s_ent, d_ent = flat[leave[flat]], arrive[flat]
    s_grp = grp[leave[flat]]
    d_flat = flat[d_ent]
    nd = np.bincount(grp[d_ent], minlength=len(keys)).astype(np.int64)
    dptr = np.r_[0, np.cumsum(nd)].astype(np.int64)
    rep = nd[s_grp]
    u = np.repeat(s_ent, rep)
    offs = np.arange(len(u), dtype=np.int64) - np.repeat(np.cumsum(rep) - rep, rep)
    v = d_flat[np.repeat(dptr[s_grp], rep) + offs]
    keep = u != v
    key = u[keep] * n + v[keep]
    tws = {}
    t_keys = []
    for u, v, ws in transfers:
        if set(node_ws[u]).isdisjoint(node_ws[v]):  # else an inside edge (maybe pruned)
            tws[(int(u), int(v))] = tuple(ws)
            t_keys.append(int(u) * n + int(v))
    key = _sorted_unique(np.concatenate([key, np.asarray(t_keys, dtype=np.int64)]))
    uu, vv = key // n if n else key, key % n if n else key
    is_t = np.isin(key, np.asarray(t_keys, dtype=np.int64))
    indptr = np.searchsorted(uu, np.arange(n + 1)).astype(np.int64)
    return PointArrays(names, P, node_ws, kinds, indptr, vv.astype(np.int64), is_t, tws,
                       keys, ptr, flat, bool(prune), {nm: i for i, nm in enumerate(names)})
