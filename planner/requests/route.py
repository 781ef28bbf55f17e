"""``route``: a legal route from a start to a goal, verified with the robot when the cell has
one, and its program.

Where the start comes from (exactly one): ``start`` (a pose, world or ``wsN:`` framed),
``from_ws`` (a workspace's centre, tool down), ``from_point`` (a teach point), or ``joints``
alone (where those joints put the TCP). ``joints`` with a start pose must put the TCP within
``JOINTS_TOLERANCE_MM`` of it. The goal: ``goal``, ``to_ws`` (the centre, the start's
orientation) or ``to_point``.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from planner.model import validators
from planner.model.conventions import DEFAULT_ORIENTATION
from planner.model.errors import Code, WspcError
from planner.requests.answer import Answer
from planner.requests.poses import centre, teach_point, world_pose

__all__ = ["JOINTS_TOLERANCE_MM", "RouteRequest", "move_report", "route"]

#: how far (mm) the TCP of the given start joints may be from the given start position
JOINTS_TOLERANCE_MM = 0.5


@dataclass(frozen=True)
class RouteRequest:
    """One ``wspc route``. Poses: text or six numbers (mm, deg); ``velocity`` mm/s (the
    program's VelocityCruise); ``margin`` mm (clearance to obstacles); ``k`` workspace routes
    tried; ``orientation`` "interpolate" or "keep"; ``active`` workspace numbers (default
    all); ``tcp_only`` skips the robot checks; ``joint_path`` adds each move's joints;
    ``include_program`` puts the program text in the answer; ``cell_name`` is how the
    program's header names the cell (default: the path as given)."""

    cell: str
    start: object = None
    from_ws: int | None = None
    from_point: str | None = None
    goal: object = None
    to_ws: int | None = None
    to_point: str | None = None
    joints: object = None
    k: int = 3
    orientation: str = "interpolate"
    active: object = None
    velocity: float | None = None
    margin: float | None = None
    tcp_only: bool = False
    joint_path: bool = False
    include_program: bool = True
    cell_name: str | None = None


def _one_of(req, names, what, required=True):
    given = [n for n in names if getattr(req, n) is not None]
    if len(given) > 1:
        raise WspcError(Code.CONFLICTING_OPTIONS, f"give one {what}: {' or '.join(given)}, not both")
    if required and not given:
        raise WspcError(Code.BAD_ROUTE_OPTION, f"give the {what}: {', '.join(names)}")
    return given[0] if given else None


def _start(req, cell, tcp_of_joints):
    which = _one_of(req, ("start", "from_ws", "from_point"), "start", required=tcp_of_joints is None)
    if which == "start":
        return world_pose(cell, req.start, "start")
    if which == "from_ws":
        return np.r_[centre(cell, req.from_ws, "from_ws"), DEFAULT_ORIENTATION]
    if which == "from_point":
        return teach_point(cell, req.from_point, "from_point")
    return np.asarray(tcp_of_joints, dtype=float)


def _goal(req, cell, start):
    which = _one_of(req, ("goal", "to_ws", "to_point"), "goal")
    if which == "goal":
        return world_pose(cell, req.goal, "goal")
    if which == "to_ws":
        return np.r_[centre(cell, req.to_ws, "to_ws"), start[3:]]
    return teach_point(cell, req.to_point, "to_point")


#: LegReport fields not put in a move's report: the verdict (always ok in a verified route),
#: the bulky joint path (``joint_path`` asks for it) and the input-error code
_LEG_SKIP = {"ok", "stage", "reason", "q_path", "code"}
#: LegReport field -> answer name (same things, same names everywhere)
_LEG_NAMES = {"min_clearance_mm": "clearance_mm"}


def _floor3(v) -> float | None:
    """A clearance as reported: never rounded up (a reported clearance is never larger than
    the true one), 0.001 mm steps; None when there is nothing near (infinite)."""
    return float(np.floor(float(v) * 1000.0) / 1000.0) + 0.0 if np.isfinite(v) else None


def _figure(v, name=""):
    if isinstance(v, (float, np.floating)):
        if "clearance" in name:
            return _floor3(v)
        return None if not np.isfinite(v) else (float(f"{v:.6g}") if abs(v) < 1e-3 and v else round(float(v), 3))
    if isinstance(v, np.ndarray):
        return [_figure(x) for x in v.reshape(-1)]
    if isinstance(v, (list, tuple)):
        return [_figure(x) for x in v]
    return v


def move_report(route_move, leg=None, detour=False, joint_path=False) -> dict:
    """One move as JSON: kind, workspaces, from, to, and, for a verified move, every public
    figure of its ``LegReport`` (new fields flow through under their own names)."""
    out = route_move.to_json()
    if leg is None:
        return out
    for f in dataclasses.fields(leg):
        if f.name in _LEG_SKIP or f.name.startswith("_"):
            continue
        out[_LEG_NAMES.get(f.name, f.name)] = _figure(getattr(leg, f.name), f.name)
    out["min_manipulability"] = float(f"{leg.min_manipulability:.6g}")
    if detour:
        out["detour"] = True
    if joint_path:
        out["joints"] = np.round(leg.q_path, 3).tolist()
    return out


def _options(req, cell):
    from planner.routing.router import RouteOptions

    if req.velocity is not None:
        validators.positive(req.velocity, "velocity", Code.BAD_ROUTE_OPTION)
    if req.margin is not None:
        validators.non_negative(req.margin, "margin", Code.BAD_ROUTE_OPTION)
    active = validators.workspace_numbers(req.active, "active", Code.BAD_ROUTE_OPTION)
    return RouteOptions(k=req.k, orientation=req.orientation, active=active)


def route(req: RouteRequest, loader) -> Answer:
    """ok (the route, its moves and program), no_route (why), or a ``WspcError`` raised."""
    from planner.routing.program import emit_program
    from planner.routing.router import NoRoute, plan_route

    entry = loader(req.cell)
    cell = entry.valid()
    options = _options(req, cell)
    robot_checks = cell.robot is not None and not req.tcp_only
    if not robot_checks and (req.joints is not None or req.margin is not None or req.joint_path):
        raise WspcError(Code.NO_ROBOT_MODEL, "joints, margin and joint path need the robot checks: a cell "
                        "with a robot, without tcp-only")
    verified = None
    try:
        if robot_checks:
            from planner.robot.kinematics import tcp_pose
            from planner.robot.verified_route import plan_verified_route

            ctx = entry.context(req.margin, req.velocity)
            q0 = at = None
            if req.joints is not None:
                q0 = validators.joints(req.joints, ctx.robot.nq)
                at = tcp_pose(ctx.robot, q0)
            start = _start(req, cell, at)
            goal = _goal(req, cell, start)
            if q0 is not None:
                off = float(np.linalg.norm(at[:3] - start[:3]))
                if off > JOINTS_TOLERANCE_MM:
                    raise WspcError(Code.BAD_ROUTE_OPTION, f"joints put the TCP at {np.round(at[:3], 3).tolist()}, "
                                    f"{off:.1f} mm from the start")
            verified = plan_verified_route(cell, start, goal, options, ctx=ctx, q_start=q0)
            r = verified.route
        else:
            start = _start(req, cell, None)
            goal = _goal(req, cell, start)
            r = plan_route(cell, start, goal, options)
    except NoRoute as nr:
        return Answer("route", "no_route", {"reason": nr.reason}, detail=nr)
    body = {"robot": r.robot_name, "workspaces": list(r.workspaces),
            "length_mm": round(r.length_mm, 3)}
    if verified is None:
        body["moves"] = [move_report(m) for m in r.moves]
    else:
        body["moves"] = [move_report(m, verified.legs[i], i in verified.detoured, req.joint_path)
                         for i, m in enumerate(r.moves)]
        body["clearance_mm"] = _floor3(verified.min_clearance_mm)
        body["start_joints"] = np.round(verified.q_start, 3).tolist()
        body["detoured"] = list(verified.detoured)
    body["transfers"] = sum(1 for m in r.moves if m.kind == "transfer")
    notes = list(r.notes)
    if verified is not None:
        notes += [n for n in verified.notes if n not in notes]
    body["notes"] = notes
    program = emit_program(r, robot_name=cell.robot_name, cell_name=req.cell_name or req.cell,
                           velocity_cruise=req.velocity)
    if req.include_program:
        body["program"] = program
    return Answer("route", "ok", body, detail={"route": r, "verified": verified, "program": program,
                                               "cell": cell, "start": start, "goal": goal})
