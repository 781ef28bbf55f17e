"""Hypothesis strategies for random cells, built straight from the spec (mm, degrees).

A workspace is an oriented cuboid: origin O = (x, y, z, yaw, pitch, roll) at a corner, size
(W, L, H) along its local x, y, z (spec "WorkSpace Properties"). Entry and exit points are given
in O's frame and lie on the surface (rule 10): on a face, an edge or a corner. A link i -> j is
an exit point of i with ``ws_num=j`` and an entry point of j with ``ws_num=i`` (rules 8, 12).

Every strategy returns a ``RandomCell``: the ``WorkspaceSet`` the planner reads, and the same
cell as plain data (``params``, ``links``) from which ``oracle_data()`` builds the inputs of the
independent oracle (tests/oracle.py) without going through planner.model.geometry.

Shapes the strategies deliberately produce:

* thin boxes (0.5 mm, 1 mm) next to big ones;
* pairs with exactly touching faces (same frame, shifted by one dimension);
* intersecting pairs (the second box's corner strictly inside the first);
* points on faces, on edges (two coordinates at a bound) and on corners (all three);
* angles that are multiples of 90 degrees, 45 degrees and arbitrary.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from hypothesis import strategies as st

from oracle import Box
from planner.model.workspace import LinkPoint, Workspace, WorkspaceSet

__all__ = ["RandomCell", "cells", "workspace_sets", "surface_points", "angles", "sizes",
           "CONVENTIONS"]

CONVENTIONS = ("zyx", "xyz")

angles = st.sampled_from([0.0, 90.0, -90.0, 180.0, 45.0, -135.0]) | st.floats(-180, 180)
#: box edge lengths, mm; thin ones on purpose
sizes = st.sampled_from([0.5, 1.0, 2.0, 100.0]) | st.floats(0.5, 200.0)
coordinate = st.floats(-500.0, 500.0)
tolerance = st.sampled_from([1.0, 5.0]) | st.floats(0.5, 10.0)


@dataclass(frozen=True)
class RandomCell:
    """A random valid cell.

    wset : the WorkspaceSet (numbers in ``numbers``, convention ``convention``)
    params : per workspace, (origin6, dims3, tolerance), in set order
    links : (src_number, dst_number, exit_local3, entry_local3)
    kinds : how each workspace was placed: "free", "touching" or "intersecting"
    """

    wset: WorkspaceSet
    params: tuple
    links: tuple
    kinds: tuple
    convention: str

    @property
    def numbers(self) -> tuple[int, ...]:
        return self.wset.numbers

    def oracle_data(self):
        """(boxes, olinks) for ``oracle.oracle_straight_legal`` — built with the oracle's own
        rotation, independently of planner.model.geometry."""
        boxes = [Box(o, d, self.convention) for o, d, _ in self.params]
        pos = {n: i for i, n in enumerate(self.numbers)}
        olinks = []
        for s, d, ex, en in self.links:
            bs, bd = boxes[pos[s]], boxes[pos[d]]
            olinks.append((bs, bs.world(ex), self.params[pos[s]][2],
                           bd, bd.world(en), self.params[pos[d]][2]))
        return boxes, olinks


@st.composite
def surface_points(draw, dims):
    """A local point (x, y, z) on the surface of [0, W] x [0, L] x [0, H]: on a face, an edge or
    a corner (1, 2 or 3 coordinates at a bound)."""
    d = [float(v) for v in dims]
    fixed = draw(st.sampled_from([1, 1, 1, 2, 3]))
    axes = draw(st.permutations([0, 1, 2]))[:fixed]
    u = []
    for k in range(3):
        if k in axes:
            u.append(draw(st.sampled_from([0.0, d[k]])))
        else:
            u.append(draw(st.floats(0.0, d[k])))
    return tuple(u)


@st.composite
def _box_near(draw, params, kinds_wanted, convention):
    """A new (origin, dims): free, touching an earlier box's face, or intersecting one."""
    kind = draw(st.sampled_from(kinds_wanted)) if params else "free"
    dims = tuple(draw(sizes) for _ in range(3))
    if kind == "free":
        o = tuple(draw(coordinate) for _ in range(3)) + tuple(draw(angles) for _ in range(3))
        return o, dims, kind
    o0, d0, _ = params[draw(st.integers(0, len(params) - 1))]
    b = Box(o0, d0, convention)
    if kind == "touching":
        # The same frame, shifted by exactly one dimension along one local axis (+ or -).
        axis = draw(st.integers(0, 2))
        shift = np.zeros(3)
        if draw(st.booleans()):
            shift[axis] = d0[axis]
        else:
            shift[axis] = -dims[axis]
        return tuple(float(v) for v in b.world(shift)) + tuple(o0[3:]), dims, kind
    # Intersecting: the new box's corner strictly inside the old one (any orientation).
    frac = [draw(st.floats(0.1, 0.9)) for _ in range(3)]
    corner = b.world(np.array(frac) * np.array(d0))
    return (tuple(float(v) for v in corner) + tuple(draw(angles) for _ in range(3)), dims, kind)


@st.composite
def cells(draw, min_size: int = 1, max_size: int = 5, links: bool = True,
          kinds=("free", "touching", "intersecting"), any_numbers: bool = True,
          conventions=CONVENTIONS):
    """A random *valid* cell (a ``RandomCell``): boxes, and matched exit/entry pairs."""
    convention = draw(st.sampled_from(conventions))
    m = draw(st.integers(min_size, max_size))
    params, placed = [], []
    for _ in range(m):
        o, d, kind = draw(_box_near(params, list(kinds), convention))
        params.append((o, d, draw(tolerance)))
        placed.append(kind)
    if any_numbers and draw(st.booleans()):
        numbers = draw(st.lists(st.integers(1, 16), min_size=m, max_size=m, unique=True))
    else:
        numbers = list(range(1, m + 1))
    pairs = [(i, j) for i in range(m) for j in range(m) if i != j]
    chosen = draw(st.lists(st.sampled_from(pairs), unique=True, max_size=2 * m)) \
        if links and pairs else []
    exits = [[] for _ in range(m)]
    entries = [[] for _ in range(m)]
    out_links = []
    for i, j in chosen:
        ex = draw(surface_points(params[i][1]))
        en = draw(surface_points(params[j][1]))
        exits[i].append(LinkPoint("exit", numbers[j], ex))
        entries[j].append(LinkPoint("entry", numbers[i], en))
        out_links.append((numbers[i], numbers[j], ex, en))
    ws = []
    for k in range(m):
        o, d, tol = params[k]
        name = draw(st.sampled_from(["", "ws", "Greifer Ü", "工位 🤖", 'a<b>&"c"']))
        ws.append(Workspace(numbers[k], tuple(float(v) for v in o), tuple(float(v) for v in d),
                            float(tol), tuple(entries[k]), tuple(exits[k]), name))
    order = sorted(range(m), key=lambda k: numbers[k]) if draw(st.booleans()) else range(m)
    ws = tuple(ws[k] for k in order)
    params = tuple(params[k] for k in order)
    return RandomCell(WorkspaceSet(ws, convention), params, tuple(out_links),
                      tuple(placed[k] for k in order), convention)


def workspace_sets(**kw):
    """Random valid ``WorkspaceSet`` objects (see ``cells``)."""
    return cells(**kw).map(lambda c: c.wset)
