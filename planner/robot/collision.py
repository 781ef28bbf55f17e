"""Collision checks of the arm and the tool against the cell's obstacles (python-fcl).

Units: FCL works in **millimetres** here (as the rest of the domain); only the Pinocchio adapter
converts to metres. Rotations are plain matrices.

The moving bodies are

* the arm, one or more capsules per URDF link (``RobotSpec.link_capsules`` or the UR5 defaults
  ``UR5_LINK_CAPSULES``), each attached to the model frame of that link;
* the tool shapes of the cell, attached to the TCP.

The base link is not modelled: it never moves, so an obstacle touching it is either the robot's
mount (fine) or a cell error that no motion can fix. The lowest moving capsule of the UR5
(shoulder) stays 19 mm above the base plane, so a mount/table whose top is at or below the base
plane never counts as a collision. Self-collisions (arm vs arm, tool vs arm) are not checked.

Continuous check of a joint path (``check_leg``): conservative advancement with a proven bound.
Between two samples the joints move linearly. Joint j turning by |dq_j| (rad) moves any point of
a body by at most |dq_j| * r_jb, where r_jb bounds the distance of the body's points from joint
j's axis over every configuration: the sum of the joint-to-joint offsets from j to the body's
joint plus the body's bounding radius in its joint frame (triangle inequality along the chain).
So along the whole step every point of body b moves at most ``delta_b = sum_j |dq_j| r_jb``.
Distance is 1-Lipschitz in the body's displacement, so with distances d_a, d_b at the ends the
clearance anywhere on the step is at least ``min(d_a, d_b)`` if ``delta_b <= |d_a - d_b|``, else
``(d_a + d_b - delta_b) / 2``. A step whose bound is below the margin is bisected (new exact
distances at the midpoint) until the bound clears or a sample violates the margin. The check
therefore guarantees a clearance of at least ``margin_mm - tolerance_mm`` everywhere on the
path, not only at samples; it terminates because a step with ``delta <= 2 tolerance`` between
samples that meet the margin is always accepted.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import fcl
import numpy as np

from planner.model import geometry as geo
from planner.model.cell import Cell, Pose, Shape
from planner.model.errors import Code, WspcError
from planner.robot import kinematics as kin
from planner.robot.kinematics import RobotModel

__all__ = [
    "UR5_LINK_CAPSULES",
    "CollisionOptions",
    "Body",
    "Scene",
    "LegCollision",
    "make_scene",
    "clearance",
    "clearance_details",
    "check_leg",
    "shape_geometry",
]

#: UR5 arm capsules: (link, radius mm, end a mm, end b mm), ends in the link frame. Fitted to the
#: URDF collision meshes of example-robot-data: the three wrist links are fully enclosed; for the
#: shoulder, upper arm and forearm (tubes with flat-ended joint housings) the capsules follow
#: the housings and the tube and the mesh pokes out by at most 24 mm at the housing rims (where a
#: capsule's round cap meets a flat-ended cylinder). Add that to ``margin_mm`` if you need
#: a guarantee against the real shell.
UR5_LINK_CAPSULES: tuple[tuple[str, float, tuple[float, float, float], tuple[float, float, float]], ...] = (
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


@dataclass(frozen=True)
class CollisionOptions:
    """Options of the collision stage."""

    #: Required clearance between any moving body and any obstacle, mm.
    margin_mm: float = 5.0
    #: Resolution of the continuous check, mm: the guaranteed clearance along a leg is
    #: ``margin_mm - tolerance_mm`` (keep it below ``margin_mm``: then contact is impossible).
    tolerance_mm: float = 0.5
    #: Deepest bisection of one step between two samples (a safety net; the bound terminates).
    max_depth: int = 24


@dataclass(eq=False)
class Body:
    """One moving collision shape: attached to model frame ``frame_id`` at ``(R, t mm)``."""

    name: str  # link name, or "tool:<shape name>"
    frame_id: int
    R: np.ndarray
    t: np.ndarray
    obj: fcl.CollisionObject
    joint: int  # the Pinocchio joint that carries it
    radius: float  # bounding radius around the joint origin, mm


@dataclass(frozen=True, eq=False)
class Scene:
    """Obstacles (static FCL objects) and moving bodies, with the motion bound ``reach``.

    ``reach`` (n_bodies, nq) mm/rad: r_jb of the module doc, so that a joint step dq (rad)
    moves body b by at most ``reach[b] @ |dq|`` mm.
    """

    obstacles: tuple[fcl.CollisionObject, ...]
    obstacle_names: tuple[str, ...]
    bodies: tuple[Body, ...]
    reach: np.ndarray
    frame_ids: tuple[int, ...] = field(default=())

    @property
    def empty(self) -> bool:
        return not self.obstacles or not self.bodies


@dataclass(frozen=True, eq=False)
class LegCollision:
    """Verdict of ``check_leg``.

    ``min_clearance_mm``: the smallest exact distance over every configuration evaluated (the
    samples and the bisection points; +inf with no obstacles); ``guaranteed_mm``: a proven lower
    bound of the clearance on the whole continuous path (at least ``margin - tolerance`` when
    ok); ``where``: the path parameter in [0, 1] (sample index / (k - 1), fractional between
    samples) of that minimum or of the first violation; ``which``: (obstacle name, body name).
    """

    ok: bool
    min_clearance_mm: float
    where: float | None = None
    which: tuple[str, str] | None = None
    reason: str = ""
    checks: int = 0  # number of configurations whose distances were computed
    guaranteed_mm: float = math.inf


# -- building the scene ------------------------------------------------------------------------
def shape_geometry(shape: Shape) -> tuple[fcl.CollisionGeometry, float]:
    """FCL geometry of a cell shape (mm) and its bounding radius about its centre."""
    size = tuple(float(x) for x in shape.size)
    if not all(math.isfinite(x) and x > 0 for x in size):
        raise WspcError(Code.BAD_OBSTACLE, f"obstacle {shape.name or shape.kind!r}: sizes must be positive, got {size}")
    if shape.kind == "box" and len(size) == 3:
        return fcl.Box(*size), 0.5 * math.sqrt(sum(x * x for x in size))
    if shape.kind == "sphere" and len(size) == 1:
        return fcl.Sphere(size[0]), size[0]
    if shape.kind == "cylinder" and len(size) == 2:
        return fcl.Cylinder(size[0], size[1]), math.hypot(size[0], size[1] / 2)
    if shape.kind == "capsule" and len(size) == 2:
        return fcl.Capsule(size[0], size[1]), size[0] + size[1] / 2
    raise WspcError(Code.BAD_OBSTACLE, f"obstacle {shape.name or shape.kind!r}: bad kind/size {shape.kind} {size}")


def _pose_Rt(pose: Pose, convention: str) -> tuple[np.ndarray, np.ndarray]:
    return geo.rotation_from_euler(pose.as_tuple()[3:], convention), np.asarray(pose.as_tuple()[:3], float)


def _capsule_between(a, b, r: float):
    """FCL capsule along z centred between a and b, and its placement (R, t) in the link frame."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    v = b - a
    L = float(np.linalg.norm(v))
    z = v / L if L > 1e-9 else np.array([0.0, 0.0, 1.0])
    # any rotation taking e_z to z
    x = np.cross(z, [1.0, 0.0, 0.0])
    if np.linalg.norm(x) < 1e-6:
        x = np.cross(z, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    R = np.column_stack([x, np.cross(z, x), z])
    return fcl.Capsule(r, max(L, 1e-6)), R, (a + b) / 2


def make_scene(cell: Cell, robot: RobotModel) -> Scene:
    """Build the FCL scene of a cell for a loaded robot. Raises ``WspcError`` 306 (bad shape) or
    602 (a capsule names a link that is not in the model)."""
    conv = cell.convention
    obstacles, names = [], []
    for i, sh in enumerate(cell.obstacles):
        g, _ = shape_geometry(sh)
        R, t = _pose_Rt(sh.pose, conv)
        obstacles.append(fcl.CollisionObject(g, fcl.Transform(R, t)))
        names.append(sh.name or f"obstacle {i + 1}")
    model = robot.model
    spec = robot.spec
    caps = spec.link_capsules if spec.link_capsules is not None else UR5_LINK_CAPSULES
    bodies: list[Body] = []
    for link, r, a, b in caps:
        if not model.existFrame(link):
            raise WspcError(Code.UNKNOWN_FRAME, f"link capsule names link {link!r}, which is not in the robot model")
        fid = model.getFrameId(link)
        frame = model.frames[fid]
        g, R, t = _capsule_between(a, b, float(r))
        # bounding radius about the parent joint origin: capsule ends placed in the joint frame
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
        R2, t2 = tcpR @ R, tcpR @ t + tcpt  # shape in the tool frame
        centre_in_joint = fM.rotation @ t2 + fM.translation * 1e3
        bodies.append(Body(f"tool:{sh.name or sh.kind + str(i + 1)}", tool_fid, R2, t2,
                           fcl.CollisionObject(g, fcl.Transform()), model.frames[tool_fid].parentJoint,
                           float(np.linalg.norm(centre_in_joint)) + brad))
    reach = _reach(model, bodies)
    return Scene(tuple(obstacles), tuple(names), tuple(bodies), reach,
                 tuple(sorted({b.frame_id for b in bodies})))


def _reach(model, bodies: list[Body]) -> np.ndarray:
    """r_jb (n_bodies, nq) mm: bound on the distance of body b's points from joint j's axis."""
    return kin.reach_bounds(model, [b.joint for b in bodies], [b.radius for b in bodies])


# -- distances ----------------------------------------------------------------------------------
_REQ = fcl.DistanceRequest()
_CREQ = fcl.CollisionRequest()


def _pair_distance(a: fcl.CollisionObject, b: fcl.CollisionObject) -> float:
    # Contact first, and then 0: python-fcl 0.7's signed distance (EPA) can loop forever on a
    # deep penetration (e.g. a sphere inside a long cylinder), so the depth is never asked for.
    if fcl.collide(a, b, _CREQ, fcl.CollisionResult()):
        return 0.0
    return max(fcl.distance(a, b, _REQ, fcl.DistanceResult()), 0.0)


def _place(scene: Scene, robot: RobotModel, q_rad: np.ndarray) -> None:
    """Move every body's FCL object to its world placement at q (radians)."""
    placements = dict(zip(scene.frame_ids,
                          kin.frame_transforms(robot, np.degrees(q_rad), scene.frame_ids)))
    for b in scene.bodies:
        R, t = placements[b.frame_id]
        b.obj.setRotation(R @ b.R)
        b.obj.setTranslation(R @ b.t + t)


def _distances(scene: Scene, robot: RobotModel, q_rad: np.ndarray, mask: np.ndarray | None = None,
               prev: np.ndarray | None = None) -> np.ndarray:
    """(n_bodies, n_obstacles) mm at q; only pairs in ``mask`` are computed (others from prev)."""
    _place(scene, robot, q_rad)
    nb, no = len(scene.bodies), len(scene.obstacles)
    D = np.full((nb, no), np.inf) if prev is None else prev.copy()
    for i, b in enumerate(scene.bodies):
        for j, o in enumerate(scene.obstacles):
            if mask is None or mask[i, j]:
                D[i, j] = _pair_distance(b.obj, o)
    return D


def clearance_details(scene: Scene, robot: RobotModel, q_deg) -> tuple[float, str | None, str | None]:
    """``(min distance mm, obstacle name, body name)`` at one configuration (+inf, None, None
    without obstacles). The distance is 0 on contact (penetration depth is not computed)."""
    if scene.empty:
        return math.inf, None, None
    D = _distances(scene, robot, np.radians(np.asarray(q_deg, float)))
    i, j = np.unravel_index(int(np.argmin(D)), D.shape)
    return float(D[i, j]), scene.obstacle_names[j], scene.bodies[i].name


def clearance(scene: Scene, robot: RobotModel, q_deg) -> float:
    """Smallest distance (mm) between any moving body and any obstacle at ``q_deg`` (degrees);
    0 on contact, +inf without obstacles."""
    return clearance_details(scene, robot, q_deg)[0]


def check_leg(scene: Scene, robot: RobotModel, q_path, margin_mm: float | None = None,
              options: CollisionOptions | None = None) -> LegCollision:
    """Continuous check of the joint path ``q_path`` (k, n) degrees (linear between samples).

    Refused (``ok=False``) when the clearance anywhere on the path may be below ``margin_mm``
    (default ``options.margin_mm``) by more than ``options.tolerance_mm``; see the module doc for
    the bound. Returns a ``LegCollision``.
    """
    options = options or CollisionOptions()
    margin = options.margin_mm if margin_mm is None else float(margin_mm)
    tol = min(options.tolerance_mm, max(margin, 0.0)) if margin > 0 else options.tolerance_mm
    Q = np.radians(np.atleast_2d(np.asarray(q_path, dtype=float)))
    k = len(Q)
    if k == 0:
        return LegCollision(True, math.inf)
    if scene.empty:
        return LegCollision(True, math.inf, checks=0)
    names_o, names_b = scene.obstacle_names, [b.name for b in scene.bodies]
    reach = scene.reach
    checks = 0
    span = max(k - 1, 1)

    def violation(D, where):
        i, j = np.unravel_index(int(np.argmin(D)), D.shape)
        d = float(D[i, j])
        what = "contact" if d <= 0 else f"clearance {d:.1f} mm < margin {margin:g} mm"
        return LegCollision(False, d, where, (names_o[j], names_b[i]),
                            f"{what}: {names_b[i]} vs {names_o[j]} at {100 * where:.1f}% of the leg",
                            checks, min(d, guaranteed))

    D_a = _distances(scene, robot, Q[0])
    checks += 1
    guaranteed = math.inf
    best = [math.inf, 0.0, (0, 0)]  # exact minimum, where, (body, obstacle)

    def note(D, where, exact=None):
        Dx = D if exact is None else np.where(exact, D, np.inf)
        m = float(Dx.min())
        if m < best[0]:
            best[:] = [m, where, np.unravel_index(int(np.argmin(Dx)), Dx.shape)]

    if D_a.min() < margin:
        return violation(D_a, 0.0)
    note(D_a, 0.0)
    for s in range(k - 1):
        # Pairs whose distance at the previous sample exceeds the whole step's motion bound by the
        # margin need no fresh distance: carry the (still proven) lower bound D_a - delta.
        carry = D_a - (reach @ np.abs(Q[s + 1] - Q[s]))[:, None]
        need = carry < margin
        if need.any():
            D_b = _distances(scene, robot, Q[s + 1], need, carry)
            checks += 1
            exact_b = np.where(need, D_b, np.inf)
            if exact_b.min() < margin:
                return violation(exact_b, (s + 1) / span)
        else:
            D_b, exact_b = carry, None
        # stack of sub-intervals (t0, t1, qa, qb, Da, Db, depth)
        stack = [(0.0, 1.0, Q[s], Q[s + 1], D_a, D_b, 0)]
        while stack:
            t0, t1, qa, qb, Da, Db, depth = stack.pop()
            delta = reach @ np.abs(qb - qa)  # (n_bodies,) mm
            dl = delta[:, None]
            lower = np.where(dl <= np.abs(Da - Db), np.minimum(Da, Db), (Da + Db - dl) / 2)
            uncertain = lower < margin - tol
            if not uncertain.any():
                guaranteed = min(guaranteed, float(lower.min()))
                continue
            if depth >= options.max_depth:
                i, j = np.unravel_index(int(np.argmin(lower)), lower.shape)
                w = (s + (t0 + t1) / 2) / span
                return LegCollision(False, float(lower.min()), w, (names_o[j], names_b[i]),
                                    "continuous check did not converge (bisection depth limit)", checks,
                                    float(lower.min()))
            qm = (qa + qb) / 2
            tm = (t0 + t1) / 2
            # only pairs that are still uncertain need a fresh distance
            Dm = _distances(scene, robot, qm, uncertain, np.maximum(Da, Db) - dl / 2)
            checks += 1
            exact = np.where(uncertain, Dm, np.inf)
            if exact.min() < margin:
                return violation(exact, (s + tm) / span)
            note(exact, (s + tm) / span)
            stack.append((tm, t1, qm, qb, Dm, Db, depth + 1))
            stack.append((t0, tm, qa, qm, Da, Dm, depth + 1))
        D_a = D_b
        if exact_b is not None:
            note(exact_b, (s + 1) / span)
    m, where, (i, j) = best
    return LegCollision(True, m, where, (names_o[j], names_b[i]), "", checks, min(guaranteed, m))
