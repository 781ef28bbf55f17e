"""``wspc route CELL``: a legal route from a start pose to a goal pose, as a program.

The start is ``--start "#{x, y, z, yaw, pitch, roll}"`` or ``--from-ws N`` (the centre of
workspace N, orientation yaw 0, pitch 180, roll 0 — tool pointing down, the usual TCP pose);
the goal is ``--goal "#{...}"`` or ``--to-ws M`` (the centre of M, with the start's
orientation). Without ``--json``: a summary and the program on stdout. With ``--json``: exactly
one JSON object on stdout::

    {"status": "ok", "robot": "ROBOT", "workspaces": [1, 2, 3], "length_mm": 956.097,
     "moves": [{"kind": "inside", "workspaces": [1], "from": [...6], "to": [...6]}, ...],
     "program": "..."}

``{"status": "no_route", "reason": "..."}`` with exit 3 when no legal route exists;
``{"status": "error", "error": {...}}`` with exit 2 for bad input. ``-o FILE`` also writes the
program (atomically).
"""
from __future__ import annotations

import json
import sys

import numpy as np

from planner.model.errors import Code, WspcError
from . import EXIT_BAD_INPUT, EXIT_NO_ROUTE, EXIT_OK, parse_workspace_numbers

__all__ = ["add_parser", "run", "DEFAULT_ORIENTATION"]

#: Orientation (yaw, pitch, roll) for --from-ws when no start pose gives one: tool down.
from planner.model.conventions import DEFAULT_ORIENTATION  # noqa: E402


def add_parser(sub):
    p = sub.add_parser("route", help="plan a legal route and write it as an MC-Basic program",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("cell", metavar="CELL", help="cell file (.toml) or workspace-set XML (.xml)")
    s = p.add_mutually_exclusive_group()
    s.add_argument("--start", metavar='"#{x,y,z,yaw,pitch,roll}"', help="start pose, mm/deg")
    s.add_argument("--from-ws", type=int, metavar="N", help="start at the centre of workspace N")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--goal", metavar='"#{x,y,z,yaw,pitch,roll}"', help="goal pose, mm/deg")
    g.add_argument("--to-ws", type=int, metavar="M", help="go to the centre of workspace M")
    p.add_argument("--k", type=int, default=3, metavar="K",
                   help="refine the K best graph routes, keep the shortest (default 3)")
    p.add_argument("--orientation", choices=("keep", "interpolate"), default="interpolate",
                   help="keep the start orientation, or slerp to the goal's (default)")
    p.add_argument("--active", metavar="N,M,...", help="active workspaces (default: all)")
    p.add_argument("--velocity", type=float, metavar="V",
                   help="VelocityCruise for every move (controller units)")
    p.add_argument("--joints", metavar="A1,...,A6",
                   help="the robot's joints at the start, deg (default: solved by IK); with "
                        "--from-ws omitted, the start pose is where these joints put the TCP")
    p.add_argument("--tcp-only", action="store_true",
                   help="workspace rules only: skip the robot checks (IK, collision, detours)")
    p.add_argument("--margin", type=float, metavar="MM",
                   help="clearance margin to obstacles, mm (default 5)")
    p.add_argument("--joint-path", action="store_true",
                   help="with --json: add the joint path of every move")
    p.add_argument("--plot", metavar="PNG", help="also draw the cell and the route to PNG")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.add_argument("-o", "--output", metavar="FILE", help="write the program to FILE")
    return p


def _parse_location(text: str, what: str) -> np.ndarray:
    from planner.io.mcbasic import parse_location

    try:
        return np.asarray(parse_location(text), dtype=float)
    except WspcError as err:
        raise WspcError(err.code, f"--{what}: {err.message}") from None


def _centre(wset, n: int, what: str) -> np.ndarray:
    if n not in wset:
        raise WspcError(Code.UNKNOWN_WORKSPACE, f"--{what} {n}: no such workspace (the set has {list(wset.numbers)})")
    return np.asarray(wset.centre(n), dtype=float)


def _poses(args, wset, start_from_joints=None):
    """(start, goal) poses from the options; ``start_from_joints`` is where --joints put the
    TCP, the start when neither --start nor --from-ws is given."""
    if args.start is not None:
        start = _parse_location(args.start, "start")
    elif args.from_ws is not None:
        start = np.r_[_centre(wset, args.from_ws, "from-ws"), DEFAULT_ORIENTATION]
    elif start_from_joints is not None:
        start = np.asarray(start_from_joints, dtype=float)
    else:
        raise WspcError(Code.BAD_ROUTE_OPTION, "give the start: --start \"#{...}\", --from-ws N, or --joints")
    if args.goal is not None:
        goal = _parse_location(args.goal, "goal")
    else:
        goal = np.r_[_centre(wset, args.to_ws, "to-ws"), start[3:]]
    return start, goal


def _verified(args, cell, options):
    """The route with the robot checks (``verified_route``); the start may come from joints."""
    from dataclasses import replace as dc_replace

    from planner.rules.checker import parse_joints
    from planner.robot.kinematics import tcp_pose
    from planner.robot.verified_route import plan_verified_route
    from planner.robot.context import VerifyOptions, make_context

    vopts = VerifyOptions()
    if args.margin is not None:
        vopts = dc_replace(vopts, collision=dc_replace(vopts.collision, margin_mm=args.margin,
                                                        tolerance_mm=min(vopts.collision.tolerance_mm,
                                                                         args.margin / 2)))
    ctx = make_context(cell, vopts)
    q0 = at = None
    if args.joints is not None:
        q0 = parse_joints(args.joints, ctx.robot.nq)
        at = tcp_pose(ctx.robot, q0)
    start, goal = _poses(args, cell.workspaces, at)
    if q0 is not None:
        if np.linalg.norm(at[:3] - start[:3]) > 0.5:
            raise WspcError(Code.BAD_ROUTE_OPTION, f"--joints put the TCP at {np.round(at[:3], 3).tolist()}, "
                                 f"{np.linalg.norm(at[:3] - start[:3]):.1f} mm from the start")
    return plan_verified_route(cell, start, goal, options, ctx=ctx, q_start=q0), start, goal


def _emit(obj) -> None:
    print(json.dumps(obj))


def run(args) -> int:
    try:
        return _run(args)
    except WspcError as err:
        if not args.json:
            raise
        print(f"error {err}", file=sys.stderr)
        _emit({"status": "error", "error": err.to_json()})
        return EXIT_BAD_INPUT


def _run(args) -> int:
    from planner.rules.validation import load_cell
    from planner.routing.program import emit_program, write_program
    from planner.routing.router import NoRoute, RouteOptions, plan_route

    cell = load_cell(args.cell)
    wset = cell.workspaces
    if args.velocity is not None and not (np.isfinite(args.velocity) and args.velocity > 0):
        raise WspcError(Code.BAD_ROUTE_OPTION, f"--velocity must be a positive number, got {args.velocity}")
    if args.margin is not None and not (np.isfinite(args.margin) and args.margin >= 0):
        raise WspcError(Code.BAD_ROUTE_OPTION, f"--margin must be a number of mm >= 0, got {args.margin}")
    options = RouteOptions(k=args.k, orientation=args.orientation, active=parse_workspace_numbers(args.active, "--active", 504))
    robot_checks = cell.robot is not None and not args.tcp_only
    if not robot_checks and (args.joints or args.margin is not None or args.joint_path):
        raise WspcError(Code.NO_ROBOT_MODEL, "--joints, --margin and --joint-path need the robot checks: a cell "
                             "with a robot, without --tcp-only")
    verified = None
    try:
        if robot_checks:
            verified, start, goal = _verified(args, cell, options)
            route = verified.route
        else:
            start, goal = _poses(args, wset)
            route = plan_route(cell, start, goal, options)
    except NoRoute as nr:
        if args.json:
            _emit({"status": "no_route", "reason": nr.reason})
        else:
            print(f"no legal route: {nr.reason}", file=sys.stderr)
        return EXIT_NO_ROUTE
    program = emit_program(route, robot_name=cell.robot_name, cell_name=args.cell,
                           velocity_cruise=args.velocity)
    if args.output:
        write_program(args.output, program)
    if args.plot:
        from planner.plot.figures import plot_cell, save_figure

        save_figure(plot_cell(cell, route, q=None if verified is None else verified.q_start),
                    args.plot)
    if args.json:
        body = route.to_json() if verified is None else verified.to_json(args.joint_path)
        out = {"status": "ok", **body, "program": program}
        if route.notes:
            out["notes"] = list(route.notes)
        _emit(out)
        return EXIT_OK
    seq = " -> ".join(str(w) for w in route.workspaces)
    print(f"route for {route.robot_name}: workspaces {seq}, {route.length_mm:.3f} mm, "
          f"{len(route.moves)} moves")
    for i, m in enumerate(route.moves, 1):
        extra = ""
        if verified is not None:
            leg = verified.legs[i - 1]
            extra = (f"  clearance {leg.min_clearance_mm:.1f} mm, max joint step "
                     f"{leg.max_joint_step_deg:.2f} deg" + (" (detour)" if i - 1 in verified.detoured else ""))
        print(f"  {i:2d}. {m.kind:<8} {','.join(map(str, m.workspaces)):<7} "
              f"-> ({m.end[0]:.3f}, {m.end[1]:.3f}, {m.end[2]:.3f})  {m.length:.3f} mm{extra}")
    for note in route.notes:
        print(f"  note: {note}")
    if args.output:
        print(f"program written to {args.output}")
    print()
    sys.stdout.write(program)
    return EXIT_OK
