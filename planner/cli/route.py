"""``wspc route CELL``: a legal route from a start to a goal, as an MC-Basic program.

The start (one of): ``--start "#{x,y,z,yaw,pitch,roll}"`` (world, mm/deg), ``--start
"ws3:#{...}"`` (in workspace 3's own frame: position from its origin, orientation relative to
it), ``--from-ws N`` (the centre of workspace N, tool pointing down: yaw 0, pitch 180, roll 0),
``--from-point NAME`` (a teach point of the cell's ``[points]`` table), or only ``--joints``
(where those joints put the TCP). The goal (one of): ``--goal``, ``--to-ws M`` (the centre of
M, with the start's orientation), ``--to-point NAME``.

Without ``--json``: a summary and the program on stdout. ``-o FILE`` writes the program
(atomically; ``-o -`` to stdout) and says so in one line on stderr; stdout then stays empty
(``--verbose`` adds the summary). ``--json``: one JSON object on stdout (schema
``route.schema.json``), ``"status"`` ``ok`` (exit 0), ``no_route`` (exit 3) or ``error``
(exit 2). ``--plot FILE.png`` draws the cell and the route; ``--html FILE.html`` writes a
self-contained 3D page. Output paths are checked before anything is written.
"""
from __future__ import annotations

from planner.requests import RouteRequest, answer

from . import add_command, output
from .view import html_page

__all__ = ["add_parser", "run"]


def add_parser(sub):
    p = add_command(sub, "route", "plan a legal route and write it as an MC-Basic program", __doc__)
    p.add_argument("cell", metavar="CELL", help="cell file (.toml) or workspace-set XML (.xml)")
    s = p.add_mutually_exclusive_group()
    s.add_argument("--start", metavar="LOC",
                   help='start pose "#{x,y,z,yaw,pitch,roll}" (mm, deg) or "wsN:#{...}" in '
                        "workspace N's frame")
    s.add_argument("--from-ws", type=int, metavar="N", help="start at the centre of workspace N")
    s.add_argument("--from-point", metavar="NAME", help="start at the cell's teach point NAME")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--goal", metavar="LOC",
                   help='goal pose "#{x,y,z,yaw,pitch,roll}" (mm, deg) or "wsN:#{...}"')
    g.add_argument("--to-ws", type=int, metavar="M", help="go to the centre of workspace M")
    g.add_argument("--to-point", metavar="NAME", help="go to the cell's teach point NAME")
    p.add_argument("--k", type=int, default=3, metavar="K",
                   help="refine the K best graph routes, keep the shortest (default 3)")
    p.add_argument("--orientation", choices=("keep", "interpolate"), default="interpolate",
                   help="keep the start orientation, or interpolate to the goal's (default)")
    p.add_argument("--active", metavar="N,M,...", help="active workspaces (default: all)")
    p.add_argument("--velocity", type=float, metavar="V",
                   help="VelocityCruise for every move (controller units)")
    p.add_argument("--joints", metavar="A1,...,A6",
                   help="the robot's joints at the start, deg (default: solved by IK); without "
                        "another start, the start pose is where these joints put the TCP")
    p.add_argument("--tcp-only", action="store_true",
                   help="workspace rules only: skip the robot checks (IK, collision, detours)")
    p.add_argument("--margin", type=float, metavar="MM",
                   help="clearance margin to obstacles, mm (default 5)")
    p.add_argument("--joint-path", action="store_true",
                   help="add the joint path of every move to the --json answer (needs --json)")
    p.add_argument("--plot", metavar="FILE.png", help="also draw the cell and the route (PNG)")
    p.add_argument("--html", metavar="FILE.html", help="also write a self-contained 3D page")
    p.add_argument("--json", action="store_true", help="the answer as one JSON object on stdout")
    p.add_argument("-o", "--output", metavar="FILE", help="write the program to FILE (- : stdout)")
    return p


def _summary(ans) -> str:
    b = ans.body
    r, verified = ans.detail["route"], ans.detail["verified"]
    seq = " -> ".join(str(w) for w in b["workspaces"])
    lines = [f"route for {b['robot']}: workspaces {seq}, {r.length_mm:.3f} mm, {len(r.moves)} moves"]
    for i, m in enumerate(r.moves, 1):
        extra = ""
        if verified is not None:
            leg = verified.legs[i - 1]
            extra = (f"  clearance {leg.min_clearance_mm:.1f} mm, max joint step "
                     f"{leg.max_joint_step_deg:.2f} deg" + (" (detour)" if i - 1 in verified.detoured else ""))
        lines.append(f"  {i:2d}. {m.kind:<8} {','.join(map(str, m.workspaces)):<7} "
                     f"-> ({m.end[0]:.3f}, {m.end[1]:.3f}, {m.end[2]:.3f})  {m.length:.3f} mm{extra}")
    lines += [f"  note: {n}" for n in b["notes"]]
    return "\n".join(lines) + "\n"


def run(args):
    from planner.model.errors import Code, WspcError

    if args.joint_path and not args.json:
        raise WspcError(Code.CONFLICTING_OPTIONS, "--joint-path adds the joints to the --json answer: give --json")
    inputs = [args.cell]
    prg = output.prepare_target(args.output, inputs=inputs)
    png = output.prepare_target(args.plot, inputs=inputs, suffixes=(".png",))
    page = output.prepare_target(args.html, inputs=inputs, suffixes=(".html", ".htm"))
    if "-" in (png, page):
        raise WspcError(Code.OUTPUT_NOT_HERE, "--plot and --html write files: give a file name, not -")
    if args.json and prg == "-":
        raise WspcError(Code.CONFLICTING_OPTIONS, "-o - and --json both write to stdout: give -o FILE")
    req = RouteRequest(args.cell, start=args.start, from_ws=args.from_ws, from_point=args.from_point,
                       goal=args.goal, to_ws=args.to_ws, to_point=args.to_point, joints=args.joints,
                       k=args.k, orientation=args.orientation, active=args.active,
                       velocity=args.velocity, margin=args.margin, tcp_only=args.tcp_only,
                       joint_path=args.joint_path)
    ans = answer(req)
    if ans.status == "no_route":
        if not args.json:
            output.info(None, f"no legal route: {ans.body['reason']}")  # the answer: said even with -q
        return ans
    if ans.status != "ok":
        return ans
    cell, program = ans.detail["cell"], ans.detail["program"]
    more = [cell.workspaces.source, cell.robot.urdf if cell.robot is not None else None]
    for target in (prg, png, page):  # the cell's XML and URDF are inputs too
        if target not in (None, "-"):
            output.prepare_target(str(target), inputs=more)
    html = None
    if page is not None:  # built before anything is written: a missing module writes nothing
        html = html_page(cell, ans.detail["route"], ans.detail["verified"])
    figure = None
    if png is not None:
        from planner.plot.figures import figure_bytes, plot_cell

        verified = ans.detail["verified"]
        figure = figure_bytes(plot_cell(cell, ans.detail["route"],
                                        q=None if verified is None else verified.q_start))
    if prg is not None:
        output.put(args, prg, program, "the program")
    if figure is not None:
        output.put(args, png, figure, "the picture")
    if html is not None:
        output.put(args, page, html, "the 3D page")
    if not args.json and prg != "-":
        if prg is None:
            output.write(_summary(ans) + "\n" + program)
        elif args.verbose:
            output.write(_summary(ans))
    return ans

