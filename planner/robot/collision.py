"""Collision checks of the robot's real collision geometry, the tool and the obstacles, and of the
robot against itself (python-fcl, mm).

Units: FCL works in **millimetres** here (as the rest of the domain); only the Pinocchio adapter
converts to metres. Rotations are plain matrices.

Parts. Every ``<collision>`` element of the URDF (``RobotModel.geometry``: meshes, boxes,
cylinders, spheres), each tool shape (attached to the TCP) and each obstacle (fixed in the world)
is a *part* with three nested levels, each enclosing the next:

1. a bounding **ball** (centre and radius over every vertex, or the primitive's own bound),
2. the **convex hull** of a mesh (python-fcl ``Convex``; it contains every vertex, hence the
   mesh), absent for primitives, which are convex already,
3. the **exact** shape: the mesh as an FCL BVH model, or the FCL primitive.

A distance at a lower level is never larger than the exact one, so ``_evaluate`` returns, per
pair, the exact distance when it is below a threshold ``upto`` and otherwise a lower bound that
is at least ``upto`` (usually from the ball or the hull, at 1 and ~12 us instead of ~100 us).

Pairs. Obstacle pairs: every moving part (links on a moving joint, tool shapes) against every
obstacle, with ``margin_mm``. Links on the fixed base (joint 0) are not checked against obstacles:
they never move, and a mount or table touching the base is the robot's stand, not a collision.
Self pairs, with ``self_margin_mm``: every two links except those on the same joint or on
adjacent joints (parent and child in the kinematic tree) and those the SRDF disables; every tool
shape against every link except those on the joint the tool is mounted on.

Continuous check of a joint path (``check_leg``): conservative advancement with a proven bound.
Between two samples the joints move linearly. Joint j turning by |dq_j| (rad) moves any point of
a part by at most |dq_j| * r_jb, where r_jb bounds the distance of the part's points from joint
j's axis over every configuration (``kinematics.reach_bounds``). So along a step every point of
part a moves at most ``delta_a = sum_j |dq_j| r_ja`` and a pair's distance changes by at most
``delta_a + delta_b`` (0 for an obstacle). Distance is 1-Lipschitz in the displacement, so with
(lower bounds of the) distances d_a, d_b at the ends the distance anywhere on the step is at
least ``min(d_a, d_b)`` if ``delta <= |d_a - d_b|``, else ``(d_a + d_b - delta) / 2``.

* **Safety**: a step whose bound is below the pair's margin minus ``tolerance_mm`` is bisected
  (new distances at the midpoint) until the bound clears or a configuration violates the margin.
* **Honest figure** (obstacle pairs): then a best-first bisection over the accepted steps tightens the lower bound
  until it is within ``report_gap_mm`` of the smallest exact distance found on the path. The
  reported clearance is that lower bound: never above the true minimum over the whole
  (linearly interpolated) joint path, and at most ``report_gap_mm`` below it. Obstacle and self
  clearances are reported separately, each with its pair and the path parameter.
"""
from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field

import fcl
import numpy as np
import trimesh

from planner.model import geometry as geo
from planner.model.cell import Cell, Pose, Shape
from planner.model.errors import Code, WspcError
from planner.robot import kinematics as kin
from planner.robot import meshes
from planner.robot.kinematics import RobotModel

__all__ = [
    "CollisionOptions",
    "Part",
    "Scene",
    "LegCollision",
    "make_scene",
    "clearance",
    "clearance_details",
    "self_clearance_details",
    "conflict",
    "check_leg",
    "shape_geometry",
]


@dataclass(frozen=True)
class CollisionOptions:
    """Options of the collision stage."""

    #: Required clearance between any moving part and any obstacle, mm.
    margin_mm: float = 5.0
    #: Required clearance between two links of the robot, or the tool and a link, mm.
    self_margin_mm: float = 2.0
    #: Resolution of the continuous check, mm: the guaranteed clearance along a leg is
    #: ``margin - tolerance_mm`` (keep it below the margins: then contact is impossible).
    tolerance_mm: float = 0.5
    #: The reported clearance is a proven lower bound at most this far below the true minimum
    #: over the move, mm.
    report_gap_mm: float = 0.75
    #: Distances up to ``margin + lookahead_mm`` are computed exactly during the safety pass
    #: (fewer bisections near the margin), mm.
    lookahead_mm: float = 10.0
    #: Deepest bisection of one step between two samples (a safety net; the bound terminates).
    max_depth: int = 24


@dataclass(eq=False)
class Part:
    """One collision object. ``joint``: the Pinocchio joint that carries it (0 the fixed base,
    -1 a world obstacle); ``R`` (3, 3), ``t`` (3,) mm: its placement in that joint's frame (the
    world for an obstacle); ``centre`` (3,) mm and ``radius`` mm: a ball, in the part's own
    frame, that encloses it; ``hull`` the enclosing convex hull (None for a primitive);
    ``exact`` the exact shape; ``reach_radius``: bound on the distance of its points from its
    joint's origin, mm."""

    name: str
    kind: str  # "link" | "tool" | "obstacle"
    joint: int
    link: str
    R: np.ndarray
    t: np.ndarray
    centre: np.ndarray
    radius: float
    hull: fcl.CollisionObject | None
    exact: fcl.CollisionObject
    reach_radius: float = 0.0


@dataclass(frozen=True, eq=False)
class Scene:
    """Parts and the pairs to check.

    ``pa``, ``pb`` (npairs,) part indices (``pa`` always moving); ``margin`` (npairs,) mm;
    ``is_self`` (npairs,) bool; ``reach`` (nparts, nq) mm/rad: r_jb of the module doc (zero rows
    for fixed parts), so that a joint step dq (rad) moves part b by at most ``reach[b] @ |dq|``.
    """

    parts: tuple[Part, ...]
    pa: np.ndarray
    pb: np.ndarray
    margin: np.ndarray
    is_self: np.ndarray
    reach: np.ndarray
    moving: np.ndarray  # indices of parts that are not world obstacles
    options: CollisionOptions = field(default_factory=CollisionOptions)

    @property
    def empty(self) -> bool:
        return len(self.pa) == 0

    @property
    def obstacle_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parts if p.kind == "obstacle")

    def pair_names(self, k: int) -> tuple[str, str]:
        """(other, moving part) of pair ``k``: (obstacle, body) or (link, link)."""
        return self.parts[self.pb[k]].name, self.parts[self.pa[k]].name


@dataclass(frozen=True, eq=False)
class LegCollision:
    """Verdict of ``check_leg``.

    ``min_clearance_mm``: the honest obstacle clearance of the whole continuous path (a proven
    lower bound within ``report_gap_mm`` of the true minimum; the violating exact distance when
    refused; +inf without obstacles); ``where``: the path parameter in [0, 1] (sample index /
    (k - 1), fractional between samples) of that minimum or of the violation; ``which``: (other,
    part). ``self_clearance_mm``, ``self_where``, ``self_which``: the same for the robot against
    itself (and the tool against the arm; the safety pass's proven bound, not tightened).
    ``guaranteed_mm``: the obstacle bound (= ``min_clearance_mm`` when accepted).
    """

    ok: bool
    min_clearance_mm: float
    where: float | None = None
    which: tuple[str, str] | None = None
    reason: str = ""
    checks: int = 0  # number of configurations whose distances were computed
    guaranteed_mm: float = math.inf
    self_clearance_mm: float = math.inf
    self_where: float | None = None
    self_which: tuple[str, str] | None = None


# -- building the scene ------------------------------------------------------------------------
def shape_geometry(shape: Shape) -> tuple[fcl.CollisionGeometry, float]:
    """FCL geometry of a cell primitive (mm) and its bounding radius about its centre."""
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


def _bvh(V: np.ndarray, F: np.ndarray) -> fcl.BVHModel:
    m = fcl.BVHModel()
    m.beginModel(len(V), len(F))
    m.addSubModel(np.ascontiguousarray(V, float), np.ascontiguousarray(F, np.int32))
    m.endModel()
    return m


_MESH_PARTS: dict = {}


def _mesh_levels(V: np.ndarray, F: np.ndarray):
    """(centre, radius, hull geometry, BVH geometry, hull vertices) of a mesh in its own frame,
    cached per process by the arrays' identity (the mesh loader caches those per file)."""
    key = (id(V), id(F), V.shape, F.shape)
    hit = _MESH_PARTS.get(key)
    if hit is not None and hit[0] is V:
        return hit[1]
    hull = trimesh.convex.convex_hull(V)
    HV = np.asarray(hull.vertices, float)
    HF = np.asarray(hull.faces, np.int64)
    faces = np.hstack([np.full((len(HF), 1), 3), HF]).ravel()
    centre = (V.min(axis=0) + V.max(axis=0)) / 2
    radius = float(np.linalg.norm(V - centre, axis=1).max())
    levels = (centre, radius, fcl.Convex(HV, len(HF), faces), _bvh(V, F), HV)
    _MESH_PARTS[key] = (V, levels)
    return levels


def _primitive(kind: str, size) -> tuple[fcl.CollisionGeometry, float]:
    return shape_geometry(Shape(kind, tuple(size)))


def _shape_part(sh: Shape, kind: str, index: int, joint: int, R: np.ndarray, t: np.ndarray,
                base_dir: str | None = None) -> Part:
    name = sh.name or f"{sh.kind} {index + 1}"
    if kind == "tool":
        name = f"tool:{sh.name or sh.kind + str(index + 1)}"
    if sh.kind == "mesh":
        V, F = meshes.load_mesh(sh.file, sh.scale, unit_mm=1.0)
        centre, radius, hull, exact, HV = _mesh_levels(V, F)
        part = Part(name, kind, joint, "", R, t, centre, radius, fcl.CollisionObject(hull),
                    fcl.CollisionObject(exact))
        part.reach_radius = float(np.linalg.norm(HV @ R.T + t, axis=1).max())
        return part
    g, brad = shape_geometry(sh)
    part = Part(name, kind, joint, "", R, t, np.zeros(3), brad, None, fcl.CollisionObject(g))
    part.reach_radius = float(np.linalg.norm(t)) + brad
    return part


def _link_parts(robot: RobotModel) -> list[Part]:
    out = []
    for g, lm in zip(robot.geometry, meshes.link_meshes(robot)):
        if g.kind == "mesh":
            V, F = meshes.load_mesh(g.mesh_path, g.scale)
            centre, radius, hull, exact, HV = _mesh_levels(V, F)
            part = Part(lm.name, "link", g.joint, g.link, g.R, g.t, centre, radius,
                        fcl.CollisionObject(hull), fcl.CollisionObject(exact))
            part.reach_radius = float(np.linalg.norm(HV @ g.R.T + g.t, axis=1).max())
        else:
            geom, brad = _primitive(g.kind, g.size)
            part = Part(lm.name, "link", g.joint, g.link, g.R, g.t, np.zeros(3), brad, None,
                        fcl.CollisionObject(geom))
            part.reach_radius = float(np.linalg.norm(g.t)) + brad
        out.append(part)
    return out


def make_scene(cell: Cell, robot: RobotModel, options: CollisionOptions | None = None) -> Scene:
    """Build the collision scene of a cell for a loaded robot: the URDF's collision elements, the
    tool shapes (TCP frame), the obstacles (world) and the pairs to check (module doc). Raises
    ``WspcError`` 306 (a bad shape) or 601 (a mesh file that cannot be read)."""
    options = options or CollisionOptions()
    if robot.spec.link_capsules is not None:
        raise WspcError(Code.CELL_BAD_VALUE, "robot.capsules is no longer used: the robot's collision geometry "
                        "is its URDF's own <collision> meshes; remove the [[robot.capsules]] tables")
    conv = cell.convention
    parts = _link_parts(robot)
    n_links = len(parts)
    tj, tR, tt = kin.tool_mount(robot)
    for i, sh in enumerate(cell.tool):
        R, t = _pose_Rt(sh.pose, conv)
        parts.append(_shape_part(sh, "tool", i, tj, tR @ R, tR @ t + tt))
    n_moving = len(parts)
    for i, sh in enumerate(cell.obstacles):
        R, t = _pose_Rt(sh.pose, conv)
        p = _shape_part(sh, "obstacle", i, -1, R, t)
        for obj in (p.hull, p.exact):
            if obj is not None:
                obj.setTransform(fcl.Transform(R, t))
        parts.append(p)
    pa, pb, margin, is_self = [], [], [], []
    parents = robot.parents
    disabled = robot.disabled_pairs

    def adjacent(a: Part, b: Part) -> bool:
        ja, jb = a.joint, b.joint
        return ja == jb or parents[ja] == jb or parents[jb] == ja

    for a in range(n_moving):
        A = parts[a]
        if A.joint == 0:  # fixed links: only in self pairs
            continue
        for b in range(n_moving, len(parts)):
            pa.append(a), pb.append(b), margin.append(options.margin_mm), is_self.append(False)
    for a in range(n_moving):
        for b in range(a):
            A, B = parts[a], parts[b]
            if A.kind == "tool" and B.kind == "tool":
                continue
            if A.kind == "tool" or B.kind == "tool":
                if (B if A.kind == "tool" else A).joint == tj:
                    continue  # the link the tool is mounted on
            elif adjacent(A, B) or tuple(sorted((A.link, B.link))) in disabled:
                continue
            if A.joint == 0 and B.joint == 0:
                continue
            # the moving one first (a part on joint 0 never moves)
            first, second = (a, b) if A.joint != 0 else (b, a)
            pa.append(first), pb.append(second), margin.append(options.self_margin_mm), is_self.append(True)
    reach = np.zeros((len(parts), robot.nq))
    mov = [i for i, p in enumerate(parts) if p.joint > 0]
    if mov:
        reach[mov] = kin.reach_bounds(robot.model, [parts[i].joint for i in mov],
                                      [parts[i].reach_radius for i in mov])
    return Scene(tuple(parts), np.array(pa, int), np.array(pb, int), np.array(margin, float),
                 np.array(is_self, bool), reach, np.arange(n_moving), options)


def _pose_Rt(pose: Pose, convention: str) -> tuple[np.ndarray, np.ndarray]:
    return geo.rotation_from_euler(pose.as_tuple()[3:], convention), np.asarray(pose.as_tuple()[:3], float)


# -- distances ----------------------------------------------------------------------------------
_REQ = fcl.DistanceRequest()
_CREQ = fcl.CollisionRequest()


def _fcl_distance(a: fcl.CollisionObject, b: fcl.CollisionObject) -> float:
    # Contact first, and then 0: python-fcl 0.7's signed distance (EPA) can loop forever on a
    # deep penetration (e.g. a sphere inside a long cylinder), so the depth is never asked for.
    if fcl.collide(a, b, _CREQ, fcl.CollisionResult()):
        return 0.0
    return max(fcl.distance(a, b, _REQ, fcl.DistanceResult()), 0.0)


_STATIC: dict = {}


def _static(scene: Scene) -> dict:
    """The parts' constant data as arrays (cached per scene)."""
    hit = _STATIC.get(id(scene))
    if hit is None or hit[0] is not scene:
        parts = scene.parts
        hit = (scene, {"joint": np.array([max(p.joint, 0) for p in parts]),
                       "fixed": np.array([p.joint < 0 for p in parts]),
                       "R": np.stack([p.R for p in parts]), "t": np.stack([p.t for p in parts]),
                       "centre": np.stack([p.centre for p in parts]),
                       "radius": np.array([p.radius for p in parts])})
        _STATIC[id(scene)] = hit
    return hit[1]


class _Placed:
    """The parts' world placements at one configuration; FCL objects are moved on demand."""

    def __init__(self, scene: Scene, robot: RobotModel, q_rad: np.ndarray):
        self.scene = scene
        Rj, tj = kin.joint_transforms(robot, np.degrees(q_rad))
        st = _static(scene)
        J = st["joint"]
        self.R = np.where(st["fixed"][:, None, None], st["R"], Rj[J] @ st["R"])
        self.t = np.where(st["fixed"][:, None], st["t"], np.einsum("nij,nj->ni", Rj[J], st["t"]) + tj[J])
        self.c = np.einsum("nij,nj->ni", self.R, st["centre"]) + self.t
        self.placed = st["fixed"].copy()

    def objects(self, i: int) -> Part:
        p = self.scene.parts[i]
        if not self.placed[i]:
            tf = fcl.Transform(self.R[i], self.t[i])
            p.exact.setTransform(tf)
            if p.hull is not None:
                p.hull.setTransform(tf)
            self.placed[i] = True
        return p


def _evaluate(scene: Scene, robot: RobotModel, q_rad: np.ndarray, upto: np.ndarray,
              need: np.ndarray | None = None, prev: np.ndarray | None = None):
    """Distances of the pairs at q (radians): ``(L, exact)`` (npairs,) mm and bool. For each pair
    in ``need`` (all when None): the exact distance when it is below ``upto`` (then ``exact``),
    else a lower bound >= ``upto``. Pairs not needed keep ``prev`` (a lower bound), or +inf."""
    pl = _Placed(scene, robot, q_rad)
    pa, pb = scene.pa, scene.pb
    radius = _static(scene)["radius"]
    ball = np.linalg.norm(pl.c[pa] - pl.c[pb], axis=1) - radius[pa] - radius[pb]
    L = np.full(len(pa), np.inf) if prev is None else prev.copy()
    X = np.zeros(len(pa), bool)
    idx = np.arange(len(pa)) if need is None else np.flatnonzero(need)
    for k in idx:
        if ball[k] >= upto[k]:
            L[k] = ball[k]
            continue
        A, B = pl.objects(pa[k]), pl.objects(pb[k])
        if A.hull is not None or B.hull is not None:
            h = _fcl_distance(A.hull or A.exact, B.hull or B.exact)
            if h >= upto[k]:
                L[k] = max(h, ball[k])
                continue
        L[k] = _fcl_distance(A.exact, B.exact)
        X[k] = True
    return L, X


def _pair_report(scene: Scene, robot: RobotModel, q_deg, mask: np.ndarray):
    if not mask.any():
        return math.inf, None, None
    upto = np.where(mask, np.inf, -np.inf)
    L, _ = _evaluate(scene, robot, np.radians(np.asarray(q_deg, float)), upto, mask)
    L = np.where(mask, L, np.inf)
    k = int(np.argmin(L))
    other, body = scene.pair_names(k)
    return float(L[k]), other, body


def clearance_details(scene: Scene, robot: RobotModel, q_deg) -> tuple[float, str | None, str | None]:
    """``(min distance mm, obstacle name, part name)`` over the obstacle pairs at one
    configuration (+inf, None, None without obstacles); exact shapes, 0 on contact (penetration
    depth is not computed)."""
    return _pair_report(scene, robot, q_deg, ~scene.is_self)


def self_clearance_details(scene: Scene, robot: RobotModel, q_deg) -> tuple[float, str | None, str | None]:
    """``(min distance mm, link, part)`` over the self pairs (link-link, tool-link)."""
    return _pair_report(scene, robot, q_deg, scene.is_self)


def clearance(scene: Scene, robot: RobotModel, q_deg) -> float:
    """Smallest distance (mm) between any moving part and any obstacle at ``q_deg`` (degrees);
    0 on contact, +inf without obstacles."""
    return clearance_details(scene, robot, q_deg)[0]


def conflict(scene: Scene, robot: RobotModel, q_deg, margins: np.ndarray | None = None) -> str | None:
    """At one configuration (degrees): None when every pair keeps its margin (obstacles and
    self; ``margins`` (npairs,) mm overrides ``scene.margin``), else one sentence naming the
    closest offending pair. Cheap for clear poses (only distances below the margins are
    computed exactly)."""
    if scene.empty:
        return None
    margin = scene.margin if margins is None else np.asarray(margins, float)
    L, X = _evaluate(scene, robot, np.radians(np.asarray(q_deg, float)), margin)
    bad = np.flatnonzero(L < margin)
    if not len(bad):
        return None
    k = int(bad[np.argmin(L[bad] - margin[bad])])
    other, body = scene.pair_names(k)
    what = "self-collision" if scene.is_self[k] else "collision"
    d = float(L[k])
    return (f"{what}: {body} is {d:.1f} mm from {other} (margin {margin[k]:g} mm)" if d > 0
            else f"{what}: {body} touches {other}")


# -- the continuous check ------------------------------------------------------------------------
def _interval_bound(Da, Db, delta):
    return np.where(delta <= np.abs(Da - Db), np.minimum(Da, Db), (Da + Db - delta) / 2)


def check_leg(scene: Scene, robot: RobotModel, q_path, margin_mm: float | None = None,
              options: CollisionOptions | None = None) -> LegCollision:
    """Continuous check of the joint path ``q_path`` (k, n) degrees (linear between samples).

    Refused (``ok=False``) when the distance of a pair anywhere on the path may be below its
    margin (obstacles: ``margin_mm``, default ``options.margin_mm``; self pairs:
    ``options.self_margin_mm``) by more than ``options.tolerance_mm``. Accepted legs carry the
    honest clearance figures (module doc). Returns a ``LegCollision``.
    """
    options = options or scene.options
    obst_margin = options.margin_mm if margin_mm is None else float(margin_mm)
    Q = np.radians(np.atleast_2d(np.asarray(q_path, dtype=float)))
    k = len(Q)
    if k == 0 or scene.empty:
        return LegCollision(True, math.inf)
    M = np.where(scene.is_self, options.self_margin_mm, obst_margin)
    tol = np.where(M > 0, np.minimum(options.tolerance_mm, np.maximum(M, 0.0)), options.tolerance_mm)
    # Exact below margin + lookahead for obstacle pairs; self pairs (mesh against mesh, ~100x
    # dearer) exactly only below their margin: above it their hull distance is the bound.
    upto = M + np.where(scene.is_self, 0.0, options.lookahead_mm)
    reach = scene.reach
    pa, pb = scene.pa, scene.pb
    span = max(k - 1, 1)
    checks = [0]
    exact_min = np.full(len(pa), np.inf)  # smallest exact distance seen, per pair
    exact_at = np.zeros(len(pa))

    def pair_delta(qa, qb):
        d = reach @ np.abs(qb - qa)
        return d[pa] + d[pb]

    def evaluate(q, w, need=None, prev=None, thr=upto):
        L, X = _evaluate(scene, robot, q, thr, need, prev)
        checks[0] += 1
        better = X & (L < exact_min)
        exact_min[better] = L[better]
        exact_at[better] = w
        return L, X

    def violation(L, X, where):
        bad = X & (L < M)
        j = int(np.flatnonzero(bad)[np.argmin((L - M)[bad])])
        d = float(L[j])
        other, body = scene.pair_names(j)
        what = ("self-collision" if scene.is_self[j] else "collision") if d <= 0 else \
            f"clearance {d:.1f} mm < margin {M[j]:g} mm"
        kind = "self" if scene.is_self[j] else ""
        return LegCollision(False, d, where,
                            (other, body), f"{what}: {body} vs {other} at {100 * where:.1f}% of the leg",
                            checks[0], d, d if kind else math.inf, where if kind else None,
                            (other, body) if kind else None)

    # -- safety pass: the continuous check against the margins. A point is (w, q, D, X): path
    # parameter, joints (rad), per-pair distance lower bounds, which of them are exact.
    D, X = evaluate(Q[0], 0.0)
    if (X & (D < M)).any():
        return violation(D, X, 0.0)
    a = (0.0, Q[0], D, X)
    leaves = []  # accepted pieces (point a, point b)
    for s in range(k - 1):
        # Pairs whose lower bound at the previous sample exceeds the whole step's motion bound by
        # the margin need no fresh distance: carry the (still proven) lower bound D_a - delta.
        w = (s + 1) / span
        carry = a[2] - pair_delta(a[1], Q[s + 1])
        need = carry < M
        if need.any():
            D, X = evaluate(Q[s + 1], w, need, carry)
            if (X & (D < M)).any():
                return violation(D, X, w)
        else:
            D, X = carry, np.zeros(len(pa), bool)
        b = (w, Q[s + 1], D, X)
        stack = [(a, b, 0)]
        while stack:
            pa_, pb_, depth = stack.pop()
            delta = pair_delta(pa_[1], pb_[1])
            lower = _interval_bound(pa_[2], pb_[2], delta)
            uncertain = lower < M - tol
            if not uncertain.any():
                leaves.append((pa_, pb_))
                continue
            wm = (pa_[0] + pb_[0]) / 2
            if depth >= options.max_depth:
                j = int(np.argmin(lower - M))
                return LegCollision(False, float(lower[j]), wm, scene.pair_names(j),
                                    "continuous check did not converge (bisection depth limit)",
                                    checks[0], float(lower[j]))
            qm = (pa_[1] + pb_[1]) / 2
            Dm, Xm = evaluate(qm, wm, uncertain, np.maximum(pa_[2], pb_[2]) - delta / 2)
            if (Xm & (Dm < M)).any():
                return violation(Dm, Xm, wm)
            m = (wm, qm, Dm, Xm)
            stack.append((m, pb_, depth + 1))
            stack.append((pa_, m, depth + 1))
        a = b
    if k == 1:
        leaves.append((a, a))

    # -- report pass: tighten the bound of each class (obstacles, self) to the exact minimum
    def bound(p0, p1, mask):
        return float(np.min(np.where(mask, _interval_bound(p0[2], p1[2], pair_delta(p0[1], p1[1])), np.inf)))

    settled: dict = {}  # w -> the point as settled last (pieces share their ends)

    def settle(p, mask, E, gap):
        """The point with its loose bounds (not exact, below E - gap) replaced by distances
        that are exact below E (or a bound >= E)."""
        p = settled.get(p[0], p)
        need = mask & ~p[3] & (p[2] < E - gap)
        if not need.any():
            return p
        thr = np.where(need, E, np.inf)
        D, X = evaluate(p[1], p[0], need, p[2], thr)
        p = (p[0], p[1], D, p[3] | X | (need & (D >= E - gap)))
        settled[p[0]] = p
        return p

    def report(mask: np.ndarray, tighten: bool = True):
        if not mask.any():
            return math.inf, None, None
        gap = options.report_gap_mm
        lows = [bound(p0, p1, mask) for p0, p1 in leaves]
        i0 = int(np.argmin(lows))
        p0, p1 = leaves[i0]
        Lb = np.where(mask, _interval_bound(p0[2], p1[2], pair_delta(p0[1], p1[1])), np.inf)
        j = int(np.argmin(Lb))
        if not tighten:  # the proven bound of the safety pass as it stands
            return lows[i0], (p0[0] + p1[0]) / 2, scene.pair_names(j)
        E = float(np.min(np.where(mask, exact_min, np.inf)))
        if not math.isfinite(E):  # nothing exact yet: the closest pair where it is closest
            one = np.zeros(len(pa), bool)
            one[j] = True
            p = p0 if p0[2][j] <= p1[2][j] else p1
            evaluate(p[1], p[0], one, None, np.full(len(pa), np.inf))
            E = float(np.min(np.where(mask, exact_min, np.inf)))
        heap = [(v, i, p0, p1, 0) for i, (v, (p0, p1)) in enumerate(zip(lows, leaves))]
        heapq.heapify(heap)
        final = math.inf
        counter = len(heap)
        while heap:
            v, _, p0, p1, depth = heapq.heappop(heap)
            if v >= E - gap:  # the heap's smallest: every other piece is at least as clear
                final = min(final, v)
                break
            if depth >= options.max_depth:  # a safety net: keep its (valid) bound
                final = min(final, v)
                continue
            # first make the ends' bounds exact where they matter, then bisect if still loose
            q0_, q1_ = settle(p0, mask, E, gap), settle(p1, mask, E, gap)
            E = float(np.min(np.where(mask, exact_min, np.inf)))
            v = bound(q0_, q1_, mask)
            if v < E - gap:
                delta = pair_delta(q0_[1], q1_[1])
                lb = np.where(mask, _interval_bound(q0_[2], q1_[2], delta), np.inf)
                need = lb < E - gap
                qm, wm = (q0_[1] + q1_[1]) / 2, (q0_[0] + q1_[0]) / 2
                Dm, Xm = evaluate(qm, wm, need, np.maximum(q0_[2], q1_[2]) - delta / 2,
                                  np.where(need, E, np.inf))
                E = float(np.min(np.where(mask, exact_min, np.inf)))
                m = (wm, qm, Dm, Xm | (need & (Dm >= E - gap)))
                children = ((q0_, m), (m, q1_))
            else:
                children = ((q0_, q1_),)
            for c0, c1 in children:
                counter += 1
                heapq.heappush(heap, (bound(c0, c1, mask), counter, c0, c1, depth + 1))
        value = min(final, E)
        j = int(np.argmin(np.where(mask, exact_min, np.inf)))
        return value, float(exact_at[j]), scene.pair_names(j)

    d_o, w_o, which_o = report(~scene.is_self)
    d_s, w_s, which_s = report(scene.is_self, tighten=False)
    return LegCollision(True, d_o, w_o, which_o, "", checks[0], d_o, d_s, w_s, which_s)
