"""``check_program`` on a 10,000-line program (the UR5 example cell's routes, back and forth),
on a 10,000-line program with loops and Subs (issue 15), and parsing a 1 MB program.

Baselines, measured in the same run:
* route program: the same moves' legality decided one ``straight_verdicts`` call per line
  (unbatched), only the legality part of the work, so the ratio is conservative;
* loops and Subs: microseconds per *executed* statement (``CheckResult.statements``), against
  a plain Python loop doing one dict update and one float add per statement (the floor of any
  Python interpreter of the program);
* 1 MB parse: seconds, against splitting the same text into lines and matching each line with
  one regular expression (what any line-oriented reader must at least do);
* both against the session-2 reader and replay (kept verbatim under tests/mcbasic_reference/
  as the reference of the equivalence tests), on the same 10,000-line program: the speed-up
  of this session's line-by-line reader and compiled replay, same input, same run.
"""
from __future__ import annotations

import re
import time

import sys
from pathlib import Path

import numpy as np

from planner.rules import legality
from planner.rules.validation import load_cell
from planner.rules.checker import check_program
from planner.routing.program import format_location
from planner.routing.router import RouteOptions, plan_route

from .harness import best_time

CELL = Path(__file__).resolve().parents[1] / "configs" / "spec_example.xml"
DOWN = np.array([0.0, 180.0, 0.0])


def program_lines(cell, n_lines: int):
    """An MC-Basic program of about ``n_lines`` lines (Moves between the workspace centres,
    around the cycle of routes), its start pose and the moves' ends (n, 6)."""
    wset = cell.workspaces
    nums = list(wset.numbers)
    ends = []
    start = np.r_[wset.centre(nums[0]), DOWN]
    pose = start
    k = 0
    while len(ends) < n_lines - 4:
        goal = np.r_[wset.centre(nums[(k + 1) % len(nums)]), DOWN]
        r = plan_route(cell, pose, goal, RouteOptions(k=1))
        ends += [m.end for m in r.moves]
        pose = np.asarray(r.moves[-1].end)
        k += 1
    ends = np.asarray(ends[:n_lines - 4], dtype=float)
    lines = ["Program", "Attach ROBOT"]
    lines += [f"Moves ROBOT {format_location(e)}" for e in ends]
    lines += ["Detach ROBOT", "End Program"]
    return "\n".join(lines) + "\n", start, ends


def loops_and_subs_program(n_lines: int) -> str:
    """About ``n_lines`` lines: blocks of a For loop calling a Sub, an If, a While, each block
    moving inside workspace 1 of the spec example."""
    head = ["Dim Shared dx as Double = 2", "Program", "  Dim i as Long", "  Dim k as Long",
            "  Attach ROBOT"]
    block = ["  For i = 1 To 5", "    Call Nudge(i)", "  Next i", "  k = 0", "  While k < 3",
             "    k = k + 1", "    Moves ROBOT #{500, 0, 0, 0, 180, 0} VTran = 250", "  End While",
             "  If k = 3 Then", "    Moves ROBOT #{510, 10, 0, 0, 180, 0}", "  End If"]
    tail = ["  Detach ROBOT", "End Program", "Sub Nudge(ByVal j as Long)",
            "  Moves ROBOT #{480 + j * dx, -10, 0, 0, 180, 0}", "End Sub"]
    body = []
    while len(head) + len(body) + len(tail) + len(block) <= n_lines:
        body += block
    return "\n".join(head + body + tail) + "\n"


def megabyte_program() -> str:
    text = loops_and_subs_program(10_000)
    lines = text.splitlines()
    head, body, tail = lines[:5], lines[5:-5], lines[-5:]
    out = list(body)
    while sum(len(x) + 1 for x in out) < 1_000_000:
        out += body
    return "\n".join(head + out + tail) + "\n"


def run(quick: bool) -> dict:
    cell = load_cell(CELL)
    n = 10_000
    text, start, ends = program_lines(cell, n)
    n_lines = text.count("\n")
    res = check_program(cell, text, start_pose=start)
    t = best_time(lambda: check_program(cell, text, start_pose=start), repeat=1 if quick else 3)
    p0 = np.vstack([start[None, :3], ends[:-1, :3]])
    p1 = ends[:, :3]
    m = len(p1) if not quick else 2_000  # the unbatched loop is slow: a sample in quick mode

    def unbatched():
        return [bool(legality.straight_verdicts(cell.workspaces, p0[i:i + 1], p1[i:i + 1]).legal[0])
                for i in range(m)]

    t_base = best_time(unbatched, repeat=1)
    base_ok = all(unbatched()) if not quick else None
    us = t / n_lines * 1e6
    us_base = t_base / m * 1e6
    loops = loops_and_subs_program(10_000)
    start = np.array([500.0, 0, 0, 0, 180, 0])
    res_l = check_program(cell, loops, start_pose=start)
    t_l = best_time(lambda: check_program(cell, loops, start_pose=start), repeat=1 if quick else 3)
    n_exec = res_l.statements
    cpu = time.process_time()  # CPU time of one check: less sensitive to the shared machine's load
    check_program(cell, loops, start_pose=start)
    cpu = time.process_time() - cpu

    def floor():
        v = {"x": 0.0}
        for _ in range(n_exec):
            v["x"] = v["x"] + 1.0

    t_floor = best_time(floor, repeat=3)
    from planner.io import mcbasic as mb

    big = megabyte_program()
    mb.parse_program("Program\nEnd Program\n")  # the parser is built once per process
    t_parse = best_time(lambda: mb.parse_program(big), repeat=1 if quick else 2)
    cpu_parse = time.process_time()
    mb.parse_program(big)
    cpu_parse = time.process_time() - cpu_parse
    line_re = re.compile(r"[ \t]*([A-Za-z_]+)[^\n]*")
    t_split = best_time(lambda: [line_re.match(x) for x in big.splitlines()], repeat=3)
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from mcbasic_reference import checker as ref_checker
    from mcbasic_reference import parser as ref_parser

    ref_parser.parse_program("Program\nEnd Program\n")
    res_r = ref_checker.check_program(cell, loops, start_pose=start)
    assert (res_r.verdict, res_r.statements) == (res_l.verdict, n_exec)
    t_ref = best_time(lambda: ref_checker.check_program(cell, loops, start_pose=start), repeat=1)
    t_ref_parse = best_time(lambda: ref_parser.parse_program(loops), repeat=1)
    t_new_parse = best_time(lambda: mb.parse_program(loops), repeat=3)
    return {
        "check_loops_subs_us_per_statement": round(t_l / n_exec * 1e6, 2),
        "check_loops_subs_cpu_us_per_statement": round(cpu / n_exec * 1e6, 2),
        "check_loops_subs_statements": n_exec,
        "check_loops_subs_verdict": res_l.verdict,
        "check_loops_subs_floor_us_per_statement": round(t_floor / n_exec * 1e6, 3),
        "check_loops_subs_ratio_to_floor": round(t_l / t_floor, 1),
        "check_loops_subs_session2_us_per_statement": round(t_ref / n_exec * 1e6, 2),
        "check_loops_subs_speedup_vs_session2": round(t_ref / t_l, 1),
        "parse_1mb_s": round(t_parse, 3),
        "parse_1mb_cpu_s": round(cpu_parse, 3),
        "parse_1mb_bytes": len(big),
        "parse_1mb_ratio_to_line_regex": round(t_parse / t_split, 1),
        "parse_10k_lines_speedup_vs_session2": round(t_ref_parse / t_new_parse, 1),
        "check_program_us_per_line": round(us, 2),
        "check_program_lines": n_lines,
        "check_program_legal": bool(res.legal),
        "check_program_baseline_us_per_line": round(us_base, 2),
        "check_program_speedup_vs_unbatched": round(us_base / us, 2),
        "check_program_baseline_agrees": base_ok if base_ok is None else bool(base_ok == res.legal),
    }
