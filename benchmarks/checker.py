"""``check_program`` on a 10,000-line program (the UR5 example cell's routes, back and forth).

Baseline: the same moves' legality decided one ``straight_verdicts`` call per line (unbatched),
which is only the legality part of the work — no parsing, no controller replay — so the ratio
is conservative.
"""
from __future__ import annotations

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
    return {
        "check_program_us_per_line": round(us, 2),
        "check_program_lines": n_lines,
        "check_program_legal": bool(res.legal),
        "check_program_baseline_us_per_line": round(us_base, 2),
        "check_program_speedup_vs_unbatched": round(us_base / us, 2),
        "check_program_baseline_agrees": base_ok if base_ok is None else bool(base_ok == res.legal),
    }
