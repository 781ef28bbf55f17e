"""One route query's view of the prepared point graph: the cached graph is never changed.

A ``QueryGraph`` is the read-only union of

* ``G`` — the cached point graph of a workspace set (shared by every query, every thread);
* ``H`` — this query's overlay: the "start" and "goal" nodes and their edges, and the inside
  edges a veto makes necessary again (``graphs.build.pruned_edges``);
* ``moved`` — crossing points this query has moved onto the conic solver's optimum (the
  alternation of search and corner solve, ``router._alternate``). A moved point keeps only the
  workspaces (shrunk by the router's inset) that still contain it, so every edge through it
  stays a straight move inside one box; its edges' lengths follow the new position.

``nodes[n]`` and ``edges[u, v]`` read like networkx (attribute dicts: ``pos``, ``kind``,
``workspaces``, ``weight``); ``weight(u, v, d)`` is the search's weight callable (None hides an
edge whose moved end left every shared workspace) and ``heuristic(u, goal_pos)`` the straight
distance (admissible and consistent: every weight is a straight length of the same positions).
All of it lives in the query object: answers are pure functions of the query's inputs.
"""
from __future__ import annotations

import math

import networkx as nx
import numpy as np

__all__ = ["QueryGraph"]


class _Nodes:
    def __init__(self, q: QueryGraph):
        self._q = q

    def __getitem__(self, n):
        q = self._q
        d = q.node_data(n)
        m = q.moved.get(n)
        if m is None:
            return d
        return {**d, "pos": m[0], "workspaces": m[1]}

    def __contains__(self, n) -> bool:
        return n in self._q.H or n in self._q.G


class _Edges:
    def __init__(self, q: QueryGraph):
        self._q = q

    def __getitem__(self, uv):
        u, v = uv
        q = self._q
        d = q.raw_edge(u, v)
        if d is None:
            raise KeyError(f"no edge {u!r} -> {v!r}")
        if not q.moved or (u not in q.moved and v not in q.moved):
            return d
        ws = tuple(d["workspaces"])
        if d["kind"] == "inside":
            for n in (u, v):
                if n in q.moved:
                    keep = set(q.moved[n][1])
                    ws = tuple(w for w in ws if w in keep)
        return {**d, "workspaces": ws, "weight": math.dist(q.pos(u), q.pos(v))}


class QueryGraph:
    """Union of the cached graph ``G`` and the query's overlay ``H`` (module docstring)."""

    def __init__(self, G: nx.DiGraph, H: nx.DiGraph, positions: dict | None = None):
        self.G = G
        self.H = H
        #: node -> pos of the cached graph (read-only, shared; built once per graph)
        self._pos = positions if positions is not None else {}
        #: node -> (pos (3,) tuple mm, workspaces still containing it)
        self.moved: dict = {}
        self.nodes = _Nodes(self)
        self.edges = _Edges(self)

    def node_data(self, n) -> dict:
        """The node's own attributes: the overlay's for its own nodes (start, goal), else the
        cached graph's (an overlay edge into a cached node adds that node bare to ``H``)."""
        d = self.H._node.get(n)
        if d:
            return d
        if n in self.G:
            return self.G._node[n]
        raise KeyError(f"node {n!r} is not in the graph")

    def raw_edge(self, u, v):
        d = self.H._succ.get(u, {}).get(v)
        return d if d is not None else self.G._succ.get(u, {}).get(v)

    def pos(self, n) -> tuple:
        m = self.moved.get(n)
        if m is not None:
            return m[0]
        p = self._pos.get(n)
        return p if p is not None else self.node_data(n)["pos"]

    def search_weight(self):
        """The weight for a search now: the stored lengths while nothing has moved (fast),
        else ``self.weight`` (lengths of the moved positions)."""
        return self.weight if self.moved else "weight"

    def move(self, node, pos, workspaces) -> None:
        """Put crossing point ``node`` at ``pos`` (mm) for the rest of this query; it stays in
        ``workspaces`` (those of its own that still contain the new position)."""
        self.moved[node] = (tuple(float(c) for c in pos), tuple(workspaces))

    def weight(self, u, v, d):
        """Search weight: straight length; None hides an inside edge left without a workspace."""
        if self.moved and (u in self.moved or v in self.moved):
            e = self.edges[u, v]
            if e["kind"] == "inside" and not e["workspaces"]:
                return None
            return e["weight"]
        return d["weight"]

    def materialise(self) -> nx.DiGraph:
        """A plain networkx copy of the union (tests and baselines; copies the whole graph)."""
        U = nx.compose(self.H, self.G)  # the cached graph's node attributes win over bare ones
        U.add_edges_from(self.H.edges(data=True))  # the overlay's edges win
        for n in self.moved:
            U.nodes[n].update(pos=self.moved[n][0], workspaces=self.moved[n][1])
        for u, v in list(U.edges):
            if u in self.moved or v in self.moved:
                U.edges[u, v].update(self.edges[u, v])
        return U


def inside_shrunk(wset, point, workspaces, inset: float) -> tuple[int, ...]:
    """The workspaces among ``workspaces`` whose box shrunk by ``inset`` (mm) holds ``point``
    (1e-9 mm slack for float noise, as the graph's memberships)."""
    p = np.asarray(point, dtype=float)
    out = []
    for w in workspaces:
        i = wset.position_of(w)
        u = (p - wset.origins[i]) @ wset.rotations[i]
        d = wset.dims[i]
        lo = np.minimum(inset, d / 2)
        if np.all(u >= lo - 1e-9) and np.all(u <= d - lo + 1e-9):
            out.append(int(w))
    return tuple(out)
