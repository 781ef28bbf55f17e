"""One route query's view of the prepared point graph: the cached graph is never changed.

A ``QueryGraph`` is the read-only union of

* the cached point graph of a workspace set as arrays (``graphs.arrays.PointArrays``, shared by
  every query and thread; node ids ``0 .. n-1``);
* this query's "start" (id n) and "goal" (id n + 1) and their edges: inside edges to every
  point of their workspaces, transfers when the start is at an exit / the goal at an entry;
* ``moved`` — crossing points this query has moved onto the conic solver's optimum (the
  alternation of search and corner solve, ``router._alternate``). A moved point keeps only the
  workspaces (shrunk by the router's inset) that still contain it, so every edge through it
  stays a straight move inside one box; edge lengths follow the positions (weights are never
  stored: every weight is the distance of the edge's ends).

``nodes[name]`` and ``edges[u, v]`` read like networkx (attribute dicts: ``pos``, ``kind``,
``workspaces``, ``weight``), by node *name* (``"start"``, ``"x:3&7"`` ...). ``search(hidden
edges, hidden nodes)`` is the compiled A* (``planner.routing.fastsearch``). A search that hides
an inside edge switches this query to the unpruned arrays (``graphs.build.point_graph`` Notes:
a pruned edge is unneeded only because a bypass exists, which a veto may hide), so vetoed
searches stay exact. All of it lives in the query object: answers are pure functions of the
query's inputs.
"""
from __future__ import annotations

import math

import networkx as nx
import numpy as np

from planner.routing import bound_kernel, emit_kernel, fastsearch

__all__ = ["LazyRows", "QueryGraph", "inside_shrunk", "inside_shrunk_many"]

#: Graph size (nodes) from which a search after moves repairs the first search's heuristic
#: (``fastsearch.moved_h``) rather than using the straight distance: the repair costs ~25 µs
#: a search, paid back on the peer problems from ~1,000 boxes (~3,500 nodes), not at 256
#: (~950 nodes; measured in one process, the same paths either way).
MOVED_H_MIN_NODES = 2000

#: Graph edges whose (kind, workspaces) (``graphs.arrays.PointArrays.edge_kind_ws``, a
#: function of the arrays alone) are kept on the arrays for the graph's later queries, which
#: label the same corridors' edges: ~150 bytes each at most, ~30 MB per arrays.
EDGE_MEMO_MAX = 200_000

#: Hidden node sets (frozensets) from which a search keeps their ids on the arrays
#: (``QueryGraph._node_ids``): the corridors' workspaces; a pivot branch hides a few nodes.
_NODE_SET_MIN = 8


class LazyRows:
    """Row i of a per-node or per-box table, made by ``make(i)`` when first read and kept:
    the accessors read single points and boxes, which numpy makes slow, and converting a
    whole 10,000-box graph up front cost its first query ~0.1 s per table for the few dozen
    rows a query reads. Shared (read-only) by every query of a graph."""

    __slots__ = ("_make", "_memo")

    def __init__(self, make):
        self._make = make
        self._memo: dict = {}

    def __getitem__(self, i):
        hit = self._memo.get(i)
        if hit is None:
            hit = self._memo[i] = self._make(i)
        return hit


def _pos_tuples(A) -> LazyRows:
    """``A.pos[i]`` as an (x, y, z) float tuple, mm, cached on ``A``."""
    hit = A._cache.get("pos_tuples")
    if hit is None:
        pos = A.pos
        hit = A._cache["pos_tuples"] = LazyRows(lambda i: tuple(pos[i].tolist()))
    return hit


def _members(A):
    """``A.members`` by a dict of each workspace's slice of ``A.ws_nodes`` (made once per
    arrays and cached on them): the same arrays, without a numpy search per call."""
    hit = A._cache.get("member_slices")
    if hit is None:
        nodes, ptr = A.ws_nodes, A.ws_ptr.tolist()
        spans = dict(zip(A.ws_keys.tolist(), zip(ptr[:-1], ptr[1:])))
        none = (0, 0)

        def members(w):
            a, b = spans.get(w, none)
            return nodes[a:b]
        hit = A._cache["member_slices"] = members
    return hit


def _crossing_mask(A) -> np.ndarray:
    """``QueryGraph.crossing_mask`` of the arrays ``A`` (n + 2,) bool, cached on ``A``."""
    hit = A._cache.get("crossing_mask")
    if hit is None:
        n = A.n_nodes
        hit = np.zeros(n + 2, dtype=bool)
        hit[:n] = np.asarray(A.kinds, dtype=object) == "crossing"
        A._cache["crossing_mask"] = hit
    return hit


class _Nodes:
    def __init__(self, q: QueryGraph):
        self._q = q

    def __getitem__(self, name):
        q = self._q
        i = q.id(name)
        return {"pos": q.pos(i), "workspaces": q.ws(i), "kind": q.kind(i)}

    def __contains__(self, name) -> bool:
        return name in self._q._ids or name in ("start", "goal")


class _Edges:
    def __init__(self, q: QueryGraph):
        self._q = q

    def __getitem__(self, uv):
        u, v = uv
        q = self._q
        d = q.raw_edge(u, v)
        if d is None:
            raise KeyError(f"no edge {u!r} -> {v!r}")
        if not q.moved:
            return d
        iu, iv = q.id(u), q.id(v)
        if iu not in q.moved and iv not in q.moved:
            return d
        kind, ws = q.kind_ws(u, v)
        return {**d, "workspaces": ws, "weight": math.dist(q.pos(iu), q.pos(iv))}


class QueryGraph:
    """The cached arrays plus one query's start, goal and moved points (module docstring).

    Parameters
    ----------
    rg : the router's ``RouteGraph`` (``A`` = the arrays, ``lists(A)``, lazy ``G``)
    start, goal : (3,) mm
    start_ws, goal_ws : workspaces containing them
    s_tr : {entry node id: (src, dst)} transfers out of a start at an exit point
    g_tr : {exit node id: (src, dst)} transfers into a goal at an entry point
    direct : ("inside" | "transfer", workspaces) of an edge start -> goal, or None
    """

    def __init__(self, rg, start, goal, start_ws, goal_ws, s_tr=None, g_tr=None, direct=None):
        self.rg = rg
        A = rg.A
        self.A = A
        self.n = n = A.n_nodes
        self._ids = A.index
        self.start_ws = tuple(start_ws)
        self.goal_ws = tuple(goal_ws)
        self._end_pos = np.empty((2, 3))
        self._end_pos[0], self._end_pos[1] = start, goal
        self._end_t = tuple(map(tuple, self._end_pos.tolist()))
        self._pt = _pos_tuples(A)
        self._pt_memo = self._pt._memo
        self.s_tr = dict(s_tr or {})
        self.g_tr = dict(g_tr or {})
        self.direct = direct
        # Each workspace's members are sorted and distinct (``graphs.arrays``): one start
        # workspace's are the start's neighbours as they are.
        members = _members(A)
        s_in = [members(w) for w in self.start_ws]
        if len(s_in) == 1:
            self.s_inside = s_in[0]
            s_set = set(self.s_inside.tolist())
        else:  # (np.unique sorts too, at ten times the cost on these few nodes)
            s_set = set().union(*(a.tolist() for a in s_in))
            self.s_inside = np.array(sorted(s_set), dtype=np.int64)
        g_in = np.zeros(n, dtype=bool)
        for w in self.goal_ws:
            g_in[members(w)] = True
        self.s_tr = {v: ws for v, ws in self.s_tr.items() if v not in s_set}
        self.g_tr = {u: ws for u, ws in self.g_tr.items() if not g_in[u]}
        self._s_set = s_set | set(self.s_tr)
        self.s_nbr = np.array(sorted(self._s_set), dtype=np.int64) if self.s_tr else \
            self.s_inside
        # (the searches only read g_in: without transfers into the goal it is g_inside too)
        self.g_inside = g_in.copy() if self.g_tr else g_in
        for u in self.g_tr:
            g_in[u] = True
        self.g_in = g_in
        #: node id -> (pos tuple mm, workspaces still containing it)
        self.moved: dict = {}
        #: True once an inside edge was hidden: search the unpruned arrays (module docstring)
        self.unpruned = False
        #: A.pruned -> (radius, lengths to the goal) (``_exact_h``), valid while nothing moved
        self._h_cache: dict = {}
        #: the router's per-path results (labels) for this query, cleared when a point moves
        self.memo: dict = {}
        #: (u id, v id) -> the edge's (kind, workspaces) as built (``path_kind_ws``)
        self._built_kw: dict = {}
        #: tuple of a path's names -> its (m,) int64 ids (``ids_of``; read only), filled by the
        #: searches too: names never change their ids, so it is kept for the whole query
        self._path_ids: dict = {}
        #: tuple of a path's names -> its length (``length``), cleared when a point moves
        self._lengths: dict = {}
        #: tuple of a path's names -> ``path_kind_ws`` (its labels and pivots read it),
        #: cleared when a point moves
        self._path_kw: dict = {}
        #: (n + 2,) bool scratch for the searches' hidden nodes, all False between searches
        self._block = None
        #: the search's (x, y, z) columns (n + 2,) mm at the current positions, made on first use
        self._xyz = None
        #: the searches' work arrays (``fastsearch.work_arrays``), made on first use
        self._work = None
        #: (n + 2,) False: no node hidden (read only by the searches)
        self._no_block = np.zeros(n + 2, dtype=bool)
        self.nodes = _Nodes(self)
        self.edges = _Edges(self)

    # -- names, nodes ------------------------------------------------------------------------
    def id(self, name) -> int:
        i = self._ids.get(name)  # (graph nodes first: most look-ups; never "start"/"goal")
        if i is not None:
            return i
        if name == "start":
            return self.n
        if name == "goal":
            return self.n + 1
        raise KeyError(f"node {name!r} is not in the graph")

    def name(self, i: int):
        return "start" if i == self.n else "goal" if i == self.n + 1 else self.A.names[i]

    def ws(self, i: int) -> tuple:
        if i == self.n:
            return self.start_ws
        if i == self.n + 1:
            return self.goal_ws
        m = self.moved.get(i)
        return m[1] if m is not None else self.A.node_ws[i]

    def kind(self, i: int) -> str:
        if i >= self.n:
            return "start" if i == self.n else "goal"
        return self.A.kinds[i]

    def pos(self, name) -> tuple:
        """(x, y, z) floats mm of a node (name or id) at its current position."""
        if type(name) is int:
            i = name
        else:
            i = int(name) if isinstance(name, np.integer) else self.id(name)
        if i >= self.n:
            return self._end_t[i - self.n]
        if self.moved:
            m = self.moved.get(i)
            if m is not None:
                return m[0]
        hit = self._pt_memo.get(i)  # (``LazyRows`` without its method call when made already)
        return hit if hit is not None else self._pt[i]

    def move(self, node, pos, workspaces) -> None:
        """Put crossing point ``node`` at ``pos`` (mm) for the rest of this query; it stays in
        ``workspaces`` (those of its own that still contain the new position)."""
        self.moved[self.id(node)] = (tuple(float(c) for c in pos), tuple(workspaces))
        self._forget_positions()

    def _forget_positions(self) -> None:
        """Drop everything derived from the points' positions and workspaces (memos of
        labels, path lengths and edge kinds, the search's coordinate array)."""
        self.memo.clear()
        self._lengths.clear()
        self._path_kw.clear()
        self._xyz = None

    def clear_moves(self) -> None:
        """Every moved point back at its built position with its built workspaces: the graph
        the query's searches started from (what was hidden, and the unpruned switch, are the
        searches' arguments or stay as they were)."""
        if self.moved:
            self.moved = {}
            self._forget_positions()

    # -- edges -------------------------------------------------------------------------------
    def _arrays(self):
        return self.A.unpruned() if self.unpruned else self.A

    def _kind_ws(self, iu: int, iv: int):
        """(kind, workspaces) of the edge iu -> iv as built (ignoring moves), or None."""
        n = self.n
        if iu == n and iv == n + 1:
            if self.direct is None:
                return None
            kind, ws = self.direct
            return kind, tuple(ws)
        if iu == n:
            if iv in self.s_tr:
                return "transfer", self.s_tr[iv]
            if iv in self._s_set:
                sw = self.start_ws
                return "inside", tuple(w for w in self.A.node_ws[iv] if w in sw)
            return None
        if iv == n + 1:
            if iu in self.g_tr:
                return "transfer", self.g_tr[iu]
            if iu < n and self.g_inside[iu]:
                gw = self.goal_ws
                return "inside", tuple(w for w in self.A.node_ws[iu] if w in gw)
            return None
        if iu >= n or iv >= n:
            return None
        A = self._arrays()
        memo = A._cache.get("edge_kind_ws")
        if memo is None:
            memo = A._cache.setdefault("edge_kind_ws", {})
        kw = memo.get((iu, iv), False)
        if kw is False:
            kw = A.edge_kind_ws(iu, iv)
            if len(memo) < EDGE_MEMO_MAX:
                memo[iu, iv] = kw
        return kw

    def raw_edge(self, u, v):
        """The edge's attributes as built (ignoring moves), or None."""
        iu, iv = self.id(u), self.id(v)
        kw = self._kind_ws(iu, iv)
        if kw is None:
            return None
        n = self.n
        if iu == n and iv == n + 1:
            w = math.dist(self.pos(iu), self.pos(iv))
        else:
            w = float(np.linalg.norm(np.subtract(self._raw_pos(iv), self._raw_pos(iu))))
        return {"kind": kw[0], "workspaces": kw[1], "weight": w}

    def has_edge(self, u, v) -> bool:
        """Whether u -> v is an edge of this query's graph as built (``raw_edge`` not None)."""
        return self._kind_ws(self.id(u), self.id(v)) is not None

    def kind_ws(self, u, v) -> tuple:
        """(kind, workspaces) of edge u -> v at the current positions (``edges[u, v]``
        without the weight): an inside edge keeps the workspaces that still hold its moved
        ends. Raises KeyError when there is no such edge."""
        iu, iv = self.id(u), self.id(v)
        kw = self._kind_ws(iu, iv)
        if kw is None:
            raise KeyError(f"no edge {u!r} -> {v!r}")
        moved = self.moved
        if not moved or kw[0] != "inside" or (iu not in moved and iv not in moved):
            return kw
        ws = kw[1]
        for i in (iu, iv):
            if i in moved:
                keep = moved[i][1]
                ws = tuple(w for w in ws if w in keep)
        return "inside", ws

    def path_kind_ws(self, path) -> list:
        """``kind_ws`` of every edge of a path of names. The edges' (kind, workspaces) as built
        are memoised for the query (the alternatives share most of their edges; an edge's
        as-built kind and workspaces are the same in the pruned and unpruned arrays, and a move
        changes only what ``moved`` filters below), and so is each path's list until a point
        moves (a path's label and its pivots both read it): shared, read only."""
        key = tuple(path)
        hit = self._path_kw.get(key)
        if hit is not None:
            return hit
        ids = self.ids_of(path).tolist()
        moved = self.moved
        built = self._built_kw
        get = built.get
        if not moved:  # (most paths: their edges' kinds as memoised, the few new ones made)
            out = [get(uv) for uv in zip(ids, ids[1:])]
            if None in out:
                for k, kw in enumerate(out):
                    if kw is None:
                        uv = (ids[k], ids[k + 1])
                        kw = self._kind_ws(*uv)
                        if kw is None:
                            raise KeyError(f"no edge {path[k]!r} -> {path[k + 1]!r}")
                        out[k] = built[uv] = kw
            self._path_kw[key] = out
            return out
        out = []
        for k, uv in enumerate(zip(ids, ids[1:])):
            kw = get(uv)
            if kw is None:
                kw = self._kind_ws(*uv)
                if kw is None:
                    raise KeyError(f"no edge {path[k]!r} -> {path[k + 1]!r}")
                built[uv] = kw
            if moved and kw[0] == "inside" and (uv[0] in moved or uv[1] in moved):
                ws = kw[1]
                for i in uv:
                    if i in moved:
                        keep = moved[i][1]
                        ws = tuple(w for w in ws if w in keep)
                kw = ("inside", ws)
            out.append(kw)
        self._path_kw[key] = out
        return out

    def is_transfer(self, u, v) -> bool:
        """Whether u -> v, an edge of this graph, is a transfer (``raw_edge(u, v)["kind"]``
        without building the edge's attributes)."""
        iu, iv = self.id(u), self.id(v)
        n = self.n
        if iu == n and iv == n + 1:
            return self.direct is not None and self.direct[0] == "transfer"
        if iu == n:
            return iv in self.s_tr
        if iv == n + 1:
            return iu in self.g_tr
        return self._arrays().is_transfer(iu, iv)

    def _raw_pos(self, i):
        return self._end_pos[i - self.n] if i >= self.n else self.A.pos[i]

    def length(self, path) -> float:
        """Length (mm) of a path of names at the current positions: ``length_reference``'s
        float, in one compiled call (``bound_kernel.path_length``) once that kernel is loaded;
        memoised per path until a point moves (the alternatives' ranking asks again)."""
        key = tuple(path)
        hit = self._lengths.get(key)
        if hit is not None:
            return hit
        out = None
        if bound_kernel.loaded():
            out = bound_kernel.path_length(self.ids_of(path), *self._columns())
        if out is None:
            out = self.length_reference(path)
        self._lengths[key] = out
        return out

    def length_reference(self, path) -> float:
        """``length`` in plain Python (the kernel's reference): the sum of ``math.dist``."""
        P = [self.pos(a) for a in path]
        return float(sum(math.dist(a, b) for a, b in zip(P, P[1:])))

    def ids_of(self, path) -> np.ndarray:
        """(m,) int64 node ids of a path of names (``id`` for each); memoised for the query
        (the searches enter the paths they return): shared, read only."""
        key = tuple(path)
        hit = self._path_ids.get(key)
        if hit is not None:
            return hit
        get = self._ids.get
        out = [get(a, -1) for a in path]
        if out:  # the start and the goal: never graph names, and only at the ends of a path
            if path[0] == "start":
                out[0] = self.n
            if path[-1] == "goal":
                out[-1] = self.n + 1
            if min(out) < 0:  # either elsewhere, or an unknown name (``id`` raises)
                out = [self.id(a) for a in path]
        hit = self._path_ids[key] = np.array(out, dtype=np.int64)
        return hit

    def crossing_mask(self) -> np.ndarray:
        """(n + 2,) bool: the crossing (free) nodes; the start and goal (n, n + 1) are not.
        Cached on the arrays (their kinds never change)."""
        return _crossing_mask(self.A)

    # -- search ------------------------------------------------------------------------------
    def search(self, hidden_edges=(), hidden_nodes=(), exact_h: bool = False,
               h_radius: float = math.inf) -> list:
        """Names of a shortest start -> goal path with ``hidden_edges`` ((u, v) name pairs) and
        every edge into ``hidden_nodes`` hidden, at the current positions.

        ``exact_h``: use every node's exact length to the goal with nothing hidden as the A*
        heuristic (one backward Dijkstra, ``fastsearch.to_goal``, kept for this query's arrays
        until a point moves): the same length, far fewer nodes expanded when many searches
        differ from the first only by a few hidden items (``graphs.search.alternative_paths``).
        Without it, or once a point has moved, the straight distance. ``h_radius`` (mm): the
        lengths are exact only up to it and bounded below beyond (``fastsearch.to_goal``) —
        the same path, as fast as the exact heuristic for a search whose route is no longer,
        and the backward Dijkstra stops there; the first radius asked for is kept (a larger
        one later recomputes it).

        Raises nx.NetworkXNoPath when none is left."""
        n = self.n
        if hidden_edges:
            ids, get = self._ids, self.id
            hidden = [(ids[u] if u in ids else get(u), ids[v] if v in ids else get(v))
                      for u, v in hidden_edges]
        else:
            hidden = ()
        if not self.unpruned and hidden:
            built = self._built_kw  # (the as-built kinds ``path_kind_ws`` memoises)
            for uv in hidden:
                kw = built.get(uv)
                if kw is None:
                    kw = self._kind_ws(*uv)
                if kw is not None and kw[0] == "inside":
                    self.unpruned = True
                    self.memo.clear()
                    break
        A = self._arrays()
        if hidden_nodes:  # (a corridor hides a whole workspace: one assignment, not one each)
            hide_ids = self._node_ids(hidden_nodes)
            if self._block is None:
                self._block = np.zeros(n + 2, dtype=bool)
            blocked_n = self._block
            if type(hide_ids) is list:  # (a few: cheaper one by one than by fancy indexing)
                for i in hide_ids:
                    blocked_n[i] = True
            else:
                blocked_n[hide_ids] = True
        else:  # the kernel only reads it: one all-False array serves every such search
            blocked_n = self._no_block
            hide_ids = None
        try:
            return self._search(A, n, hidden, blocked_n, exact_h, h_radius)
        finally:
            if hide_ids is not None:  # (all False again for the next search)
                if type(hide_ids) is list:
                    for i in hide_ids:
                        blocked_n[i] = False
                else:
                    blocked_n[hide_ids] = False

    def _node_ids(self, nodes):
        """Node ids of hidden node names (``search``): a list, or for a frozenset of many
        names (a corridor's workspace, the same object for every query of the graph) an int64
        array kept on the arrays."""
        big = type(nodes) is frozenset and len(nodes) >= _NODE_SET_MIN
        if big:
            memo = self.A._cache.get("node_set_ids")
            if memo is None:
                memo = self.A._cache.setdefault("node_set_ids", {})
            hit = memo.get(nodes)
            if hit is not None:
                return hit
        ids, get = self._ids, self.id
        out = [ids[a] if a in ids else get(a) for a in nodes]
        if big:
            out = memo.setdefault(nodes, np.array(out, dtype=np.int64))
        return out

    def _search(self, A, n, hidden, blocked_n, exact_h, h_radius) -> list:
        """``search`` with the hidden edges as id pairs and the hidden nodes set in
        ``blocked_n``."""
        # g_in is copied only when this search changes it (a hidden edge into the goal, a
        # moved point); the kernel only reads it.
        s_drop, g_in, direct = set(), self.g_in, self.direct is not None
        g_own = False
        keys = []
        for iu, iv in hidden:
            if iu == n and iv == n + 1:
                direct = False
            elif iu == n:
                s_drop.add(iv)
            elif iv == n + 1:
                if not g_own:
                    g_in, g_own = g_in.copy(), True
                g_in[iu] = False
            elif iu < n and iv < n:
                keys.append(iu * (n + 2) + iv)
        # (sorted, distinct: what the kernel's binary search needs; np.unique costs ~5x more
        # on these few keys)
        hidden_keys = np.array(sorted(set(keys)), dtype=np.int64) if keys else None
        P = self._columns()
        nw_ok = wn_ok = None
        if self.moved:
            # A moved point leaves the workspaces that no longer hold it, in both directions
            # of the memberships; its edges to the start and goal follow.
            nw_ok = np.ones(A.n_memberships, dtype=bool)
            wn_ok = np.ones(A.n_memberships, dtype=bool)
            for m, (p, keep) in self.moved.items():
                keep = set(keep)
                lo, hi = int(A.nw_ptr[m]), int(A.nw_ptr[m + 1])
                for j, w in zip(range(lo, hi), A.node_ws[m]):
                    if w not in keep:
                        nw_ok[j] = False
                        wn_ok[A.nw_pos[j]] = False
                if m in self._s_set and m not in self.s_tr and keep.isdisjoint(self.start_ws):
                    s_drop.add(m)
                if g_in[m] and m not in self.g_tr and keep.isdisjoint(self.goal_ws):
                    if not g_own:
                        g_in, g_own = g_in.copy(), True
                    g_in[m] = False
        s_nbr = self.s_nbr if not s_drop else \
            np.array([v for v in self.s_nbr.tolist() if v not in s_drop], dtype=np.int64)
        hg = moved_h = None
        if exact_h and not self.moved:
            hg = self._exact_h(A, P, h_radius)
        elif self.moved and n >= MOVED_H_MIN_NODES and A.pruned in self._h_cache:
            # The heuristic of the graph before the moves (the first search's, kept), repaired
            # for the moved points (``graphs.astar``, "Moved points"): the alternation's
            # re-search then expands little more than the route's neighbourhood.
            hg, moved_h = fastsearch.moved_h(A, P, nw_ok, wn_ok, g_in, self._h_cache[A.pruned][1],
                                             list(self.moved), lists=self._lists(A))
        if self._work is None:
            self._work = fastsearch.work_arrays(A)  # the pruned and unpruned arrays: same n
        cut_after = fastsearch.CUT_AFTER if hg is not None else 0
        lists = self._lists(A)
        if lists is None:  # compiled: the arguments are in the kernel's types already
            ids = fastsearch.search_ready(A, P.xyz, nw_ok, wn_ok, blocked_n, s_nbr, g_in,
                                          direct, hidden_keys, hg, cut_after, moved_h,
                                          self._work)
            path = ids.tolist()
        else:
            path = fastsearch.search(A, P, nw_ok, wn_ok, blocked_n, s_nbr, g_in, direct,
                                     hidden_keys, lists=lists, hg=hg, work=self._work,
                                     cut_after=cut_after, moved=moved_h)
            ids = path
        if not path:
            raise nx.NetworkXNoPath("no route from 'start' to 'goal'")
        # path[0] is the start (n), path[-1] the goal (n + 1), the rest graph nodes (< n).
        names = self.A.names
        out = ["start", *[names[i] for i in path[1:-1]], "goal"]
        self._path_ids[tuple(out)] = np.array(ids, dtype=np.int64)  # (a copy: ids is a view)
        return out

    def first_search(self, h_factor: float) -> list:
        """``search()`` — nothing hidden — and, from the same backward search, the exact
        heuristic that ``search(exact_h=True, h_radius=h_factor * length)`` then uses
        (``fastsearch.first_and_h``): for a query that searches alternatives, the forward
        search's expansions are saved (the backward search settles those nodes anyway).
        Names of the path; raises nx.NetworkXNoPath when there is none. Before any move."""
        if self.moved:
            raise ValueError("first_search: points have moved; use search()")
        A = self._arrays()
        P = self._columns()
        path, h, radius = fastsearch.first_and_h(A, P, self.g_in, self.s_nbr,
                                                 self.direct is not None, h_factor,
                                                 lists=self._lists(A))
        if not path:
            raise nx.NetworkXNoPath("no route from 'start' to 'goal'")
        names = self.A.names
        out = ["start", *[names[i] for i in path[1:-1]], "goal"]
        self._path_ids[tuple(out)] = np.array(path, dtype=np.int64)
        # Cached for the radius the router asks for (its factor times ``length``, which
        # sums the same edges in the other order: the two may differ in the last bit).
        self._h_cache[A.pruned] = (max(radius, h_factor * self.length(out)), h)
        return out

    def _lists(self, A):
        """``A``'s arrays as Python lists for the interpreted search, or None when the compiled
        one runs (the lists of a 10,000-box graph cost ~0.2 s to make, once per graph)."""
        return None if fastsearch.compiled_for(A) else self.rg.lists(A)

    def _columns(self) -> tuple:
        """(px, py, pz): (n + 2,) float mm each, the nodes at their current positions (the
        start at n, the goal at n + 1), made once per query and again after a move."""
        if self._xyz is None:
            n = self.n
            xyz = np.empty((3, n + 2))  # (one array: the compiled search's one argument)
            xyz[:, :n] = self.A.pos.T
            xyz[:, n:] = self._end_pos.T
            for m, (p, _) in self.moved.items():
                xyz[:, m] = p
            self._xyz = fastsearch.columns(xyz)
        return self._xyz

    def _exact_h(self, A, P, radius: float = math.inf) -> np.ndarray:
        """``fastsearch.to_goal`` on ``A`` with this query's edges into the goal (nothing
        hidden: a lower bound for every search that hides something), settled up to
        ``radius`` mm, cached per arrays (reused for any radius up to the cached one)."""
        hit = self._h_cache.get(A.pruned)
        if hit is None or hit[0] < radius:
            hit = (radius, fastsearch.to_goal(A, P, self.g_in, radius=radius,
                                              lists=self._lists(A)))
            self._h_cache[A.pruned] = hit
        return hit[1]

    # -- networkx forms (tests, baselines, display) -------------------------------------------
    def overlay(self) -> nx.DiGraph:
        """The start, goal and their edges as a small networkx graph (as the router once built)."""
        H = nx.DiGraph()
        H.add_node("start", pos=self.pos("start"), workspaces=self.start_ws, kind="start")
        H.add_node("goal", pos=self.pos("goal"), workspaces=self.goal_ws, kind="goal")
        for v in self.s_nbr.tolist():
            H.add_edge("start", self.name(v), **self.raw_edge("start", self.name(v)))
        for u in np.flatnonzero(self.g_in).tolist():
            H.add_edge(self.name(u), "goal", **self.raw_edge(self.name(u), "goal"))
        if self.direct is not None:
            H.add_edge("start", "goal", **self.raw_edge("start", "goal"))
        return H

    def materialise(self) -> nx.DiGraph:
        """A plain networkx copy of the union (tests and baselines; copies the whole graph)."""
        H = self.overlay()
        U = nx.compose(H, self.rg.G)
        U.add_edges_from(H.edges(data=True))
        for i, (p, ws) in self.moved.items():
            U.nodes[self.name(i)].update(pos=p, workspaces=ws)
        moved = {self.name(i) for i in self.moved}
        for u, v in list(U.edges):
            if u in moved or v in moved:
                U.edges[u, v].update(self.edges[u, v])
        return U


def inside_shrunk(wset, point, workspaces, inset: float, tables=None) -> tuple[int, ...]:
    """The workspaces among ``workspaces`` whose box shrunk by ``inset`` (mm) holds ``point``
    (1e-9 mm slack for float noise, as the graph's memberships). In plain floats: a corner is
    in two or three boxes, where numpy's per-call cost was most of the time. ``tables``:
    optional (origins, rotations, dims) of the set as nested lists (``.tolist()``), for a
    caller that asks many times."""
    ws = [int(w) for w in workspaces]
    if not ws:
        return ()
    x = [float(c) for c in point[:3]]
    out = []
    for w in ws:
        i = wset.position_of(w)
        if tables is not None:
            o, R, d = tables[0][i], tables[1][i], tables[2][i]
        else:
            o, R, d = wset.origins[i].tolist(), wset.rotations[i].tolist(), wset.dims[i].tolist()
        dx = (x[0] - o[0], x[1] - o[1], x[2] - o[2])
        for c in range(3):
            # u = R^T (p - o): the point in the box's frame (R's columns are the local axes)
            u = dx[0] * R[0][c] + dx[1] * R[1][c] + dx[2] * R[2][c]
            lo = min(inset, d[c] / 2)
            if not (lo - 1e-9 <= u <= d[c] - lo + 1e-9):
                break
        else:
            out.append(w)
    return tuple(out)


#: Box tests from which ``inside_shrunk_many`` makes one compiled call (below, the plain-float
#: loop is as fast as the call's set-up).
_MANY_FROM = 6


def inside_shrunk_many(wset, points, workspaces, inset: float) -> list[tuple[int, ...]]:
    """``inside_shrunk`` of each point of ``points`` ((3,) mm each) among its ``workspaces``
    (a tuple of numbers per point): one compiled call (``emit_kernel.in_shrunk``, the same
    arithmetic) once the kernel is loaded and there are more than a few boxes to test, else
    one ``inside_shrunk`` per point (the same answers)."""
    points, workspaces = list(points), list(workspaces)
    flat = [int(w) for wl in workspaces for w in wl]
    if not emit_kernel.loaded() or len(flat) < _MANY_FROM:
        return [inside_shrunk(wset, p, wl, inset) for p, wl in zip(points, workspaces)]
    pos = wset.position_of
    ptr = [0]
    for wl in workspaces:
        ptr.append(ptr[-1] + len(wl))
    X = np.array(points, dtype=float).reshape(len(points), -1)
    keep = emit_kernel.in_shrunk(np.ascontiguousarray(X[:, :3]),
                                 np.array(ptr, dtype=np.int64),
                                 np.array([pos(w) for w in flat], dtype=np.int64),
                                 wset.origins, wset.rotations, wset.dims, inset).tolist()
    return [tuple([w for w, k in zip(flat[a:b], keep[a:b]) if k]) for a, b in zip(ptr, ptr[1:])]
