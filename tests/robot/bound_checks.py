"""Checks of the collision module's two proven bounds, shared by the tests of the numpy path,
the compiled loops and prismatic joints: the per-piece motion bound against the real meshes'
vertex displacements, and the projection bound against FCL's exact distance."""
from __future__ import annotations

import numpy as np

from planner.robot import collision as col
from planner.robot import kinematics as kin
from planner.robot import meshes


def worst_displacement_ratio(scene, robot, pieces) -> float:
    """Assert that ``_Path.delta`` of each obstacle pair encloses the largest displacement of any
    vertex of the moving link's real mesh between two configurations on each piece ``(qa, qb)``
    (public units, 25 samples); return the largest displacement / bound (how tight it is)."""
    lm = meshes.link_meshes(robot)
    obst = [k for k in range(len(scene.pa)) if not scene.is_self[k]]
    worst = 0.0
    for qa, qb in pieces:
        path = col._Path(scene, robot, kin.to_model(robot, np.stack([qa, qb])), np.array([0.0, 1.0]))
        delta = path.delta(np.array([0]), np.array([1]))[0]
        S = np.linspace(qa, qb, 25)
        R, t = kin.joint_transforms_many(robot, S)
        for k in obst:
            part = scene.parts[scene.pa[k]]
            V = next(m for m in lm if m.name == part.name).vertices
            P = np.einsum("sij,nj->sni", R[:, part.joint], V) + t[:, part.joint][:, None]
            moved = max(np.linalg.norm(P - P[0], axis=-1).max(), np.linalg.norm(P - P[-1], axis=-1).max())
            assert moved <= delta[k] + 1e-6, (part.name, moved, delta[k])
            worst = max(worst, moved / delta[k])
    return worst


def assert_projection_bound_below_exact(scene, robot, Q_model) -> None:
    """At the configurations ``Q_model`` (k, n) (Pinocchio's units), the projection bound
    ``_separation`` of every pair is at most FCL's exact distance, and within 1 mm of it for
    at least three (not vacuous)."""
    path = col._Path(scene, robot, Q_model, np.linspace(0, 1, len(Q_model)))
    I, K = np.nonzero(np.ones(path.D.shape, bool))
    gap = col._separation(scene, path.R, path.t, path.c, I, K)
    path.evaluate(np.ones(path.D.shape, bool), np.full(len(scene.pa), np.inf))
    exact = path.D[I, K]
    assert path.X.all()
    assert (gap <= exact + 1e-6).all(), np.max(gap - exact)
    assert (np.abs(gap - exact) < 1.0).sum() >= 3
