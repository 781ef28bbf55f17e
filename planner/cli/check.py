"""``wspc check CELL PROGRAM.prg [--start LOC | --joints A1,...,A6] [--json]``

Replays the program through the controller emulation (``planner.rules.checker``). Exit 0 when
every motion is legal (a one-line summary), 1 at the first refused motion (``line N: <command>:
<reason>``), 5 when the program cannot be decided offline, 2 for bad input (a coded error).
Without ``--start`` / ``--joints`` the TCP is assumed at the first motion's absolute location,
and the assumption is printed. ``--joints`` needs the cell's robot model. ``PROGRAM`` ``-``
reads the program from stdin.
"""
from __future__ import annotations

import sys

from planner.requests import CheckRequest, answer

from . import add_command, output

__all__ = ["add_parser", "run"]


def add_parser(sub):
    p = add_command(sub, "check", "check an MC-Basic program against a cell's workspace rules",
                    __doc__)
    p.add_argument("cell", help="cell file (TOML) or a bare workspace-set XML")
    p.add_argument("program", help="MC-Basic program (.prg); - reads it from stdin")
    start = p.add_mutually_exclusive_group()
    start.add_argument("--start", metavar="LOC",
                       help='start TCP pose "#{x,y,z,yaw,pitch,roll}" (mm, deg), or '
                            '"wsN:#{...}" in workspace N\'s frame')
    start.add_argument("--joints", metavar="A1,...,A6",
                       help="start joints in degrees (negative values welcome: -12.6,-90,...)")
    p.add_argument("--json", action="store_true", help="the answer as one JSON object on stdout")
    return p


def run(args):
    text = None
    if args.program == "-":
        text = sys.stdin.read()
    ans = answer(CheckRequest(args.cell, args.program, args.start, args.joints, program_text=text))
    if ans.status != "error" and not args.json:
        r = ans.detail
        lines = []
        if not args.quiet:
            lines += [f"assumption: {a}" for a in r.assumptions]
            if r.program_robot is not None:
                lines.append(f"note: the program's robot {r.program_robot!r} is the cell's robot "
                             f"{r.robot!r}")
            lines += [f"warning: {w}" for w in r.warnings]
        lines.append(r.summary())
        output.write("\n".join(lines) + "\n")
    return ans
