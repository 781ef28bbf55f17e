"""The exhaustive reference of issue 17: the shortest route over EVERY simple workspace
sequence, solved sequence by sequence (shared by test_exhaustive_oriented.py, without links,
and test_exhaustive_links.py, with them).

A route is a polyline start -> ... -> goal that visits a sequence of workspaces; each step
from one workspace to the next is either

* an intersection: one free corner in the two boxes' intersection, both shrunk by the
  router's inset (``min(inset, thinnest side / 2)``: the router's feasible region), or
* an active link a -> b (rule 13.2): the fixed exit point of a, then the fixed entry point of
  b, each clamped into its box shrunk by the inset (each local coordinate into
  [inset, d - inset], as the router nudges them). Rule 11: a start "at" the exit (closer than
  a's tolerance radius R, inside a) may transfer from where it is — the step's first corner
  is the start itself — and a goal "at" the entry (closer than b's R, inside b) may be the
  transfer's end. Both ways are tried (the nudged corner too).

Between two steps the polyline is straight inside one (convex) box, so every such polyline
is legal; conversely a shortest route never meets a box twice (the stretch between two
visits could be replaced by a straight move inside that box), so the simple sequences hold
the optimum. Each sequence and choice of steps is solved by the corner SOCP on its own
(``crossing.shortest_polyline``, checked against SLSQP in test_crossing.py), with no
search, no representative points and no repair.
"""
from __future__ import annotations

import itertools

import networkx as nx
import numpy as np

from planner.routing.crossing import box_halfspaces, shortest_polyline


def shrunk_halfspaces(wset, inset: float) -> dict:
    """{number: (A (6, 3), b (6,))}: every box shrunk by the inset (at most half its thinnest
    side), ``A x <= b``."""
    out = {}
    for w in wset.numbers:
        i = wset.position_of(w)
        out[w] = box_halfspaces(wset.origins[i], wset.rotations[i], wset.dims[i],
                                min(inset, float(wset.dims[i].min()) / 2))
    return out


def nudged(wset, number: int, world, inset: float) -> np.ndarray:
    """A point of box ``number`` with each local coordinate clamped into [inset, d - inset]
    (at most d / 2), world mm."""
    d = wset.dims[wset.position_of(number)]
    lo = np.minimum(inset, d / 2.0)
    return wset.to_world(number, np.clip(wset.to_local(number, world), lo, d - lo))


def workspace_digraph(wset) -> nx.DiGraph:
    """Workspaces joined both ways by an intersection, one way by a link (exit -> entry)."""
    W = nx.DiGraph()
    W.add_nodes_from(wset.numbers)
    for a, b in wset.intersecting_pairs:
        W.add_edge(a, b)
        W.add_edge(b, a)
    for link in wset.links:
        W.add_edge(link.src, link.dst)
    return W


def best_of_every_sequence(wset, s, g, inset: float) -> tuple[float, int, tuple]:
    """(shortest length mm over every simple workspace sequence and choice of steps, how many
    were solved, the best (sequence, steps)); steps: "x" intersection, "l" link, "l<" link
    from the start, "l>" link to the goal, "l<>" the start's transfer to the goal."""
    hs = shrunk_halfspaces(wset, inset)
    inter = {frozenset(p) for p in wset.intersecting_pairs}
    links = {(k.src, k.dst): k for k in wset.links}
    R = {w: float(wset.tolerances[wset.position_of(w)]) for w in wset.numbers}
    W = workspace_digraph(wset)
    s, g = np.asarray(s, float)[:3], np.asarray(g, float)[:3]
    in_s, in_g = set(wset.containing(s)), set(wset.containing(g))
    best, solved, arg = np.inf, 0, None
    for a in sorted(in_s):
        for b in sorted(in_g):
            if a == b:
                length = float(np.linalg.norm(g - s))
                if length < best:
                    best, arg = length, ((a,), ())
                continue
            for seq in nx.all_simple_paths(W, a, b):
                # Exact pruning: a later box holding the start (an earlier one holding the
                # goal) makes the sequence from (to) that box, which is also enumerated, at
                # least as short (triangle inequality inside that box).
                if in_s & set(seq[1:]) or in_g & set(seq[:-1]):
                    continue
                for steps in itertools.product(*(_steps(seq, j, s, g, inter, links, R)
                                                 for j in range(len(seq) - 1))):
                    length = _solve(seq, steps, s, g, hs, links, wset, inset)
                    if length is None:
                        continue
                    solved += 1
                    if length < best:
                        best, arg = length, (tuple(seq), steps)
    return best, solved, arg


def _steps(seq, j, s, g, inter, links, R) -> list:
    """The ways of stepping from seq[j] to seq[j + 1]."""
    a, b = seq[j], seq[j + 1]
    out = ["x"] if frozenset((a, b)) in inter else []
    k = links.get((a, b))
    if k is not None:
        out.append("l")
        # Rule 11 (the router's ``_attach``): closer than R to the raw point, inside its box
        # (seq[0] holds the start, seq[-1] the goal).
        at_s = j == 0 and bool(np.linalg.norm(k.exit_world - s) < R[a])
        at_g = j == len(seq) - 2 and bool(np.linalg.norm(k.entry_world - g) < R[b])
        out += ["l<"] * at_s + ["l>"] * at_g + ["l<>"] * (at_s and at_g)
    return out


def _solve(seq, steps, s, g, hs, links, wset, inset) -> float | None:
    """The shortest polyline of one sequence and choice of steps (None: infeasible)."""
    P, free, H = [s], [False], [None]
    for j, step in enumerate(steps):
        a, b = seq[j], seq[j + 1]
        if step == "x":
            P.append((s + g) / 2)
            free.append(True)
            H.append((np.vstack([hs[a][0], hs[b][0]]), np.r_[hs[a][1], hs[b][1]]))
            continue
        k = links[(a, b)]
        if "<" not in step:
            P.append(nudged(wset, a, k.exit_world, inset))
            free.append(False)
            H.append(None)
        if ">" not in step:
            P.append(nudged(wset, b, k.entry_world, inset))
            free.append(False)
            H.append(None)
    P.append(g)
    free.append(False)
    H.append(None)
    P = np.vstack(P)
    if not any(free):
        return float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum())
    # The mid-point start is usually infeasible: take the solver's optimum as is.
    r = shortest_polyline(P, np.array(free), H, start_feasible=False)
    # An empty (shrunk) intersection is infeasible: no route there.
    return float(r.length) if r.refined else None
