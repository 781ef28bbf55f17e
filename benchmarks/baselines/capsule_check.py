"""The capsule collision check that the real-mesh check replaced (benchmark baseline only).

A copy of ``planner/robot/collision.py`` as of commit 357bc88 (before the mesh work of branch
issue-14), trimmed to what a leg check needs: the UR5 arm as ten hand-fitted capsules plus the
cell's tool shapes, against the obstacles; no self-collision; the continuous check with the
proven Lipschitz bound, reporting the smallest *sampled* exact distance (not tightened). It is
what ``route_full_ms_example`` measured before the mesh check (``benchmarks/verify.py`` times it
end to end through the same ``plan_verified_route`` by swapping the check in for the run).

Never imported by ``planner/`` or by a test's assertion: it is known to be unsafe (the capsules
leave up to 24 mm of the real shell outside, issue 14).
"""
from __future__ import annotations

import contextlib
import dataclasses
import math

import fcl
import numpy as np

from planner.model import geometry as geo
from planner.robot import kinematics as kin
from planner.robot.collision import LegCollision, shape_geometry

#: UR5 arm capsules (link, radius mm, end a mm, end b mm), ends in the link frame (357bc88).
UR5_LINK_CAPSULES = (
    ("shoulder_link", 60.0, (0.0, 0.0, -10.0), (0.0, 0.0, 10.0)),
    ("shoulder_link", 60.0, (0.0, 0.0, 0.0), (0.0, 12.0, 0.0)),
    ("upper_arm_link", 56.0, (0.0, 0.0, 0.0), (0.0, 0.0, 425.0)),
    ("upper_arm_link", 60.0, (0.0, -6.0, 0.0), (0.0, 10.0, 0.0)),
    ("upper_arm_link", 60.0, (0.0, -6.0, 425.0), (0.0, 10.0, 425.0)),
    ("forearm_link", 50.0, (0.0, 0.0, 0.0), (0.0, 0.0, 392.0)),
    ("forearm_link", 58.0, (0.0, -4.0, 0.0), (0.0, 2.0, 0.0)),
    ("wrist_1_link", 57.0, (0.0, 90.0, -8.0), (0.0, 90.0, 8.0)),
    ("wrist_2_link", 57.0, (0.0, -9.0, 91.0), (0.0, 9.0, 91.0)),
    ("wrist_3_link", 42.0, (0.0, 65.0, 0.0), (0.0, 65.0, 2.0)),
)


@dataclasses.dataclass(eq=False)
class Body:
    name: str
    frame_id: int
    R: np.ndarray
    t: np.ndarray
    obj: fcl.CollisionObject
    joint: int
    radius: float


@dataclasses.dataclass(frozen=True, eq=False)
class CapsuleScene:
    obstacles: tuple
    obstacle_names: tuple
    bodies: tuple
    reach: np.ndarray
    frame_ids: tuple

    @property
    def empty(self) -> bool:
        return not self.obstacles or not self.bodies


def _capsule_between(a, b, r: float):
    a, b = np.asarray(a, float), np.asarray(b, float)
    v = b - a
    L = float(np.linalg.norm(v))
    z = v / L if L > 1e-9 else np.array([0.0, 0.0, 1.0])
    x = np.cross(z, [1.0, 0.0, 0.0])
    if np.linalg.norm(x) < 1e-6:
        x = np.cross(z, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    R = np.column_stack([x, np.cross(z, x), z])
    return fcl.Capsule(r, max(L, 1e-6)), R, (a + b) / 2


def _pose_Rt(pose, convention):
    return geo.rotation_from_euler(pose.as_tuple()[3:], convention), np.asarray(pose.as_tuple()[:3], float)


def make_capsule_scene(cell, robot) -> CapsuleScene:
    """The capsule scene of a UR5 cell (357bc88's ``make_scene``)."""
    conv = cell.convention
    obstacles, names = [], []
    for i, sh in enumerate(cell.obstacles):
        g, _ = shape_geometry(sh)
        R, t = _pose_Rt(sh.pose, conv)
        obstacles.append(fcl.CollisionObject(g, fcl.Transform(R, t)))
        names.append(sh.name or f"obstacle {i + 1}")
    model = robot.model
    bodies = []
    for link, r, a, b in UR5_LINK_CAPSULES:
        fid = model.getFrameId(link)
        frame = model.frames[fid]
        g, R, t = _capsule_between(a, b, float(r))
        fM = frame.placement
        ends = [fM.rotation @ np.asarray(p, float) + fM.translation * 1e3 for p in (a, b)]
        rad = max(float(np.linalg.norm(e)) for e in ends) + float(r)
        bodies.append(Body(link, fid, R, t, fcl.CollisionObject(g, fcl.Transform()), frame.parentJoint, rad))
    tool_fid = robot.frame_id
    tcpR, tcpt = robot.tcp.rotation, robot.tcp.translation * 1e3
    fM = model.frames[tool_fid].placement
    for i, sh in enumerate(cell.tool):
        g, brad = shape_geometry(sh)
        R, t = _pose_Rt(sh.pose, conv)
        R2, t2 = tcpR @ R, tcpR @ t + tcpt
        centre_in_joint = fM.rotation @ t2 + fM.translation * 1e3
        bodies.append(Body(f"tool:{sh.name or sh.kind + str(i + 1)}", tool_fid, R2, t2,
                           fcl.CollisionObject(g, fcl.Transform()), model.frames[tool_fid].parentJoint,
                           float(np.linalg.norm(centre_in_joint)) + brad))
    reach = kin.reach_bounds(model, [b.joint for b in bodies], [b.radius for b in bodies])
    return CapsuleScene(tuple(obstacles), tuple(names), tuple(bodies), reach,
                        tuple(sorted({b.frame_id for b in bodies})))


_REQ = fcl.DistanceRequest()
_CREQ = fcl.CollisionRequest()


def _pair_distance(a, b) -> float:
    if fcl.collide(a, b, _CREQ, fcl.CollisionResult()):
        return 0.0
    return max(fcl.distance(a, b, _REQ, fcl.DistanceResult()), 0.0)


def _place(scene, robot, q_rad) -> None:
    placements = dict(zip(scene.frame_ids, kin.frame_transforms(robot, np.degrees(q_rad), scene.frame_ids)))
    for b in scene.bodies:
        R, t = placements[b.frame_id]
        b.obj.setRotation(R @ b.R)
        b.obj.setTranslation(R @ b.t + t)


def _distances(scene, robot, q_rad, mask=None, prev=None) -> np.ndarray:
    _place(scene, robot, q_rad)
    nb, no = len(scene.bodies), len(scene.obstacles)
    D = np.full((nb, no), np.inf) if prev is None else prev.copy()
    for i, b in enumerate(scene.bodies):
        for j, o in enumerate(scene.obstacles):
            if mask is None or mask[i, j]:
                D[i, j] = _pair_distance(b.obj, o)
    return D


def clearance(scene, robot, q_deg) -> float:
    """Smallest capsule/tool-to-obstacle distance at ``q_deg`` (deg), mm."""
    if scene.empty:
        return math.inf
    return float(_distances(scene, robot, np.radians(np.asarray(q_deg, float))).min())


def conflict(scene, robot, q_deg, margins=None) -> str | None:
    """The old start check: clearance below the obstacle margin (no self-collision)."""
    d = clearance(scene, robot, q_deg)
    return None if d >= 5.0 else f"collision: {d:.1f} mm"


def check_leg(scene, robot, q_path, margin_mm=None, options=None) -> LegCollision:
    """357bc88's continuous capsule check of a joint path (k, n) deg."""
    margin = 5.0 if margin_mm is None else float(margin_mm)
    tol = 0.5
    max_depth = 24
    Q = np.radians(np.atleast_2d(np.asarray(q_path, dtype=float)))
    k = len(Q)
    if k == 0 or scene.empty:
        return LegCollision(True, math.inf)
    reach = scene.reach
    span = max(k - 1, 1)
    best = [math.inf, 0.0]

    def note(D, where):
        m = float(D.min())
        if m < best[0]:
            best[:] = [m, where]

    D_a = _distances(scene, robot, Q[0])
    if D_a.min() < margin:
        return LegCollision(False, float(D_a.min()), 0.0)
    note(D_a, 0.0)
    guaranteed = math.inf
    for s in range(k - 1):
        carry = D_a - (reach @ np.abs(Q[s + 1] - Q[s]))[:, None]
        need = carry < margin
        if need.any():
            D_b = _distances(scene, robot, Q[s + 1], need, carry)
            exact_b = np.where(need, D_b, np.inf)
            if exact_b.min() < margin:
                return LegCollision(False, float(exact_b.min()), (s + 1) / span)
        else:
            D_b, exact_b = carry, None
        stack = [(0.0, 1.0, Q[s], Q[s + 1], D_a, D_b, 0)]
        while stack:
            t0, t1, qa, qb, Da, Db, depth = stack.pop()
            dl = (reach @ np.abs(qb - qa))[:, None]
            lower = np.where(dl <= np.abs(Da - Db), np.minimum(Da, Db), (Da + Db - dl) / 2)
            uncertain = lower < margin - tol
            if not uncertain.any():
                guaranteed = min(guaranteed, float(lower.min()))
                continue
            if depth >= max_depth:
                return LegCollision(False, float(lower.min()), (s + (t0 + t1) / 2) / span)
            qm, tm = (qa + qb) / 2, (t0 + t1) / 2
            Dm = _distances(scene, robot, qm, uncertain, np.maximum(Da, Db) - dl / 2)
            exact = np.where(uncertain, Dm, np.inf)
            if exact.min() < margin:
                return LegCollision(False, float(exact.min()), (s + tm) / span)
            note(exact, (s + tm) / span)
            stack.append((tm, t1, qm, qb, Dm, Db, depth + 1))
            stack.append((t0, tm, qa, qm, Da, Dm, depth + 1))
        D_a = D_b
        if exact_b is not None:
            note(exact_b, (s + 1) / span)
    return LegCollision(True, best[0], best[1], None, "", 0, min(guaranteed, best[0]))


@contextlib.contextmanager
def capsule_checks(ctx):
    """A ``RobotContext`` whose leg and start checks are the capsule ones, for the duration of a
    ``with`` block: ``plan_verified_route(..., ctx=that)`` then runs the old pipeline end to end.
    Swaps the module attributes that ``planner.robot.context`` and ``verified_route`` call."""
    from planner.robot import context, detour, recovery, verified_route

    cap = dataclasses.replace(ctx, scene=make_capsule_scene(ctx.cell, ctx.robot))
    saved = [(m, name, getattr(m, name)) for m in (context, verified_route, detour, recovery)
             for name in ("check_leg", "conflict") if hasattr(m, name)]
    try:
        for m, name, _ in saved:
            setattr(m, name, check_leg if name == "check_leg" else conflict)
        yield cap
    finally:
        for m, name, value in saved:
            setattr(m, name, value)
