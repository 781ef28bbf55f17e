"""The build's preparation step (``router._prepare``): a fresh graph's first query reads tables
made at build instead of making them, with the answers of the lazy way.

* the per-graph tables ``route_graph`` prepares equal those a graph made by
  ``_build_route_graph`` alone makes on first use;
* the crossing partners' table (``_partner_table``) gives every pair of workspaces the same
  partners, common neighbours and detours as the node names (the lazy way) and as a reference
  written here from the names;
* ``_reaches`` (strongly connected components first, then a breadth-first search) is
  networkx's reachability in the workspace graph;
* a fresh graph's first route is the route of a later query on it and of a query on a graph
  whose tables are all made lazily."""
import dataclasses

import networkx as nx
import numpy as np
import pytest

from benchmarks import peer_problems as pp
from benchmarks.routes import _queries
from planner.model.random_sets import random_workspace_set
from planner.model.workspace import WorkspaceSet
from planner.routing import fastsearch, query
from planner.routing import router as routing
from planner.routing.route import NoRoute
from planner.rules import legality, legality_kernel

INSET = 0.01


def _fresh(wset):
    """The same set as a new object: nothing cached on it, and a new key of the graph cache."""
    return WorkspaceSet(wset.workspaces, wset.convention, wset.source)


def _sets():
    out = [pp.make_problem(64, 0).wset, pp.make_problem(256, 1).wset]
    for seed in (0, 1):
        rng = np.random.default_rng(seed)
        w = random_workspace_set(rng, 40)
        out.append(w)
    return out


def _tables(rg):
    A = rg.A
    return {"packed": fastsearch._packed(A), "ones": fastsearch._ones(A),
            "crossing_mask": query._crossing_mask(A), "flags": A.edge_flags(),
            "box_tables": routing._box_tables(rg), "positions": routing._positions(rg),
            "packed_boxes": routing._packed_boxes(rg), "bound_tables": routing._bound_tables(rg),
            "legality": (legality._cache(rg.wset).boxes, legality._cache(rg.wset).links),
            "components": routing._reach_components(rg)}


def _equal(a, b):
    if isinstance(a, (tuple, list)):
        assert type(a) is type(b) and len(a) == len(b)
        for x, y in zip(a, b):
            _equal(x, y)
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b)
    else:
        assert a == b


@pytest.mark.parametrize("i", range(4))
def test_prepared_tables_are_the_lazy_ones(i):
    from planner import routing as warm_up
    warm_up.warm()  # every kernel loaded: ``_prepare`` makes every table
    w = _sets()[i]
    opts = routing.RouteOptions(max_workspaces=None)
    rg = routing.route_graph(_fresh(w), opts)
    made = set(rg._lazy) | set(rg.A._cache)
    assert {"packed", "ones_m", "crossing_mask", "flags", "box_halfspaces", "positions",
            "bound_tables", "reach_components", "partner_table"} <= made
    assert "_legality_cache" in rg.wset.__dict__  # the packed boxes (containment + re-check)
    # The containment's packed boxes are the re-check's: every row it reads (all but the
    # tolerances) is what packing without tolerances gives.
    own = legality_kernel.pack_boxes(w.origins, w.rotations, w.dims, w.surface_eps)
    assert np.array_equal(routing._packed_boxes(rg)[:legality_kernel.TOL], own[:legality_kernel.TOL])
    w2 = _fresh(w)
    lazy = routing._build_route_graph(w2, legality.active_mask(w2, None), opts.inset_mm)
    assert not lazy._lazy and "packed" not in lazy.A._cache  # nothing made yet
    want, got = _tables(lazy), _tables(rg)
    for key in want:
        _equal(got[key], want[key])


def _reference(rg, a, b):
    """(partners of a, common neighbours, detours) of workspaces a, b from the node names."""
    names, nums = set(rg.A.names), rg.wset.numbers

    def node(x, y):
        name = f"x:{min(x, y)}&{max(x, y)}"
        return name if name in names else None

    partners = frozenset(i for i, c in enumerate(nums) if node(a, c))
    common = tuple(i for i, c in enumerate(nums) if c not in (a, b) and node(a, c) and node(c, b))
    detours = tuple((nums[i], node(a, nums[i]), node(nums[i], b)) for i in common
                    if node(a, nums[i]) != node(nums[i], b))
    return partners, common, detours


@pytest.mark.parametrize("i", range(4))
def test_partner_table_gives_the_pairs_of_the_node_names(i):
    """Every ordered pair with a crossing point, every intersecting pair, a = b and random
    pairs: the table's values (filled at build) are the lazy ones (``crossing_boxes`` None:
    read from the names box by box) and the reference's."""
    w = _sets()[i]
    opts = routing.RouteOptions(max_workspaces=None)
    rg = routing.route_graph(_fresh(w), opts)
    assert routing._partner_table(rg) is not None
    w2 = _fresh(w)
    lazy = dataclasses.replace(
        routing._build_route_graph(w2, legality.active_mask(w2, None), opts.inset_mm),
        crossing_boxes=None)
    assert routing._partner_table(lazy) is None
    nums = rg.wset.numbers
    crossing = [tuple(int(x) for x in n[2:].split("&")) for n in rg.A.names
                if n.startswith("x:")]
    rng = np.random.default_rng(i)
    pairs = crossing + [(b, a) for a, b in crossing] + list(rg.wset.intersecting_pairs) + \
        [(a, a) for a in nums[:20]] + \
        [tuple(int(x) for x in rng.choice(nums, 2)) for _ in range(200)]
    with_detours = 0
    for a, b in pairs:
        partners, common, detours = _reference(rg, a, b)
        for g in (rg, lazy):
            assert routing._crossing_partners(g, a) == partners
            assert routing._common_neighbours(g, a, b) == common
            assert routing._detours(g, a, b) == detours
            arr = routing._detour_arrays(g, a, b)
            assert arr.dtype == np.int64 and arr.shape == (3, len(detours))
            assert arr.flags.c_contiguous
            assert arr.tolist() == [[rg.wset.position_of(c) for c, _, _ in detours],
                                    [rg.A.index[n] for _, n, _ in detours],
                                    [rg.A.index[n] for _, _, n in detours]]
        with_detours += bool(detours)
    assert with_detours > 10


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_reaches_is_reachability_in_the_workspace_graph(seed):
    """On oriented sets with one-way links and some workspaces inactive: every (start, goal)
    pair of workspaces as networkx answers it on the workspace graph, including pairs in two
    strongly connected components (the breadth-first search's answer)."""
    rng = np.random.default_rng(seed)
    w = random_workspace_set(rng, 30, link_prob=0.5, intersect_prob=0.1)
    active = rng.random(len(w)) < 0.85
    opts = routing.RouteOptions(max_workspaces=None,
                                active=tuple(n for n, a in zip(w.numbers, active) if a))
    rg = routing.route_graph(w, opts)
    W = rg.reach.tocoo()
    G = nx.DiGraph()
    G.add_nodes_from(range(len(w)))
    G.add_edges_from(zip(W.row.tolist(), W.col.tolist()))
    comp = routing._reach_components(rg)
    nums = w.numbers
    split = 0
    for i, a in enumerate(nums):
        for j, b in enumerate(nums):
            want = nx.has_path(G, i, j)
            assert routing._reaches(rg, (a,), (b,)) == want
            split += want and comp[i] != comp[j]
    assert split  # some answers are the breadth-first search's
    many = nums[:3], nums[-3:]
    assert routing._reaches(rg, *many) == any(
        nx.has_path(G, w.position_of(a), w.position_of(b)) for a in many[0] for b in many[1])


def _same(a, b):
    assert a.moves == b.moves
    assert a.length_mm == b.length_mm
    assert a.path_nodes == b.path_nodes
    assert a.refined == b.refined and a.notes == b.notes


def _problems():
    out = []
    for n, seed in ((64, 0), (256, 1), (256, 3)):
        p = pp.make_problem(n, seed)
        out.append((p.wset, [(p.pose(p.start), p.pose(p.goal))], "keep"))
    for seed in (0, 1):
        rng = np.random.default_rng(seed)
        w = random_workspace_set(rng, 30)
        out.append((w, _queries(w, rng, 4)[0], "interpolate"))
    return out


@pytest.mark.parametrize("k", [1, 3])
@pytest.mark.parametrize("i", range(5))
def test_first_query_is_a_later_query_and_a_lazy_query(i, k, monkeypatch):
    """Per query a fresh set: its first route (tables made at build) is the route of a later
    query on the same graph and of the first query on a graph whose tables are all made on
    first use (``_prepare`` off, the crossing partners read from the node names)."""
    w, queries, orient = _problems()[i]
    opts = routing.RouteOptions(k=k, max_workspaces=None, orientation=orient)
    done = 0
    for s, g in queries:
        prepared = _fresh(w)
        try:
            first = routing.plan_route(prepared, s, g, opts)
        except NoRoute:
            continue
        _same(first, routing.plan_route(prepared, s, g, opts))
        with monkeypatch.context() as m:
            m.setattr(routing, "_prepare", lambda rg: None)
            m.setattr(routing, "_partner_table", lambda rg: None)
            lazy = _fresh(w)
            _same(first, routing.plan_route(lazy, s, g, opts))
            rg = routing.route_graph(lazy, opts)
            assert "reach_components" in rg._lazy and "partner_table" not in rg._lazy
        done += 1
    assert done
