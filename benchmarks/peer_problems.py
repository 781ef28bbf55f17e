"""The problems of the peer benchmark (``benchmarks.peers``): paths through collections of boxes.

Both published solvers for "shortest path through a collection of boxes" take axis-aligned
boxes only (fastpathplanning's ``SafeSet(L, U)``; Drake's ``HPolyhedron.MakeBox(lb, ub)`` would
take any polytope, but we give it the same boxes). So a problem here is:

* a set of ``n`` overlapping **axis-aligned** boxes from our own generator
  (``planner.model.random_sets.random_workspace_set`` with ``axis_aligned=True``, ``link_prob=0``: no
  exit -> entry paths, so the only way between boxes is through their intersections — exactly
  the peers' problem), kept as a ``WorkspaceSet`` so that our router gets the very same boxes
  (``RouteOptions(max_workspaces=None)``: the controller's 16-workspace limit relaxed);
* a start and a goal point, each well inside one box (5 % margin), in **different boxes of one
  connected component** of the intersection graph. That graph joins two boxes only when they
  overlap by at least ``MIN_OVERLAP_MM`` on every axis, so every solver's route exists with room
  to spare (no zero-width contacts); a solver may still use thinner overlaps. The goal box is
  drawn among the boxes at least half the start box's eccentricity away (in box hops), so a
  route crosses several boxes instead of one intersection.

Layout defaults (``INTERSECT_PROB``, ``SPACING_MM``) give one big component at every size
(largest component ~60-100 % of the boxes) and routes of several to ~20 box hops at 1,000 boxes.

``path_violations`` is the legality check of any solver's polyline (ours and the peers'):
every segment must stay inside the union of the boxes — decided exactly by
``planner.rules.legality.segments_inside`` (the controller checker's own test: slab clipping, boxes
grown by ``WorkspaceSet.surface_eps``, 1e-6 of the box's largest size) — and the polyline must
start at the start and end at the goal within ``END_TOL_MM``. No peer library is needed here.
"""
from __future__ import annotations

from dataclasses import dataclass

import networkx as nx
import numpy as np

from planner.model.random_sets import random_point_inside, random_workspace_set
from planner.rules.legality import segments_inside
from planner.model.workspace import WorkspaceSet

__all__ = ["PeerProblem", "make_problem", "problems", "overlap_graph", "path_violations",
           "polyline_length", "MIN_OVERLAP_MM", "END_TOL_MM", "INTERSECT_PROB", "SPACING_MM"]

#: Two boxes are "connected" for problem generation when they overlap this much on every axis.
MIN_OVERLAP_MM = 1.0
#: How far (mm) a polyline's ends may be from the start / goal (the program's 0.001 mm
#: resolution: our router writes the goal with 3 decimals).
END_TOL_MM = 1e-3
#: Generator layout: the fraction of boxes placed overlapping an earlier one, and the typical
#: distance between box centres (boxes are 60-250 mm on a side).
INTERSECT_PROB = 0.2
SPACING_MM = 150.0


@dataclass(frozen=True)
class PeerProblem:
    """One benchmark problem. ``lo``/``hi`` (n, 3) are the boxes' corners (mm, world frame),
    box ``i`` being workspace number ``i + 1`` of ``wset``; ``start``/``goal`` (3,) mm;
    ``start_box``/``goal_box`` are 0-based box indices; ``component`` is the size of their
    connected component and ``hops`` the box hops between the two boxes in the overlap graph."""

    n: int
    seed: int
    wset: WorkspaceSet
    lo: np.ndarray
    hi: np.ndarray
    start: np.ndarray
    goal: np.ndarray
    start_box: int
    goal_box: int
    component: int
    hops: int

    def pose(self, p) -> np.ndarray:
        """A 6-number pose (x, y, z, yaw, pitch, roll) at point p, orientation 0."""
        return np.r_[np.asarray(p, dtype=float), 0.0, 0.0, 0.0]


def overlap_graph(lo: np.ndarray, hi: np.ndarray, min_overlap: float = MIN_OVERLAP_MM) -> nx.Graph:
    """Boxes 0..n-1, an edge where two boxes overlap by >= ``min_overlap`` mm on every axis.

    Sweep on x (sorted lower corners), exact test on the candidates: O(n log n + pairs)."""
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    n = len(lo)
    G = nx.Graph()
    G.add_nodes_from(range(n))
    order = np.argsort(lo[:, 0], kind="stable")
    lo_s, hi_s = lo[order], hi[order]
    for a in range(n):
        # Candidates b > a in sorted order whose lower x is below a's upper x - min_overlap.
        last = int(np.searchsorted(lo_s[:, 0], hi_s[a, 0] - min_overlap, side="right"))
        if last <= a + 1:
            continue
        b = np.arange(a + 1, last)
        ov = np.minimum(hi_s[a], hi_s[b]) - np.maximum(lo_s[a], lo_s[b])
        ok = np.all(ov >= min_overlap, axis=1)
        G.add_edges_from((int(order[a]), int(order[j])) for j in b[ok])
    return G


def make_problem(n: int, seed: int, *, intersect_prob: float = INTERSECT_PROB,
                 spacing_mm: float = SPACING_MM) -> PeerProblem:
    """The problem of ``n`` boxes for ``seed`` (deterministic). Raises ValueError when the set
    has no component of two boxes or more (does not happen with the defaults for n >= 2)."""
    if n < 2:
        raise ValueError(f"n must be >= 2 (start and goal in different boxes), got {n}")
    rng = np.random.default_rng([n, seed])
    wset = random_workspace_set(rng, n, axis_aligned=True, link_prob=0.0,
                                intersect_prob=intersect_prob, spacing_mm=spacing_mm)
    lo = wset.origins.copy()
    hi = lo + wset.dims
    G = overlap_graph(lo, hi)
    comp = max(nx.connected_components(G), key=lambda c: (len(c), -min(c)))
    if len(comp) < 2:
        raise ValueError(f"n={n} seed={seed}: no two boxes overlap by {MIN_OVERLAP_MM} mm")
    members = sorted(comp)
    a = int(rng.choice(members))
    dist = nx.single_source_shortest_path_length(G, a)
    ecc = max(dist.values())
    far = sorted(b for b, d in dist.items() if b != a and d >= max(1, (ecc + 1) // 2))
    b = int(rng.choice(far))
    start = random_point_inside(rng, wset, a + 1)
    goal = random_point_inside(rng, wset, b + 1)
    return PeerProblem(n, seed, wset, lo, hi, start, goal, a, b, len(comp), int(dist[b]))


def problems(sizes, seeds) -> list[PeerProblem]:
    """Every (size, seed) problem, sizes outer."""
    return [make_problem(n, s) for n in sizes for s in seeds]


def polyline_length(points) -> float:
    P = np.asarray(points, dtype=float).reshape(-1, 3)
    return float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum()) if len(P) > 1 else 0.0


def path_violations(problem: PeerProblem, points) -> list[str]:
    """Why the polyline ``points`` (k, 3) is not a legal path of ``problem``; [] when legal.

    Legal: finite, at least two corners, first corner at the start and last at the goal
    (within ``END_TOL_MM``), and every segment inside the union of the boxes (exact test,
    ``planner.rules.legality.segments_inside``)."""
    P = np.asarray(points, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3 or len(P) < 2:
        return [f"not a polyline of 3-d points (shape {P.shape})"]
    if not np.all(np.isfinite(P)):
        return ["non-finite coordinates"]
    out = []
    d0 = float(np.linalg.norm(P[0] - problem.start))
    d1 = float(np.linalg.norm(P[-1] - problem.goal))
    if d0 > END_TOL_MM:
        out.append(f"starts {d0:.3g} mm from the start")
    if d1 > END_TOL_MM:
        out.append(f"ends {d1:.3g} mm from the goal")
    # Zero-length segments are trivially inside when their point is; test all the same.
    inside = segments_inside(problem.wset, P[:-1], P[1:])
    for k in np.flatnonzero(~inside):
        out.append(f"segment {int(k)} {P[k].round(4).tolist()} -> {P[k + 1].round(4).tolist()} "
                   "leaves the union of the boxes")
    return out
