"""``wspc recover CELL --joints a1,...,a6``: single-axis moves (rule 14) into the nearest workspace.

Prints the MC-Basic program (or writes it with ``-o``, atomically); ``--json`` prints the moves,
the workspace reached and the final TCP as JSON instead. Bad joints: E408; a start in collision:
E603; no way in found: E604 (exit 2, as every coded error).
"""
from __future__ import annotations

import json

from planner.io.atomic import atomic_write_text
from planner.model.errors import Code, WspcError
from . import EXIT_OK, parse_workspace_numbers

__all__ = ["add_parser", "run"]


def add_parser(sub):
    p = sub.add_parser("recover", help="single-axis moves from any joint position into a workspace",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("cell", metavar="CELL", help="cell file (.toml) or workspace-set XML (.xml)")
    p.add_argument("--joints", required=True, metavar="A1,...,A6",
                   help="current joint positions, degrees, comma separated")
    p.add_argument("--active", default=None, metavar="N,M,...",
                   help="workspace numbers to consider (default: all)")
    p.add_argument("-o", "--output", default=None, metavar="OUT.prg", help="write the program here")
    p.add_argument("--json", action="store_true", help="machine-readable output on stdout")
    return p


def run(args) -> int:
    try:
        from planner.rules.validation import load_cell
        cell = load_cell(args.cell)
    except ImportError as exc:  # pragma: no cover - the cell reader is a separate module
        raise WspcError(Code.CELL_MALFORMED, f"the cell reader is not available: {exc}") from None
    from planner.rules.checker import parse_joints
    from planner.robot.recovery import plan_recovery, recovery_program
    from planner.robot.context import make_context

    ctx = make_context(cell)
    q = parse_joints(args.joints, ctx.robot.nq)
    active = parse_workspace_numbers(args.active, "--active", 503)
    plan = plan_recovery(ctx, cell.workspaces, q, active)
    name = cell.robot.name if cell.robot is not None else cell.robot_name
    text = recovery_program(name, plan.moves)
    if args.output:
        atomic_write_text(args.output, text)
    if args.json:
        print(json.dumps({
            "robot": name, "workspace": plan.workspace,
            "moves": [{"axis": a, "target_deg": t} for a, t in plan.moves],
            "tcp_end": [round(float(x), 3) + 0.0 for x in plan.tcp_end],
            "program": None if args.output else text, "output": args.output}, indent=2))
    elif not args.output:
        print(text, end="")
    return EXIT_OK
