"""Seeded random workspace sets, for tests and benchmarks (any size: 16 is a validation rule).

Every set is valid by construction: positive dimensions, entry/exit points exactly on a face
(given in the box's own frame, one coordinate 0 or the dimension), exactly one exit and the
matching entry per linked ordered pair (rule 12), tolerance radius 5 mm by default.

Layout: boxes are scattered in a cube whose side grows with n^(1/3) (constant density, so a
1,000-box set is as sparse as a 10-box one); with probability ``intersect_prob`` a box is put
with its centre inside an earlier box, so the two intersect. Links join near neighbours: each
ordered pair among a box's ``neighbours`` nearest boxes (by centre) is linked with probability
``link_prob`` — the graph stays sparse at any n, and links are short, as in a real cell.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from planner.model import geometry as geo
from planner.model.workspace import LinkPoint, Workspace, WorkspaceSet

__all__ = ["random_workspace_set", "random_point_on_surface", "random_point_inside"]


def random_point_on_surface(rng: np.random.Generator, d) -> tuple[float, float, float]:
    """A point on the surface of the box [0, d] (local frame, mm); faces by area."""
    d = np.asarray(d, dtype=float)
    areas = np.array([d[1] * d[2], d[0] * d[2], d[0] * d[1]])
    axis = int(rng.choice(3, p=np.repeat(areas, 1) / areas.sum()))
    u = rng.uniform(0.0, 1.0, 3) * d
    u[axis] = d[axis] if rng.random() < 0.5 else 0.0
    # Round to 0.001 mm as an XML file would hold it; a face coordinate stays exact.
    return tuple(float(x) for x in np.round(u, 3))


def random_point_inside(rng: np.random.Generator, wset: WorkspaceSet, number: int,
                        margin: float = 0.05) -> np.ndarray:
    """A world point well inside workspace ``number`` (``margin`` = fraction of each size)."""
    i = wset.position_of(number)
    u = rng.uniform(margin, 1.0 - margin, 3) * wset.dims[i]
    return wset.to_world(number, u)


def random_workspace_set(rng: np.random.Generator, n: int, *, rotated: bool = True,
                         link_prob: float = 0.35, intersect_prob: float = 0.2,
                         axis_aligned: bool = False, neighbours: int = 6,
                         size_mm: tuple[float, float] = (60.0, 250.0),
                         spacing_mm: float = 450.0, tolerance_mm: float = 5.0,
                         convention: str = geo.DEFAULT_CONVENTION) -> WorkspaceSet:
    """A random, valid workspace set of ``n`` boxes numbered 1..n.

    Parameters
    ----------
    rng : np.random.Generator (seeded by the caller: ``np.random.default_rng(seed)``)
    n : number of workspaces, >= 1
    rotated : full random orientations (yaw, pitch, roll); False: yaw only
    link_prob : probability that an ordered pair of near neighbours gets an exit -> entry path
    intersect_prob : probability that a box is placed overlapping an earlier one
    axis_aligned : all angles 0 (overrides ``rotated``)
    neighbours : how many nearest boxes are link candidates
    size_mm : range of box dimensions, mm
    spacing_mm : typical distance between box centres, mm
    tolerance_mm : tolerance radius R of every box, mm
    """
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    side = spacing_mm * n ** (1.0 / 3.0)
    dims = rng.uniform(size_mm[0], size_mm[1], (n, 3)).round(3)
    if axis_aligned:
        ypr = np.zeros((n, 3))
    elif rotated:
        ypr = np.column_stack([rng.uniform(-180, 180, n), rng.uniform(-89, 89, n),
                               rng.uniform(-180, 180, n)]).round(3)
    else:
        ypr = np.column_stack([rng.uniform(-180, 180, n), np.zeros(n), np.zeros(n)]).round(3)
    R = geo.rotation_from_euler(ypr, convention).reshape(n, 3, 3)
    centres = rng.uniform(0.0, side, (n, 3))
    for i in range(1, n):
        if rng.random() < intersect_prob:
            j = int(rng.integers(0, i))
            # Centre of i inside the middle half of j: the two boxes certainly intersect.
            u = (rng.uniform(0.25, 0.75, 3)) * dims[j]
            cj0 = centres[j] - R[j] @ (dims[j] / 2)
            centres[i] = cj0 + R[j] @ u
    origins = (centres - np.einsum("kij,kj->ki", R, dims / 2)).round(3)
    centres = origins + np.einsum("kij,kj->ki", R, dims / 2)

    exits: list[list[LinkPoint]] = [[] for _ in range(n)]
    entries: list[list[LinkPoint]] = [[] for _ in range(n)]
    if n > 1:
        kq = min(neighbours + 1, n)
        _, nbr = cKDTree(centres).query(centres, k=kq)
        nbr = np.asarray(nbr).reshape(n, kq)
        links = _draw_links(rng, nbr, dims, link_prob)
        for (i, j), ex, en in zip(links[0], links[1], links[2]):
            exits[i].append(LinkPoint("exit", j + 1, ex))
            entries[j].append(LinkPoint("entry", i + 1, en))
    o_list, ypr_list, d_list = origins.tolist(), ypr.tolist(), dims.tolist()
    ws = tuple(
        Workspace(number=i + 1,
                  origin=(*o_list[i], *ypr_list[i]),
                  dimensions=tuple(d_list[i]),
                  tolerance=float(tolerance_mm),
                  entry_points=tuple(entries[i]), exit_points=tuple(exits[i]),
                  name=f"ws{i + 1}")
        for i in range(n))
    return WorkspaceSet(ws, convention=convention, source=f"random(n={n})")


#: Uniform doubles one accepted link consumes: the accept draw, then per end point the face
#: draw (``rng.choice(3, p=...)`` takes one), three coordinates and the 0-or-d draw.
_PER_LINK = 1 + 2 * 5


def _draw_links(rng: np.random.Generator, nbr: np.ndarray, dims: np.ndarray, link_prob: float):
    """The links and their points, drawn from ``rng`` exactly as the loop

        for i: for j in nbr[i, 1:]:
            if j == i or rng.random() >= link_prob: continue
            exit point of i = random_point_on_surface(rng, dims[i])
            entry point of j = random_point_on_surface(rng, dims[j])

    draws them (same numbers, same generator state afterwards: every draw there is one uniform
    double of the stream), but vectorised: the doubles are drawn in one block from a copy of
    the generator's state, the loop only walks the accept draws, and the generator is then
    advanced by exactly the number of doubles the loop would have used. Returns
    ``(pairs [(i, j)], exit points, entry points)`` as lists (local mm tuples).
    """
    n, kq = nbr.shape
    cand_i = np.repeat(np.arange(n), kq - 1)
    cand_j = nbr[:, 1:].reshape(-1).astype(np.int64)
    # An upper bound on the doubles used; drawn from a copy so ``rng`` is advanced exactly.
    fork = np.random.Generator(type(rng.bit_generator)())
    fork.bit_generator.state = rng.bit_generator.state
    block = fork.random(len(cand_i) * _PER_LINK)
    accepted = (block < link_prob).tolist()  # only the walk below knows which draws decide
    pos = 0
    seen: set[tuple[int, int]] = set()
    pairs, at = [], []
    for i, j in zip(cand_i.tolist(), cand_j.tolist()):
        if j == i:
            continue  # no draw (the loop's short-circuit)
        accept = accepted[pos]
        pos += 1
        if not accept or (i, j) in seen:
            continue
        seen.add((i, j))
        pairs.append((i, j))
        at.append(pos)
        pos += 2 * 5
    rng.random(pos)  # what the loop would have drawn
    if not pairs:
        return [], [], []
    at = np.asarray(at)
    ii = np.array([p[0] for p in pairs])
    jj = np.array([p[1] for p in pairs])
    return pairs, _surface_points(block, at, dims[ii]), _surface_points(block, at + 5, dims[jj])


def _surface_points(block: np.ndarray, at: np.ndarray, d: np.ndarray) -> list:
    """``random_point_on_surface`` for k boxes d (k, 3) from the doubles block[at[k]:at[k] + 5]
    (face draw, three coordinates, 0-or-d draw), the same arithmetic row by row."""
    areas = np.stack([d[:, 1] * d[:, 2], d[:, 0] * d[:, 2], d[:, 0] * d[:, 1]], axis=1)
    p = areas / areas.sum(axis=1, keepdims=True)
    cdf = np.cumsum(p, axis=1)
    cdf /= cdf[:, -1:]
    # Generator.choice(3, p=p): the first index whose cdf exceeds the uniform draw.
    axis = (cdf <= block[at][:, None]).sum(axis=1)
    u = block[at[:, None] + np.arange(1, 4)] * d
    top = block[at + 4] < 0.5
    rows = np.arange(len(d))
    u[rows, axis] = np.where(top, d[rows, axis], 0.0)
    return [tuple(r) for r in np.round(u, 3).tolist()]
