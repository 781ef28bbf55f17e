"""The one entry point the router needs: is this straight MOVES leg physically feasible?

``make_context(cell)`` loads the robot and builds the FCL scene once per cell;
``verify_leg(ctx, pose_from, pose_to, q_start)`` follows the leg with IK (joint limits, joint
jumps, singularities) and checks the resulting joint path continuously against the obstacles.
The router calls it for every leg and vetoes a leg whose report is not ``ok``; the report's
``q_end`` is the warm start (``q_start``) of the next leg.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from planner.model.cell import Cell, RobotSpec
from planner.robot.collision import CollisionOptions, LegCollision, Scene, check_leg, conflict, make_scene
from planner.model.errors import Code, WspcError
from planner.robot.kinematics import JointPath, KinematicsOptions, RobotModel, ik_along_segment, ik_solutions, load_robot

__all__ = ["VerifyOptions", "RobotContext", "LegReport", "make_context", "verify_leg", "start_joints",
           "kinematics_for_cell", "max_tcp_speed"]


@dataclass(frozen=True)
class VerifyOptions:
    """Options of leg verification: one for IK, one for collisions."""

    kinematics: KinematicsOptions = field(default_factory=KinematicsOptions)
    collision: CollisionOptions = field(default_factory=CollisionOptions)
    #: Programmed Cartesian TCP speed of every move, mm/s; None: the cell's robot default
    #: (``RobotSpec.velocity_mm_s``).
    velocity_mm_s: float | None = None
    #: A move whose programmed speed would drive a joint past its URDF velocity limit is refused;
    #: with ``slow_down`` it is accepted at its highest feasible speed instead (the program then
    #: needs that lower speed for the move).
    slow_down: bool = False


@dataclass(frozen=True, eq=False)
class RobotContext:
    """Everything that is built once per cell: the robot model and the FCL scene."""

    cell: Cell
    robot: RobotModel
    scene: Scene
    options: VerifyOptions


@dataclass(frozen=True, eq=False)
class LegReport:
    """Verdict on one straight leg.

    ``ok``; ``stage``: "ik", "speed" or "collision" (which check refused it, "" when ok); ``reason``: one
    sentence; ``code``: an error code when the refusal is an input error (604 unreachable) else 0;
    ``q_path`` (k, n) deg (mm on a prismatic joint); ``q_end`` (n,) or None; ``max_joint_step_deg``;
    ``min_manipulability`` (m^3); ``min_clearance_mm``: the obstacle clearance of the whole
    continuous move (a proven lower bound, at most ``CollisionOptions.report_gap_mm`` below the
    true minimum; the offending distance when refused); ``where`` in [0, 1] along the leg and
    ``which`` (obstacle, part) of that minimum / collision; ``self_clearance_mm``,
    ``self_where``, ``self_which`` the same for the robot against itself and the tool against
    the arm (a proven lower bound within the same gap); ``guaranteed_clearance_mm`` the obstacle bound.
    """

    ok: bool
    stage: str
    reason: str
    q_path: np.ndarray
    max_joint_step_deg: float
    min_manipulability: float
    min_clearance_mm: float = float("inf")
    guaranteed_clearance_mm: float = float("inf")
    where: float | None = None
    which: tuple[str, str] | None = None
    code: int = 0
    self_clearance_mm: float = float("inf")
    self_where: float | None = None
    self_which: tuple[str, str] | None = None
    #: highest TCP speed at which no joint exceeds its URDF velocity limit along the move, mm/s
    max_tcp_speed_mm_s: float = float("inf")
    #: the speed the move is planned at (programmed, or lowered with ``slow_down``), mm/s
    speed_mm_s: float = float("nan")
    #: estimated duration at ``speed_mm_s`` (constant speed, no acceleration phases), s
    duration_s: float = 0.0
    #: largest step of a prismatic joint between samples, mm (0 without one)
    max_joint_step_mm: float = 0.0

    @property
    def q_end(self) -> np.ndarray | None:
        return self.q_path[-1] if self.ok and len(self.q_path) else None


def make_context(cell: Cell, options: VerifyOptions | None = None) -> RobotContext:
    """Load the cell's robot (the UR5 when ``cell.robot`` is None) and build its scene.
    Raises ``WspcError`` 601/602 (robot model) or 306 (a bad obstacle)."""
    options = options or VerifyOptions()
    spec = cell.robot or RobotSpec(name=cell.robot_name)
    robot = load_robot(spec, cell.convention)
    return RobotContext(cell, robot, make_scene(cell, robot, options.collision), options)


def start_joints(ctx: RobotContext, pose6, q_seed=None, what: str = "start") -> np.ndarray:
    """Joint angles (deg) at a pose, collision-free: the first IK solution, in seed order (the
    seed, the robot's start joints, standard postures, restarts), whose clearance meets the
    margin. Raises ``WspcError`` 604 when no IK solution exists, 603 when every one collides."""
    seed = q_seed if q_seed is not None else ctx.robot.start_joints
    tried = []
    for q in ik_solutions(ctx.robot, pose6, seed, ctx.options.kinematics):
        why = conflict(ctx.scene, ctx.robot, q)
        if why is None:
            return q
        tried.append(why)
    if not tried:
        raise WspcError(Code.UNREACHABLE, f"the robot cannot reach the {what} "
                             f"{np.round(np.asarray(pose6, float), 3).tolist()}")
    raise WspcError(Code.START_IN_COLLISION, f"at the {what} pose, {tried[0]} "
                         f"(and every one of the {len(tried)} IK solutions found collides)")


def verify_leg(ctx: RobotContext, pose_from, pose_to, q_start,
               options: VerifyOptions | None = None) -> LegReport:
    """Check one straight leg pose_from -> pose_to (each (6,) mm / deg) from joints ``q_start``
    (deg, None: solve pose_from cold). Never raises for an infeasible leg: the report says why."""
    options = options or ctx.options
    jp: JointPath = ik_along_segment(ctx.robot, pose_from, pose_to, q_start, options.kinematics)
    if not jp.ok:
        return LegReport(False, "ik", jp.reason, jp.q, jp.max_joint_step_deg, jp.min_manipulability,
                         where=jp.where, code=jp.code, max_joint_step_mm=jp.max_joint_step_mm)
    v_max, length = max_tcp_speed(ctx.robot, jp.q, pose_from, pose_to)
    v = options.velocity_mm_s or (ctx.robot.spec.velocity_mm_s if ctx.robot.spec else 100.0)
    speed_ok = v <= v_max * (1 + 1e-9)
    if not speed_ok and not options.slow_down:
        return LegReport(False, "speed", f"at {v:g} mm/s a joint would exceed its velocity limit "
                         f"(highest feasible TCP speed {v_max:.1f} mm/s)", jp.q, jp.max_joint_step_deg,
                         jp.min_manipulability, max_tcp_speed_mm_s=v_max, speed_mm_s=v,
                         max_joint_step_mm=jp.max_joint_step_mm)
    v_eff = min(v, v_max)
    lc: LegCollision = check_leg(ctx.scene, ctx.robot, jp.q, None, options.collision)
    return LegReport(lc.ok, "" if lc.ok else "collision", lc.reason, jp.q, jp.max_joint_step_deg,
                     jp.min_manipulability, lc.min_clearance_mm, lc.guaranteed_mm, lc.where, lc.which,
                     0, lc.self_clearance_mm, lc.self_where, lc.self_which, v_max, v_eff,
                     length / v_eff if v_eff > 0 else 0.0, jp.max_joint_step_mm)


def max_tcp_speed(robot, q_path, pose_from, pose_to) -> tuple[float, float]:
    """``(highest TCP speed mm/s, TCP path length mm)`` of a straight move followed by the
    joint path ``q_path`` (k, n) deg / mm (samples evenly spaced along the move): the largest speed
    at which no joint's rate between two samples exceeds the URDF velocity limit. An estimate
    from the samples (2 mm / 2 deg apart), not a bound between them. +inf for a move that
    turns no joint."""
    a, b = np.asarray(pose_from, float), np.asarray(pose_to, float)
    length = float(np.linalg.norm(b[:3] - a[:3]))
    q = np.asarray(q_path, float)
    if len(q) < 2 or length <= 0:
        return float("inf"), length
    ds = length / (len(q) - 1)  # TCP travel per sample step, mm
    dq = np.abs(np.diff(q, axis=0)).max(axis=0)  # (n,) deg (mm) per step, worst step per joint
    with np.errstate(divide="ignore"):
        v = np.where(dq > 0, robot.velocity_limit_deg_s * ds / dq, np.inf)
    return float(v.min()), length


def kinematics_for_cell(cell: Cell):
    """The cell's robot as the checker's ``Kinematics`` (FK and IK, mm and degrees). E412 without
    a robot model (a bare workspace XML)."""
    from planner.robot import kinematics as kin
    from planner.rules.controller import ModuleKinematics

    if cell.robot is None:
        raise WspcError(Code.NO_ROBOT_MODEL, "the cell has no robot model (a bare workspace XML): joints cannot "
                        "be turned into a TCP position")
    return ModuleKinematics(kin.load_robot(cell.robot, cell.convention), kin)
