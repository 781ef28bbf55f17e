"""Pinocchio adapter: forward and inverse kinematics of the cell's robot, in mm and degrees.

Metres and radians exist only inside this module (Pinocchio's units); every public function takes
and returns mm and degrees. A joint vector q holds, per joint, degrees for a revolute joint and
mm for a prismatic one (a linear track): ``to_model`` / ``from_model`` are the one place where
it becomes Pinocchio's radians and metres (``RobotModel.scale``). A TCP pose is
``(x, y, z, yaw, pitch, roll)``: mm in the world (workpiece) frame, degrees in the cell's Euler convention (``geometry.rotation_from_euler``).

The frame chain is ``world <- base (RobotSpec.base) <- model root ... tool_frame <- TCP
(RobotSpec.tcp)``. Functions are free functions over a small ``RobotModel`` (pyroboplan style);
the model is read-only, its ``data`` is a reusable scratch buffer (so one ``RobotModel`` must not
be used from two threads at once).

Inverse kinematics is damped least squares on the SE(3) log error (Newton steps through
``Jlog6``), joint limits enforced by projection after every step. Along a straight leg each
sample is warm-started from the previous one, which needs one or two iterations.
"""
from __future__ import annotations

import contextlib
import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin
from scipy.linalg import lapack
from scipy.spatial.transform import Rotation, Slerp

from planner.io.urdf_check import check_urdf
from planner.model import geometry as geo
from planner.model.cell import Pose, RobotSpec
from planner.model.errors import Code, WspcError
from planner.robot import ik_kernel

__all__ = [
    "JointPath",
    "KinematicsOptions",
    "LinkGeometry",
    "RobotModel",
    "example_robot_data_dir",
    "frame_transforms",
    "from_model",
    "ik_along_segment",
    "ik_solutions",
    "joint_axes",
    "joint_positions",
    "joint_transforms",
    "joint_transforms_many",
    "load_robot",
    "manipulability",
    "segment_samples",
    "solve_ik",
    "tcp_pose",
    "tcp_positions",
    "tcp_transform",
    "to_model",
    "tool_mount",
    "ur5_urdf_path",
]

_MM = 1e-3  # mm -> m


@dataclass(frozen=True)
class KinematicsOptions:
    """Options of the IK stage. No mutable defaults; units in each field's doc."""

    #: Largest TCP travel between two IK samples of a straight leg, mm.
    eef_step_mm: float = 2.0
    #: Largest TCP rotation between two IK samples of a straight leg, degrees.
    eef_step_deg: float = 2.0
    #: Largest change of any revolute joint between two successive samples, degrees (absolute).
    #: A bigger step is a configuration flip or a near-singular sweep: the leg is refused.
    max_joint_step_deg: float = 10.0
    #: The same for a prismatic joint (a linear track), mm: a rail that moves more than this
    #: while the TCP moves ``eef_step_mm`` is a near-singular sweep too.
    max_joint_step_mm: float = 50.0
    #: Smallest Yoshikawa manipulability sqrt(det(J J^T)) accepted along a leg, with J the 6x6
    #: Jacobian of the tool frame (linear part in m/rad, angular in rad/rad, so the value is in
    #: m^3). A UR5 in ordinary poses has ~1e-2; the wrist singularity (A5 = 0) gives 0.
    min_manipulability: float = 1e-3
    #: IK convergence: position error, mm.
    tol_mm: float = 1e-3
    #: IK convergence: orientation error, degrees.
    tol_deg: float = 1e-3
    #: Damping of the least-squares step (lambda^2 added to J J^T; J in m and rad).
    damping: float = 1e-6
    #: Newton iterations for a warm-started sample.
    max_iter_warm: int = 12
    #: Newton iterations for each cold restart.
    max_iter_cold: int = 100
    #: Number of cold restarts (seeds) tried when a pose is solved without a warm start.
    restarts: int = 24
    #: Seed of the deterministic random restarts.
    seed: int = 0


@dataclass(frozen=True, eq=False)
class LinkGeometry:
    """One ``<collision>`` element of the URDF, as plain data (read from Pinocchio's collision
    GeometryModel).

    ``kind``: "mesh" | "box" | "sphere" | "cylinder" | "capsule"; ``size`` mm: box full edge
    lengths (3,), sphere (radius,), cylinder / capsule (radius, length) along local z;
    ``mesh_path`` (resolved file) and ``scale`` (3,) for meshes (the file's own units, metres for
    URDF meshes, times ``scale``, are converted to mm by the mesh loader). Placed at ``R`` (3, 3),
    ``t`` (3,) mm in the frame of joint ``joint`` (Pinocchio joint index; 0 is the fixed base).
    """

    name: str
    link: str
    joint: int
    R: np.ndarray
    t: np.ndarray
    kind: str
    size: tuple[float, ...] = ()
    mesh_path: str = ""
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)


@dataclass(frozen=True, eq=False)
class RobotModel:
    """A loaded robot: Pinocchio model and a scratch ``data``, the tool frame, the base and TCP
    placements (Pinocchio SE3, metres) and the joint limits.

    Joint values are public units per joint: degrees for a revolute joint, mm for a prismatic
    one (``prismatic`` (n,) bool); ``scale`` (n,) is the factor public -> Pinocchio (pi/180, or
    1e-3 for mm -> m). The ``_deg`` names of the limits predate prismatic joints: their values
    are in the same public units (mm and mm/s on a prismatic joint)."""

    name: str
    model: pin.Model
    data: pin.Data
    frame_id: int
    base: pin.SE3  # world <- model root
    tcp: pin.SE3  # tool_frame <- TCP
    lower_deg: np.ndarray  # (n,) deg, or mm on a prismatic joint
    upper_deg: np.ndarray  # (n,) deg, or mm on a prismatic joint
    convention: str = geo.DEFAULT_CONVENTION
    spec: RobotSpec = field(default_factory=RobotSpec)
    # cached inverses, metres
    base_inv: pin.SE3 = field(default=None, repr=False)
    tcp_inv: pin.SE3 = field(default=None, repr=False)
    #: the URDF's collision elements (after locking joints)
    geometry: tuple[LinkGeometry, ...] = ()
    #: joint index -> parent joint index (Pinocchio's tree; 0 is the fixed base)
    parents: tuple[int, ...] = ()
    #: link-name pairs the SRDF disables (each pair sorted), empty without an SRDF
    disabled_pairs: frozenset = frozenset()
    #: joint names of the (reduced) model, in q order
    joint_names: tuple[str, ...] = ()
    #: the URDF's joint velocity limits (n,), deg/s or mm/s (inf where the URDF gives none)
    velocity_limit_deg_s: np.ndarray = field(default=None, repr=False)
    #: (n,) bool: the joint is prismatic (its q is mm)
    prismatic: np.ndarray = field(default=None, repr=False)
    #: (n,) public -> Pinocchio factor per joint: pi/180 (deg -> rad) or 1e-3 (mm -> m)
    scale: np.ndarray = field(default=None, repr=False)
    #: (n,) Pinocchio -> public factor: 180/pi or 1000
    unscale: np.ndarray = field(default=None, repr=False)

    @property
    def nq(self) -> int:
        return int(self.model.nq)

    @property
    def start_joints(self) -> np.ndarray | None:
        return None if self.spec.start_joints is None else np.asarray(self.spec.start_joints, float)


@dataclass(frozen=True, eq=False)
class JointPath:
    """The result of following a straight leg with IK.

    ``q``: (k, n) deg / mm, the samples solved so far (all of them when ``ok``); ``s``: (k,) the
    leg parameter of each sample in [0, 1]; ``max_joint_step_deg``: largest absolute change of a
    revolute joint between successive samples (``max_joint_step_mm``: of a prismatic joint, 0
    without one); ``min_manipulability``: smallest Yoshikawa measure seen
    (m^3, see ``KinematicsOptions``). When refused, ``reason`` says why, ``code`` is the error
    code that fits (604 unreachable, 0 for a joint jump or a singularity, which are not input
    errors) and ``where`` is the leg parameter of the offending sample.
    """

    ok: bool
    q: np.ndarray
    s: np.ndarray
    max_joint_step_deg: float
    min_manipulability: float
    reason: str = ""
    where: float | None = None
    code: int = 0
    max_joint_step_mm: float = 0.0

    @property
    def q_end(self) -> np.ndarray:
        return self.q[-1]


# -- loading ----------------------------------------------------------------------------------
def ur5_urdf_path() -> Path:
    """The UR5 URDF shipped by example-robot-data (it installs no Python module, only files)."""
    roots = [Path(p) for p in os.environ.get("CMEEL_PREFIX", "").split(os.pathsep) if p]
    roots += [Path(p) / "cmeel.prefix" for p in sys.path if p]
    roots += [parent for parent in Path(pin.__file__).resolve().parents if parent.name == "cmeel.prefix"]
    for root in roots:
        p = root / "share" / "example-robot-data" / "robots" / "ur_description" / "urdf" / "ur5_robot.urdf"
        if p.is_file():
            return p
    raise WspcError(Code.URDF_LOAD, "the UR5 URDF of example-robot-data is not installed")


def example_robot_data_dir() -> Path:
    """The ``share`` directory that holds ``example-robot-data/robots/...`` (the package root
    that URDF ``package://example-robot-data/...`` mesh names resolve against)."""
    return ur5_urdf_path().parents[4]


def _se3(pose: Pose, convention: str) -> pin.SE3:
    R = geo.rotation_from_euler(pose.as_tuple()[3:], convention)
    return pin.SE3(np.ascontiguousarray(R), np.asarray(pose.as_tuple()[:3], float) * _MM)


@contextlib.contextmanager
def _quiet_stderr():
    """Silence native prints (urdfdom, assimp) on file descriptor 2 while parsing: they are not
    for the user; failures reach the user as a WspcError instead."""
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):  # no real fd 2 (embedded interpreter): nothing to silence
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def _package_dirs(path: Path) -> list[str]:
    """Where ``package://NAME/...`` mesh names may resolve: example-robot-data's share directory
    and the URDF's own ancestors (a ROS package layout ``NAME/urdf/robot.urdf``)."""
    dirs = [str(p) for p in list(path.resolve().parents)[:4]]
    try:
        dirs.insert(0, str(example_robot_data_dir()))
    except WspcError:
        pass
    return dirs


def _geometry_data(model: pin.Model, gmodel) -> tuple[LinkGeometry, ...]:
    out = []
    for g in gmodel.geometryObjects:
        geom = g.geometry
        kind = type(geom).__name__
        M = g.placement
        link = model.frames[g.parentFrame].name if g.parentFrame < len(model.frames) else g.name
        common = dict(name=g.name, link=link, joint=int(g.parentJoint), R=np.array(M.rotation),
                      t=np.array(M.translation) / _MM)
        if kind.startswith("BVH") or kind == "Convex" or g.meshPath not in ("", "BOX", "SPHERE", "CYLINDER", "CAPSULE"):
            out.append(LinkGeometry(kind="mesh", mesh_path=str(g.meshPath),
                                    scale=tuple(float(x) for x in g.meshScale), **common))
        elif kind == "Box":
            out.append(LinkGeometry(kind="box", size=tuple(float(2 * x / _MM) for x in geom.halfSide), **common))
        elif kind == "Sphere":
            out.append(LinkGeometry(kind="sphere", size=(float(geom.radius / _MM),), **common))
        elif kind in ("Cylinder", "Capsule"):
            out.append(LinkGeometry(kind=kind.lower(), size=(float(geom.radius / _MM),
                                                              float(2 * geom.halfLength / _MM)), **common))
        else:
            raise WspcError(Code.URDF_LOAD, f"collision element {g.name!r}: unsupported geometry {kind}")
    return tuple(out)


def _srdf_pairs(model: pin.Model, gmodel, srdf: str | None) -> frozenset:
    """Link-name pairs an SRDF disables (``<disable_collisions link1 link2>``), via Pinocchio's
    own SRDF reader: all pairs minus the ones it removes."""
    if not srdf or len(gmodel.geometryObjects) < 2:
        return frozenset()
    if not Path(srdf).is_file():
        raise WspcError(Code.URDF_LOAD, f"robot SRDF {srdf!r} does not exist", file=str(srdf))
    gm = gmodel.copy()
    gm.addAllCollisionPairs()
    before = {(p.first, p.second) for p in gm.collisionPairs}
    try:
        with _quiet_stderr():
            pin.removeCollisionPairs(model, gm, str(srdf))
    except Exception as exc:
        raise WspcError(Code.URDF_LOAD, f"robot SRDF cannot be read: {exc}", file=str(srdf)) from None
    after = {(p.first, p.second) for p in gm.collisionPairs}
    names = [model.frames[g.parentFrame].name for g in gm.geometryObjects]
    return frozenset(tuple(sorted((names[a], names[b]))) for a, b in before - after)


def default_srdf_path(urdf: Path) -> Path | None:
    """The SRDF example-robot-data ships for its UR5 (the default robot), else None."""
    if urdf.name == "ur5_robot.urdf":
        p = urdf.parents[1] / "srdf" / "ur5.srdf"
        return p if p.is_file() else None
    return None


def robot_file(name: str) -> Path:
    """A URDF/SRDF path; ``"example-robot-data:<path under robots/>"`` names a file of the
    installed example-robot-data package."""
    prefix = "example-robot-data:"
    if name.startswith(prefix):
        return example_robot_data_dir() / "example-robot-data" / "robots" / name[len(prefix):]
    return Path(name)


def load_robot(spec: RobotSpec | None = None, convention: str = geo.DEFAULT_CONVENTION) -> RobotModel:
    """Load the robot of ``spec`` (None or ``urdf=None``: the UR5 of example-robot-data) with its
    collision geometry (the URDF's ``<collision>`` elements) and the SRDF's disabled pairs.

    ``spec.locked_joints`` (joint name -> value, deg or mm) are removed from the model at that
    value (Pinocchio's reduced model). Raises ``WspcError`` 601 when the URDF (or SRDF, or a
    mesh) cannot be found or loaded, 602 when ``tool_frame`` is not a frame of the model, and the
    codes of ``planner.io.urdf_check.check_urdf``.
    """
    spec = spec or RobotSpec()
    path = robot_file(spec.urdf) if spec.urdf else ur5_urdf_path()
    if not os.path.lexists(path):
        raise WspcError(Code.URDF_LOAD, f"robot URDF {str(path)!r} does not exist", file=str(path))
    check_urdf(path)  # the input boundary: file kind, loops, size, links, depth, limits, meshes
    try:
        with _quiet_stderr():
            model = pin.buildModelFromUrdf(str(path))
            gmodel = pin.buildGeomFromUrdf(model, str(path), pin.GeometryType.COLLISION,
                                           package_dirs=_package_dirs(path))
    except Exception as exc:  # pinocchio raises ValueError/RuntimeError with urdfdom's text
        raise WspcError(Code.URDF_LOAD, f"robot URDF cannot be loaded: {exc}", file=str(path)) from None
    locked = dict(getattr(spec, "locked_joints", ()) or ())
    if locked:
        model, gmodel = _lock_joints(model, gmodel, locked, path)
    if model.nq != model.nv or model.nq == 0:
        raise WspcError(Code.URDF_LOAD, f"robot URDF {path.name}: only serial arms of revolute/prismatic "
                             f"joints are supported (nq={model.nq}, nv={model.nv})", file=str(path))
    if not model.existFrame(spec.tool_frame):
        names = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
        raise WspcError(Code.UNKNOWN_FRAME, f"tool frame {spec.tool_frame!r} is not in the robot model "
                             f"(body frames: {', '.join(names)})", file=str(path))
    if spec.start_joints is not None and len(spec.start_joints) != model.nq:
        # the checker names axes A1..An from this count before the model is loaded
        raise WspcError(Code.CELL_BAD_VALUE, f"robot.start_joints has {len(spec.start_joints)} values, "
                        f"the robot model has {model.nq} joints (after locked_joints)", file=spec.urdf)
    fid = model.getFrameId(spec.tool_frame)
    prismatic, scale = _joint_scale(model)
    with np.errstate(over="ignore"):  # a limit of +-max float stays infinite
        lo = np.asarray(model.lowerPositionLimit, float) / scale
        hi = np.asarray(model.upperPositionLimit, float) / scale
    # A URDF without limits gives +-inf or +-max float: keep them, but cap random seeds later.
    base = _se3(spec.base, convention)
    tcp = _se3(spec.tcp, convention)
    srdf = robot_file(spec.srdf) if spec.srdf else default_srdf_path(path)
    return RobotModel(spec.name, model, model.createData(), fid, base, tcp, lo, hi, convention,
                      spec, base.inverse(), tcp.inverse(), _geometry_data(model, gmodel),
                      tuple(int(p) for p in model.parents), _srdf_pairs(model, gmodel, srdf),
                      tuple(model.names[1:]), _velocity_limits(model, scale), prismatic, scale,
                      np.where(prismatic, 1 / _MM, 180 / math.pi))


def _joint_scale(model) -> tuple[np.ndarray, np.ndarray]:
    """Per q index: ``prismatic`` (nq,) bool and the factor public -> Pinocchio units (pi/180
    for a revolute joint's degrees, 1e-3 for a prismatic joint's mm)."""
    prismatic = np.zeros(model.nq, bool)
    for j in model.joints[1:]:
        if j.nq == 1 and _is_prismatic(j):
            prismatic[j.idx_q] = True
    return prismatic, np.where(prismatic, _MM, math.pi / 180)


def to_model(robot: RobotModel, q) -> np.ndarray:
    """Public joint values (deg / mm per joint), shape (n,) or (k, n), -> Pinocchio's (rad / m)."""
    return np.asarray(q, dtype=float) * robot.scale


def from_model(robot: RobotModel, q) -> np.ndarray:
    """Pinocchio's joint values (rad / m), shape (n,) or (k, n), -> public ones (deg / mm)."""
    # times the exact inverse (180/pi), so that revolute values are bit-identical to np.degrees
    return np.asarray(q, dtype=float) * robot.unscale


def _velocity_limits(model, scale: np.ndarray) -> np.ndarray:
    v = np.asarray(model.velocityLimit, float) / scale
    return np.where((v > 0) & np.isfinite(v) & (v < 1e12), v, np.inf)


def _is_prismatic(joint_model) -> bool:
    """Pinocchio names an axis-aligned prismatic joint JointModelPX/PY/PZ (e.g. the Panda's
    first finger) and any other JointModelPrismaticUnaligned."""
    name = joint_model.shortname()
    return name in ("JointModelPX", "JointModelPY", "JointModelPZ") or "Prismatic" in name


def _lock_joints(model, gmodel, locked: dict, path: Path):
    """Pinocchio's reduced model with ``locked`` joints (name -> deg, or mm when prismatic)."""
    q_ref = pin.neutral(model)
    ids = []
    for name, value in locked.items():
        if not model.existJointName(name):
            raise WspcError(Code.URDF_LOAD, f"locked joint {name!r} is not a joint of {path.name} "
                            f"(joints: {', '.join(model.names[1:])})", file=str(path))
        jid = model.getJointId(name)
        j = model.joints[jid]
        if j.nq != 1:
            raise WspcError(Code.URDF_LOAD, f"locked joint {name!r}: only 1-dof joints can be locked",
                            file=str(path))
        q_ref[j.idx_q] = float(value) * (_MM if _is_prismatic(j) else math.pi / 180)
        ids.append(jid)
    return pin.buildReducedModel(model, gmodel, ids, q_ref)


# -- forward kinematics -----------------------------------------------------------------------
def _check_q(robot: RobotModel, q_deg) -> np.ndarray:
    q = np.asarray(q_deg, dtype=float)
    if q.shape != (robot.nq,):
        raise WspcError(Code.BAD_JOINTS, f"joint vector must have {robot.nq} values, got shape {q.shape}")
    if not np.all(np.isfinite(q)):
        raise WspcError(Code.BAD_JOINTS, "joint vector holds NaN or infinity")
    return q


def _fk_rad(robot: RobotModel, q_rad: np.ndarray) -> pin.SE3:
    """World <- TCP for radians, metres (uses and overwrites ``robot.data``)."""
    pin.forwardKinematics(robot.model, robot.data, q_rad)
    return robot.base * pin.updateFramePlacement(robot.model, robot.data, robot.frame_id) * robot.tcp


def tcp_transform(robot: RobotModel, q_deg) -> tuple[np.ndarray, np.ndarray]:
    """World pose of the TCP as ``(R (3, 3), p (3,) mm)``."""
    M = _fk_rad(robot, to_model(robot, _check_q(robot, q_deg)))
    return M.rotation.copy(), M.translation / _MM


def tcp_pose(robot: RobotModel, q_deg) -> np.ndarray:
    """(6,) x, y, z mm and yaw, pitch, roll degrees of the TCP in the world, cell convention."""
    R, p = tcp_transform(robot, q_deg)
    return np.concatenate([p, geo.euler_from_rotation(R, robot.convention)])


def tcp_positions(robot: RobotModel, Q_deg) -> np.ndarray:
    """TCP positions for many configurations. Q_deg (k, n) deg / mm -> (k, 3) mm, world."""
    Q = to_model(robot, np.atleast_2d(np.asarray(Q_deg, dtype=float)))
    if Q.shape[1] != robot.nq:
        raise WspcError(Code.BAD_JOINTS, f"joint vectors must have {robot.nq} values, got shape {Q.shape}")
    out = np.empty((len(Q), 3))
    for i, q in enumerate(Q):
        out[i] = _fk_rad(robot, q).translation
    return out / _MM


def joint_positions(robot: RobotModel, q_deg) -> np.ndarray:
    """World positions (k, 3) mm of the base, every joint frame, the tool flange and the TCP, in
    chain order; coincident frames (UR wrist joints share origins) are dropped."""
    q = to_model(robot, _check_q(robot, q_deg))
    pin.forwardKinematics(robot.model, robot.data, q)
    pts = [np.asarray(robot.base.translation)]
    pts += [np.asarray((robot.base * robot.data.oMi[j]).translation)
            for j in range(1, robot.model.njoints)]
    pts.append(np.asarray((robot.base * pin.updateFramePlacement(robot.model, robot.data,
                                                                  robot.frame_id)).translation))
    pts = np.array(pts) / _MM
    pts = np.vstack([pts, tcp_pose(robot, q_deg)[:3]])
    keep = np.r_[True, np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-6]
    return pts[keep]


def reach_bounds(model, joints, radii) -> np.ndarray:
    """r_jb (n_bodies, nq) mm: for a body rigidly attached to joint ``joints[b]`` with every point
    within ``radii[b]`` mm of that joint's origin, a bound on the distance of its points from the
    axis of each joint up the chain (the Lipschitz constants of the continuous clearance bound),
    per unit of Pinocchio's q: mm/rad for a revolute joint, mm/m (1000) for a prismatic one.
    ``model`` is the robot's kinematic model (``RobotModel.model``)."""
    out = np.zeros((len(joints), model.nq))
    for k, (j, acc) in enumerate(zip(joints, radii)):
        # walk up the chain: the distance from joint i's origin grows by each placement passed
        while j > 0:
            iq, nqj = model.joints[j].idx_q, model.joints[j].nq
            # a prismatic joint moves every point by exactly its travel (1000 mm per metre)
            if _is_prismatic(model.joints[j]):
                out[k, iq:iq + nqj] = 1 / _MM
                # ... and moves them away from the joints above by up to its largest travel
                acc += float(np.abs(np.r_[model.lowerPositionLimit[iq:iq + nqj],
                                          model.upperPositionLimit[iq:iq + nqj]]).max()) / _MM
            else:
                out[k, iq:iq + nqj] = acc
            acc += float(np.linalg.norm(model.jointPlacements[j].translation)) / _MM
            j = model.parents[j]
    return out


def frame_transforms(robot: RobotModel, q_deg, frame_ids) -> list[tuple[np.ndarray, np.ndarray]]:
    """World placements ``(R, p mm)`` of several model frames at one configuration."""
    pin.forwardKinematics(robot.model, robot.data, to_model(robot, q_deg))
    out = []
    for fid in frame_ids:
        M = robot.base * pin.updateFramePlacement(robot.model, robot.data, fid)
        out.append((M.rotation, M.translation / _MM))
    return out


def joint_transforms(robot: RobotModel, q_deg) -> tuple[np.ndarray, np.ndarray]:
    """World placements of every joint frame: ``R`` (njoints, 3, 3), ``t`` (njoints, 3) mm;
    index 0 is the robot's base (the fixed links' frame)."""
    pin.forwardKinematics(robot.model, robot.data, to_model(robot, _check_q(robot, q_deg)))
    n = robot.model.njoints
    R = np.empty((n, 3, 3))
    t = np.empty((n, 3))
    for j in range(n):
        M = robot.base * robot.data.oMi[j]
        R[j] = M.rotation
        t[j] = M.translation
    return R, t / _MM


@dataclass(frozen=True, eq=False)
class _Chain:
    """The model's kinematic tree as arrays, for FK in numpy: per joint j >= 1 its parent, its
    placement in the parent (``R`` (nj, 3, 3), ``t`` (nj, 3) m), its unit ``axis`` (nj, 3) in
    its own frame, whether it is ``prismatic`` and its q index ``iq``; ``K``, ``K2`` (nj, 3, 3)
    the axis' cross-product matrix and its square (Rodrigues: Rz = I + sin K + (1 - cos) K2)."""

    parents: np.ndarray
    R: np.ndarray
    t: np.ndarray
    axis: np.ndarray
    prismatic: np.ndarray
    iq: np.ndarray
    K: np.ndarray
    K2: np.ndarray


_CHAINS: dict = {}


def _chain(robot: RobotModel) -> _Chain | None:
    """The robot's chain (cached per model), or None when a joint is neither a revolute nor a
    prismatic joint about an axis through its origin (then FK stays with Pinocchio)."""
    hit = _CHAINS.get(id(robot.model))
    if hit is not None and hit[0] is robot.model:
        return hit[1]
    model = robot.model
    data = model.createData()
    pin.computeJointJacobians(model, data, pin.neutral(model))
    nj = model.njoints
    R, t = np.zeros((nj, 3, 3)), np.zeros((nj, 3))
    axis, prismatic, iq = np.zeros((nj, 3)), np.zeros(nj, bool), np.zeros(nj, int)
    chain: _Chain | None = None
    ok = True
    for j in range(1, nj):
        jm = model.joints[j]
        if jm.nq != 1 or jm.nv != 1:
            ok = False
            break
        S = pin.getJointJacobian(model, data, j, pin.LOCAL)[:, jm.idx_v]  # (v, w) in its frame
        v, w = S[:3], S[3:]
        if abs(np.linalg.norm(w) - 1) < 1e-9 and np.linalg.norm(v) < 1e-9:
            axis[j] = w
        elif np.linalg.norm(w) < 1e-9 and abs(np.linalg.norm(v) - 1) < 1e-9:
            axis[j], prismatic[j] = v, True
        else:
            ok = False
            break
        M = model.jointPlacements[j]
        R[j], t[j], iq[j] = M.rotation, M.translation, jm.idx_q
    if ok:
        K = np.zeros((nj, 3, 3))
        K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
        K -= K.transpose(0, 2, 1)
        chain = _Chain(np.asarray(model.parents, int), R, t, axis, prismatic, iq, K, K @ K)
    _CHAINS[id(model)] = (model, chain)
    return chain


def joint_axes(robot: RobotModel) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Per q index: ``(joint index (nq,), unit axis in that joint's frame (nq, 3), prismatic
    (nq,) bool)``; None when the model has a joint of another kind (see ``_chain``)."""
    ch = _chain(robot)
    if ch is None:
        return None
    order = np.argsort(ch.iq[1:]) + 1
    return order, ch.axis[order], ch.prismatic[order]


def joint_transforms_many(robot: RobotModel, Q_deg) -> tuple[np.ndarray, np.ndarray]:
    """``joint_transforms`` for many configurations at once: Q_deg (k, n) (the same angle
    convention as ``joint_transforms``) -> ``R`` (k, njoints, 3, 3), ``t`` (k, njoints, 3) mm,
    world frame. numpy over the k configurations (Rodrigues per joint), or the compiled loop of
    ``ik_kernel`` once it is loaded (equal to rounding); Pinocchio per configuration when the
    model has a joint that ``_chain`` does not cover."""
    Q = np.atleast_2d(np.asarray(Q_deg, dtype=float))
    if Q.ndim != 2 or Q.shape[1] != robot.nq:
        raise WspcError(Code.BAD_JOINTS, f"joint vectors must have {robot.nq} values, got shape {Q.shape}")
    Q = to_model(robot, Q)
    ch = _chain(robot)
    k, nj = len(Q), robot.model.njoints
    if ch is None:
        out = [joint_transforms(robot, from_model(robot, q)) for q in Q]
        return np.stack([o[0] for o in out]).reshape(k, nj, 3, 3), np.stack([o[1] for o in out]).reshape(k, nj, 3)
    if ik_kernel.loaded():  # compiled, the same composition per configuration
        kc = _kernel_chain(robot)
        R, t = ik_kernel.fk_many(Q, *kc[:6], np.array(robot.base.rotation), np.array(robot.base.translation))
        return R, t / _MM
    R = np.empty((k, nj, 3, 3))
    t = np.empty((k, nj, 3))
    R[:, 0] = robot.base.rotation
    t[:, 0] = robot.base.translation
    for j in range(1, nj):
        p, th = ch.parents[j], Q[:, ch.iq[j]]
        Rp = R[:, p] @ ch.R[j]
        t[:, j] = R[:, p] @ ch.t[j] + t[:, p]
        if ch.prismatic[j]:
            R[:, j] = Rp
            t[:, j] += (Rp @ ch.axis[j]) * th[:, None]
        else:  # Rp @ (I + sin K + (1 - cos) K2), without forming the rotation
            s, c = np.sin(th)[:, None, None], (1 - np.cos(th))[:, None, None]
            R[:, j] = Rp + s * (Rp @ ch.K[j]) + c * (Rp @ ch.K2[j])
    return R, t / _MM


def tool_mount(robot: RobotModel) -> tuple[int, np.ndarray, np.ndarray]:
    """Where the TCP is fixed: ``(joint index, R (3, 3), t (3,) mm)`` of the TCP in that joint's
    frame (tool frame placement times ``RobotSpec.tcp``)."""
    f = robot.model.frames[robot.frame_id]
    M = f.placement * robot.tcp
    return int(f.parentJoint), np.array(M.rotation), np.array(M.translation) / _MM


def manipulability(robot: RobotModel, q_deg) -> float:
    """Yoshikawa measure sqrt(det(J J^T)) of the tool frame, J in m and rad (m^3)."""
    pin.computeJointJacobians(robot.model, robot.data, to_model(robot, _check_q(robot, q_deg)))
    J = pin.getFrameJacobian(robot.model, robot.data, robot.frame_id, pin.ReferenceFrame.LOCAL)
    return _yoshikawa(J)


_EYE6 = np.eye(6)


def _yoshikawa(J: np.ndarray) -> float:
    if J.shape[0] == J.shape[1]:
        lu = lapack.dgetrf(J)[0]  # |det J| = |prod diag(U)|, without numpy.linalg's overhead
        return abs(math.prod(lu.diagonal().tolist()))  # np.prod's order (left to right), cheaper
    return math.sqrt(max(float(np.linalg.det(J @ J.T)), 0.0))


# -- inverse kinematics -----------------------------------------------------------------------
def _target_in_model(robot: RobotModel, R_world: np.ndarray, p_world_mm: np.ndarray) -> pin.SE3:
    """The tool-frame placement (model root frame, metres) that puts the TCP at the world pose."""
    return robot.base_inv * pin.SE3(np.ascontiguousarray(R_world), p_world_mm * _MM) * robot.tcp_inv


def _newton(robot: RobotModel, oMdes: pin.SE3, q: np.ndarray, lo: np.ndarray, hi: np.ndarray,
            max_iter: int, tol_p: float, tol_r: float, damping: float, exact: bool = True):
    """Damped Newton on log6(oMf^-1 oMdes). q radians / metres (a modified copy is returned).

    Returns ``(q, ok, J)`` with J the LOCAL tool-frame Jacobian at the last linearisation point
    (at most one tiny Newton step from the returned q). ``exact`` maps the step through Jlog6
    (needed for large errors, i.e. cold starts); a warm sample's error is tiny and the plain
    Jacobian is enough there (``_newton_warm``, the same iterates with fewer calls).
    """
    return _newton_warm(robot.model, robot.data, robot.frame_id, oMdes, q, lo, hi, max_iter,
                        tol_p, tol_r, _EYE6 * damping, exact)


def _newton_warm(model, data, fid: int, oMdes: pin.SE3, q: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                 max_iter: int, tol_p: float, tol_r: float, eye: np.ndarray, exact: bool = False):
    """``_newton`` on Pinocchio's objects directly (the warm loop calls it per sample), with few
    calls: ``computeJointJacobians`` does the forward kinematics too (its placements are
    bit-identical to ``forwardKinematics``'), so one pass per iteration gives the error and,
    if needed, the Jacobian; the convergence test runs on Python floats. ``eye``: damping * I;
    ``exact``: the step through Jlog6 (cold starts)."""
    q = q.copy()
    J = None
    for it in range(max_iter + 1):
        pin.computeJointJacobians(model, data, q)
        iMd = pin.updateFramePlacement(model, data, fid).actInv(oMdes)
        err = pin.log6(iMd).vector
        e0, e1, e2, e3, e4, e5 = err.tolist()
        if math.sqrt(e0 * e0 + e1 * e1 + e2 * e2) < tol_p and math.sqrt(e3 * e3 + e4 * e4 + e5 * e5) < tol_r:
            if J is None:
                J = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL)
            return q, True, J
        if it == max_iter:
            break
        J = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL)
        # d/dq log6(oMf^-1 oMdes) = -Jlog6(oMdes^-1 oMf) J: the exact step solves Jl dq = err;
        # a warm sample's error is tiny and the plain Jacobian is enough there.
        Jl = pin.Jlog6(iMd.inverse()) @ J if exact else J
        # lapack's SPD solve directly: numpy.linalg.solve spends ~4 us in Python-side checks.
        A = Jl @ Jl.T + eye
        x, info = lapack.dposv(A, err)[1:]
        if info != 0:
            x = np.linalg.lstsq(A, err, rcond=None)[0]
        q += Jl.T @ x
        np.minimum(np.maximum(q, lo, out=q), hi, out=q)
    return q, False, J


def _limits_rad(robot: RobotModel) -> tuple[np.ndarray, np.ndarray]:
    return to_model(robot, robot.lower_deg), to_model(robot, robot.upper_deg)


def _tols(options: KinematicsOptions) -> tuple[float, float]:
    return options.tol_mm * _MM, math.radians(options.tol_deg)


def _as_pose6(pose) -> np.ndarray:
    if isinstance(pose, Pose):
        pose = pose.as_tuple()
    p = np.asarray(pose, dtype=float).reshape(-1)
    if p.shape != (6,):
        raise WspcError(Code.BAD_LOCATION, f"a pose is (x, y, z, yaw, pitch, roll), got {p.shape[0]} values")
    if not np.all(np.isfinite(p)):
        raise WspcError(Code.LOCATION_NOT_FINITE, "a pose holds NaN or infinity")
    return p


#: Half-width of the random IK seeds of a prismatic joint without finite limits, mm.
_SEED_RANGE_MM = 2000.0


def _cold_seeds(robot: RobotModel, q_seed_deg, options: KinematicsOptions) -> list[np.ndarray]:
    n = robot.nq
    seeds = []
    if q_seed_deg is not None:
        seeds.append(np.asarray(q_seed_deg, float))
    if robot.start_joints is not None and robot.start_joints.shape == (n,):
        seeds.append(robot.start_joints)
    rev = ~robot.prismatic
    # random seeds span a revolute joint's turn and a prismatic joint's range (capped at 2 m)
    cap = np.where(rev, 180.0, _SEED_RANGE_MM)
    lo = np.maximum(robot.lower_deg, -cap)
    hi = np.minimum(robot.upper_deg, cap)
    if rev.sum() == 6:  # the usual UR-style postures: elbow up/down, wrist flipped or not
        for s in ([0, -90, 90, -90, -90, 0], [0, -90, -90, 90, 90, 0], [0, -45, 90, -135, -90, 0],
                  [0, -135, -90, -45, 90, 0], [180, -90, 90, -90, -90, 0]):
            seed = (lo + hi) / 2  # a track (prismatic joint) at mid-range
            seed[rev] = s
            seeds.append(seed)
    rng = np.random.default_rng(options.seed)
    while len(seeds) < max(options.restarts, 1):
        seeds.append(rng.uniform(lo, hi))
    return [np.clip(s, robot.lower_deg, robot.upper_deg) for s in seeds[:max(options.restarts, 1)]]


def solve_ik(robot: RobotModel, pose6, q_seed_deg=None, options: KinematicsOptions | None = None,
             *, warm: bool = False) -> np.ndarray | None:
    """Joint angles (n,) degrees that put the TCP at ``pose6``, or None when none is found.

    pose6: (6,) x, y, z mm, yaw, pitch, roll deg (world, cell convention) or a ``Pose``.
    ``q_seed_deg`` is tried first. With ``warm=True`` only the seed is tried (a warm start along
    a path); otherwise the seed, the robot's start joints, a few standard postures and
    deterministic random restarts (``options.seed``) are tried in turn, and the solution closest
    to the seed (if any) among the first that converge is returned. Joint limits are respected.
    """
    options = options or KinematicsOptions()
    p = _as_pose6(pose6)
    oMdes = _target_in_model(robot, geo.rotation_from_euler(p[3:], robot.convention), p[:3])
    lo, hi = _limits_rad(robot)
    tol_p, tol_r = _tols(options)
    if warm:
        if q_seed_deg is None:
            raise ValueError("warm=True needs q_seed_deg")
        q, ok, _ = _newton(robot, oMdes, to_model(robot, np.clip(q_seed_deg, robot.lower_deg, robot.upper_deg)),
                           lo, hi, options.max_iter_warm, tol_p, tol_r, options.damping)
        return from_model(robot, q) if ok else None
    found = []
    for q in _cold_solutions(robot, oMdes, q_seed_deg, options):
        found.append(q)
        if q_seed_deg is None or len(found) >= 3:
            break
    if not found:
        return None
    if q_seed_deg is None:
        return found[0]
    ref = np.asarray(q_seed_deg, float)
    return min(found, key=lambda q: float(np.abs(q - ref).max()))


def _cold_solutions(robot: RobotModel, oMdes, q_seed_deg, options: KinematicsOptions):
    """Converged IK solutions (deg), one per cold seed that converges, in seed order."""
    lo, hi = _limits_rad(robot)
    tol_p, tol_r = _tols(options)
    for seed in _cold_seeds(robot, q_seed_deg, options):
        q, ok, _ = _newton(robot, oMdes, to_model(robot, seed), lo, hi, options.max_iter_cold,
                           tol_p, tol_r, options.damping)
        if ok:
            yield from_model(robot, q)


def ik_solutions(robot: RobotModel, pose6, q_seed_deg=None,
                 options: KinematicsOptions | None = None, distinct_deg: float = 1.0):
    """Distinct IK solutions (deg) for ``pose6`` (elbow up/down, wrist flipped ...), lazily, in
    the order of the cold seeds: ``q_seed_deg`` first, then the robot's start joints, standard
    postures and random restarts. For callers that need more than the first solution, e.g.
    one that does not collide with the cell."""
    options = options or KinematicsOptions()
    p = _as_pose6(pose6)
    oMdes = _target_in_model(robot, geo.rotation_from_euler(p[3:], robot.convention), p[:3])
    seen: list[np.ndarray] = []
    for q in _cold_solutions(robot, oMdes, q_seed_deg, options):
        if all(np.abs(q - o).max() > distinct_deg for o in seen):
            seen.append(q)
            yield q


def segment_samples(pose_from, pose_to, convention: str, options: KinematicsOptions):
    """Samples of a straight leg: ``s (k,)``, positions ``(k, 3)`` mm, rotations ``(k, 3, 3)``.

    Position is linear, orientation slerp (Ra exp(s log(Ra^T Rb)), the geodesic, as scipy's
    ``Slerp``, here by Rodrigues over all samples at once); k - 1 steps so that no step exceeds
    ``eef_step_mm`` nor ``eef_step_deg``.
    """
    a, b = _as_pose6(pose_from), _as_pose6(pose_to)
    Ra, Rb = geo.rotation_from_euler(np.stack([a[3:], b[3:]]), convention)
    # the relative rotation Ra^T Rb: sin(theta) * axis from its skew part, theta by atan2
    # (accurate at every angle)
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = (Ra.T @ Rb).tolist()
    sx, sy, sz = (m21 - m12) / 2, (m02 - m20) / 2, (m10 - m01) / 2
    sin_t = math.sqrt(sx * sx + sy * sy + sz * sz)
    theta = math.atan2(sin_t, (m00 + m11 + m22 - 1) / 2)
    dist = math.dist(a[:3], b[:3])
    n = max(1, math.ceil(max(dist / options.eef_step_mm, math.degrees(theta) / options.eef_step_deg) - 1e-9))
    s = np.arange(n + 1) * (1.0 / n)  # np.linspace(0, 1, n + 1), bit for bit, without its overhead
    s[-1] = 1.0
    P = a[:3] + s[:, None] * (b[:3] - a[:3])
    if sin_t == 0.0 and theta == 0.0:
        return s, P, np.broadcast_to(Ra, (n + 1, 3, 3)).copy()
    if theta > math.pi - 1e-3:  # near a half turn the skew part loses the axis: scipy's Slerp
        return s, P, Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([Ra, Rb])))(s).as_matrix()
    ux, uy, uz = sx / sin_t, sy / sin_t, sz / sin_t
    K = np.array([[0.0, -uz, uy], [uz, 0.0, -ux], [-uy, ux, 0.0]])
    RK = Ra @ K
    R = (Ra + np.sin(s * theta)[:, None, None] * RK
         + (1.0 - np.cos(s * theta))[:, None, None] * (RK @ K))
    return s, P, R


def ik_along_segment(robot: RobotModel, pose_from, pose_to, q_start,
                     options: KinematicsOptions | None = None) -> JointPath:
    """Follow the straight leg pose_from -> pose_to with IK, warm-starting every sample.

    pose_from, pose_to: (6,) mm / deg. q_start: (n,) deg / mm at (or near) pose_from; None solves
    pose_from cold first. The leg is sampled per ``segment_samples``. Returns a ``JointPath``:
    refused (``ok=False``, never None) when a sample is unreachable, when a revolute joint moves
    more than ``max_joint_step_deg`` between samples (a prismatic one more than
    ``max_joint_step_mm``), or when the manipulability falls below ``min_manipulability`` (a
    wrist, elbow or shoulder singularity); the first such sample decides.

    Where the time goes (per sample, usually one Newton step and one converged check): two
    Pinocchio FK passes (one with the joint Jacobians), two log6, one 6x6 LAPACK solve and one
    LU for the manipulability; the rest is kept off the per-sample path (targets, joint steps and
    the result built with numpy per leg, the checks on Python floats).
    """
    options = options or KinematicsOptions()
    s, P, R = segment_samples(pose_from, pose_to, robot.convention, options)
    n = robot.nq
    if q_start is None:
        q0 = solve_ik(robot, pose_from, None, options)
        if q0 is None:
            return JointPath(False, np.zeros((0, n)), s[:0], 0.0, 0.0,
                             "the start pose is unreachable", 0.0, 604)
    else:
        q0 = _check_q(robot, q_start)
    lo, hi = _limits_rad(robot)
    tol_p, tol_r = _tols(options)
    # per joint, model units (rad / m)
    jump = np.where(robot.prismatic, options.max_joint_step_mm * _MM, math.radians(options.max_joint_step_deg))
    # All targets at once: tool frame in the model root, metres.
    bR = robot.base_inv.rotation
    bt = robot.base_inv.translation
    tR_inv = robot.tcp_inv.rotation
    tt_inv = robot.tcp_inv.translation
    Rm = bR @ R @ tR_inv
    pm = (P * _MM) @ bR.T + bt + (R @ tt_inv) @ bR.T
    k = len(s)
    out = np.empty((k + 1, n))  # row 0: the start, row i + 1: sample i (model units)
    out[0] = to_model(robot, np.clip(q0, robot.lower_deg, robot.upper_deg))
    chain = _kernel_chain(robot) if ik_kernel.loaded() else None
    if chain is not None:
        kargs = (*chain, lo, hi, jump, tol_p, tol_r, options.damping, options.max_iter_warm,
                 options.min_manipulability)
    i, min_w = 0, math.inf
    while True:  # the compiled loop hands back the samples that need the exact fallback
        if chain is not None:
            status, i, min_w, w = ik_kernel.run(i, out, Rm, pm, *kargs, min_w)
            if status != ik_kernel.NEED_PY:
                break
        status, i, min_w, w = _interpreted_samples(robot, i, i + 1 if chain is not None else k, out, Rm, pm,
                                                   lo, hi, jump, tol_p, tol_r, options, min_w)
        if status != ik_kernel.DONE or i >= k:
            break
    if status == ik_kernel.DONE:
        return _joint_path(robot, True, out[1:], s, _steps(out), min_w)
    m = i + (status != ik_kernel.UNREACHABLE)  # samples solved: the refused one unless unreachable
    if status == ik_kernel.UNREACHABLE:
        reason, code = (f"unreachable at {100 * s[i]:.1f}% of the leg "
                        f"(x={P[i, 0]:.1f}, y={P[i, 1]:.1f}, z={P[i, 2]:.1f} mm)"), 604
    elif status == ik_kernel.JUMP:
        dq = np.abs(out[m] - out[m - 1])
        j = int(np.argmax(dq / jump))
        rev = ~robot.prismatic
        reason, code = (f"joint jump of {math.degrees(dq[rev].max()):.1f} deg (> {options.max_joint_step_deg:g}) "
                        if rev[j] else f"prismatic joint jump of {dq[j] / _MM:.1f} mm "
                        f"(> {options.max_joint_step_mm:g}) ") + f"at {100 * s[i]:.1f}% of the leg", 0
    else:
        reason, code = (f"near a singularity at {100 * s[i]:.1f}% of the leg (manipulability "
                        f"{w:.2e} < {options.min_manipulability:.0e})"), 0
    return _joint_path(robot, False, out[1:m + 1], s[:m], _steps(out[:m + 1]), min_w if m else 0.0,
                       reason, float(s[i]), code)


_KERNEL_CHAINS: dict = {}


def _kernel_chain(robot: RobotModel) -> tuple | None:
    """The chain arguments of ``ik_kernel.run`` (cached per model and tool frame): parents,
    placements, axes, prismatic, q indices, the joints that move the tool frame, its joint and
    placement (metres). None when ``_chain`` does not cover the model."""
    key = (id(robot.model), robot.frame_id)
    hit = _KERNEL_CHAINS.get(key)
    if hit is not None and hit[0] is robot.model:
        return hit[1]
    ch = _chain(robot)
    out = None
    if ch is not None:
        frame = robot.model.frames[robot.frame_id]
        fj = int(frame.parentJoint)
        support = np.array([j for j in robot.model.supports[fj] if j > 0], np.int64)
        out = (ch.parents.astype(np.int64), ch.R, ch.t, ch.axis, ch.prismatic, ch.iq.astype(np.int64),
               support, fj, np.array(frame.placement.rotation), np.array(frame.placement.translation))
    _KERNEL_CHAINS[key] = (robot.model, out)
    return out


def _interpreted_samples(robot: RobotModel, i0: int, i1: int, out: np.ndarray, Rm, pm, lo, hi,
                         jump: np.ndarray, tol_p: float, tol_r: float, options: KinematicsOptions,
                         min_w: float):
    """Samples i0..i1-1 of ``ik_along_segment`` with Pinocchio, into out[i + 1] (model units):
    the same contract as ``ik_kernel.run`` (``(status, i, min_w, w_i)``)."""
    model, data, fid = robot.model, robot.data, robot.frame_id
    eye = _EYE6 * options.damping
    max_iter = options.max_iter_warm
    jumps = jump.tolist()
    jump_all = jumps[0] if np.all(jump == jump[0]) else None  # one threshold: a max() suffices
    oMdes = pin.SE3.Identity()  # one target object, refilled per sample
    for i in range(i0, i1):
        oMdes.rotation = Rm[i]
        oMdes.translation = pm[i]
        q_prev = out[i]
        # Warm start by linear extrapolation of the last two samples: the prediction error is
        # second order in the step, so one Newton step usually converges.
        q_pred = q_prev if i < 2 else np.minimum(np.maximum(2.0 * q_prev - out[i - 1], lo), hi)
        q, ok, J = _newton_warm(model, data, fid, oMdes, q_pred, lo, hi, max_iter, tol_p, tol_r, eye)
        if not ok and i >= 2:
            q, ok, J = _newton(robot, oMdes, q_prev, lo, hi, max_iter, tol_p, tol_r,
                               options.damping, exact=True)
        if not ok:
            return ik_kernel.UNREACHABLE, i, min_w, 0.0
        out[i + 1] = q
        w = _yoshikawa(J)
        min_w = min(min_w, w)
        dq = (q - q_prev).tolist()
        if (max(map(abs, dq)) > jump_all if jump_all is not None
                else any(abs(d) > t for d, t in zip(dq, jumps))):
            return ik_kernel.JUMP, i, min_w, w
        if w < options.min_manipulability:
            return ik_kernel.SINGULAR, i, min_w, w
    return ik_kernel.DONE, i1, min_w, 0.0


def _steps(q_model: np.ndarray) -> np.ndarray:
    """(n,) the largest absolute change of each joint between successive rows (zeros for < 2)."""
    if len(q_model) < 2:
        return np.zeros(q_model.shape[1])
    return np.abs(np.diff(q_model, axis=0)).max(axis=0)


def _joint_path(robot: RobotModel, ok: bool, q_model: np.ndarray, s: np.ndarray, max_step: np.ndarray,
                min_w: float, reason: str = "", where: float | None = None, code: int = 0) -> JointPath:
    """A ``JointPath`` from model-unit samples and the per-joint largest steps (rad / m)."""
    step = from_model(robot, max_step)
    rev = ~robot.prismatic
    return JointPath(ok, from_model(robot, q_model), s, float(step[rev].max(initial=0.0)), min_w,
                     reason, where, code, float(step[robot.prismatic].max(initial=0.0)))
