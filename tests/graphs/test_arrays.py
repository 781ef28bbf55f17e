"""graphs.arrays and graphs.astar: the CSR point graph is point_graph's graph, and A* over it
finds networkx's shortest lengths (the reference: nx.dijkstra on the networkx form)."""
import doctest
import math

import networkx as nx
import numpy as np
import pytest

import graphs.arrays as ga
import graphs.astar as gastar
import graphs.build as gb
import graphs.search as gs


def _random_inputs(rng, n=40, m=6, n_tr=8):
    names = [f"p{i}" for i in range(n)]
    pos = rng.uniform(0, 100, (n, 3))
    node_ws = [tuple(sorted(set(rng.choice(m, rng.integers(1, 3)).tolist()))) for _ in range(n)]
    kinds = rng.choice(["exit", "entry", "crossing"], n).tolist()
    transfers = []
    for _ in range(n_tr):
        u, v = (int(x) for x in rng.choice(n, 2, replace=False))
        transfers.append((u, v, (int(node_ws[u][0]), int(node_ws[v][0]))))
    return names, pos, node_ws, kinds, transfers


def _as_networkx(names, pos, node_ws, kinds, transfers, prune):
    return gb.point_graph(dict(zip(names, pos)), dict(zip(names, node_ws)),
                          [(names[u], names[v], {"workspaces": ws}) for u, v, ws in transfers],
                          dict(zip(names, kinds)), prune=prune)


def test_doctests():
    for mod in (ga, gs):
        result = doctest.testmod(mod, optionflags=doctest.ELLIPSIS)
        assert result.failed == 0 and result.attempted > 0


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("prune", [True, False])
def test_point_arrays_is_point_graph(seed, prune):
    rng = np.random.default_rng(seed)
    inputs = _random_inputs(rng)
    names = inputs[0]
    A = ga.point_arrays(*inputs, prune=prune)
    G = _as_networkx(*inputs, prune=prune)
    U, V = A.edges()
    got = {(names[u], names[v]) for u, v in zip(U.tolist(), V.tolist())}
    assert got == set(G.edges)
    for u, v in zip(U.tolist(), V.tolist()):
        d = G.edges[names[u], names[v]]
        assert A.has_edge(u, v)
        assert A.edge_workspaces(u, v) == d["workspaces"]
        assert A.is_transfer(u, v) == (d["kind"] == "transfer")
        assert A.edge_kind_ws(u, v) == (d["kind"], d["workspaces"])
        assert math.isclose(math.dist(A.pos[u], A.pos[v]), d["weight"], rel_tol=1e-12)
    missing = [(u, v) for u in range(A.n_nodes) for v in range(A.n_nodes)
               if not G.has_edge(names[u], names[v])]
    assert not any(A.has_edge(u, v) for u, v in missing)
    assert all(A.edge_kind_ws(u, v) is None for u, v in missing)
    # The two membership orders index the same entries.
    for j in range(A.n_memberships):
        assert A.ws_nodes[A.nw_pos[j]] == np.searchsorted(A.nw_ptr, j, side="right") - 1
        assert A.ws_keys[A.nw_slot[j]] in A.node_ws[A.ws_nodes[A.nw_pos[j]]]
    if prune:
        U2, V2 = A.unpruned().edges()
        G2 = _as_networkx(*inputs, prune=False)
        assert {(names[u], names[v]) for u, v in zip(U2.tolist(), V2.tolist())} == set(G2.edges)


def _query(rng, A):
    n = A.n_nodes
    s_nbr = np.sort(rng.choice(n, 5, replace=False)).astype(np.int64)
    g_in = np.zeros(n, dtype=bool)
    g_in[rng.choice(n, 5, replace=False)] = True
    P = np.vstack([A.pos, rng.uniform(0, 100, (2, 3))])
    return s_nbr, g_in, P


def _nx_reference(A, s_nbr, g_in, P, direct, hidden, blocked_n, gone):
    """Dijkstra on the materialised edges, minus hidden edges and memberships ``gone``."""
    G = nx.DiGraph()
    n = A.n_nodes
    U, V = A.edges()
    ws = [set(w) for w in A.node_ws]
    for i, w in gone:
        ws[i].discard(w)
    edges = [(u, v) for u, v in zip(U.tolist(), V.tolist()) if (u, v) not in hidden
             and (A.is_transfer(u, v) or ws[u] & ws[v])]
    edges += [(n, v) for v in s_nbr.tolist()] + [(u, n + 1) for u in np.flatnonzero(g_in).tolist()]
    if direct:
        edges.append((n, n + 1))
    G.add_nodes_from(range(n + 2))
    G.add_weighted_edges_from((u, v, math.dist(P[u], P[v])) for u, v in edges if not blocked_n[v])
    try:
        return nx.dijkstra_path_length(G, n, n + 1)
    except nx.NetworkXNoPath:
        return None


@pytest.mark.parametrize("seed", range(20))
def test_astar_members_finds_the_dijkstra_length(seed):
    rng = np.random.default_rng(100 + seed)
    A = ga.point_arrays(*_random_inputs(rng, n=60, m=8))
    s_nbr, g_in, P = _query(rng, A)
    n = A.n_nodes
    U, V = A.edges()
    pick = rng.random(len(U)) < 0.2
    hidden = set(zip(U[pick].tolist(), V[pick].tolist()))
    keys = sorted(u * (n + 2) + v for u, v in hidden)
    blocked_n = np.zeros(n + 2, dtype=bool)
    blocked_n[rng.choice(n, 3, replace=False)] = True
    # Some memberships hidden (a moved point), in both orders.
    nw_ok = np.ones(A.n_memberships, dtype=bool)
    wn_ok = np.ones(A.n_memberships, dtype=bool)
    gone = []
    for j in rng.choice(A.n_memberships, 6, replace=False).tolist():
        nw_ok[j] = wn_ok[A.nw_pos[j]] = False
        gone.append((int(A.ws_nodes[A.nw_pos[j]]), int(A.ws_keys[A.nw_slot[j]])))
    direct = bool(seed % 5 == 0)
    dist, parent, closed = [math.inf] * (n + 2), [-1] * (n + 2), [False] * (n + 2)
    L = {k: getattr(A, k).tolist() for k in ("nw_ptr", "nw_slot", "ws_ptr", "ws_nodes",
                                               "leave", "arrive", "t_ptr", "t_dst")}
    count = gastar.astar_members(L["nw_ptr"], L["nw_slot"], nw_ok.tolist(), L["ws_ptr"],
                                 L["ws_nodes"], wn_ok.tolist(), L["leave"], L["arrive"],
                                 L["t_ptr"], L["t_dst"], P[:, 0].tolist(), P[:, 1].tolist(),
                                 P[:, 2].tolist(), keys, blocked_n.tolist(), s_nbr.tolist(),
                                 g_in.tolist(), direct, n, dist, parent, closed)
    ref = _nx_reference(A, s_nbr, g_in, P, direct, hidden, blocked_n, gone)
    if ref is None:
        assert count == 0
        return
    path = [n + 1]
    while parent[path[-1]] != -1:
        path.append(parent[path[-1]])
    path.reverse()
    assert count == len(path) and path[0] == n
    length = sum(math.dist(P[a], P[b]) for a, b in zip(path, path[1:]))
    assert length == pytest.approx(ref, rel=1e-12, abs=1e-9)
    for a, b in zip(path[1:-2], path[2:-1]):  # every step an edge, not hidden
        assert A.has_edge(a, b) and (a, b) not in hidden and not blocked_n[b]


def test_alternative_paths_is_alternative_routes():
    rng = np.random.default_rng(5)
    G = nx.gnm_random_graph(30, 120, seed=3, directed=True)
    for u, v in G.edges:
        G.edges[u, v]["weight"] = float(rng.uniform(1, 10))
    pivots = lambda p: p[1:-1]  # noqa: E731
    a = gs.alternative_routes(G, 0, 29, 4, pivots=pivots)

    def search(h_edges, h_nodes):
        return gs.shortest_route(G, 0, 29, gs.hide_edges("weight", h_edges, nodes=h_nodes))

    b = gs.alternative_paths(search, lambda p: gs.route_length(G, p), 4, pivots=pivots)
    assert a == b and len(a) >= 2
