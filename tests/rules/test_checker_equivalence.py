"""The replay (planner.rules.checker) gives the verdicts of the session-2 tree-walking replay
(tests/mcbasic_reference/checker.py with its own parser, kept verbatim): same verdict, refusal
(line, column, reason, the path's conditions), undecided reasons, motion and statement counts,
paths and final pose, on the test programs and on random programs with loops, Subs, unknown
conditions and moves near the workspace walls."""
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mcbasic_reference.checker as old
from planner.model.cell import Cell
from planner.model.errors import WspcError
from planner.rules import checker as new
from wspc_fixtures import FakeArm, spec_set

PROGRAMS = Path(__file__).resolve().parent / "programs"
INSIDE = np.array([500.0, 0, 0, 0, 0, 0])


def result(module, cell, text, **kw):
    try:
        r = module.check_program(cell, text, **kw)
    except WspcError as e:
        return ("error", e.code, e.line, e.message)
    fr = r.first_refused
    return (r.verdict, None if fr is None else (fr.line, fr.column, fr.command, fr.reason, fr.conditions),
            [(u.line, u.reason) for u in r.undecided], r.motions_checked, r.motions_total,
            r.statements, r.paths, [c.__dict__ for c in r.calls], r.assumptions, r.warnings,
            None if r.final_pose is None else np.round(r.final_pose, 9).tolist(), r.program_robot)


def same(text, **kw):
    cell = Cell(spec_set())
    a = result(new, cell, text, **kw)
    assert a == result(old, cell, text, **kw)
    return a


@pytest.mark.parametrize("name, kw", [
    ("touch_probe.prg", {"start_pose": INSIDE}), ("touch_probe.prg", {}),
    ("scara_circle.prg", {"start_pose": INSIDE}), ("with_robot.prg", {"start_pose": INSIDE}),
    ("jog_pendant.prg", {"start_joints": np.zeros(6), "kinematics": FakeArm((500, 0, 0), 30)}),
    ("jog_pendant.prg", {"start_joints": [9, 0, 0, 0, 0, 0], "kinematics": FakeArm((250, 0, 0), 300)}),
    ("jog_pendant.prg", {"start_pose": INSIDE}),
])
def test_test_programs_replay_the_same(name, kw):
    same((PROGRAMS / name).read_text(encoding="utf-8"), **kw)


def test_the_benchmark_program_replays_the_same():
    from benchmarks.checker import loops_and_subs_program

    r = same(loops_and_subs_program(300), start_pose=[500.0, 0, 0, 0, 180, 0])
    assert r[0] == "legal" and r[5] > 300


# -- random programs: statements over x, k and unknown inputs, moves in and out of workspace 1 ----
_EXPR = st.sampled_from(["1", "k", "x", "k + 1", "x * 2 - k", "k Mod 3", "(x + k) / 2", "-x", "Not k",
                         "k > 2", "x = k Or k < 1", "System.DIn[1]", "ABS(x - 7)", "INT(x / 3)",
                         "Twice(k)", "a[k Mod 3]", "LEN(\"ab\") + k", "x * 1e308 * 10 > 1",
                         "k * 1e308 - x * 1e308", "s + k", "y * 3 <= x - 1", "q + 1"])
_X = st.sampled_from(["500", "520", "545", "560", "500 + x", "500 + k * 10", "480 + x * 5", "900"])


@st.composite
def stmt(draw, depth):
    kinds = ["assign", "assign", "move", "move", "call", "sleep", "print", "rel"]
    if depth < 3:
        kinds += ["if", "for", "while", "do", "select", "try", "ifline"]
    k = draw(st.sampled_from(kinds))
    if k == "assign":
        return [f"{draw(st.sampled_from(['x', 'k', 'a[1]', 'a[k Mod 3]']))} = {draw(_EXPR)}"]
    if k == "move":
        return [f"Moves ROBOT #{{{draw(_X)}, {draw(st.sampled_from(['0', '-20', 'k']))}, 0, 0, 0, 0}}"
                + draw(st.sampled_from(["", " VTran = 250", " Abs = 1"]))]
    if k == "rel":
        return ["Moves ROBOT #{" + draw(st.sampled_from(["5", "-5", "k"])) + ", 0, 0, 0, 0, 0} Abs = 0"]
    if k == "call":
        return [draw(st.sampled_from(["Call Nudge(k)", "Nudge(x)", "Call Bump(x)", "y = Twice(x)"]))]
    if k == "sleep":
        return ["Sleep 1"]
    if k == "print":
        return [f"Print {draw(_EXPR)}"]
    if k == "ifline":
        return [f"If {draw(_EXPR)} Then x = {draw(_EXPR)} Else k = {draw(_EXPR)}"]
    b = lambda: draw(body(depth + 1))  # noqa: E731
    if k == "if":
        out = [f"If {draw(_EXPR)} Then"] + b()
        if draw(st.booleans()):
            out += [f"ElseIf {draw(_EXPR)} Then"] + b()
        if draw(st.booleans()):
            out += ["Else"] + b()
        return out + ["End If"]
    if k == "for":
        return [f"For i = 1 To {draw(st.sampled_from(['3', 'k', 'x']))}"] + b() + ["Next i"]
    if k == "while":
        return ["n = 0", f"While n < {draw(st.sampled_from(['2', 'k', 'System.DIn[2]']))}", "n = n + 1"] + b() \
            + ["End While"]
    if k == "do":
        return ["n = 0", "Do", "n = n + 1"] + b() + [f"Loop Until n >= {draw(st.sampled_from(['2', 'k']))}"]
    if k == "select":
        out = [f"Select Case {draw(_EXPR)}"]
        for item in draw(st.lists(st.sampled_from(["1", "0, 2", "3 To 5", "Is >= 7", "Else"]), max_size=3)):
            out += ["Case " + item] + b()
        return out + ["End Select"]
    out = ["Try"] + b() + ["Catch 3001"] + b() + ["End Try"]
    return out


@st.composite
def body(draw, depth=0):
    out = []
    for _ in range(draw(st.integers(0, 4))):
        out += draw(stmt(depth))
    return out


@st.composite
def program(draw):
    lines = ["Dim Shared x as Double = " + draw(st.sampled_from(["1", "4", "7"])),
             "Dim Shared a[3] as Double", "Program", "Dim i as Long", "Dim n as Long",
             "Dim k as Long = " + draw(st.sampled_from(["0", "2", "3"])), "Dim y as Double", "Attach ROBOT"]
    lines += draw(body(0))
    lines += ["Detach ROBOT", "End Program",
              "Sub Nudge(ByVal j as Long)", "  Moves ROBOT #{500 + j * 2, -10, 0, 0, 0, 0}", "End Sub",
              "Sub Bump(v as Double)", "  v = v + 1", "  If v > 9 Then Exit Sub", "  k = k + 1", "End Sub",
              "Function Twice(ByVal v as Double) as Double", "  Twice = v * 2", "End Function"]
    return "\n".join(lines) + "\n"


@settings(max_examples=60, deadline=None)
@given(program(), st.sampled_from([None, (500.0, 0, 0, 0, 0, 0), (545.0, 40, 0, 0, 0, 0)]))
def test_random_programs_replay_the_same(text, start):
    opts = new.CheckOptions(max_statements=3_000, max_paths=16)
    cell = Cell(spec_set())
    kw = {} if start is None else {"start_pose": start}
    a = result(new, cell, text, options=opts, **kw)
    b = result(old, cell, text, options=old.CheckOptions(max_statements=3_000, max_paths=16), **kw)
    assert a == b

