"""``wspc validate CELL``: check a cell (TOML) or a bare workspace-set XML against every rule.

Valid: prints a summary (robot, convention, workspaces, links, intersecting pairs), exit 0.
Invalid: prints every violation, one per line, ``error E<code>: <message> (<file>:<line>)`` on
stderr, exit 2. ``--json`` prints the summary (or the errors) as JSON on stdout instead.
"""
from __future__ import annotations

import json
import sys

import numpy as np

from planner.model.cell import Cell
from planner.rules.validation import read_cell
from planner.io.workspace_xml import format_number
from planner.model.errors import WspcError
from planner.model.workspace import MAX_WORKSPACES
from . import EXIT_BAD_INPUT, EXIT_OK

__all__ = ["add_parser", "run", "summary", "summary_text"]


def add_parser(sub):
    p = sub.add_parser("validate", help="check a cell or workspace-set XML against the spec's rules",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("cell", metavar="CELL", help="cell file (.toml) or workspace-set XML (.xml)")
    p.add_argument("--json", action="store_true", help="machine-readable output on stdout")
    p.add_argument("--max-workspaces", type=int, default=MAX_WORKSPACES, metavar="N",
                   help=f"rule 1's limit (default {MAX_WORKSPACES}; raise only for design studies)")
    return p


def _r(x: float) -> float:
    return float(np.round(x, 3)) + 0.0  # + 0.0 turns -0.0 into 0.0


def summary(cell: Cell) -> dict:
    """The cell as plain data (mm, degrees)."""
    ws = cell.workspaces
    robot = cell.robot
    return {
        "source": cell.source,
        "robot": None if robot is None else {
            "name": robot.name, "urdf": robot.urdf or "UR5 (example-robot-data)",
            "tool_frame": robot.tool_frame, "base": list(robot.base.as_tuple()),
            "tcp": list(robot.tcp.as_tuple())},
        "robot_name": cell.robot_name,
        "convention": ws.convention,
        "workspaces": [{
            "number": w.number, "name": w.name, "size": list(w.dimensions),
            "origin": list(w.origin[:3]), "rotation": list(w.origin[3:]),
            "centre": [_r(c) for c in ws.centre(w.number)], "tolerance": w.tolerance,
            "entry_points": [{"ws_num": p.ws_num, "local": list(p.local)} for p in w.entry_points],
            "exit_points": [{"ws_num": p.ws_num, "local": list(p.local)} for p in w.exit_points],
        } for w in ws],
        "links": [{"from": k.src, "to": k.dst, "length": _r(k.length),
                   "exit": [_r(c) for c in k.exit_world], "entry": [_r(c) for c in k.entry_world]}
                  for k in ws.links],
        "intersecting": [list(p) for p in ws.intersecting_pairs],
        "tool": [{"name": s.name, "shape": s.kind, "size": list(s.size)} for s in cell.tool],
        "obstacles": [{"name": s.name, "shape": s.kind, "size": list(s.size),
                       "pose": list(s.pose.as_tuple())} for s in cell.obstacles],
    }


def summary_text(cell: Cell) -> str:
    s = summary(cell)
    f = format_number

    def vec(v):
        return "(" + ", ".join(f(_r(x)) for x in v) + ")"

    lines = [f"cell {s['source']}: valid"]
    if s["robot"] is None:
        lines.append(f"robot: {s['robot_name']} (bare workspace set: no robot model)")
    else:
        r = s["robot"]
        lines.append(f"robot: {r['name']}, {r['urdf']}, tool frame {r['tool_frame']}, "
                     f"base {vec(r['base'])}, tcp {vec(r['tcp'])}")
    lines.append(f"euler convention: {s['convention']}")
    lines.append(f"workspaces: {len(s['workspaces'])}")
    for w in s["workspaces"]:
        name = f" {w['name']!r}" if w["name"] else ""
        size = "x".join(f(x) for x in w["size"])
        lines.append(f"  {w['number']}{name}: size {size} mm, centre {vec(w['centre'])}, "
                     f"rotation (yaw, pitch, roll) {vec(w['rotation'])} deg, tolerance "
                     f"{f(w['tolerance'])} mm, {len(w['entry_points'])} entry / "
                     f"{len(w['exit_points'])} exit points")
    lines.append(f"links: {len(s['links'])}")
    for k in s["links"]:
        lines.append(f"  {k['from']} -> {k['to']}: {f(k['length'])} mm, "
                     f"{vec(k['exit'])} -> {vec(k['entry'])}")
    pairs = ", ".join(f"{a}&{b}" for a, b in s["intersecting"]) or "none"
    lines.append(f"intersecting pairs: {pairs}")
    if s["robot"] is not None or s["tool"] or s["obstacles"]:
        lines.append(f"tool: {', '.join(t['name'] or t['shape'] for t in s['tool']) or 'none'}")
        lines.append("obstacles: "
                     f"{', '.join(o['name'] or o['shape'] for o in s['obstacles']) or 'none'}")
    return "\n".join(lines)


def run(args) -> int:
    try:
        cell, errors = read_cell(args.cell, max_workspaces=args.max_workspaces)
    except WspcError as err:  # the file cannot be read as a cell at all: one error
        cell, errors = None, [err]
    if errors:
        if args.json:
            print(json.dumps({"valid": False, "errors": [e.to_json() for e in errors]}, indent=2))
        for e in errors:
            print(f"error {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.json:
        print(json.dumps({"valid": True, **summary(cell)}, indent=2))
    else:
        print(summary_text(cell))
    return EXIT_OK
