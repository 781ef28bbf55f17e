"""graphs/: building, searching and exporting route graphs (networkx only, no planner)."""
import doctest
import itertools
import json
import math
import re
from pathlib import Path

import networkx as nx
import numpy as np
import pytest

import graphs.build as gb
import graphs.export as ge
import graphs.search as gs


@pytest.mark.parametrize("module", [gb, gs, ge])
def test_doctests(module):
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.failed == 0 and result.attempted > 0


def test_graphs_never_imports_planner():
    for path in Path(gb.__file__).parent.glob("*.py"):
        text = path.read_text()
        assert not re.search(r"^\s*(from|import)\s+planner", text, re.M), path


def test_workspace_graph_kinds():
    G = gb.workspace_graph({1: {"name": "a"}, 2: {}, 3: {}}, links=[(1, 2), (3, 1, {"length": 5})],
                           adjacency=[(2, 1)])
    assert G.nodes[1]["name"] == "a"
    assert G.edges[3, 1] == {"kind": "transfer", "length": 5}
    # 1->2 is both a link and a crossing: crossing wins, the link is remembered.
    assert G.edges[1, 2] == {"kind": "crossing", "transfer": True}
    assert G.edges[2, 1] == {"kind": "crossing"}
    assert not G.has_edge(1, 3) and not G.has_edge(2, 3)
    with pytest.raises(nx.NodeNotFound):
        gb.workspace_graph([1], links=[(1, 9)])
    with pytest.raises(nx.NodeNotFound):
        gb.workspace_graph([1], adjacency=[(1, 9)])


def test_point_graph_structure():
    pts = {"s": (0, 0, 0), "a": (1, 0, 0), "x": (2, 0, 0), "b": (3, 0, 0), "g": (4, 0, 0),
           "e": (9, 9, 9)}
    mem = {"s": [1], "a": [1], "x": [1, 2], "b": [2], "g": [2], "e": [3]}
    G = gb.point_graph(pts, mem, transfers=[("a", "e", {"workspaces": (1, 3)}),
                                            ("x", "b", {"workspaces": (1, 2)})],
                       kinds={"x": "crossing"})
    # Cliques per workspace, both directions.
    for u, v in itertools.permutations(["s", "a", "x"], 2):
        assert G.edges[u, v]["kind"] == "inside" and G.edges[u, v]["workspaces"] == (1,)
    for u, v in itertools.permutations(["x", "b", "g"], 2):
        assert G.edges[u, v]["workspaces"] == (2,)
    assert not G.has_edge("s", "g")
    assert G.edges["a", "e"]["kind"] == "transfer" and G.edges["a", "e"]["workspaces"] == (1, 3)
    assert not G.has_edge("e", "a")
    # A transfer between points sharing a workspace stays an inside edge.
    assert G.edges["x", "b"]["kind"] == "inside"
    assert G.edges["s", "x"]["weight"] == pytest.approx(2.0)
    assert G.nodes["x"]["kind"] == "crossing" and G.nodes["x"]["workspaces"] == (1, 2)
    assert set(G.graph["members"][1]) == {"s", "a", "x"}
    new = gb.attach_point(G, "q", (0, 1, 0), [2], outgoing=False, transfers=[("e", {"workspaces": (3, 2)})])
    assert {(u, v) for u, v, _ in new} == {("x", "q"), ("b", "q"), ("g", "q"), ("e", "q")}
    assert "q" not in G  # pure


def _random_graph(seed, n=9, p=0.35):
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0, 100, (n, 3))
    G = nx.DiGraph()
    for i in range(n):
        G.add_node(i, pos=tuple(pos[i]))
    for i, j in itertools.permutations(range(n), 2):
        if rng.random() < p:
            G.add_edge(i, j, weight=float(np.linalg.norm(pos[i] - pos[j])) * rng.uniform(1, 2))
    return G


def _brute(G, s, t, weight="weight"):
    best = math.inf
    for path in nx.all_simple_paths(G, s, t):
        best = min(best, sum(G.edges[u, v][weight] for u, v in zip(path, path[1:])))
    return best


@pytest.mark.parametrize("seed", range(12))
def test_shortest_equals_brute_force(seed):
    G = _random_graph(seed)
    s, t = 0, len(G) - 1
    best = _brute(G, s, t)
    if math.isinf(best):
        with pytest.raises(nx.NetworkXNoPath):
            gs.shortest_route(G, s, t)
        return
    length, path = gs.shortest_route_length(G, s, t)
    assert length == pytest.approx(best)
    assert gs.route_length(G, path) == pytest.approx(best)
    h = lambda u, v: math.dist(G.nodes[u]["pos"], G.nodes[v]["pos"])  # admissible: weight >= dist
    assert gs.route_length(G, gs.shortest_route(G, s, t, heuristic=h)) == pytest.approx(best)


@pytest.mark.parametrize("seed", range(8))
def test_k_shortest_ordered_and_distinct(seed):
    G = _random_graph(seed, p=0.5)
    s, t = 0, len(G) - 1
    try:
        paths = gs.k_shortest_routes(G, s, t, 5)
    except nx.NetworkXNoPath:
        assert math.isinf(_brute(G, s, t))
        return
    lengths = [gs.route_length(G, p) for p in paths]
    assert lengths == sorted(lengths)
    assert lengths[0] == pytest.approx(_brute(G, s, t))
    assert len({tuple(p) for p in paths}) == len(paths)
    all_lengths = sorted(gs.route_length(G, p) for p in nx.all_simple_paths(G, s, t))
    assert lengths == pytest.approx(all_lengths[:len(lengths)])


def test_k_shortest_key_dedupes():
    G = nx.DiGraph()
    G.add_weighted_edges_from([("s", "a1", 1), ("a1", "g", 1), ("s", "a2", 1.1), ("a2", "g", 1),
                               ("s", "b", 3), ("b", "g", 3)])
    paths = gs.k_shortest_routes(G, "s", "g", 2, key=lambda p: p[1][0])
    assert paths == [["s", "a1", "g"], ["s", "b", "g"]]


def test_vetoes_and_errors():
    G = nx.DiGraph()
    G.add_weighted_edges_from([("s", "a", 1), ("a", "g", 1), ("s", "g", 5)])
    assert gs.shortest_route(G, "s", "g") == ["s", "a", "g"]
    w = gs.hide_edges("weight", [("a", "g")])
    assert gs.shortest_route(G, "s", "g", weight=w) == ["s", "g"]
    assert gs.k_shortest_routes(G, "s", "g", 3, weight=w) == [["s", "g"]]
    w2 = gs.hide_edges(w, [("s", "g")])
    with pytest.raises(nx.NetworkXNoPath):
        gs.shortest_route(G, "s", "g", weight=w2)
    with pytest.raises(nx.NetworkXNoPath):
        gs.k_shortest_routes(G, "s", "g", 2, weight=w2)
    with pytest.raises(nx.NetworkXNoPath):
        gs.route_length(G, ["s", "a", "g"], weight=w)
    with pytest.raises(nx.NodeNotFound):
        gs.shortest_route(G, "s", "nowhere")
    with pytest.raises(nx.NodeNotFound):
        gs.k_shortest_routes(G, "nowhere", "g", 2)
    with pytest.raises(ValueError):
        gs.k_shortest_routes(G, "s", "g", 0)
    assert gs.shortest_route(G, "s", "s") == ["s"]
    assert "s" in G and G.number_of_edges() == 3  # never mutated


def test_export_round_trip():
    G = gb.point_graph({"s": (0, 0, 0), "a": (1.5, 0, 0), "b": (3, 0, 0)},
                       {"s": [1], "a": [1, 2], "b": [2]}, kinds={"a": "crossing"})
    H = ge.from_node_link_json(ge.to_node_link_json(G))
    assert set(H.nodes) == set(G.nodes) and set(H.edges) == set(G.edges)
    for n in G.nodes:
        assert tuple(H.nodes[n]["pos"]) == G.nodes[n]["pos"]
        assert H.nodes[n]["kind"] == G.nodes[n]["kind"]
    for u, v, d in G.edges(data=True):
        assert H.edges[u, v]["weight"] == d["weight"] and tuple(H.edges[u, v]["workspaces"]) == d["workspaces"]
    json.loads(ge.to_node_link_json(G, indent=2))
    dot = ge.to_dot(G, name='we"ird')
    assert dot.startswith('digraph "we\\"ird" {') and dot.rstrip().endswith("}")
    edges = set(re.findall(r'^\s+"([^"]+)" -> "([^"]+)"', dot, re.M))
    assert edges == set(G.edges)
    nodes = set(re.findall(r'^\s+"([^"]+)" \[', dot, re.M))
    assert nodes == set(G.nodes)
    U = nx.Graph([(1, 2)])
    assert '"1" -- "2"' in ge.to_dot(U)


# -- overlay search: the prepared graph is searched together with a per-query overlay --------

@pytest.mark.parametrize("seed", range(8))
def test_overlay_search_equals_dijkstra_on_the_union_and_leaves_G_unchanged(seed):
    """A* over G plus an overlay (new nodes, new edges, an edge that overrides G's) gives the
    length networkx's Dijkstra gives on the composed graph; G is not changed."""
    import math
    import random

    from graphs.search import route_length, shortest_route, shortest_route_length

    rnd = random.Random(seed)
    pos = {i: (rnd.uniform(0, 100), rnd.uniform(0, 100), 0.0) for i in range(40)}
    G = nx.DiGraph()
    for u in pos:
        for v in rnd.sample(sorted(pos), 5):
            if u != v:
                G.add_edge(u, v, weight=math.dist(pos[u], pos[v]) * rnd.uniform(1.0, 1.5))
    before = sorted(G.edges(data="weight"))
    H = nx.DiGraph()
    pos["s"], pos["t"] = (0.0, 0.0, 0.0), (100.0, 100.0, 0.0)
    for v in rnd.sample(range(40), 4):
        H.add_edge("s", v, weight=math.dist(pos["s"], pos[v]))
    for u in rnd.sample(range(40), 4):
        H.add_edge(u, "t", weight=math.dist(pos[u], pos["t"]))
    u, v = next(iter(G.edges))
    H.add_edge(u, v, weight=math.dist(pos[u], pos[v]))  # overrides G's (longer) weight
    U = nx.compose(G, H)
    try:
        ref = nx.dijkstra_path_length(U, "s", "t")
    except nx.NetworkXNoPath:
        with pytest.raises(nx.NetworkXNoPath):
            shortest_route(G, "s", "t", overlay=H)
        return
    def h(a, b):  # admissible: every weight >= the distance
        return math.dist(pos[a], pos[b])

    for heuristic in (None, h):
        L, path = shortest_route_length(G, "s", "t", heuristic=heuristic, overlay=H)
        assert L == pytest.approx(ref, rel=1e-12)
        assert route_length(G, path, overlay=H) == pytest.approx(L)
    assert sorted(G.edges(data="weight")) == before and "s" not in G and "t" not in G


def test_dot_uses_the_pictures_colours_and_integer_weights():
    """Issue 18: a DOT rendering and the PNG of the same graph agree in colour, and dot gets
    integer weights (it refuses fractions)."""
    import re

    from matplotlib.colors import to_hex

    from graphs.export import to_dot
    from planner.plot.figures import COLOURS

    G = nx.DiGraph()
    G.add_edge(1, 2, kind="transfer", weight=225.4)
    G.add_edge(2, 3, kind="crossing", weight=7.0)
    dot = to_dot(G)
    for kind in ("transfer", "crossing"):
        assert f'color="{to_hex(COLOURS[kind])}"' in dot
    weights = re.findall(r'\bweight="([^"]+)"', dot)
    assert weights == ["225", "7"]
    assert 'weight_exact="225.4"' in dot


def _eager_alternative_paths(search, length, k, pivots, budget):
    """The branching of ``alternative_paths`` as it was before the lazy requests (a frozen
    reference copy): every pivot of every route taken is searched at once."""
    import heapq

    first = search(frozenset(), frozenset())
    tie = itertools.count()
    heap = [(length(first), next(tie), first, frozenset(), frozenset())]
    out, seen, tried = [], set(), set()
    while heap and len(out) < k:
        _, _, path, h_edges, h_nodes = heapq.heappop(heap)
        tag = tuple(pivots(path))
        if tag in seen:
            continue
        seen.add(tag)
        out.append(path)
        if len(out) == k:
            break
        for item in pivots(path):
            if budget <= 0:
                break
            n2 = h_nodes | {item}
            if (h_edges, n2) in tried:
                continue
            tried.add((h_edges, n2))
            budget -= 1
            try:
                p = search(h_edges, n2)
            except nx.NetworkXNoPath:
                continue
            heapq.heappush(heap, (length(p), next(tie), p, h_edges, n2))
    return out


@pytest.mark.parametrize("seed", range(6))
def test_lazy_alternatives_equal_the_eager_branching_with_fewer_searches(seed):
    """``alternative_paths`` (branches searched only when their lower bound reaches the top)
    returns the routes of the eager branching, in the same order (random real weights: no
    ties), with at most as many searches; nodes are the pivots, as in the router."""
    rng = np.random.default_rng(seed)
    # A grid: long routes with many near alternatives (a random sparse graph often has one hop).
    G = nx.convert_node_labels_to_integers(nx.grid_2d_graph(7, 7)).to_directed()
    for u, v in G.edges:
        G.edges[u, v]["weight"] = float(rng.uniform(1.0, 10.0))
    calls = []

    def search(h_edges, h_nodes):
        calls.append(1)
        w = gs.hide_edges("weight", h_edges, nodes=h_nodes)
        return nx.dijkstra_path(G, 0, 48, weight=w)

    def pivots(p):
        return p[1:-1]

    saved = []
    for k in (2, 3, 5, 8):
        calls.clear()
        ref = _eager_alternative_paths(search, lambda p: gs.route_length(G, p), k, pivots, 10 * k + 10)
        n_eager = len(calls)
        calls.clear()
        got = gs.alternative_paths(search, lambda p: gs.route_length(G, p), k, pivots=pivots)
        assert got == ref
        assert len(calls) <= n_eager
        saved.append(n_eager - len(calls))
    assert sum(saved) > 0  # the bounds do skip searches


@pytest.mark.parametrize("seed", range(6))
def test_detour_paths_are_the_shortest_avoiding_each_group(seed):
    """``detour_paths``: per group, the shortest path with the group's nodes hidden — against
    networkx's Dijkstra on the graph with those nodes removed (an independent search), in the
    group order, a key seen before dropped, a group that disconnects giving nothing."""
    rng = np.random.default_rng(seed)
    G = nx.convert_node_labels_to_integers(nx.grid_2d_graph(6, 6)).to_directed()
    for u, v in G.edges:
        G.edges[u, v]["weight"] = float(rng.uniform(1.0, 10.0))
    s, t = 0, 35

    def search(h_edges, h_nodes):
        return gs.shortest_route(G, s, t, gs.hide_edges("weight", h_edges, nodes=h_nodes))

    first = search(frozenset(), frozenset())
    # Groups: 2x2 blocks of the grid around the route's inner nodes, and one cut (the start's
    # neighbours) that leaves no path.
    groups = [[v, v + 1, v + 6, v + 7] for v in first[1:-1] if v % 6 < 5 and v < 30]
    groups.append(list(G.successors(s)))
    got = gs.detour_paths(search, first, groups, key=tuple)
    want, taken = [], {tuple(first)}
    for g in groups:  # random real weights: every shortest path is unique
        H = G.copy()
        H.remove_nodes_from(set(g) - {s, t})
        if not nx.has_path(H, s, t):
            continue
        ref = nx.dijkstra_path(H, s, t)
        if tuple(ref) not in taken:
            taken.add(tuple(ref))
            want.append(ref)
    assert got == want
    assert len(got) >= 2 and len(want) < len(groups)  # some branch found, some dropped
