"""``wspc recover CELL --joints A1,...,A6``: single-axis moves (rule 14) into the nearest workspace.

Prints the MC-Basic program, or writes it with ``-o FILE`` (atomically, one line on stderr
saying so; ``-o -`` is stdout). ``--json``: the answer (moves, the workspace reached, the final
TCP, the program) as one JSON object on stdout (schema ``recover.schema.json``). Bad joints:
E408; a start in collision: E603; no way in found: E604 (exit 2, as every coded error).
"""
from __future__ import annotations

from planner.requests import RecoverRequest, answer

from . import add_command, output

__all__ = ["add_parser", "run"]


def add_parser(sub):
    p = add_command(sub, "recover", "single-axis moves from any joint position into a workspace",
                    __doc__)
    p.add_argument("cell", metavar="CELL", help="cell file (.toml) or workspace-set XML (.xml)")
    p.add_argument("--joints", required=True, metavar="A1,...,A6",
                   help="current joint positions, degrees, comma separated (negative values welcome)")
    p.add_argument("--active", default=None, metavar="N,M,...",
                   help="workspace numbers to consider (default: all)")
    p.add_argument("-o", "--output", default=None, metavar="OUT.prg",
                   help="write the program here (- : stdout)")
    p.add_argument("--json", action="store_true", help="the answer as one JSON object on stdout")
    return p


def run(args):
    from planner.model.errors import Code, WspcError

    target = output.prepare_target(args.output, inputs=[args.cell])
    if args.json and target == "-":
        raise WspcError(Code.CONFLICTING_OPTIONS, "-o - and --json both write to stdout: give -o FILE")
    ans = answer(RecoverRequest(args.cell, args.joints, args.active))
    if ans.status != "ok":
        return ans
    program = ans.body["program"]
    if target is not None:
        output.put(args, target, program, "the program")
    elif not args.json:
        output.write(program)
    return ans
