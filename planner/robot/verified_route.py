"""Verified routes: a legal TCP route that the robot can also follow without hitting the cell.

Stage 4 of the data flow (route -> verified route). ``plan_route`` gives the shortest route that
the controller's workspace rules allow; here every move of it is followed with IK (joint limits,
joint jumps, manipulability) and checked continuously against the obstacles (``verify``),
each move warm-started from the joints where the previous one ended. When a move fails:

* an **inside** move (one workspace) gets an OMPL detour inside that workspace's cuboid
  (``detour.plan_detour``): a few straight moves, rounded as the program writes them and each
  verified again;
* a **transfer** (a fixed exit -> entry line) or a **crossing** move, or an inside move with no
  detour, is **vetoed**: its graph edges are hidden and the router searches again (bounded by
  ``max_reroutes``). A vetoed transfer is vetoed for good; a vetoed crossing hides that move's
  edges (the refined crossing point of the next route may differ).

Every move of the result is re-checked against the workspace rules on the rounded coordinates
(``legality.straight_verdicts``), so a detour can never make a route illegal.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from planner.model import geometry as geo
from planner.rules import legality
from planner.robot.kinematics import tcp_pose, tcp_transform
from planner.model.cell import Cell
from planner.robot.collision import conflict
from planner.robot.detour import DetourOptions, plan_detour
from planner.model.errors import Code, WspcError
from planner.routing.route import Move, NoRoute, Route
from planner.routing.router import DECIMALS, RouteInternalError, RouteOptions, plan_route
from planner.robot.context import (LegReport, RobotContext, VerifyOptions, make_context, start_joints,
                     verify_leg)

__all__ = ["VerifiedRoute", "plan_verified_route"]


@dataclass(frozen=True, eq=False)
class VerifiedRoute:
    """A route and, per move, the robot's verification report.

    route : the legal route (detours included as ordinary inside moves)
    legs : one ``LegReport`` per move of ``route.moves``: ``min_clearance_mm``,
        ``max_joint_step_deg`` (revolute joints), ``max_joint_step_mm`` (prismatic joints),
        ``min_manipulability``, ``q_path`` (k, n) deg (mm on a prismatic joint)
    q_start : (n,) deg / mm, the joints at the start
    detoured : indices of the moves that come from OMPL detours
    """

    route: Route
    legs: tuple[LegReport, ...]
    q_start: np.ndarray
    detoured: tuple[int, ...] = ()
    notes: tuple[str, ...] = field(default=())

    @property
    def joint_path(self) -> np.ndarray:
        """(k, n) deg / mm: the joints along the whole route, sample by sample."""
        parts = [self.q_start[None]] + [leg.q_path[1:] for leg in self.legs]
        return np.concatenate(parts, axis=0)

    @property
    def min_clearance_mm(self) -> float:
        return min((leg.min_clearance_mm for leg in self.legs), default=float("inf"))

    def move_json(self, i: int, joint_path: bool = False) -> dict:
        leg = self.legs[i]
        out = self.route.moves[i].to_json()
        out["clearance_mm"] = _finite(leg.min_clearance_mm)
        out["max_joint_step_deg"] = round(float(leg.max_joint_step_deg), 3)
        if leg.max_joint_step_mm > 0.0:  # a prismatic joint (a track) moved on this leg
            out["max_joint_step_mm"] = round(float(leg.max_joint_step_mm), 3)
        out["min_manipulability"] = float(f"{leg.min_manipulability:.6g}")
        out["self_clearance_mm"] = _finite(leg.self_clearance_mm)
        out["max_tcp_speed_mm_s"] = _finite(leg.max_tcp_speed_mm_s)
        out["speed_mm_s"] = _finite(leg.speed_mm_s)
        out["duration_s"] = round(float(leg.duration_s), 4)
        if i in self.detoured:
            out["detour"] = True
        if joint_path:
            out["joints"] = np.round(leg.q_path, 3).tolist()
        return out

    def to_json(self, joint_path: bool = False) -> dict:
        out = self.route.to_json()
        out["moves"] = [self.move_json(i, joint_path) for i in range(len(self.legs))]
        out["clearance_mm"] = _finite(self.min_clearance_mm)
        out["duration_s"] = round(float(sum(leg.duration_s for leg in self.legs)), 4)
        out["start_joints"] = np.round(self.q_start, 3).tolist()
        return out


def _finite(x: float):
    return round(float(x), 3) if np.isfinite(x) else None


def _key(move: Move):
    """What a veto names: a transfer by its pair; other moves by their rounded geometry."""
    if move.kind == "transfer":
        return ("transfer", move.workspaces)
    return (move.kind, move.workspaces, tuple(np.round(move.start[:3], 1)),
            tuple(np.round(move.end[:3], 1)))


def _detour_moves(ctx: RobotContext, move: Move, q: np.ndarray, options: DetourOptions):
    """Straight inside moves around an obstacle, each rounded and verified; or None."""
    wset = ctx.cell.workspaces
    (w,) = move.workspaces
    i = wset.position_of(w)
    box = (wset.origins[i], wset.rotations[i], wset.dims[i])
    result = plan_detour(ctx, box, move.start, move.end, q, options)
    if not result.ok:
        return None, result.reason
    pts = np.round(np.asarray(result.waypoints, dtype=float), DECIMALS) + 0.0
    pts[0], pts[-1] = move.start, move.end  # the route's own corners, exactly
    moves, legs = [], []
    for a, b in zip(pts[:-1], pts[1:]):
        m = Move("inside", move.workspaces, tuple(map(float, a)), tuple(map(float, b)))
        rep = _verify(ctx, m, q)
        if not rep.ok:
            return None, f"detour segment refused after rounding: {rep.reason}"
        moves.append(m)
        legs.append(rep)
        q = rep.q_end
    return (moves, legs), ""


def _verify(ctx: RobotContext, move: Move, q: np.ndarray) -> LegReport:
    return verify_leg(ctx, np.asarray(move.start), np.asarray(move.end), q)


def plan_verified_route(cell: Cell, start, goal, options: RouteOptions = RouteOptions(), *,
                        ctx: RobotContext | None = None, q_start=None,
                        verify_options: VerifyOptions | None = None,
                        detour_options: DetourOptions | None = None) -> VerifiedRoute:
    """The shortest legal route that the cell's robot can follow without collision.

    Parameters
    ----------
    cell : Cell (with a robot; ``cell.robot`` None uses the UR5)
    start, goal : (6,) poses, mm / deg
    options : RouteOptions (the router's)
    ctx : a ``RobotContext`` from ``verify.make_context`` (built once per cell; made if None)
    q_start : (n,) deg / mm, the joints at the start; None solves IK at the start (collision-free)
    verify_options, detour_options : the robot checks' options

    Raises
    ------
    WspcError
        As ``plan_route``; 603 a start in collision; 604 the start or goal out of reach;
        601/602 the robot model.
    NoRoute
        No legal route survives the robot checks.
    """
    ctx = ctx or make_context(cell, verify_options)
    detour_options = detour_options or DetourOptions()
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    if q_start is not None:  # where the robot is: a collision there is the first thing to say
        q0 = np.asarray(q_start, dtype=float)
        why = conflict(ctx.scene, ctx.robot, q0)
        if why is not None:
            raise WspcError(Code.START_IN_COLLISION, f"at the start joints {np.round(q0, 3).tolist()}: {why}")
        _check_start_pose(ctx, q0, start)
    vetoed: dict = {}
    notes: list[str] = []
    # The workspace rules first (501/502/503, or no route at all): a start outside every
    # workspace is that error, whatever IK says about it. This is also the first candidate.
    route = plan_route(cell, start, goal, options, leg_check=lambda m: vetoed.get(_key(m)))
    if q_start is None:
        q0 = start_joints(ctx, start)
    start_joints(ctx, goal, q0, what="goal")  # an unreachable goal is bad input, not "no route"
    for attempt in range(options.max_reroutes + 1):
        if attempt:
            try:
                route = plan_route(cell, start, goal, options,
                                   leg_check=lambda m: vetoed.get(_key(m)))
            except NoRoute as nr:
                raise NoRoute(f"{nr.reason}; robot checks: " + "; ".join(notes)) from None
        moves, legs, detoured = [], [], []
        q = q0
        failure = None
        for move in route.moves:
            rep = _verify(ctx, move, q)
            if not rep.ok and move.kind == "inside":
                found, why = _detour_moves(ctx, move, q, detour_options)
                if found is not None:
                    detoured.extend(range(len(moves), len(moves) + len(found[0])))
                    moves += found[0]
                    legs += found[1]
                    q = found[1][-1].q_end
                    notes.append(f"detour in workspace {move.workspaces[0]}: {rep.reason}")
                    continue
                rep = replace(rep, reason=f"{rep.reason}; no detour: {why}")
            if not rep.ok:
                failure = (move, rep)
                break
            moves.append(move)
            legs.append(rep)
            q = rep.q_end
        if failure is None:
            return _finish(ctx, route, moves, legs, q0, detoured, notes, options.active)
        move, rep = failure
        reason = f"robot check ({rep.stage}): {rep.reason}"
        vetoed[_key(move)] = reason
        notes.append(f"vetoed {move.kind} {list(move.workspaces)}: {reason}")
    raise NoRoute(f"no route survived {options.max_reroutes} re-routes: " + "; ".join(notes))


#: How closely the start joints must put the TCP at the start pose: mm, degrees.
START_MATCH_MM = 0.5
START_MATCH_DEG = 0.5


def _check_start_pose(ctx: RobotContext, q0: np.ndarray, start: np.ndarray) -> None:
    """E504 unless the joints put the TCP at the whole start pose: position within
    ``START_MATCH_MM`` and orientation within ``START_MATCH_DEG`` (else the first move would
    start with an unchecked joint jump, e.g. of A6)."""
    R, p = tcp_transform(ctx.robot, q0)
    Rs = geo.rotation_from_euler(start[3:], ctx.robot.convention)
    angle = float(np.degrees(np.arccos(np.clip((np.trace(R.T @ Rs) - 1) / 2, -1.0, 1.0))))
    dist = float(np.linalg.norm(p - start[:3]))
    if dist > START_MATCH_MM or angle > START_MATCH_DEG:
        raise WspcError(Code.BAD_ROUTE_OPTION, f"the start joints put the TCP at "
                        f"{np.round(tcp_pose(ctx.robot, q0), 3).tolist()}: {dist:.2f} mm and {angle:.2f} deg "
                        f"from the start pose {np.round(start, 3).tolist()} (allowed {START_MATCH_MM:g} mm, "
                        f"{START_MATCH_DEG:g} deg)")


def _finish(ctx, route: Route, moves, legs, q0, detoured, notes, active) -> VerifiedRoute:
    wset = ctx.cell.workspaces
    p0 = np.array([m.start for m in moves]).reshape(-1, 6)
    p1 = np.array([m.end for m in moves]).reshape(-1, 6)
    if len(moves):
        verdict = legality.straight_verdicts(wset, p0, p1, active)
        if not verdict.legal.all():  # pragma: no cover - detours are confined to their box
            j = int(np.flatnonzero(~verdict.legal)[0])
            raise RouteInternalError(f"verified route move {j + 1} is illegal; not emitted")
    length = float(sum(m.length for m in moves))
    final = replace(route, moves=tuple(moves), length_mm=length,
                    notes=tuple(route.notes) + tuple(notes))
    return VerifiedRoute(final, tuple(legs), np.asarray(q0, dtype=float), tuple(detoured),
                         tuple(notes))

