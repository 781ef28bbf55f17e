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
obstacle, with ``margin_mm``. Links on the fixed base (joint 0) never move: they are checked
against the obstacles once, when the scene is built (E605 when one is within ``margin_mm``;
an obstacle entirely below the base plane is the robot's stand and exempt).
Self pairs, with ``self_margin_mm``: every two links except those on the same joint or on
adjacent joints (parent and child in the kinematic tree) and those the SRDF disables; every tool
shape against every link except those on the joint the tool is mounted on.

Continuous check of a joint path (``check_leg``): conservative advancement with a proven bound.
Between two samples the joints move linearly. Joint j turning by |dq_j| (rad) moves any point of
a part by at most |dq_j| * rho_jb, where rho_jb bounds the distance of the part's points from
joint j's axis *on that piece*: the distance of the part's bounding ball from the axis at the
piece's two ends plus what the joints further down the chain can add during the piece
(``sum_{i>j} |dq_i| r_ib``), capped by r_jb, the bound over every configuration
(``kinematics.reach_bounds``); a prismatic joint moves every point by its travel. So along a
piece every point of part a moves at most ``delta_a = sum_j |dq_j| rho_ja`` (0 for an obstacle).
A pair's distance is invariant under a rigid motion of both parts, so only the joints *between*
them count (``Scene.relative``: those carrying exactly one; the spindle against the wrist moves
only by the last joint). And a joint between them turns either part relative to the other: at
the closest points x_a, x_b (x_b - x_a along the normal n) the rate ``n . (w x (x - p))`` is the
same for x = x_a and x = x_b, so the distance changes at most at ``|dq_j|`` times the distance
of the *nearer* part's points from the axis (``Scene.other``: the part up the chain, whose
distance from axis j at the ends is known and changes during the piece only by the joints
between it and that axis, ``Scene.other_motion``). So a pair's distance changes by at most
``delta = sum_{j between} |dq_j| min(rho_j(carried part), rho_j(other part))``. Distance is
1-Lipschitz in the displacement, so with (lower bounds of the) distances d_a, d_b at the ends the
distance anywhere on the piece is at least ``min(d_a, d_b)`` if ``delta <= |d_a - d_b|``, else
``(d_a + d_b - delta) / 2``; and a bound carries along the path (``_Path.propagate``): at a
point j it is at least ``d_i`` minus the deltas of the pieces between i and j.

Branch and bound over all pieces of the path at once (``_Path``): a piece whose bound is too low
first gets better distances at its ends, level by level and only for the pairs concerned (ball,
then the vectorised projection bound ``_separation``, then the hull, then the exact shape), and
is bisected only when its ends are exact. In a process that loaded the compiled IK
(``ik_kernel.loaded()``), the projection bound and the elementwise parts of placing points and
bounding the pieces' motion are compiled too (``collision_kernel``: the same operations in the
same order, one call each); numpy's are the reference.

* **Safety**: until every piece's bound clears the pair's margin minus ``tolerance_mm``, or an
  exact distance violates the margin (refused).
* **Honest figures** (obstacle pairs and self pairs, both at once): then until every piece's
  bound is within ``report_gap_mm`` of the smallest exact distance found on the path in its
  class (seeded where the projection bound is lowest; a bound of that minus the gap is enough,
  so exact distances are computed only below it, first at every ``_STRIDE``-th point that needs
  one and carried to the others). The reported clearance of a class is its smallest piece
  bound: never above the true minimum over the whole (linearly interpolated) joint path, and at
  most ``report_gap_mm`` below it (the smallest exact distance found is an upper bound of the
  true minimum). An exact distance under the margin found meanwhile refuses the move. Obstacle
  and self clearances are reported separately, each with its pair and the path parameter;
  ``self_report_cap_mm`` (default: none) stops the self tightening at a figure.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import fcl
import numpy as np
import trimesh

from planner.model import geometry as geo
from planner.model.cell import Cell, Pose, Shape
from planner.model.errors import Code, WspcError
from planner.robot import kinematics as kin
from planner.robot import collision_kernel, ik_kernel, meshes
from planner.robot.kinematics import RobotModel

__all__ = [
    "CollisionOptions",
    "LegCollision",
    "Part",
    "Scene",
    "check_leg",
    "clearance",
    "clearance_details",
    "conflict",
    "make_scene",
    "self_clearance_details",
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
    #: The reported clearances (obstacles, self) are proven lower bounds at most this far below
    #: the true minimum over the move, mm.
    report_gap_mm: float = 0.75
    #: The self clearance (robot against itself, tool against arm) is tightened like the obstacle
    #: one only up to this figure, mm: above it the figure is a proven bound of at least
    #: ``self_report_cap_mm - report_gap_mm`` (inf: always tightened).
    self_report_cap_mm: float = math.inf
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
    #: what the support function (``_support``) of the part needs, in its own frame: the hull's
    #: vertices (nv, 3) mm of a mesh, or the primitive's (kind, size)
    hull_vertices: np.ndarray | None = None
    primitive: tuple | None = None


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
    #: (npairs, nq) bool: the joints that move the pair's two parts relative to each other (those
    #: that carry exactly one of them; a joint carrying both moves the pair rigidly). None: all.
    relative: np.ndarray | None = None
    #: (npairs,) the part of a self pair on the joint up the chain (-1: none such, or an obstacle
    #: pair): a joint between the two turns the other part relative to it, and the pair's distance
    #: changes at most as fast as *either* part's points are far from that axis (module doc)
    other: np.ndarray | None = None
    #: (npairs, nq, nq) mm/rad: ``[k, j, i]`` bounds how fast joint i moves ``other[k]`` relative
    #: to joint j's axis (the joints between that part and axis j; every configuration)
    other_motion: np.ndarray | None = None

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
    itself and the tool against the arm (a proven lower bound within ``report_gap_mm`` of the
    true minimum, below ``self_report_cap_mm``).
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
                    fcl.CollisionObject(exact), hull_vertices=HV)
        part.reach_radius = float(np.linalg.norm(HV @ R.T + t, axis=1).max())
        return part
    g, brad = shape_geometry(sh)
    part = Part(name, kind, joint, "", R, t, np.zeros(3), brad, None, fcl.CollisionObject(g),
                primitive=(sh.kind, tuple(float(x) for x in sh.size)))
    part.reach_radius = float(np.linalg.norm(t)) + brad
    return part


def _link_parts(robot: RobotModel) -> list[Part]:
    out = []
    for g, lm in zip(robot.geometry, meshes.link_meshes(robot)):
        if g.kind == "mesh":
            V, F = meshes.load_mesh(g.mesh_path, g.scale)
            centre, radius, hull, exact, HV = _mesh_levels(V, F)
            part = Part(lm.name, "link", g.joint, g.link, g.R, g.t, centre, radius,
                        fcl.CollisionObject(hull), fcl.CollisionObject(exact), hull_vertices=HV)
            part.reach_radius = float(np.linalg.norm(HV @ g.R.T + g.t, axis=1).max())
        else:
            geom, brad = _primitive(g.kind, g.size)
            part = Part(lm.name, "link", g.joint, g.link, g.R, g.t, np.zeros(3), brad, None,
                        fcl.CollisionObject(geom), primitive=(g.kind, tuple(float(x) for x in g.size)))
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
    _check_fixed_links(parts, n_moving, robot, options)
    reach = np.zeros((len(parts), robot.nq))
    mov = [i for i, p in enumerate(parts) if p.joint > 0]
    if mov:
        reach[mov] = kin.reach_bounds(robot.model, [parts[i].joint for i in mov],
                                      [parts[i].reach_radius for i in mov])
    carried = _carried(robot, parts)
    pa, pb, is_self = np.array(pa, int), np.array(pb, int), np.array(is_self, bool)
    other, other_motion = _other_side(robot, parts, pa, pb, is_self, carried)
    return Scene(tuple(parts), pa, pb, np.array(margin, float), is_self, reach,
                 np.arange(n_moving), options, carried[pa] != carried[pb], other, other_motion)


def _other_side(robot: RobotModel, parts, pa, pb, is_self, carried):
    """``Scene.other`` and ``Scene.other_motion`` (see there). The bound on how fast joint i
    moves a part o relative to a joint j further down the chain: o's points are within
    ``reach_radius`` of o's joint origin, which is within the summed joint offsets (and the
    largest travels of the prismatic joints passed) of joint i's origin, every configuration;
    a prismatic joint moves them by its travel."""
    model, nq = robot.model, robot.nq
    other = np.full(len(pa), -1)
    motion = np.zeros((len(pa), nq, nq))
    axes = kin.joint_axes(robot)
    if axes is None:  # a joint kind without a known axis: no per-axis bound
        return other, motion
    qjoint, _, prismatic = axes
    iq = {int(j): q for q, j in enumerate(qjoint)}

    def chain(j):  # the joints from j up to the root, j first
        out = []
        while j > 0:
            out.append(j)
            j = model.parents[j]
        return out

    for k in np.flatnonzero(is_self):
        a, b = pa[k], pb[k]
        sa, sb = carried[a], carried[b]
        if (sa <= sb).all() and (sa != sb).any():
            o = a
        elif (sb <= sa).all() and (sa != sb).any():
            o = b
        else:
            continue
        other[k] = o
        jo = parts[o].joint
        for qj in np.flatnonzero(sa != sb):
            # the joints between o's joint and axis j (strictly up the chain from j)
            length, offsets = 0.0, {}
            for m in reversed(chain(int(qjoint[qj]))[1:]):  # from the root down to j's parent
                if m == jo or m in chain(jo):
                    continue
                length += float(np.linalg.norm(model.jointPlacements[m].translation)) * 1000.0
                offsets[iq[m]] = length
                if prismatic[iq[m]]:  # it shifts the joints below it by up to its largest travel
                    q = iq[m]
                    length += 1000.0 * float(max(abs(model.lowerPositionLimit[q]), abs(model.upperPositionLimit[q])))
            for qi, off in offsets.items():
                motion[k, qj, qi] = _PRISMATIC_MM if prismatic[qi] else parts[o].reach_radius + off
    return other, motion


def _carried(robot: RobotModel, parts) -> np.ndarray:
    """(nparts, nq) bool: the q indices of the joints that move each part (its joint and every
    joint up the chain; none for the fixed base and the obstacles)."""
    model = robot.model
    out = np.zeros((len(parts), robot.nq), bool)
    for k, p in enumerate(parts):
        j = p.joint
        while j > 0:
            iq, nqj = model.joints[j].idx_q, model.joints[j].nq
            out[k, iq:iq + nqj] = True
            j = model.parents[j]
    return out


#: An obstacle whose highest point is at most this far above the base plane is the robot's stand.
_STAND_TOL_MM = 0.5


def _check_fixed_links(parts, n_moving: int, robot: RobotModel, options: CollisionOptions) -> None:
    """Links fixed to the base never move, so they are checked once per cell, not per move: an
    obstacle within ``margin_mm`` of one is E605 (no motion can clear it). Exempt: an obstacle
    entirely below the base plane (z <= 0 in the base frame: the stand or table the robot is
    mounted on, which touches the base's underside by design)."""
    fixed = [p for p in parts[:n_moving] if p.joint == 0]
    obstacles = parts[n_moving:]
    if not fixed or not obstacles:
        return
    Rj, tj = kin.joint_transforms_many(robot, np.zeros((1, robot.nq)))
    Rb, tb = Rj[0, 0], tj[0, 0]
    up = Rb[:, 2]
    for link in fixed:
        tf = fcl.Transform(Rb @ link.R, Rb @ link.t + tb)
        link.exact.setTransform(tf)
        for o in obstacles:
            top = float(_support(o, up[None, None], o.R[None], o.t[None])[0, 0] - up @ tb)
            if top <= _STAND_TOL_MM:
                continue
            d = _fcl_distance(link.exact, o.exact)
            if d < options.margin_mm:
                raise WspcError(Code.BASE_IN_COLLISION,
                                f"obstacle {o.name!r} is {d:.1f} mm from {link.name}, which is fixed to the "
                                f"robot's base (margin {options.margin_mm:g} mm): no motion can clear it. Move "
                                f"the obstacle; the robot's stand must stay below the base plane")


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
                       "radius": np.array([p.radius for p in parts]),
                       **_packed_parts(parts)})
        _STATIC[id(scene)] = hit
    return hit[1]


def _compiled() -> bool:
    """Use the compiled loops (``collision_kernel``): in a process that loaded the compiled IK
    (long-running; numba's import paid), where numba is there."""
    return ik_kernel.loaded() and collision_kernel.get() is not None


_KINDS = {"box": collision_kernel.BOX, "sphere": collision_kernel.SPHERE,
          "cylinder": collision_kernel.CYLINDER, "capsule": collision_kernel.CAPSULE}


def _packed_parts(parts) -> dict:
    """The parts' support data packed for the compiled projection bound: ``kind`` (nparts,)
    int64 (``collision_kernel.MESH`` ...), ``size`` (nparts, 3) mm as ``_support_local`` uses
    it (a box's half sizes; a sphere's radius; a cylinder's or capsule's radius and half
    length), the meshes' hull vertices ``hull_V`` (nparts, maxv, 3) mm (zeros past a part's
    count) and counts ``hull_nv`` (nparts,) int64 (0: a primitive)."""
    nv = np.array([0 if p.hull_vertices is None else len(p.hull_vertices) for p in parts], np.int64)
    V = np.zeros((len(parts), max(int(nv.max(initial=0)), 1), 3))
    kind = np.full(len(parts), collision_kernel.MESH, np.int64)
    size = np.zeros((len(parts), 3))
    for i, p in enumerate(parts):
        if nv[i]:
            V[i, :nv[i]] = p.hull_vertices
            continue
        k, sz = p.primitive
        kind[i] = _KINDS[k]
        if k == "box":
            size[i] = np.asarray(sz) / 2
        elif k == "sphere":
            size[i, 0] = sz[0]
        else:
            size[i, :2] = sz[0], sz[1] / 2
    return {"hull_V": V, "hull_nv": nv, "kind": kind, "size": size}


class _Placed:
    """The parts' world placements at one configuration; FCL objects are moved on demand."""

    def __init__(self, scene: Scene, robot: RobotModel, q_rad: np.ndarray):
        self.scene = scene
        Rj, tj = kin.joint_transforms(robot, kin.from_model(robot, q_rad))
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
    L, _ = _evaluate(scene, robot, kin.to_model(robot, q_deg), upto, mask)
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
    L, X = _evaluate(scene, robot, kin.to_model(robot, q_deg), margin)
    bad = np.flatnonzero(L < margin)
    if not len(bad):
        return None
    k = int(bad[np.argmin(L[bad] - margin[bad])])
    other, body = scene.pair_names(k)
    what = "self-collision" if scene.is_self[k] else "collision"
    d = float(L[k])
    return (f"{what}: {body} is {d:.1f} mm from {other} (margin {margin[k]:g} mm)" if d > 0
            else f"{what}: {body} touches {other}")


def _support(part: Part, U: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Support function of a placed part: ``max over its points x of u . x`` for directions
    ``U`` (r, d, 3) (unit, world) at placements ``R`` (r, 3, 3), ``t`` (r, 3) mm -> (r, d) mm.
    Exact for primitives; for a mesh over its hull's vertices (the hull holds the mesh)."""
    ul = np.einsum("rji,rdj->rdi", R, U)  # R^T u: the directions in the part's frame
    base = np.einsum("rdj,rj->rd", U, t)
    if part.hull_vertices is not None:
        return (ul @ part.hull_vertices.T).max(axis=-1) + base
    kind, size = part.primitive
    if kind == "box":
        return np.abs(ul) @ (np.asarray(size) / 2) + base
    if kind == "sphere":
        return size[0] + base
    if kind == "cylinder":
        return size[0] * np.hypot(ul[..., 0], ul[..., 1]) + size[1] / 2 * np.abs(ul[..., 2]) + base
    if kind == "capsule":
        return size[0] + size[1] / 2 * np.abs(ul[..., 2]) + base
    raise ValueError(kind)  # pragma: no cover - shape_geometry admits only these


def _support_local(part: Part, ul: np.ndarray, na: int) -> np.ndarray:
    """``_support`` without the offset, from directions ``ul`` (r, d, 3) already in the part's
    frame -> (r, d) mm: along +u for the first ``na`` rows, along -u for the others."""
    if part.hull_vertices is not None:
        # one 2-D product (BLAS) rather than a stack of r small ones: twice as fast for large r,
        # and each entry the same three-term dot product
        HV = part.hull_vertices
        P = (ul.reshape(-1, 3) @ HV.T).reshape(ul.shape[0], ul.shape[1], len(HV))  # (r, d, nv)
        if na == len(ul):
            return P.max(axis=-1)
        if na == 0:
            return -P.min(axis=-1)
        return np.concatenate([P[:na].max(axis=-1), -P[na:].min(axis=-1)])
    kind, size = part.primitive  # the primitives are symmetric: u and -u alike
    if kind == "box":
        return (np.abs(ul).reshape(-1, 3) @ (np.asarray(size) / 2)).reshape(ul.shape[:2])
    if kind == "sphere":
        return np.full(ul.shape[:2], size[0])
    if kind == "cylinder":
        return size[0] * np.hypot(ul[..., 0], ul[..., 1]) + size[1] / 2 * np.abs(ul[..., 2])
    if kind == "capsule":
        return size[0] + size[1] / 2 * np.abs(ul[..., 2])
    raise ValueError(kind)  # pragma: no cover - shape_geometry admits only these


def _separation(scene: Scene, R, t, c, I: np.ndarray, K: np.ndarray) -> np.ndarray:
    """A lower bound (N,) mm of the distance of pairs ``K`` at points ``I`` (placements ``R``,
    ``t``, centres ``c`` indexed [point, part]): the widest gap between the two parts' projections
    onto a few directions (the centre-to-centre line and the axes of the second part, e.g. a
    box's face normals). Projection onto a line shortens distances, so each gap is a bound; for
    convex shapes the best direction gives the distance itself (separating plane)."""
    if _compiled():
        # a long-running process: the same arithmetic compiled (collision_kernel), one call
        st = _static(scene)
        return collision_kernel.separation(c, R, t, I, K, scene.pa, scene.pb, st["kind"], st["size"],
                                           st["hull_V"], st["hull_nv"])
    A, B = scene.pa[K], scene.pb[K]
    ca, cb = c[I, A], c[I, B]
    v = cb - ca
    n = np.linalg.norm(v, axis=1)
    u0 = np.where(n[:, None] > 1e-9, v / np.maximum(n, 1e-9)[:, None], [0.0, 0.0, 1.0])
    RB = R[I, B]
    E = RB.transpose(0, 2, 1)  # rows: the second part's axes in the world
    sign = np.where(np.einsum("nij,nj->ni", E, v) < 0, -1.0, 1.0)
    U = np.concatenate([u0[:, None], E * sign[..., None]], axis=1)  # (N, 4, 3), from A towards B
    # Both sides at once, in as few numpy calls as possible (each call costs ~10 us, the data
    # little): the directions in each part's frame and the offsets along them for every row, then
    # one support evaluation per part over all the rows it appears in, on either side. Part B is
    # seen along -u: its support there is minus its minimum along u (negation is exact, so this
    # is bit-identical to evaluating it at -u).
    N = len(K)
    both = np.concatenate([A, B])
    RR = np.concatenate([R[I, A], RB])
    UU = np.concatenate([U, U])
    ul = np.einsum("rji,rdj->rdi", RR, UU)  # R^T u: the directions in the part's frame
    base = np.einsum("rdj,rj->rd", UU, np.concatenate([t[I, A], t[I, B]]))
    S = np.empty((2 * N, 4))  # the support along +u (A) or -u (B), without the offset
    order = np.argsort(both, kind="stable")  # per part: its rows as A, then as B
    parts_sorted = both[order]
    starts = np.flatnonzero(np.r_[len(order) > 0, parts_sorted[1:] != parts_sorted[:-1]])
    ends = np.r_[starts[1:], len(order)]
    for lo, hi in zip(starts.tolist(), ends.tolist()):
        rows = order[lo:hi]
        na = int(np.searchsorted(rows, N))  # rows < N: the part is the first of those pairs
        S[rows] = _support_local(scene.parts[parts_sorted[lo]], ul[rows], na)
    hA = S[:N] + base[:N]
    neg_hB = base[N:] - S[N:]  # minus B's support along -u
    gap = neg_hB - hA  # min over B of u.y  minus  max over A of u.x
    return gap.max(axis=1)


# -- the continuous check ------------------------------------------------------------------------
def _interval_bound(Da, Db, delta):
    return np.where(delta <= np.abs(Da - Db), np.minimum(Da, Db), (Da + Db - delta) / 2)


#: what cumulative sums of motion bounds may lose to rounding, mm
_ROUNDING_MM = 1e-9
#: in the report pass, a pair's distance is first computed at every so many of the points that
#: need it (by rank); the bounds carried from those usually settle the others
_STRIDE = 8

#: mm of travel per unit of a prismatic joint's q (metres inside Pinocchio)
_PRISMATIC_MM = 1000.0


class _Path:
    """The evaluated points of a joint path, sorted by path parameter, as arrays (m points):
    ``w`` (m,), ``Q`` (m, nq) rad, part placements ``R`` (m, nparts, 3, 3), ``t``, ``c`` (centres)
    (m, nparts, 3) mm, ``rho`` (m, nparts, nq) mm/rad: the distance bound of every point of a part
    from each joint's axis at that configuration, whether the joint carries it or not (module
    doc), and per pair ``D`` (m, npairs) a lower bound of the distance, ``X`` whether it is
    exact, ``H`` the hull distance (nan: not computed). The pieces are the intervals between
    consecutive points."""

    def __init__(self, scene: Scene, robot: RobotModel, Q: np.ndarray, w: np.ndarray):
        self.scene, self.robot = scene, robot
        self.st = _static(scene)
        self.axes = kin.joint_axes(robot)
        self.w, self.Q = w, Q
        self.R, self.t, self.c, self.rho, ball = self._place(Q)
        self.D, self.X, self.H = ball, np.zeros(ball.shape, bool), np.full(ball.shape, np.nan)
        self.computed = np.zeros(len(w), bool)  # a distance was computed there (``checks``)
        self.evaluations = 0
        i = np.arange(len(w) - 1)
        self.pdelta = self.delta(i, i + 1)  # (m - 1, npairs): each piece's motion bound

    def _place(self, Q):
        st, scene = self.st, self.scene
        Rj, tj = kin.joint_transforms_many(self.robot, kin.from_model(self.robot, Q))
        J, fixed = st["joint"], st["fixed"]
        RJ = Rj[:, J]
        R = RJ @ st["R"]
        t = np.einsum("mnij,nj->mni", RJ, st["t"]) + tj[:, J]
        R[:, fixed], t[:, fixed] = st["R"][fixed], st["t"][fixed]
        c = np.einsum("mnij,nj->mni", R, st["centre"]) + t
        reach = scene.reach
        if self.axes is None:  # a joint kind without a known axis: the global bound
            rho = np.broadcast_to(reach, (len(Q),) + reach.shape).copy()
        else:
            qj, axis, prismatic = self.axes
            wax = np.einsum("mqij,qj->mqi", Rj[:, qj], axis)  # (m, nq, 3) world axes
            if _compiled():  # the same operations in one call (collision_kernel)
                rho, ball = collision_kernel.axis_distance(c, tj[:, qj], wax, st["radius"], prismatic,
                                                           scene.pa, scene.pb)
                return R, t, c, rho, ball
            rel = c[:, :, None, :] - tj[:, qj][:, None, :, :]  # (m, nparts, nq, 3)
            a = np.broadcast_to(wax[:, None], rel.shape)
            # the cross product written out: np.cross costs ~150 us a call here (same operations)
            cr = np.stack([a[..., 1] * rel[..., 2] - a[..., 2] * rel[..., 1],
                           a[..., 2] * rel[..., 0] - a[..., 0] * rel[..., 2],
                           a[..., 0] * rel[..., 1] - a[..., 1] * rel[..., 0]], axis=-1)
            rho = np.linalg.norm(cr, axis=-1) + st["radius"][None, :, None]
            rho[..., prismatic] = _PRISMATIC_MM
        ball = np.linalg.norm(c[:, scene.pa] - c[:, scene.pb], axis=-1) - st["radius"][scene.pa] - st["radius"][scene.pb]
        return R, t, c, rho, ball

    def delta(self, i0: np.ndarray, i1: np.ndarray) -> np.ndarray:
        """(len(i0), npairs) mm: how much each pair's distance can change along the pieces
        between points i0 and i1 (both parts' motion bounds)."""
        reach = self.scene.reach
        dq = np.abs(self.Q[i1] - self.Q[i0])  # (p, nq)
        scene = self.scene
        pa, pb, rel = scene.pa, scene.pb, scene.relative
        if rel is not None and _compiled():  # the same operations in one call (collision_kernel)
            per = collision_kernel.motion(dq, self.rho, reach, i0, i1, pa, pb)  # (p, npairs, nq)
        else:
            d = self._motion(dq, i0, i1)
            if rel is None:
                return d[:, pa].sum(-1) + d[:, pb].sum(-1)
            per = d[:, pa] + d[:, pb]  # (p, npairs, nq)
        if self.axes is not None and scene.other is not None:
            # A joint between the two parts turns either relative to the other: the distance
            # changes at most as fast as the nearer part's points are from the axis (the base,
            # close to the first axes, against the long upper arm).
            k = np.flatnonzero(scene.other >= 0)
            o = scene.other[k]
            ro = np.minimum(self.rho[i0][:, o], self.rho[i1][:, o])  # (p, nk, nq) at the ends
            ro = ro + np.einsum("kji,pi->pkj", scene.other_motion[k], dq)  # and during the piece
            per[:, k] = np.minimum(per[:, k], ro * dq[:, None, :])
        # A pair's distance is invariant under a rigid motion of both parts, so only the joints
        # between them count: e.g. the spindle against the wrist only by the last joint's turn.
        return np.einsum("pkq,kq->pk", per, rel)

    def _motion(self, dq, i0, i1) -> np.ndarray:
        """(p, nparts, nq) mm: every part's motion bound per joint on each piece."""
        reach = self.scene.reach
        rw = reach[None] * dq[:, None, :]  # (p, nparts, nq)
        # motion of a part relative to joint j's frame: the joints after j (further down the chain)
        A = np.cumsum(rw[:, :, ::-1], axis=2)[:, :, ::-1] - rw
        r0, r1 = np.minimum(self.rho[i0], reach), np.minimum(self.rho[i1], reach)  # 0: not carried
        up = np.where(np.abs(r0 - r1) <= A, (r0 + r1 + A) / 2, np.minimum(r0, r1) + A)
        return np.minimum(up, reach[None]) * dq[:, None, :]

    def bounds(self, mask=None) -> np.ndarray:
        """(m - 1, npairs) lower bounds of every pair on every piece (+inf outside ``mask``)."""
        L = _interval_bound(self.D[:-1], self.D[1:], self.pdelta)
        return L if mask is None else np.where(mask[None], L, np.inf)

    def evaluate(self, need: np.ndarray, thr: np.ndarray) -> None:
        """For (point, pair) in ``need`` (m, npairs) bool: the exact distance when it is below
        ``thr`` (npairs,) (then ``X``), else a lower bound >= ``thr`` (hull or ball)."""
        parts, pa, pb = self.scene.parts, self.scene.pa, self.scene.pb
        # first the projections (vectorised): pairs they show to be clear of thr need no FCL
        I, K = np.nonzero(need)
        if len(I):
            self.computed[I] = True
            gap = _separation(self.scene, self.R, self.t, self.c, I, K)
            self.D[I, K] = np.maximum(self.D[I, K], gap)
            need = need.copy()
            need[I, K] = gap < thr[K]
        for i in np.flatnonzero(need.any(axis=1)):
            self.evaluations += 1
            placed = set()
            D, X, H = self.D[i], self.X[i], self.H[i]
            for k in np.flatnonzero(need[i]):
                a, b = pa[k], pb[k]
                for n in (a, b):
                    if n not in placed and parts[n].joint >= 0:
                        tf = fcl.Transform(self.R[i, n], self.t[i, n])
                        parts[n].exact.setTransform(tf)
                        if parts[n].hull is not None:
                            parts[n].hull.setTransform(tf)
                        placed.add(n)
                A, B = parts[a], parts[b]
                if A.hull is not None or B.hull is not None:
                    if np.isnan(H[k]):
                        H[k] = _fcl_distance(A.hull or A.exact, B.hull or B.exact)
                    if H[k] >= thr[k]:
                        D[k] = max(D[k], H[k])
                        continue
                D[k] = _fcl_distance(A.exact, B.exact)
                X[k] = True

    def propagate(self) -> None:
        """Carry the bounds along the path: a pair's distance changes by at most a piece's motion
        bound across it, so ``D[j] >= D[i] - (the motion bounds of the pieces between)``; one
        exact distance far above the target then clears many points around it."""
        if len(self.w) < 3:
            return
        C = np.concatenate([np.zeros((1, self.D.shape[1])), np.cumsum(self.pdelta, axis=0)])
        fwd = np.maximum.accumulate(self.D + C, axis=0) - C
        bwd = np.maximum.accumulate((self.D - C)[::-1], axis=0)[::-1] + C
        carried = np.maximum(fwd, bwd) - _ROUNDING_MM  # never above a proven bound by rounding
        self.D = np.where(self.X, self.D, np.maximum(self.D, carried))

    def split(self, pieces: np.ndarray) -> None:
        """Insert the midpoints of ``pieces`` (indices of their first points): new points with
        the ball bound or the bound carried from the piece's ends, whichever is larger."""
        if not len(pieces):
            return
        i0, i1 = pieces, pieces + 1
        carried = np.maximum(self.D[i0], self.D[i1]) - self.pdelta[pieces] / 2
        Qm = (self.Q[i0] + self.Q[i1]) / 2
        R, t, c, rho, ball = self._place(Qm)
        n, m = len(pieces), len(self.w)
        new = i1 + np.arange(n)  # the midpoints' indices after the insertion
        # one permutation for every array (as np.insert, which costs ~30 us a call): output row
        # -> row of the old array followed by the new rows
        src = np.empty(m + n, np.intp)
        keep = np.ones(m + n, bool)
        keep[new] = False
        src[keep] = np.arange(m)
        src[new] = m + np.arange(n)

        def grow(old, rows, src=src):
            return np.concatenate([old, rows]).take(src, axis=0)

        self.w = grow(self.w, (self.w[i0] + self.w[i1]) / 2)
        self.Q = grow(self.Q, Qm)
        self.R, self.t, self.c, self.rho = grow(self.R, R), grow(self.t, t), grow(self.c, c), grow(self.rho, rho)
        self.D = grow(self.D, np.maximum(ball, carried))
        self.X = grow(self.X, np.zeros((n,) + self.X.shape[1:], bool))
        self.H = grow(self.H, np.full((n,) + self.H.shape[1:], np.nan))
        self.computed = grow(self.computed, np.zeros(n, bool))
        # the split pieces' halves: the left one in the old row, the right one inserted after it
        # (both halves' motion bounds in one call)
        # pieces: the same permutation less the last point (never a new one)
        self.pdelta = grow(self.pdelta, np.zeros((n,) + self.pdelta.shape[1:]), src[:-1] - ~keep[:-1])
        halves = np.concatenate([new - 1, new])
        self.pdelta[halves] = self.delta(halves, halves + 1)


def check_leg(scene: Scene, robot: RobotModel, q_path, margin_mm: float | None = None,
              options: CollisionOptions | None = None) -> LegCollision:
    """Continuous check of the joint path ``q_path`` (k, n) degrees (linear between samples).

    Refused (``ok=False``) when the distance of a pair anywhere on the path may be below its
    margin (obstacles: ``margin_mm``, default ``options.margin_mm``; self pairs:
    ``options.self_margin_mm``) by more than ``options.tolerance_mm``. Accepted legs carry the
    honest clearance figures (module doc). Returns a ``LegCollision``.

    Branch and bound over the pieces between evaluated points, all pieces at once per round: a
    piece whose bound is too low first gets better distances at its ends (ball -> hull -> exact,
    only for the pairs concerned), and is bisected only when its ends are already exact.
    """
    options = options or scene.options
    obst_margin = options.margin_mm if margin_mm is None else float(margin_mm)
    Q = kin.to_model(robot, np.atleast_2d(np.asarray(q_path, dtype=float)))
    k = len(Q)
    if k == 0 or scene.empty:
        return LegCollision(True, math.inf)
    if k == 1:  # one configuration: the degenerate piece from it to itself
        Q = np.vstack([Q, Q])
    M = np.where(scene.is_self, options.self_margin_mm, obst_margin)
    tol = np.where(M > 0, np.minimum(options.tolerance_mm, np.maximum(M, 0.0)), options.tolerance_mm)
    # Exact below margin + lookahead for obstacle pairs (fewer bisections near the margin); self
    # pairs (mesh against mesh, ~100x dearer) only below their margin.
    upto = M + np.where(scene.is_self, 0.0, options.lookahead_mm)
    span = max(k - 1, 1)
    path = _Path(scene, robot, Q, np.arange(len(Q)) / span if k > 1 else np.zeros(2))
    min_len = (1.0 / span) / 2.0 ** options.max_depth

    def known(thr):  # (m, npairs): the pair's value needs no computing for threshold thr
        return path.X | (path.D >= thr[None])

    def ends_of(pieces_pairs):  # (m-1, npairs) -> (m, npairs): the pieces' two end points
        e = np.zeros(path.D.shape, bool)
        e[:-1] |= pieces_pairs
        e[1:] |= pieces_pairs
        return e

    def violation():
        bad = path.X & (path.D < M[None])
        if not bad.any():
            return None
        i = int(np.flatnonzero(bad.any(axis=1))[0])  # the first along the path
        j = int(np.flatnonzero(bad[i])[np.argmin((path.D[i] - M)[bad[i]])])
        d, where = float(path.D[i, j]), float(path.w[i])
        other, body = scene.pair_names(j)
        what = ("self-collision" if scene.is_self[j] else "collision") if d <= 0 else \
            f"clearance {d:.1f} mm < margin {M[j]:g} mm"
        is_self = bool(scene.is_self[j])
        return LegCollision(False, d, where, (other, body),
                            f"{what}: {body} vs {other} at {100 * where:.1f}% of the leg",
                            int(path.computed.sum()), d, d if is_self else math.inf,
                            where if is_self else None, (other, body) if is_self else None)

    # -- safety pass: every piece's bound at least margin - tolerance, or a violation
    while True:
        low = path.bounds()
        loose = low < (M - tol)[None]
        if not loose.any():
            break
        need = ends_of(loose) & ~known(upto)
        if need.any():
            path.evaluate(need, upto)
            v = violation()
            if v is not None:
                return v
            continue
        pieces = np.flatnonzero(loose.any(axis=1))
        short = (path.w[pieces + 1] - path.w[pieces]) < min_len
        if short.any():  # a safety net: the bound terminates long before
            i = int(pieces[short][0])
            j = int(np.argmin(low[i] - M))
            return LegCollision(False, float(low[i, j]), float(path.w[i]), scene.pair_names(j),
                                "continuous check did not converge (bisection depth limit)",
                                int(path.computed.sum()), float(low[i, j]))
        path.split(pieces)

    # -- report pass: tighten the bounds of both classes of pairs (obstacles, self) at once, each
    # to within report_gap of the smallest exact distance found in its class (branch and bound:
    # only the pieces and pairs whose bound is below it; one round of evaluations and splits
    # serves both classes)
    gap = options.report_gap_mm
    classes = ((~scene.is_self, math.inf), (scene.is_self, options.self_report_cap_mm))
    _seed(path, scene, [mask for mask, _ in classes])

    def targets():  # (npairs,) mm: per pair, its class's smallest exact distance (or cap)
        ex = np.where(path.X, path.D, np.inf).min(axis=0)
        E = np.full(len(M), np.inf)
        for mask, cap in classes:
            if mask.any():
                E[mask] = min(float(ex[mask].min()), cap)
        return E

    sparse = True
    while True:
        E = targets() - gap
        loose = path.bounds() < E[None]
        if not loose.any():
            break
        need = ends_of(loose) & ~(path.X | (path.D >= E[None]))
        if need.any():
            # a bound of at least E - gap is enough: exact distances only below it. First at
            # every _STRIDE-th point that needs one, carried to the others; then where still needed
            chosen = _sparse(need) if sparse else need
            path.evaluate(chosen, E)
            left = sparse and bool((chosen != need).any())
            if left:  # some left out: carry the new bounds to them, then compute what remains
                path.propagate()
            sparse = not left
            continue
        pieces = np.flatnonzero(loose.any(axis=1))
        # the safety net (and a single configuration's zero-length piece): keep a valid bound
        pieces = pieces[(path.w[pieces + 1] - path.w[pieces]) >= min_len]
        if not len(pieces):
            break
        path.split(pieces)
        sparse = True
    v = violation()  # an exact distance under the margin found while tightening: refused too
    if v is not None:
        return v

    def report(mask: np.ndarray, cap: float):
        """(value, where, which) over the pairs in ``mask``: a proven lower bound within ``gap``
        of the smallest exact distance found, or, when that exceeds ``cap``, a proven bound of
        at least ``cap - gap``."""
        if not mask.any():
            return math.inf, None, None
        ex = np.where(path.X & mask[None], path.D, np.inf)
        low = path.bounds(mask)
        value = min(float(low.min()), float(ex.min()))
        if np.isfinite(ex).any() and float(ex.min()) <= cap:
            i, j = _first_min(ex)
            return value, float(path.w[i]), scene.pair_names(int(j))
        i, j = _first_min(low)  # where the bound is lowest
        return value, float((path.w[i] + path.w[i + 1]) / 2), scene.pair_names(int(j))

    (d_o, w_o, which_o), (d_s, w_s, which_s) = (report(mask, cap) for mask, cap in classes)
    return LegCollision(True, d_o, w_o, which_o, "", int(path.computed.sum()), d_o, d_s, w_s, which_s)


#: values this close to a minimum tie with it, mm (far below the 0.001 mm of the output)
_TIE_MM = 1e-4


def _first_min(A: np.ndarray) -> tuple[int, int]:
    """(row, column) of the first entry of ``A`` (m, n), in row order (along the path), within
    ``_TIE_MM`` of its minimum. A pair at a constant distance (the spindle against the wrist) has
    its minimum at many points that differ only by rounding: the compiled and the numpy forward
    kinematics (equal to ~1e-9) must still name the same one."""
    flat = A.ravel()
    k = int(np.flatnonzero(flat <= flat.min() + _TIE_MM)[0])
    return k // A.shape[1], k % A.shape[1]


def _sparse(need: np.ndarray) -> np.ndarray:
    """Of the (point, pair) entries in ``need`` (m, npairs), every ``_STRIDE``-th of each pair's
    (all of a pair's when it needs few): the others may be settled by the carried bounds."""
    rank = np.cumsum(need, axis=0) - 1
    keep = need & (rank % _STRIDE == 0)
    few = need.sum(axis=0) <= _STRIDE
    keep[:, few] = need[:, few]
    return keep


def _seed(path: _Path, scene: Scene, masks) -> None:
    """A first exact distance per class of pairs where the (cheap, tight) projection bound is
    lowest: the minimum is most likely there, and every piece clear of it is then left alone.
    (at up to 16 points along the path: the seed only has to be good, not best)"""
    m = len(path.w)
    some = np.zeros(m, bool)
    some[np.linspace(0, m - 1, min(16, m)).round().astype(int)] = True
    loose = ~path.X & some[:, None]
    I, K = np.nonzero(loose)
    if len(I):
        path.D[I, K] = np.maximum(path.D[I, K], _separation(scene, path.R, path.t, path.c, I, K))
    one = np.zeros(path.D.shape, bool)
    for mask in masks:
        if not mask.any():
            continue
        ex = np.where(path.X & mask[None], path.D, np.inf)
        cand = np.where(loose & mask[None], path.D, np.inf)
        i, j = _first_min(cand)
        if cand[i, j] < ex.min():
            one[i, j] = True
    if one.any():
        path.evaluate(one, np.full(len(scene.pa), np.inf))
