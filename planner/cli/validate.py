"""``wspc validate CELL``: check a cell (TOML) or a bare workspace-set XML against every rule.

Valid: a summary (robot, convention, workspaces, links, intersecting pairs, teach points),
exit 0. Invalid: every violation, one per line, ``error E<code>: <message> (<file>:<line>)`` on
stderr, exit 2. ``--json``: the answer ``{"kind": "validate", "status": "ok"|"error", "valid":
..., ...}`` on stdout (schema ``validate.schema.json``).
"""
from __future__ import annotations

from planner.io.workspace_xml import format_number
from planner.model.conventions import MAX_WORKSPACES
from planner.requests import ValidateRequest, answer

from . import add_command, output

__all__ = ["add_parser", "run", "summary_text"]


def add_parser(sub):
    p = add_command(sub, "validate", "check a cell or workspace-set XML against the spec's rules",
                    __doc__)
    p.add_argument("cell", metavar="CELL", help="cell file (.toml) or workspace-set XML (.xml)")
    p.add_argument("--json", action="store_true", help="the answer as one JSON object on stdout")
    p.add_argument("--max-workspaces", type=int, default=MAX_WORKSPACES, metavar="N",
                   help=f"rule 1's limit (default {MAX_WORKSPACES}; raise only for design studies)")
    return p


def summary_text(s: dict) -> str:
    """The text form of a validate answer's body."""
    f = format_number

    def vec(v):
        return "(" + ", ".join(f(x) for x in v) + ")"

    lines = [f"cell {s['source']}: valid"]
    r = s["robot_model"]
    if r is None:
        lines.append(f"robot: {s['robot']} (bare workspace set: no robot model)")
    else:
        lines.append(f"robot: {r['name']}, {r['urdf']}, tool frame {r['tool_frame']}, "
                     f"base {vec(r['base'])}, tcp {vec(r['tcp'])}")
    lines.append(f"euler convention: {s['convention']}")
    lines.append(f"workspaces: {len(s['workspaces'])}")
    for w in s["workspace_boxes"]:
        name = f" {w['name']!r}" if w["name"] else ""
        size = "x".join(f(x) for x in w["size_mm"])
        lines.append(f"  {w['number']}{name}: size {size} mm, centre {vec(w['centre'])}, "
                     f"rotation (yaw, pitch, roll) {vec(w['rotation_deg'])} deg, tolerance "
                     f"{f(w['tolerance_mm'])} mm, {len(w['entry_points'])} entry / "
                     f"{len(w['exit_points'])} exit points")
    lines.append(f"links: {len(s['links'])}")
    for k in s["links"]:
        lines.append(f"  {k['from']} -> {k['to']}: {f(k['length_mm'])} mm, "
                     f"{vec(k['exit'])} -> {vec(k['entry'])}")
    pairs = ", ".join(f"{a}&{b}" for a, b in s["intersecting"]) or "none"
    lines.append(f"intersecting pairs: {pairs}")
    if r is not None or s["tool"] or s["obstacles"]:
        lines.append(f"tool: {', '.join(t['name'] or t['shape'] for t in s['tool']) or 'none'}")
        lines.append("obstacles: "
                     f"{', '.join(o['name'] or o['shape'] for o in s['obstacles']) or 'none'}")
    for p in s["points"]:
        frame = "world" if p["ws"] is None else f"workspace {p['ws']}'s frame"
        lines.append(f"point {p['name']}: {vec(p['pose'])} ({frame})")
    return "\n".join(lines) + "\n"


def run(args):
    ans = answer(ValidateRequest(args.cell, args.max_workspaces))
    if ans.status == "ok" and not args.json:
        output.write(summary_text(ans.to_json()))
    return ans
