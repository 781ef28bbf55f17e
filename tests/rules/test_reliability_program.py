"""Reliability of checking MC-Basic programs (issue 8): size, bad locations, fuzz, CLI exits.

Every outcome of ``check_program`` is a ``CheckResult`` or a ``WspcError`` with a declared code;
``wspc check`` exits 0 (legal), 1 (a refused motion) or 2 (bad input), never with a traceback.
"""
from __future__ import annotations

import tempfile
import time
from pathlib import Path

import pytest
from hypothesis import event, given, note, settings
from hypothesis import strategies as st

from planner.model.cell import Cell
from planner.rules.checker import CheckResult, check_program
from planner.cli import main
from planner.model.errors import CODES, WspcError
from planner.io.mcbasic import parse_location
from wspc_fixtures import PATHS, SPEC_XML, spec_set

CELL = Cell(spec_set())
#: Time bounds are CPU seconds of this process (time.process_time), so that other jobs on a
#: busy machine cannot make them flaky; a hang or a blowup still fails them.
PER_EXAMPLE_S = 2.0


def loc(p, o=(0, 0, 0)):
    return "#{" + ", ".join(f"{v:g}" for v in (*p, *o)) + "}"


def prog(*lines):
    return "\n".join(["Program", "  Attach ROBOT", *("  " + ln for ln in lines),
                      "  Detach ROBOT", "End Program", ""])


TOUR = prog(f"Moves ROBOT {loc((500, 0, 0))}", f"Moves ROBOT {loc(PATHS[(1, 2)][0])}",
            f"MovesKD ROBOT {loc(PATHS[(1, 2)][1])} VelocityCruise = 200",
            f"Moves ROBOT {loc((500, 200, 0))}", f"Moves ROBOT {loc(PATHS[(2, 3)][0])}",
            f"Moves ROBOT {loc(PATHS[(2, 3)][1])}", f"Moves ROBOT {loc(PATHS[(3, 1)][0])}",
            f"Moves ROBOT {loc(PATHS[(3, 1)][1])}", "Moves ROBOT #{10, 10, 0, 0, 0, 0} Abs=0",
            "x = WSPC_GET_INDEX(ROBOT.ElementID)", "WSPC_DEACTIVATE(ROBOT.ElementID, 2)")


def _big_program(n: int, bad_at: int | None = None) -> str:
    # n motions alternating between two points of workspace 1; one illegal target if asked.
    a, b = "Moves ROBOT #{460, -40, -40, 0, 0, 0}", "Moves ROBOT #{540, 40, 40, 0, 0, 180}"
    body = [a if k % 2 == 0 else b for k in range(n)]
    if bad_at is not None:
        body[bad_at] = "Moves ROBOT #{900, 0, 0, 0, 0, 0}"
    return prog(*body)


# -- size ------------------------------------------------------------------------------------------
def test_100k_line_program_is_checked_in_bounded_time():
    text = _big_program(100_000 - 4)
    assert text.count("\n") == 100_000
    t0 = time.process_time()
    r = check_program(CELL, text)
    dt = time.process_time() - t0
    assert r.legal and r.motions_checked == r.motions_total == 100_000 - 4
    assert dt < 10.0, dt


def test_100k_line_program_via_cli(tmp_path, capsys):
    (tmp_path / "cell.xml").write_text(SPEC_XML)
    p = tmp_path / "big.prg"
    n = 100_000 - 4
    p.write_text(_big_program(n, bad_at=n - 1))
    t0 = time.process_time()
    rc = main(["check", str(tmp_path / "cell.xml"), str(p)])
    out, err = capsys.readouterr()
    assert time.process_time() - t0 < 10.0
    # The one illegal move, near the end, is found at its line (Program, Attach, then motions).
    assert rc == 1 and f"line {n + 2}: Moves ROBOT #{{900, 0, 0, 0, 0, 0}}: " in out
    assert "Traceback" not in out + err


# -- bad locations -----------------------------------------------------------------------------------
@pytest.mark.parametrize("text, code", [
    ("#{1, 2, 3, 4, 5}", 405), ("#{1, 2, 3, 4, 5, 6, 7}", 405), ("#{}", 405), ("#{1,,2,3,4,5}", 405),
    ("#{1, 2, 3, 4, 5, x}", 405), ("#{1 2 3 4 5 6}", 405), ("#(1,2,3,4,5,6)", 405),
    ("#{nan, 0, 0, 0, 0, 0}", 406), ("#{0, 0, 0, 0, 0, inf}", 406), ("#{-Infinity,0,0,0,0,0}", 406),
    ("#{1e400, 0, 0, 0, 0, 0}", 406), ("#{0, 0, 0, NaN, 0, 0}", 406),
])
def test_bad_locations_parse_location(text, code):
    with pytest.raises(WspcError) as ei:
        parse_location(text)
    assert ei.value.code == code


@pytest.mark.parametrize("target, code", [
    ("#{500, 0, 0, 0, 0}", 405), ("#{500, 0, 0, 0, 0, 0, 0}", 405), ("#{nan, 0, 0, 0, 0, 0}", 406),
    ("#{500, 0, 0, inf, 0, 0}", 406), ("#{1e999, 0, 0, 0, 0, 0}", 406),
])
def test_bad_locations_in_a_program_and_via_cli(target, code, tmp_path, capsys):
    text = prog(f"Moves ROBOT {loc((500, 0, 0))}", f"Moves ROBOT {target}")
    with pytest.raises(WspcError) as ei:
        check_program(CELL, text)
    assert ei.value.code == code and ei.value.line == 4
    (tmp_path / "cell.xml").write_text(SPEC_XML)
    p = tmp_path / "p.prg"
    p.write_text(text)
    rc = main(["check", str(tmp_path / "cell.xml"), str(p)])
    out, err = capsys.readouterr()
    assert rc == 2 and err.startswith(f"error E{code}: ") and f"{p}:4" in err
    assert "Traceback" not in out + err


@pytest.mark.parametrize("start, code", [("#{500,0,0,0,0}", 405), ("#{500,0,0,0,0,0,0}", 405),
                                         ("#{nan,0,0,0,0,0}", 406), ("#{500,0,0,0,0,-inf}", 406)])
def test_bad_start_via_cli(start, code, tmp_path, capsys):
    (tmp_path / "cell.xml").write_text(SPEC_XML)
    (tmp_path / "p.prg").write_text(TOUR)
    rc = main(["check", str(tmp_path / "cell.xml"), str(tmp_path / "p.prg"), "--start", start])
    out, err = capsys.readouterr()
    assert rc == 2 and err.startswith(f"error E{code}: ") and "Traceback" not in out + err


# -- fuzz ----------------------------------------------------------------------------------------------
PROGRAM_SNIPPETS = ["#{", "}", "{", ",", "nan", "inf", "1e400", "9" * 400, "\x00", "'", '"', "(",
                    ")", "=", " Abs=0", " VelocityCruise=", "\n", "\r", "\t", "Program\n",
                    "End Program\n", "Attach ROBOT\n", "Detach ROBOT\n", "Moves ", "MovesKD ",
                    "Move ", "Circle ", "Jog ", "Move A1 10\n", "Moves OTHER #{0,0,0,0,0,0}\n",
                    "WSPC_ACTIVATE(ROBOT.ElementID, 17)\n", "WSPC_PARSE_XML(ROBOT.ElementID, \"x.xml\")\n",
                    "WSPC_DEACTIVATE_ALL(ROBOT.ElementID)\n", "ROBOT.En = 1\n", "Dim x as long\n",
                    "If 1 Then\n", "Goto 10\n", "#{1,2,3,4,5}", "#{1,2,3,4,5,6,7}", "工位", "🤖",
                    "\u2028", "\x85", "\ufeff", "-", "+", ".", "e", "ROBOT", "A7"]


@st.composite
def mutated_program(draw, base: str = TOUR):
    s = base
    for op in draw(st.lists(st.sampled_from(["insert", "delete", "char", "dup_line", "swap"]),
                            min_size=1, max_size=5)):
        n = len(s)
        pos = min(int(draw(st.floats(0, 1)) * n), max(n - 1, 0))
        if op == "insert":
            s = s[:pos] + draw(st.sampled_from(PROGRAM_SNIPPETS)) + s[pos:]
        elif op == "delete":
            s = s[:pos] + s[pos + draw(st.integers(1, 30)):]
        elif op == "char":
            s = s[:pos] + draw(st.characters(blacklist_categories=("Cs",))) + s[pos + 1:]
        else:
            lines = s.split("\n")
            i, j = (draw(st.integers(0, len(lines) - 1)) for _ in range(2))
            if op == "dup_line":
                lines.insert(j, lines[i])
            else:
                lines[i], lines[j] = lines[j], lines[i]
            s = "\n".join(lines)
    return s


def _outcome(call):
    t0 = time.process_time()
    try:
        out = call()
    except WspcError as err:
        assert err.code in CODES, err
        event(f"E{err.code}")
        note(str(err))
        out = err
    else:
        assert isinstance(out, CheckResult), type(out)
        event("legal" if out.legal else "refused")
        if not out.legal:
            note(out.summary())
    dt = time.process_time() - t0
    assert dt < PER_EXAMPLE_S, f"took {dt:.2f} s"
    return out


@given(mutated_program())
def test_fuzz_program_text(text):
    _outcome(lambda: check_program(CELL, text))


@settings(max_examples=60)
@given(st.text(max_size=300))
def test_fuzz_arbitrary_text(text):
    _outcome(lambda: check_program(CELL, text))


@settings(max_examples=60)
@given(mutated_program().map(lambda s: s.encode("utf-8")) | st.binary(max_size=300))
def test_fuzz_program_files_via_cli(data):
    # The CLI's exit code is 0, 1 or 2 and agrees with the library; never a traceback or 4.
    import contextlib
    import io

    with tempfile.TemporaryDirectory() as d:
        (Path(d) / "cell.xml").write_text(SPEC_XML)
        p = Path(d) / "fuzz.prg"
        p.write_bytes(data)
        out, err = io.StringIO(), io.StringIO()
        t0 = time.process_time()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            rc = main(["check", str(Path(d) / "cell.xml"), str(p)])
        assert time.process_time() - t0 < PER_EXAMPLE_S
        text = out.getvalue() + err.getvalue()
        assert "Traceback" not in text and "internal error" not in text, text
        # check's documented answers: legal 0, refused 1, bad input 2, undecided 5 (issue 15)
        assert rc in (0, 1, 2, 5), (rc, text)
        if rc == 2:
            code = int(err.getvalue().split(":")[0].removeprefix("error E"))
            assert code in CODES
        event(f"exit {rc}")


# -- regression tests for bugs found by these tests (fixed) ------------------------------------------------
def test_regression_get_index_with_a_large_workspace_number_does_not_crash(tmp_path, capsys):
    from xml_helpers import set_xml, ws_xml

    xml = tmp_path / "cell.xml"
    xml.write_text(set_xml(ws_xml(2000)))
    p = tmp_path / "p.prg"
    p.write_text("Moves ROBOT #{50, 50, 50, 0, 0, 0}\nx = WSPC_GET_INDEX(ROBOT.ElementID)\n")
    # Rule 2 with rule 1: numbers are 1..16 (one bit each in WSPC_GET_INDEX), so the set is
    # refused up front rather than overflowing the bitmask later.
    assert main(["validate", str(xml)]) == 2
    assert "error E202" in capsys.readouterr().err
    rc = main(["check", str(xml), str(p)])
    out, err = capsys.readouterr()
    assert rc == 2 and "internal error" not in err and "E202" in err, err


# -- the grammar (issue 15): control flow, Subs, events, points; no input crashes the checker ------
PROGRAMS = Path(__file__).resolve().parent / "programs"
GRAMMAR_SNIPPETS = ["If ", " Then\n", "Else\n", "ElseIf x Then\n", "End If\n", "For i = 1 To 3\n",
                    "Next i\n", " Step -1", "While ", "End While\n", "Do\n", "Loop Until ", "Sub s()\n",
                    "End Sub\n", "Function f() as Long\n", "End Function\n", "Call s()\n", "s(1)\n",
                    "Select Case x\n", "Case 1\n", "Case Else\n", "End Select\n", "With ROBOT\n",
                    "End With\n", "Try\n", "Catch 3001\n", "Finally\n", "End Try\n", "OnEvent E = 1\n",
                    "End OnEvent\n", "EventOn E\n", "x[", "]", ":", "System.DIn[1]", "A1.Abs = 0\n",
                    "ROBOT.Abs = 0\n", "Moves #{1,2,3}\n", "Moves #{500,0,0,0}\n", "Circle Angle = 9e9 ",
                    "CircleCenter = {5}\n", "Move A1 1e12\n", "Move A9 1\n", "Dim p As Generic Location\n",
                    "Common Shared g as Long\n", "WSPC_FIND_ENTRY(ROBOT.ElementID, 1, 3, p)\n",
                    "Moves ROBOT p\n", "While ROBOT.IsMoving\n", "Sleep 1\n", "Exit For\n", "Exit Sub\n",
                    "x = 1 / 0\n", "x = 2 ^ 99999\n", "x = LEFT$(\"ab\", -3)\n", "x = SQRT(-1)\n",
                    " And ", " Or ", " Not ", " Mod ", "<>", "<=", "\"", "?", ";", ","]


@st.composite
def mutated_task(draw):
    base = draw(st.sampled_from(sorted(PROGRAMS.glob("*.prg")))).read_text()
    s = base
    for _ in range(draw(st.integers(1, 4))):
        n = len(s)
        pos = min(int(draw(st.floats(0, 1)) * n), max(n - 1, 0))
        op = draw(st.sampled_from(["insert", "delete", "dup_line"]))
        if op == "insert":
            s = s[:pos] + draw(st.sampled_from(GRAMMAR_SNIPPETS + PROGRAM_SNIPPETS)) + s[pos:]
        elif op == "delete":
            s = s[:pos] + s[pos + draw(st.integers(1, 20)):]
        else:
            lines = s.split("\n")
            i, j = (draw(st.integers(0, len(lines) - 1)) for _ in range(2))
            lines.insert(j, lines[i])
            s = "\n".join(lines)
    return s


@settings(max_examples=150, deadline=None)
@given(mutated_task())
def test_fuzz_grammar_and_control_flow(text):
    out = _outcome(lambda: check_program(CELL, text, start_pose=[500, 0, 0, 0, 180, 0]))
    if isinstance(out, CheckResult):
        assert out.verdict in ("legal", "refused", "undecided")
        assert out.legal == (out.verdict == "legal")
        if out.verdict == "refused":
            assert out.first_refused.line >= 1
        if out.verdict == "undecided":
            assert out.undecided and all(u.reason for u in out.undecided)


@settings(max_examples=80, deadline=None)
@given(st.lists(st.sampled_from(GRAMMAR_SNIPPETS), min_size=1, max_size=12).map("".join))
def test_fuzz_snippet_soup(text):
    _outcome(lambda: check_program(CELL, "Program\nAttach ROBOT\n" + text + "\nDetach ROBOT\nEnd Program\n",
                                   start_pose=[500, 0, 0, 0, 180, 0]))


def test_regression_deep_nesting_is_bad_input_not_a_crash():
    for text in ["If 1 Then\n" * 3000 + "Moves ROBOT #{500,0,0,0,0,0}\n" + "End If\n" * 3000,
                 "x = 1" + " + 1" * 3000 + "\n", "x = " + "(" * 3000 + "1" + ")" * 3000 + "\n"]:
        try:
            out = check_program(CELL, text)
        except WspcError as err:
            assert err.code == 401 and "nested too deeply" in err.message
        else:
            assert out.verdict == "legal"
