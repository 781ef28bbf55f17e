"""The point graph as arrays, built with numpy: what the route search runs on.

Same nodes and edges as ``graphs.build.point_graph`` (which stays the networkx form, for
export, plots and tests), but the clique edges are never materialised: on a large set every
workspace is a clique of points (47k edges at 1,000 random boxes, 2.4M at 10,000 overlapping
ones) and creating them was most of the build time. What is stored instead:

* memberships both ways — node -> workspace slots (``nw_ptr``, ``nw_slot``) and workspace slot
  -> nodes (``ws_ptr``, ``ws_nodes``; ``ws_keys[slot]`` is the workspace number), and
  ``nw_pos[j]``: where node-major entry j sits in ``ws_nodes`` (so a query can hide one
  membership in both directions);
* the pruning as two node masks: an inside edge ``u -> v`` exists iff ``u != v``,
  ``leave[u]``, ``arrive[v]`` and the two share a workspace (``point_graph`` Notes: out of a
  sealed exit / into a sealed entry nothing is needed); ``unpruned()`` sets both to True;
* transfers as a small CSR (``t_ptr``, ``t_dst``; exit -> entry pairs sharing no workspace).

Nodes are integers ``0 .. n-1`` (``names[i]`` is the networkx name). No weights are stored:
every edge's weight is the straight distance of its ends (mm), which the search computes from
the positions — so a query that moves a point (the corner solve) needs no weight update.
``edges()`` materialises the edge list (tests, baselines).
"""
from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

__all__ = ["PointArrays", "point_arrays"]


@dataclass(frozen=True, eq=False)
class PointArrays:
    """A point graph by memberships (module docstring). Read-only once built."""

    names: tuple                   # (n,) node names
    pos: np.ndarray                # (n, 3) float mm
    node_ws: tuple                 # (n,) sorted tuples of workspace numbers
    kinds: tuple                   # (n,) "exit" | "entry" | "crossing" | ...
    leave: np.ndarray              # (n,) bool: inside edges may leave the node
    arrive: np.ndarray             # (n,) bool: inside edges may arrive at the node
    nw_ptr: np.ndarray             # (n + 1,) int64
    nw_slot: np.ndarray            # (M,) workspace slot of each node-major membership entry
    nw_pos: np.ndarray             # (M,) position of that entry in ws_nodes
    ws_keys: np.ndarray            # (W,) workspace numbers holding a node, sorted
    ws_ptr: np.ndarray             # (W + 1,) int64
    ws_nodes: np.ndarray           # (M,) members of ws_keys[k]: ws_nodes[ws_ptr[k]:ws_ptr[k + 1]]
    t_ptr: np.ndarray              # (n + 1,) int64, transfers out of each node
    t_dst: np.ndarray              # (T,) int64
    transfer_ws: dict              # (u, v) index pair -> (src, dst) workspace numbers
    pruned: bool
    index: dict = field(repr=False, default=None)  # name -> node id
    _cache: dict = field(repr=False, default_factory=dict)

    @property
    def n_nodes(self) -> int:
        return len(self.names)

    @property
    def n_memberships(self) -> int:
        return len(self.ws_nodes)

    def members(self, w) -> np.ndarray:
        """Node ids lying in workspace w (empty if none)."""
        k = int(np.searchsorted(self.ws_keys, w))
        if k < len(self.ws_keys) and self.ws_keys[k] == w:
            return self.ws_nodes[self.ws_ptr[k]:self.ws_ptr[k + 1]]
        return self.ws_nodes[:0]

    def is_transfer(self, u: int, v: int) -> bool:
        return (u, v) in self.transfer_ws

    def has_edge(self, u: int, v: int) -> bool:
        """Is u -> v an edge (a transfer, or an inside edge allowed by the pruning)?"""
        if (u, v) in self.transfer_ws:
            return True
        return (u != v and bool(self.leave[u]) and bool(self.arrive[v])
                and not set(self.node_ws[u]).isdisjoint(self.node_ws[v]))

    def edge_workspaces(self, u: int, v: int) -> tuple:
        """Workspaces of edge u -> v: (src, dst) for a transfer, else those holding both ends."""
        t = self.transfer_ws.get((u, v))
        if t is not None:
            return t
        b = set(self.node_ws[v])
        return tuple(w for w in self.node_ws[u] if w in b)

    def edge_kind_ws(self, u: int, v: int):
        """("transfer", (src, dst)) or ("inside", the workspaces holding both ends) of edge
        u -> v, or None when there is no such edge: ``has_edge``, ``is_transfer`` and
        ``edge_workspaces`` in one pass (a query labels every edge of every path it ranks)."""
        t = self.transfer_ws.get((u, v))
        if t is not None:
            return "transfer", t
        flags = self.edge_flags()
        if u == v or not flags[0][u] or not flags[1][v]:
            return None
        wu, wv = self.node_ws[u], self.node_ws[v]
        # (a node lies in one to a few workspaces: a tuple's ``in`` beats making a set, and a
        # node in one workspace, most of them, needs no loop)
        if len(wu) == 1:
            return ("inside", wu) if wu[0] in wv else None
        ws = tuple([w for w in wu if w in wv])
        return ("inside", ws) if ws else None

    def edge_flags(self) -> tuple[list, list]:
        """(``leave``, ``arrive``) as Python lists (cached): indexing numpy bools one at a
        time is slow."""
        flags = self._cache.get("flags")
        if flags is None:
            flags = self._cache["flags"] = (self.leave.tolist(), self.arrive.tolist())
        return flags

    def unpruned(self) -> PointArrays:
        """The same graph with every inside edge (both masks True); cached."""
        if not self.pruned:
            return self
        hit = self._cache.get("unpruned")
        if hit is None:
            ones = np.ones(self.n_nodes, dtype=bool)
            hit = replace(self, leave=ones, arrive=ones, pruned=False, _cache={})
            self._cache["unpruned"] = hit
        return hit

    def edges(self) -> tuple[np.ndarray, np.ndarray]:
        """(u (E,), v (E,)) node ids of every edge, sorted by (u, v) — materialised (tests)."""
        n = self.n_nodes
        grp = np.repeat(np.arange(len(self.ws_keys), dtype=np.int64), np.diff(self.ws_ptr))
        flat = self.ws_nodes
        # Source entry i of workspace k is repeated once per destination of k.
        lv = self.leave[flat]
        s_ent, s_grp = flat[lv], grp[lv]
        d_mask = self.arrive[flat]
        d_flat = flat[d_mask]
        nd = np.bincount(grp[d_mask], minlength=len(self.ws_keys)).astype(np.int64)
        dptr = np.r_[0, np.cumsum(nd)].astype(np.int64)
        rep = nd[s_grp]
        u = np.repeat(s_ent, rep)
        offs = np.arange(len(u), dtype=np.int64) - np.repeat(np.cumsum(rep) - rep, rep)
        v = d_flat[np.repeat(dptr[s_grp], rep) + offs]
        keep = u != v
        t_src = np.repeat(np.arange(n, dtype=np.int64), np.diff(self.t_ptr))
        key = _sorted_unique(np.concatenate([u[keep] * n + v[keep], t_src * n + self.t_dst]))
        return (key // n, key % n) if n else (key, key)


def _sorted_unique(a: np.ndarray) -> np.ndarray:
    """np.unique by a sort (numpy 2's hash-based unique is slower on these int keys)."""
    a = np.sort(a)
    return a[np.r_[True, a[1:] != a[:-1]]] if len(a) else a


def _membership_index(n: int, counts: np.ndarray, flat_ws: np.ndarray) -> tuple:
    """(nw_ptr, nw_slot, nw_pos, ws_keys, ws_ptr, ws_nodes) of the node-major memberships
    counts (n,), flat_ws (M,) (``PointArrays``' fields)."""
    nw_ptr = np.r_[0, np.cumsum(counts)].astype(np.int64)
    flat_n = np.repeat(np.arange(n, dtype=np.int64), counts)
    perm = np.argsort(flat_ws, kind="stable")  # workspace-major order of the entries
    sorted_ws = flat_ws[perm]
    first = np.r_[True, sorted_ws[1:] != sorted_ws[:-1]] if len(sorted_ws) else np.zeros(0, bool)
    ws_keys = sorted_ws[first]
    ws_ptr = np.r_[np.flatnonzero(first), len(sorted_ws)].astype(np.int64)
    ws_nodes = flat_n[perm]
    nw_pos = np.empty(len(perm), dtype=np.int64)
    nw_pos[perm] = np.arange(len(perm), dtype=np.int64)
    nw_slot = np.searchsorted(ws_keys, flat_ws).astype(np.int64)
    return nw_ptr, nw_slot, nw_pos, ws_keys, ws_ptr, ws_nodes


def point_arrays(names: Sequence, pos, node_ws: Sequence[tuple], kinds: Sequence[str],
                 transfers: Sequence[tuple] = (), *, prune: bool = True,
                 flat: tuple | None = None, index: tuple | None = None) -> PointArrays:
    """Build the point graph's arrays.

    Parameters
    ----------
    names : (n,) node names; pos : (n, 3) mm; node_ws : (n,) sorted tuples of workspace numbers
    kinds : (n,) node kinds ("exit" and "entry" matter for pruning)
    transfers : iterable of (u, v, (src, dst)) with u, v node ids (exit -> entry)
    prune : drop the inside edges out of sealed exits / into sealed entries, exactly as
        ``graphs.build.point_graph`` (its Notes give the argument).
    flat : optional (counts (n,) int64, workspaces (sum counts,) int64): ``node_ws`` already
        flattened node by node (a caller that built the tuples from arrays passes these, so
        they are not rebuilt from 47k tuples at 10,000 boxes).
    index : optional (nw_ptr, nw_slot, nw_pos, ws_keys, ws_ptr, ws_nodes, leave, arrive), the
        arrays this function derives from ``flat`` and ``kinds`` (``prune`` True), computed by
        the caller already (a compiled build); taken as given, not checked here — the caller's
        tests compare them with the ones computed here.

    Examples
    --------
    >>> A = point_arrays(["a", "b", "c"], [(0, 0, 0), (1, 0, 0), (5, 0, 0)],
    ...                  [(1,), (1, 2), (2,)], ["point"] * 3)
    >>> [(int(u), int(v)) for u, v in zip(*A.edges())]
    [(0, 1), (1, 0), (1, 2), (2, 1)]
    >>> A.edge_workspaces(1, 2), A.has_edge(0, 2)
    ((2,), False)
    """
    names = tuple(names)
    n = len(names)
    P = np.asarray(pos, dtype=float).reshape(n, 3)
    node_ws = tuple(node_ws)
    kinds = tuple(kinds)
    if flat is None:
        counts = np.fromiter(map(len, node_ws), dtype=np.int64, count=n)
        flat_ws = np.fromiter(itertools.chain.from_iterable(node_ws), dtype=np.int64,
                              count=int(counts.sum()))
    else:
        counts, flat_ws = (np.asarray(a, dtype=np.int64) for a in flat)
    if index is not None:
        if not prune:
            raise ValueError("index holds the pruned masks: prune must be True")
        nw_ptr, nw_slot, nw_pos, ws_keys, ws_ptr, ws_nodes, leave, arrive = index
    else:
        nw_ptr, nw_slot, nw_pos, ws_keys, ws_ptr, ws_nodes = _membership_index(n, counts, flat_ws)
        if prune and n:
            single = counts == 1
            kind_arr = np.asarray(kinds, dtype=str)  # fixed-width text: compared in C
            leave = ~(single & (kind_arr == "exit"))
            arrive = ~(single & (kind_arr == "entry"))
        else:
            leave = arrive = np.ones(n, dtype=bool)
    tws = {}
    for u, v, ws in transfers:
        if set(node_ws[u]).isdisjoint(node_ws[v]):  # else an inside edge (maybe pruned)
            tws[(int(u), int(v))] = tuple(ws)
    t_pairs = sorted(tws)
    t_src = np.array([u for u, _ in t_pairs], dtype=np.int64)
    t_dst = np.array([v for _, v in t_pairs], dtype=np.int64)
    t_ptr = np.searchsorted(t_src, np.arange(n + 1)).astype(np.int64)
    return PointArrays(names, P, node_ws, kinds, np.asarray(leave, dtype=bool),
                       np.asarray(arrive, dtype=bool), nw_ptr, nw_slot, nw_pos, ws_keys, ws_ptr,
                       ws_nodes, t_ptr, t_dst, tws, bool(prune),
                       dict(zip(names, range(n))))
