"""Search the route graph: the shortest route, the k shortest, with vetoes.

As in ``networkx.algorithms.shortest_paths``: pure functions of a graph, ``weight`` is an edge
attribute name or a callable ``(u, v, d) -> float | None`` where ``None`` hides the edge (a veto
costs nothing to express), and failures raise ``nx.NodeNotFound`` / ``nx.NetworkXNoPath``.

``overlay`` (optional, every function): a second, small ``nx.DiGraph`` whose nodes and edges
count as part of ``G`` for this call only — a query's start and goal and their edges — so a
large prepared graph is searched without being changed (no copy, no add-then-remove, safe to
share between threads). An edge in both graphs uses the overlay's data.
"""
from __future__ import annotations

from itertools import islice
from typing import Callable, Hashable, Iterable

import heapq
import math
from itertools import count

import networkx as nx

__all__ = [
    "shortest_route",
    "shortest_route_length",
    "k_shortest_routes",
    "alternative_routes",
    "alternative_paths",
    "detour_paths",
    "route_length",
    "hide_edges",
]


def _check_nodes(G, source, target) -> None:
    for n in (source, target):
        if n not in G:
            raise nx.NodeNotFound(f"node {n!r} is not in the graph")


def _edge_data(G, overlay, u, v):
    """The data of edge u -> v in ``overlay`` or ``G``, or None."""
    if overlay is not None:
        d = overlay._succ.get(u, {}).get(v)
        if d is not None:
            return d
    return G._succ.get(u, {}).get(v)


def _has_node(G, overlay, n) -> bool:
    return n in G or (overlay is not None and n in overlay)


def _astar_union(G, overlay, source, target, weight: Callable, heuristic: Callable | None) -> list:
    """A* (Dijkstra when ``heuristic`` is None) over the union of ``G`` and ``overlay``; search
    state in local variables only (the same scheme as ``nx.astar_path``)."""
    h = heuristic or (lambda u, v: 0.0)
    push, pop = heapq.heappush, heapq.heappop
    c = count()
    queue = [(0.0, next(c), source, 0.0, None)]
    enqueued: dict = {}
    explored: dict = {}
    Gs = G._succ
    Os = overlay._succ if overlay is not None else {}
    empty: dict = {}
    while queue:
        _, _, cur, dist, parent = pop(queue)
        if cur == target:
            path = [cur]
            node = parent
            while node is not None:
                path.append(node)
                node = explored[node]
            path.reverse()
            return path
        if cur in explored:
            if explored[cur] is None:
                continue
            qcost, _ = enqueued[cur]
            if qcost < dist:
                continue
        explored[cur] = parent
        over = Os.get(cur, empty)
        for nbrs, skip in ((over, empty), (Gs.get(cur, empty), over)):
            for nb, d in nbrs.items():
                if nb in skip:
                    continue  # the overlay's edge wins
                w = weight(cur, nb, d)
                if w is None:
                    continue
                ncost = dist + w
                if nb in enqueued:
                    qcost, hh = enqueued[nb]
                    if qcost <= ncost:
                        continue
                else:
                    hh = h(nb, target)
                enqueued[nb] = (ncost, hh)
                push(queue, (ncost + hh, next(c), nb, ncost, cur))
    raise nx.NetworkXNoPath(f"no route from {source!r} to {target!r}")


def _weight_fn(G, weight) -> Callable:
    if callable(weight):
        return weight
    return lambda u, v, d: d.get(weight, 1)


def shortest_route(G: nx.DiGraph, source: Hashable, target: Hashable, weight="weight",
                   heuristic: Callable | None = None, *, overlay: nx.DiGraph | None = None) -> list:
    """The nodes of a shortest route from ``source`` to ``target``.

    Bidirectional Dijkstra; with ``heuristic(u, target)`` (an admissible lower bound, e.g. the
    straight distance on a geometric graph) A*, which explores far fewer nodes.

    Parameters
    ----------
    G : nx.DiGraph
    source, target : nodes
    weight : str or callable
        Edge attribute, or ``(u, v, d) -> float | None`` (None hides the edge).
    heuristic : callable, optional
        ``heuristic(u, v) -> float``, never more than the true remaining length.
    overlay : nx.DiGraph, optional
        Extra nodes and edges for this search only (module docstring); ``G`` is not changed.

    Returns
    -------
    path : list of nodes, ``source`` first and ``target`` last.

    Raises
    ------
    nx.NodeNotFound
        If ``source`` or ``target`` is not in ``G``.
    nx.NetworkXNoPath
        If no route joins them.

    Examples
    --------
    >>> G = nx.DiGraph([("s", "a", {"weight": 1}), ("a", "g", {"weight": 1}),
    ...                 ("s", "g", {"weight": 5})])
    >>> shortest_route(G, "s", "g")
    ['s', 'a', 'g']
    >>> shortest_route(G, "s", "g", weight=lambda u, v, d: None if v == "a" else d["weight"])
    ['s', 'g']
    >>> H = nx.DiGraph([("s", "g", {"weight": 1})])  # a shortcut for this search only
    >>> shortest_route(G, "s", "g", overlay=H), G.edges["s", "g"]["weight"]
    (['s', 'g'], 5)
    """
    return shortest_route_length(G, source, target, weight, heuristic, overlay=overlay)[1]


def shortest_route_length(G: nx.DiGraph, source, target, weight="weight",
                          heuristic: Callable | None = None, *,
                          overlay: nx.DiGraph | None = None) -> tuple[float, list]:
    """``(length, path)`` of a shortest route; see ``shortest_route``.

    Examples
    --------
    >>> G = nx.DiGraph([("s", "g", {"weight": 2.5})])
    >>> shortest_route_length(G, "s", "g")
    (2.5, ['s', 'g'])
    """
    if overlay is not None:
        for n in (source, target):
            if not _has_node(G, overlay, n):
                raise nx.NodeNotFound(f"node {n!r} is not in the graph")
        if source == target:
            return 0.0, [source]
        path = _astar_union(G, overlay, source, target, _weight_fn(G, weight), heuristic)
        return route_length(G, path, weight, overlay=overlay), path
    _check_nodes(G, source, target)
    if source == target:
        return 0.0, [source]
    try:
        if heuristic is None:
            length, path = nx.bidirectional_dijkstra(G, source, target, weight=weight)
        else:
            path = nx.astar_path(G, source, target, heuristic=heuristic, weight=weight)
            length = route_length(G, path, weight)
    except nx.NetworkXNoPath:
        raise nx.NetworkXNoPath(f"no route from {source!r} to {target!r}") from None
    return float(length), path


def route_length(G: nx.DiGraph, path: Iterable, weight="weight", *,
                 overlay: nx.DiGraph | None = None) -> float:
    """Total weight along ``path``.

    Raises
    ------
    nx.NetworkXNoPath
        If an edge of ``path`` is missing or hidden by ``weight``.

    Examples
    --------
    >>> G = nx.DiGraph([(1, 2, {"weight": 1.5}), (2, 3, {"weight": 2.0})])
    >>> route_length(G, [1, 2, 3])
    3.5
    """
    w = _weight_fn(G, weight)
    path = list(path)
    total = 0.0
    for u, v in zip(path, path[1:]):
        d = _edge_data(G, overlay, u, v)
        if d is None:
            raise nx.NetworkXNoPath(f"no edge {u!r} -> {v!r}")
        c = w(u, v, d)
        if c is None:
            raise nx.NetworkXNoPath(f"edge {u!r} -> {v!r} is hidden")
        total += c
    return float(total)


def k_shortest_routes(G: nx.DiGraph, source, target, k: int, weight="weight", *,
                      key: Callable[[list], Hashable] | None = None,
                      max_candidates: int | None = None,
                      heuristic: Callable | None = None) -> list[list]:
    """Up to ``k`` shortest simple routes, shortest first (Yen, ``nx.shortest_simple_paths``).

    Parameters
    ----------
    G : nx.DiGraph
    source, target : nodes
    k : int, >= 1
    weight : str or callable
        As in ``shortest_route``; a callable returning None hides the edge.
    key : callable, optional
        ``key(path)``: routes with a key already seen are skipped, so the k routes differ in
        what matters to the caller (e.g. their workspace sequence), not in detours.
    max_candidates : int, optional
        Stop after examining this many simple paths (default ``20 * k``) even if fewer than
        ``k`` distinct routes were found: the number of simple paths grows combinatorially.
    heuristic : callable, optional
        Used for ``k == 1`` only (A*, see ``shortest_route``).

    Returns
    -------
    paths : list of lists of nodes, at least one.

    Raises
    ------
    nx.NodeNotFound, nx.NetworkXNoPath

    Examples
    --------
    >>> G = nx.DiGraph()
    >>> G.add_weighted_edges_from([("s", "a", 1), ("a", "g", 1), ("s", "b", 2), ("b", "g", 2),
    ...                            ("s", "g", 9)])
    >>> k_shortest_routes(G, "s", "g", 2)
    [['s', 'a', 'g'], ['s', 'b', 'g']]
    """
    if k < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    _check_nodes(G, source, target)
    if k == 1:
        return [shortest_route(G, source, target, weight, heuristic)]
    limit = max_candidates if max_candidates is not None else 20 * k
    w = _weight_fn(G, weight)
    if not callable(weight):
        # nx.shortest_simple_paths treats a missing attribute as 1; keep one rule for both.
        weight_arg = weight
    else:
        weight_arg = w
    out, seen = [], set()
    try:
        gen = nx.shortest_simple_paths(G, source, target, weight=weight_arg)
        for path in islice(gen, max(limit, k)):
            if key is not None:
                tag = key(path)
                if tag in seen:
                    continue
                seen.add(tag)
            out.append(path)
            if len(out) == k:
                break
    except nx.NetworkXNoPath:
        pass
    if not out:
        raise nx.NetworkXNoPath(f"no route from {source!r} to {target!r}")
    return out


def alternative_routes(G: nx.DiGraph, source, target, k: int, weight="weight", *,
                       pivots: Callable[[list], Iterable], key: Callable[[list], Hashable] | None = None,
                       heuristic: Callable | None = None, max_searches: int | None = None,
                       overlay: nx.DiGraph | None = None) -> list[list]:
    """Up to ``k`` routes that differ in their *pivots*, shortest first (Lawler-style branching).

    Yen's k shortest simple paths spend most of their effort on detours that change nothing
    that matters (an extra corner inside the same workspace). Here a route is identified by its
    pivots — items ``pivots(path)`` returns: edges ``(u, v)`` or nodes (e.g. the transfers and
    crossing points a route uses). From each route found, one search per pivot runs with that
    pivot hidden (on top of the pivots hidden to reach that route); the shortest results not
    seen before are taken in order. Each route costs at most ``len(pivots)`` searches, so the
    total is bounded by ``k * max pivots`` shortest-path runs; a branch whose lower bound (its
    parent's length, or its pivot's length hidden alone) is above the k-th route is not run. The first route is the shortest
    route; later ones are good distinct alternatives, not necessarily the exact k-th best.

    Parameters
    ----------
    G, source, target, weight, heuristic, overlay : as in ``shortest_route``
    k : int, >= 1
    pivots : callable ``path -> iterable`` of edges (2-tuples) and nodes to branch on
    key : callable, optional; routes with an equal key count once (default: the pivots)
    max_searches : int, optional; cap on shortest-path runs (default ``10 * k + 10``)

    Returns
    -------
    paths : list of lists of nodes, at least one.

    Raises
    ------
    nx.NodeNotFound, nx.NetworkXNoPath

    Examples
    --------
    >>> G = nx.DiGraph()
    >>> G.add_weighted_edges_from([("s", "a", 1), ("a", "g", 1), ("s", "b", 2), ("b", "g", 2)])
    >>> alternative_routes(G, "s", "g", 3, pivots=lambda p: p[1:-1])
    [['s', 'a', 'g'], ['s', 'b', 'g']]
    """
    if k < 1:
        raise ValueError(f"k must be >= 1, got {k}")

    def search(h_edges, h_nodes):
        w = hide_edges(weight, h_edges, nodes=h_nodes) if (h_edges or h_nodes) else weight
        return shortest_route(G, source, target, w, heuristic, overlay=overlay)

    return alternative_paths(search, lambda p: route_length(G, p, weight, overlay=overlay), k,
                             pivots=pivots, key=key, max_searches=max_searches,
                             is_edge=lambda item: _edge_data(G, overlay, *item) is not None)


def alternative_paths(search: Callable, length: Callable[[list], float], k: int, *,
                      pivots: Callable[[list], Iterable], key: Callable[[list], Hashable] | None = None,
                      max_searches: int | None = None,
                      is_edge: Callable[[tuple], bool] = lambda item: True,
                      record: list | None = None) -> list[list]:
    """``alternative_routes`` for any graph: the branching scheme over a search function.

    Parameters
    ----------
    search : ``search(hidden_edges: frozenset, hidden_nodes: frozenset) -> path``, a shortest
        path with those edges (and every edge into those nodes) hidden; raises
        ``nx.NetworkXNoPath`` when none is left. Called first with nothing hidden.
    length : ``length(path) -> float``, the ranking
    k, pivots, key, max_searches : as in ``alternative_routes``
    is_edge : for a 2-tuple pivot, whether it names an edge (else it is hidden as a node)
    record : optional list; each search that hides something appends ``(hidden_edges,
        hidden_nodes, path or None)`` (None: no path) — ``detour_paths(known=)`` reuses them

    Examples
    --------
    >>> paths = {frozenset(): ["s", "a", "g"], frozenset({"a"}): ["s", "b", "g"]}
    >>> def search(e, n):
    ...     if frozenset(n) not in paths:
    ...         raise nx.NetworkXNoPath("none")
    ...     return paths[frozenset(n)]
    >>> alternative_paths(search, len, 3, pivots=lambda p: p[1:-1])
    [['s', 'a', 'g'], ['s', 'b', 'g']]
    """
    if k < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    first = search(frozenset(), frozenset())
    key = key or (lambda p: tuple(pivots(p)))
    budget = max_searches if max_searches is not None else 10 * k + 10
    tie = count()
    # Lazy branching: a branch is queued as a request with a lower bound on its length and only
    # searched when it reaches the top of the heap, so a branch that cannot be among the k is
    # never searched. Bounds: the parent's length (hiding more never shortens a route) and the
    # length found with the branch's own pivot hidden alone (a subset of what it hides), when
    # that search was run. A popped request's bound is <= its true length, so paths come out
    # in the order of their lengths, as if every branch had been searched.
    heap = [(length(first), next(tie), first, frozenset(), frozenset())]
    alone: dict = {}  # pivot -> length with only it hidden (math.inf: no path left)
    out, seen, tried = [], set(), set()
    while heap and len(out) < k:
        bound, _, path, h_edges, h_nodes = heapq.heappop(heap)
        if path is None:  # a request: search it now
            if budget <= 0:
                continue
            budget -= 1
            try:
                p = search(h_edges, h_nodes)
            except nx.NetworkXNoPath:
                if record is not None:
                    record.append((h_edges, h_nodes, None))
                if len(h_edges) + len(h_nodes) == 1:
                    alone[next(iter(h_edges | h_nodes))] = math.inf
                continue
            if record is not None:
                record.append((h_edges, h_nodes, p))
            L = length(p)
            if len(h_edges) + len(h_nodes) == 1:
                alone[next(iter(h_edges | h_nodes))] = L
            heapq.heappush(heap, (L, next(tie), p, h_edges, h_nodes))
            continue
        tag = key(path)
        if tag in seen:
            continue
        seen.add(tag)
        out.append(path)
        if len(out) == k:
            break
        for item in pivots(path):
            edge = isinstance(item, tuple) and len(item) == 2 and is_edge(item)
            e2 = h_edges | {item} if edge else h_edges
            n2 = h_nodes if edge else h_nodes | {item}
            if (e2, n2) in tried:
                continue
            tried.add((e2, n2))
            lb = max(bound, alone.get(item, bound))
            if lb < math.inf:
                heapq.heappush(heap, (lb, next(tie), None, e2, n2))
    return out


def detour_paths(search: Callable, path: list, groups: Iterable[Iterable], *,
                 key: Callable[[list], Hashable], seen: Iterable[Hashable] = (),
                 known: Iterable[tuple] = ()) -> list[list]:
    """For each group of nodes, the shortest path with every node of that group hidden (one
    group at a time): the routes that avoid a part of ``path`` altogether, not only one of its
    pivots. ``alternative_paths`` hides a route's pivots one by one, so each alternative is the
    shortest route without that pivot — usually the same corridor with one corner elsewhere;
    hiding a whole group (a router's workspace: every node in it) forces another corridor.

    Parameters
    ----------
    search : as in ``alternative_paths``: ``search(hidden_edges, hidden_nodes) -> path``,
        raising ``nx.NetworkXNoPath`` when none is left (such a group gives no path)
    path : the route the groups come from (not returned)
    groups : iterable of iterables of nodes, searched in this order
    key : ``key(path)``: a path whose key is in ``seen`` or was found before is dropped
    seen : keys already taken (e.g. the alternatives' and ``path``'s own)
    known : ``(hidden_edges, hidden_nodes, path or None)`` of earlier calls of the same
        ``search`` (``alternative_paths(record=)``); a group that one of them answers is not
        searched (below), and each group's own search is added to them.

    A known search answers a group when everything it hid is hidden by the group too — its
    hidden nodes are in the group, and each of its hidden edges ends at a group node or
    starts at one (other than the source, ``path[0]``: a node with every edge into it hidden
    is never entered, so no path leaves it) — so the group's graph is a part of the known
    search's graph, and its shortest path is at least as long; if the known path avoids the
    group, it lies in the group's graph and is therefore the group's shortest path (if the
    known search found no path, the group's graph has none either). It is the path the
    group's own search returns unless two paths have the same length.

    Returns
    -------
    paths : list of lists of nodes, in the order of their groups, distinct keys; may be empty.

    Examples
    --------
    >>> G = nx.DiGraph()
    >>> G.add_weighted_edges_from([("s", "a", 1), ("a", "g", 1), ("s", "b", 2), ("b", "g", 2),
    ...                            ("s", "c", 3), ("c", "g", 3)])
    >>> def search(e, n):
    ...     return shortest_route(G, "s", "g", hide_edges("weight", e, nodes=n))
    >>> detour_paths(search, ["s", "a", "g"], [["a"], ["a", "b"], ["b"]], key=tuple)
    [['s', 'b', 'g'], ['s', 'c', 'g']]
    """
    taken = set(seen)
    taken.add(key(path))
    source = path[0]
    known = list(known)
    out = []
    for group in groups:
        hide = frozenset(group)
        p = _known_answer(known, hide, source)
        if p is False:
            try:
                p = search(frozenset(), hide)
            except nx.NetworkXNoPath:
                p = None
            known.append((frozenset(), hide, p))
        if p is None:
            continue
        tag = key(p)
        if tag in taken:
            continue
        taken.add(tag)
        out.append(p)
    return out


def _known_answer(known: list, hide: frozenset, source):
    """The path (None: no path) of a known search that answers the search hiding the nodes
    ``hide`` (``detour_paths``: the proof), or False when none does."""
    for h_edges, h_nodes, p in known:
        if not h_nodes <= hide:
            continue
        if not all(v in hide or (u in hide and u != source) for u, v in h_edges):
            continue
        if p is None or hide.isdisjoint(p):
            return p
    return False


def hide_edges(weight, edges: Iterable[tuple], nodes: Iterable = ()) -> Callable:
    """A weight callable that hides ``edges`` (vetoes) — and every edge into ``nodes`` — and
    otherwise uses ``weight``.

    Examples
    --------
    >>> G = nx.DiGraph([("s", "g", {"weight": 1}), ("s", "a", {"weight": 1}),
    ...                 ("a", "g", {"weight": 1})])
    >>> shortest_route(G, "s", "g", weight=hide_edges("weight", [("s", "g")]))
    ['s', 'a', 'g']
    """
    hidden = frozenset(edges)
    hidden_nodes = frozenset(nodes)
    base = weight if callable(weight) else None

    def w(u, v, d):
        if (u, v) in hidden or v in hidden_nodes:
            return None
        if base is not None:
            return base(u, v, d)
        return d.get(weight, 1)

    return w
