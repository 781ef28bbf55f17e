"""``wspc check CELL PROGRAM.prg [--start LOC | --joints a1,...,a6] [--json]``

Replays the program through the controller emulation (``planner.rules.checker``). Exit 0 when every
motion is legal (a one-line summary), 1 at the first refused motion (``line N: <command>:
<reason>``), 2 for bad input (a coded error). Without ``--start`` / ``--joints`` the TCP is
assumed at the first motion's absolute location, and the assumption is printed.
``--joints`` needs the cell's robot model (``planner.robot.kinematics``, imported only then).
"""
from __future__ import annotations

import argparse
import json

from . import EXIT_ILLEGAL, EXIT_OK


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("check", help="check an MC-Basic program against a cell's workspace rules",
                       description=__doc__.split("\n\n")[1],
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("cell", help="cell file (TOML) or a bare workspace-set XML")
    p.add_argument("program", help="MC-Basic program (.prg)")
    start = p.add_mutually_exclusive_group()
    start.add_argument("--start", metavar="LOC",
                       help='start TCP pose "#{x,y,z,yaw,pitch,roll}" (mm, deg)')
    start.add_argument("--joints", metavar="A1,...,A6", help="start joints in degrees")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    return p


def run(args) -> int:
    from planner.rules.validation import load_cell
    from planner import check_program
    from planner.rules.checker import parse_joints
    from planner.io.mcbasic import parse_location, read_program

    cell = load_cell(args.cell)
    start = parse_location(args.start) if args.start is not None else None
    joints = parse_joints(args.joints) if args.joints is not None else None
    result = check_program(cell, read_program(args.program), start_pose=start, start_joints=joints)
    if args.json:
        print(json.dumps(result.to_json(), indent=2))
    else:
        for a in result.assumptions:
            print(f"assumption: {a}")
        if result.program_robot is not None:
            print(f"note: the program's robot {result.program_robot!r} is the cell's robot "
                  f"{result.robot!r}")
        for w in result.warnings:
            print(f"warning: {w}")
        print(result.summary())
    return EXIT_OK if result.legal else EXIT_ILLEGAL
