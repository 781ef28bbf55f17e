"""mcbasic: the tokenizer, the line parser, locations, limits and every error code."""
import time

import numpy as np
import pytest

from planner.io import mcbasic as mb
from planner.model.errors import WspcError


def code_of(text):
    with pytest.raises(WspcError) as e:
        mb.parse_program(text)
    return e.value.code, e.value.line


def test_parse_location():
    assert np.allclose(mb.parse_location("#{1, -2.5, 3e2, 0, +90, .5}"), [1, -2.5, 300, 0, 90, 0.5])
    assert np.allclose(mb.parse_location("1,2,3,4,5,6"), [1, 2, 3, 4, 5, 6])
    for bad in ("#{1,2,3,4,5}", "#{1,2,3,4,5,6,7}", "#{1,2,x,4,5,6}", "#{}", "#{1,,3,4,5,6}",
                "#{1,2,3,4,5,6", "#1,2,3,4,5,6"):
        with pytest.raises(WspcError) as e:
            mb.parse_location(bad)
        assert e.value.code == 405, bad
    for bad in ("#{nan,2,3,4,5,6}", "#{1,inf,3,4,5,6}", "#{1,2,-Infinity,4,5,6}", "#{1e999,0,0,0,0,0}"):
        with pytest.raises(WspcError) as e:
            mb.parse_location(bad)
        assert e.value.code == 406, bad


def test_statements_case_insensitive():
    p = mb.parse_program(
        "PROGRAM\n attach Robot\n moves robot #{1,2,3,0,0,0} vcruise=10 ' comment\n"
        " MovesKD ROBOT #{1,0,0,0,0,0} ABS=0\n REM a remark\n move a3 -12.5\n"
        " Move ROBOT {0,-90,90,0,0,0}\n"
        " circle ROBOT circlepoint = #{1,2,3,0,0,0} targetpoint = #{2,2,3,0,0,0}\n"
        " Circle ROBOT Angle = 90 CircleCenter = {20,10} CirclePlane = 0\n"
        " Jog A1 200 TimeJog=20\n detach\nend program\n")
    kinds = [type(s).__name__ for s in p]
    assert kinds == ["ProgramStart", "Attach", "MotionStmt", "MotionStmt", "NoOp", "MotionStmt",
                     "MotionStmt", "MotionStmt", "MotionStmt", "MotionStmt", "Detach", "ProgramEnd"]
    m = p.statements[2]
    assert m.kind == "MOVES" and m.element == "robot" and m.options == {"vcruise": ("num", 10.0)}
    assert p.statements[3].kind == "MOVESKD" and not p.statements[3].absolute()
    ax = p.statements[5]
    assert ax.kind == "MOVE_AXIS" and ax.axis == 3 and ax.target == ("num", -12.5)
    assert p.statements[6].target[0] == "vec"
    assert p.statements[9].kind == "JOG" and p.statements[9].options["timejog"] == ("num", 20.0)


def test_wspc_call_forms():
    p = mb.parse_program(
        "Program\n Dim x as long = WSPC_ACTIVATE_ALL(ROBOT.ElementID)\n ?WSPC_GET_INDEX(ROBOT.ElementID)\n Print WSPC_GET_NUM(1)\n"
        " r = WSPC_PARSE_XML(ROBOT.ElementID, \"cell.xml\")\n wspc_activate(ROBOT.ElementID, 2)\n"
        " Call WSPC_DEACTIVATE(ROBOT.ElementID, 16)\n"
        " Dim e as location of XYZYPR = #{0,0,0,0,0,0}\n"
        " WSPC_FIND_ENTRY(ROBOT.ElementID, 1, 3, e)\nEnd Program\n")
    calls = [s for s in p if isinstance(s, mb.WspcCall)]
    assert [c.function for c in calls] == ["WSPC_ACTIVATE_ALL", "WSPC_GET_INDEX", "WSPC_GET_NUM",
                                           "WSPC_PARSE_XML", "WSPC_ACTIVATE", "WSPC_DEACTIVATE",
                                           "WSPC_FIND_ENTRY"]
    assert calls[0].result == "x" and calls[1].printed and calls[3].args[1] == ("str", "cell.xml")


@pytest.mark.parametrize("text, code", [
    ("Moves ROBOT #{1,2,3,0,0,0} VelocityCruise\n", 401),
    ("Moves ROBOT\n", 401),
    ("Moves ROBOT #{1,2,3,0,0,0} Abs=2\n", 401),
    ("Moves ROBOT 12\n", 401),
    ("x = WSPC_ACTIVATE(1)\n", 401),
    ("Moves ROBOT #{1,2,3,0,0,0} @\n", 401),
    ('x = WSPC_PARSE_XML(1, "a.xml\n', 401),
    ("If x = 1 Then\n", 402),
    ("Goto here\n", 402),
    ("Frobnicate ROBOT\n", 402),
    ("x = WSPC_FROB(1)\n", 402),
    ("WSPC_ACTIVATE(ROBOT.ElementID, 17)\n", 404),
    ("WSPC_ACTIVATE(ROBOT.ElementID, 0)\n", 404),
    ("WSPC_FIND_EXIT(ROBOT.ElementID, 1, 2.5, p)\n", 404),
    ("Moves ROBOT #{1,2,3,0,0}\n", 405),
    ("Moves ROBOT #{1,2,3,0,0,0,0}\n", 405),
    ("Moves ROBOT #{1,2,nan,0,0,0}\n", 406),
    ("Move A1 -inf\n", 406),
    ("Program\nMoves ROBOT #{1,2,3,0,0,0}\n", 409),
    ("End Program\n", 409),
    ("Program\nProgram\nEnd Program\n", 409),
    ("Program\nAttach ROBOT\nEnd Program\n", 409),
    ("Program\nDetach ROBOT\nEnd Program\n", 409),
    ("Program\nAttach ROBOT\nAttach ROBOT\n", 409),
    ("Program\nEnd Program\nMoves ROBOT #{1,2,3,0,0,0}\n", 409),
])
def test_error_codes(text, code):
    assert code_of("' header\n" + text)[0] == code


def test_errors_carry_their_line():
    assert code_of("Program\n\n  Moves ROBOT #{1,2}\nEnd Program\n") == (405, 3)
    assert code_of("' a\n' b\nfoo bar\n") == (402, 3)


def test_limits():
    with pytest.raises(WspcError) as e:
        mb.parse_program("\n" * (mb.MAX_LINES + 1))
    assert e.value.code == 407
    with pytest.raises(WspcError) as e:
        mb.parse_program("'" + "x" * (mb.MAX_BYTES + 1))
    assert e.value.code == 407


def test_100k_lines_bounded_time():
    text = "Program\nAttach ROBOT\n" + "Moves ROBOT #{500, 0, 0, 0, 0, 0} Vcruise = 100\n" * 100_000 \
        + "Detach ROBOT\nEnd Program\n"
    t = time.process_time()
    p = mb.parse_program(text)
    assert len(p.statements) == 100_004
    assert time.process_time() - t < 20.0  # CPU s: a bound on hostile input, not a benchmark


def test_read_program_files(tmp_path):
    f = tmp_path / "p.prg"
    f.write_bytes(b"\xef\xbb\xbfProgram\nEnd Program\n")
    assert mb.read_program(f).has_program_block
    f.write_bytes(b"Program\n\xff\xfe\nEnd Program\n")
    with pytest.raises(WspcError) as e:
        mb.read_program(f)
    assert e.value.code == 102
    with pytest.raises(WspcError) as e:
        mb.read_program(tmp_path / "missing.prg")
    assert e.value.code == 100


def test_motion_wait_idiom_is_understood():
    text = ("Program\nAttach A1\nMove A1 10\nWhile A1.IsMoving > 0\n  Sleep 1\nEnd While\n"
            "Detach A1\nEnd Program\n")
    p = mb.parse_program(text)
    assert [s.what for s in p.statements if isinstance(s, mb.NoOp)] == ["wait-start", "sleep", "wait-end"]


@pytest.mark.parametrize("body, code", [
    ("While x > 0\nEnd While\n", 402),  # a real loop: control flow
    ("While A1.IsMoving > 0\nMove A1 5\nEnd While\n", 402),  # a motion inside the wait
    ("End While\n", 402),
    ("While A1.IsMoving > 0\n", 409),  # never closed
])
def test_other_loops_are_refused(body, code):
    with pytest.raises(WspcError) as e:
        mb.parse_program(body)
    assert e.value.code == code
