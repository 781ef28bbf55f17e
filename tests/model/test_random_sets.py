"""random_sets: the vectorised generator draws the very sets (and leaves the generator in the
very state) that the original per-link loop drew, which is kept here as the reference."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from planner.model import geometry as geo
from planner.model.random_sets import random_point_on_surface, random_workspace_set
from planner.model.workspace import LinkPoint, Workspace, WorkspaceSet


def _reference_random_workspace_set(rng, n, *, rotated=True, link_prob=0.35, intersect_prob=0.2,
                                    axis_aligned=False, neighbours=6, size_mm=(60.0, 250.0),
                                    spacing_mm=450.0, tolerance_mm=5.0,
                                    convention=geo.DEFAULT_CONVENTION):
    """The generator as it was before it was vectorised (session 3), verbatim."""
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
            u = (rng.uniform(0.25, 0.75, 3)) * dims[j]
            cj0 = centres[j] - R[j] @ (dims[j] / 2)
            centres[i] = cj0 + R[j] @ u
    origins = (centres - np.einsum("kij,kj->ki", R, dims / 2)).round(3)
    centres = origins + np.einsum("kij,kj->ki", R, dims / 2)
    exits = [[] for _ in range(n)]
    entries = [[] for _ in range(n)]
    if n > 1:
        kq = min(neighbours + 1, n)
        _, nbr = cKDTree(centres).query(centres, k=kq)
        nbr = np.asarray(nbr).reshape(n, kq)
        for i in range(n):
            for j in nbr[i, 1:]:
                j = int(j)
                if j == i or rng.random() >= link_prob:
                    continue
                if any(p.ws_num == j + 1 for p in exits[i]):
                    continue
                exits[i].append(LinkPoint("exit", j + 1, random_point_on_surface(rng, dims[i])))
                entries[j].append(LinkPoint("entry", i + 1, random_point_on_surface(rng, dims[j])))
    ws = tuple(
        Workspace(number=i + 1, origin=tuple(float(x) for x in (*origins[i], *ypr[i])),
                  dimensions=tuple(float(x) for x in dims[i]), tolerance=float(tolerance_mm),
                  entry_points=tuple(entries[i]), exit_points=tuple(exits[i]), name=f"ws{i + 1}")
        for i in range(n))
    return WorkspaceSet(ws, convention=convention, source=f"random(n={n})")


@pytest.mark.parametrize("seed,n,kw", [
    (0, 1, {}), (1, 2, {}), (2, 16, {}), (3, 64, {"rotated": False}),
    (4, 200, {"axis_aligned": True, "link_prob": 0.0}), (5, 300, {"link_prob": 1.0, "neighbours": 3}),
    (6, 40, {"size_mm": (2.0, 250.0), "intersect_prob": 0.6, "neighbours": 50}),
    (7, 500, {"convention": "xyz"}),
])
def test_random_sets_same_sets_and_generator_state_as_the_reference_loop(seed, n, kw):
    new_rng, ref_rng = np.random.default_rng(seed), np.random.default_rng(seed)
    new = random_workspace_set(new_rng, n, **kw)
    ref = _reference_random_workspace_set(ref_rng, n, **kw)
    assert new == ref
    for a, b in zip(new, ref):  # equality of floats, and the types an XML writer sees
        assert all(type(x) is float for x in a.origin + a.dimensions)
        assert [p.local for p in a.points] == [p.local for p in b.points]
    assert new_rng.random() == ref_rng.random()  # the caller's next draw is unchanged
    assert new_rng.integers(0, 7, 5).tolist() == ref_rng.integers(0, 7, 5).tolist()


def test_random_sets_points_lie_on_a_face():
    """Rule 10: every entry/exit point has one local coordinate 0 or the dimension."""
    wset = random_workspace_set(np.random.default_rng(9), 120, link_prob=0.8)
    assert wset.links
    for w in wset:
        for p in w.points:
            u, d = np.array(p.local), np.array(w.dimensions)
            assert np.all((u >= 0) & (u <= d))
            assert np.any((u == 0) | (u == d))
