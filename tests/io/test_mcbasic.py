"""mcbasic: the grammar (lark), the statements it gives, the fast path, limits and error codes."""
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.io import mcbasic as mb
from planner.model.errors import WspcError


def code_of(text):
    with pytest.raises(WspcError) as e:
        mb.parse_program(text)
    return e.value.code, e.value.line


def kinds(p):
    return [n.kind for n in p.walk()]


def test_parse_location():
    assert np.allclose(mb.parse_location("#{1, -2.5, 3e2, 0, +90, .5}"), [1, -2.5, 300, 0, 90, 0.5])
    assert np.allclose(mb.parse_location("1,2,3,4,5,6"), [1, 2, 3, 4, 5, 6])
    for bad in ("#{1,2,3,4,5}", "#{1,2,3,4,5,6,7}", "#{1,2,x,4,5,6}", "#{}", "#{1,,3,4,5,6}",
                "#{1,2,3,4,5,6", "#1,2,3,4,5,6", "#{١,2,3,4,5,6}"):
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
    assert kinds(p) == ["program", "command", "command", "command", "command", "command",
                        "command", "command", "command", "command", "end_program"]
    m = p.statements[2]
    assert m.name == "moves" and m.args[0] == ("var", "robot", "robot")
    assert m.nodal == (("vcruise", ("num", 10.0)),)
    assert p.statements[3].name == "moveskd" and p.statements[3].nodal == (("ABS", ("num", 0.0)),)
    ax = p.statements[4]
    assert ax.name == "move" and ax.args == (("var", "a3", "a3"), ("num", -12.5))
    assert p.statements[5].args[1][0] == "vec"
    assert p.statements[8].name == "jog" and p.statements[8].nodal == (("TimeJog", ("num", 20.0)),)
    assert [n.line for n in p.statements] == [1, 2, 3, 4, 6, 7, 8, 9, 10, 11, 12]


def test_wspc_call_forms():
    p = mb.parse_program(
        "Program\n Dim x as long = WSPC_ACTIVATE_ALL(ROBOT.ElementID)\n ?WSPC_GET_INDEX(ROBOT.ElementID)\n Print WSPC_GET_NUM(1)\n"
        " r = WSPC_PARSE_XML(ROBOT.ElementID, \"cell.xml\")\n wspc_activate(ROBOT.ElementID, 2)\n"
        " Call WSPC_DEACTIVATE(ROBOT.ElementID, 16)\n"
        " Dim e as Generic Location\n"
        " WSPC_FIND_ENTRY(ROBOT.ElementID, 1, 3, e)\nEnd Program\n")
    calls = []
    for n in p.walk():
        for e in [n.f.get("value")] + list(n.f.get("items") or ()):
            if e and e[0] == "call":
                calls.append(e[3].upper())
        if n.kind == "call":
            calls.append(n.orig.upper())
    assert calls == ["WSPC_ACTIVATE_ALL", "WSPC_GET_INDEX", "WSPC_GET_NUM", "WSPC_PARSE_XML",
                     "WSPC_ACTIVATE", "WSPC_DEACTIVATE", "WSPC_FIND_ENTRY"]
    assert p.statements[7].type == ("generic", "location")


# Issue 15 changed three rows of the old table: an If without End If is now a syntax error
# (If is MC-Basic the checker reads), and a workspace number out of range is the failure value
# of the call at run time (the spec's table), not E404.
@pytest.mark.parametrize("text, code", [
    ("Moves ROBOT #{1,2,3,0,0,0} @\n", 401),
    ('x = WSPC_PARSE_XML(1, "a.xml\n', 401),
    ("x = WSPC_ACTIVATE(1)\n", 401),
    ("If x = 1 Then\n", 401),
    ("End If\n", 401),
    ("For i = 1 To\n", 401),
    ("Goto here\n", 402),
    ("Frobnicate ROBOT\n", 402),
    ("x = WSPC_FROB(1)\n", 402),
    ("Call NoSuchSub(1)\n", 402),
    ("Moves ROBOT #{1,2,3,0,0}\n", 405),
    ("Moves ROBOT #{1,2,3,0,0,0,0}\n", 405),
    ("Moves ROBOT #{1,2,nan,0,0,0}\n", 406),
    ("Moves ROBOT #{1,2,1e999,0,0,0}\n", 406),
    ("Move A1 -inf\n", 406),
    ("Program\nMoves ROBOT #{1,2,3,0,0,0}\n", 409),
    ("End Program\n", 409),
    ("Program\nProgram\nEnd Program\n", 409),
    ("Program\nAttach ROBOT\nEnd Program\n", 409),
    ("Program\nDetach ROBOT\nEnd Program\n", 409),
    ("Program\nAttach ROBOT\nAttach ROBOT\n", 409),
    ("Program\nEnd Program\nMoves ROBOT #{1,2,3,0,0,0}\n", 409),
    ("Sub a()\nEnd Sub\nSub A()\nEnd Sub\n", 409),
])
def test_error_codes(text, code):
    assert code_of("' header\n" + text)[0] == code


def test_errors_carry_their_line_and_column():
    assert code_of("Program\n\n  Moves ROBOT #{1,2}\nEnd Program\n") == (405, 3)
    assert code_of("' a\n' b\nfoo bar\n") == (402, 3)
    with pytest.raises(WspcError) as e:
        mb.parse_program("Program\n  x = 1 +* 2\nEnd Program\n")
    assert e.value.code == 401 and e.value.line == 2 and "column 10" in e.value.message
    with pytest.raises(WspcError) as e:
        mb.parse_program("Program\n  While 1\n    Sleep 1\nEnd Program\n")
    assert e.value.code == 401 and e.value.line == 4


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


# -- construct families (each as real programs write it) ------------------------------------------
def test_declarations_of_every_type():
    p = mb.parse_program(
        "Common Shared ProbeHit as Long\nDim Shared g as Generic Group\nDim Shared a[4][5] as Double\n"
        "Dim Shared s as String of UTF8\nDim Shared sem as Semaphore\nProgram\n"
        "  Dim p as Location of XYZR = #{1, 2, 3, 4}\n  Dim j as Joint of SCARA\n"
        "  Dim q as Generic Location\n  Dim ax as Generic Axis\n  Dim i, k as Long\n"
        "  Static n as Long = 3\nEnd Program\n")
    dims = [n for n in p.walk() if n.kind == "dim"]
    assert [d.scope for d in dims] == ["shared"] * 5 + ["dim"] * 5 + ["static"]
    assert dims[2].vars[0][2] and len(dims[2].vars[0][2]) == 2  # two array dimensions
    assert dims[3].type == ("string", "utf8") and dims[5].type == ("location", "xyzr")
    assert [v[0] for v in dims[9].vars] == ["i", "k"]


def test_control_flow_blocks():
    p = mb.parse_program(
        "Program\n If a = 1 Then\n  x = 1\n ElseIf a > 2 And Not b Then\n  x = 2\n Else\n  x = 3\n End If\n"
        " If a <> 3 Then x = 4 Else x = 5\n For i = 10 To 1 Step -2\n  x = x + i\n Next i\n"
        " While x < 100\n  x = x * 2\n End While\n Do\n  x = x - 1\n Loop Until x <= 0\n"
        " Do While x < 3\n  x = x + 1\n Loop\n"
        " Select Case x\n  Case 1, 2\n   y = 1\n  Case 3 To 5\n  Case Is >= 7\n  Case Else\n End Select\n"
        " With ROBOT\n  Moves #{1, 2, 3}\n End With\n"
        " Try\n  StartTask t1.prg\n Catch 3001\n  KillTask t1.prg\n Catch Else\n Finally\n  y = 0\n End Try\n"
        "End Program\n")
    top = [n.kind for n in p.statements]
    assert top == ["program", "if", "if", "for", "while", "do", "do", "select", "with", "try", "end_program"]
    iff = p.statements[1]
    assert len(iff.branches) == 2 and iff.orelse[0].kind == "assign"
    assert p.statements[2].f.get("one_line") and p.statements[2].orelse[0].value == ("num", 5.0)
    assert p.statements[3].step == ("num", -2.0)
    assert p.statements[5].until == "until" and p.statements[6].pre
    sel = p.statements[7]
    assert [c[0] for c in sel.cases][3] is None and sel.cases[1][0][0][0] == "range"
    tr = p.statements[9]
    assert len(tr.catches) == 2 and tr.catches[1][0] is None and tr.final[0].kind == "assign"


def test_subs_functions_and_calls():
    p = mb.parse_program(
        "Program\n Call JogAxis(1, 2.5)\n JogAxis(2, 3)\n x = Twice(4) + LEFT$(\"abc\", 2)\nEnd Program\n"
        "Sub JogAxis(ByVal axis as Long, amount as Double)\n Exit Sub\nEnd Sub\n"
        "Public Function Twice(ByVal v as Double) as Double\n Twice = v * 2\nEnd Function\n")
    assert set(p.subs) == {"jogaxis", "twice"}
    assert p.subs["jogaxis"].params == (("byval", "axis", ("long",)), ("byref", "amount", ("double",)))
    assert p.subs["twice"].function and p.subs["twice"].rtype == ("double",)
    assert [n.kind for n in p.statements[1:3]] == ["call", "call"]


def test_events_properties_and_points():
    p = mb.parse_program(
        "OnEvent EV1 = System.DIn[1] = 1 Priority = 5\n EventOff EV1\nEnd OnEvent\n"
        "OnError\n Catch 3001\n  Print \"x\"\n Catch Else\nEnd OnError\n"
        "Program\n EventOn EV1\n ROBOT.En = ON\n A1.Abs = 0\n ROBOT.VTran = 250\n System.DOut[3] = 1\n"
        " a[1][2] = 5\n p = ROBOT.Here\n If gxyz.IsMoving Then Sleep 1\n"
        " Moves ROBOT O:#{0, WSCPL, 0, 0, 0, 0} VelocityTrans = 100\n Moves #{1, 2, 3, 4}\n Move p\n"
        " Circle Angle = 90 CircleCenter = {20, 10}\n Attach\n Detach\n ? \"done\"; x\n"
        "End Program\n")
    ev = p.statements[0]
    assert ev.kind == "onevent" and ev.cond[0] == "bin" and ev.options == (("Priority", ("num", 5.0)),)
    assert p.statements[1].kind == "onerror" and len(p.statements[1].catches) == 2
    assigns = [n for n in p.walk() if n.kind == "assign"]
    assert assigns[0].target == ("prop", ("var", "robot", "ROBOT"), "en", "En")
    assert assigns[3].target[0] == "index" and assigns[4].target[0] == "index"
    moves = [n for n in p.walk() if n.kind == "command" and n.name == "moves"]
    assert moves[0].args[1][0] == "cpd" and moves[1].args == (("loc", tuple(("num", float(v)) for v in (1, 2, 3, 4))),)
    circle = [n for n in p.walk() if n.kind == "command" and n.name == "circle"][0]
    assert circle.args == () and [k for k, _ in circle.nodal] == ["Angle", "CircleCenter"]


def test_numbers_are_ascii_only():
    # Arabic-Indic and full-width digits are not numbers in a program (nor names).
    for digits in ("١٢٣", "１２３"):
        assert code_of(f"x = {digits}\n")[0] == 401


# -- the fast path reads exactly what the grammar reads --------------------------------------------
_num = st.floats(-1e6, 1e6, allow_nan=False).map(lambda v: f"{v:.3f}") | st.integers(-999, 999).map(str)


@st.composite
def simple_motion_line(draw):
    cmd = draw(st.sampled_from(["Moves", "MOVES", "moveskd", "Move", "MovesKD"]))
    elem = draw(st.sampled_from(["ROBOT", "scara", "Arm_1"]))
    n = draw(st.sampled_from([3, 4, 6]))
    vals = ", ".join(draw(_num) for _ in range(n))
    sp = draw(st.sampled_from(["", " ", "  "]))
    nod = draw(st.lists(st.tuples(st.sampled_from(["VTran", "VelocityTrans", "Abs", "Vcruise"]), _num),
                        max_size=2, unique_by=lambda t: t[0]))
    tail = "".join(f" {k}{sp}={sp}{v}" for k, v in nod)
    comment = draw(st.sampled_from(["", " ' to the probe"]))
    return f"{sp}{cmd} {elem} #{{{sp}{vals}{sp}}}{tail}{comment}"


def _fields(n):
    return (n.kind, n.line, n.col, n.text, n.name, n.orig, n.args, n.nodal)


@settings(max_examples=150, deadline=None)
@given(st.lists(simple_motion_line(), min_size=1, max_size=6))
def test_fast_path_equals_the_grammar(lines):
    text = "\n".join(lines) + "\n"
    fast = mb._parse(text.split("\n")[:-1], None, fast=True)
    slow = mb._parse(text.split("\n")[:-1], None, fast=False)
    assert [_fields(a) for a in fast.statements] == [_fields(b) for b in slow.statements]
    assert all("fast" in n.f for n in fast.statements)


def test_regression_wspc_command_without_its_arguments():
    # Found by test_fuzz_arbitrary_text: the replay indexed the missing robot argument (a crash).
    assert code_of("WSPC_ACTIVATE_ALL\n") == (401, 1)
    assert code_of("Program\n  WSPC_ACTIVATE ROBOT.ElementID\nEnd Program\n") == (401, 2)
    mb.parse_program("Program\n  WSPC_ACTIVATE_ALL ROBOT.ElementID\nEnd Program\n")


# -- the other fast lines read exactly what the grammar reads ----------------------------------------
def _item(x):
    if isinstance(x, mb.Node):
        return ("node", x.kind, x.line, x.col, x.text, x.f)
    if isinstance(x, mb._Part):
        return ("part", x.kind, x.col, x.fields)
    return x


def _fast_and_grammar(raw):
    """(the fast reader's item, the grammar's item or its error code) for one line."""
    fast = mb._fast_simple(raw, 7)
    try:
        slow = mb._read_line(raw, 7, mb._parser(), fast=False)
    except WspcError as e:
        slow = e.code
    return fast, slow


@st.composite
def simple_line(draw):
    sp = st.sampled_from(["", " ", "  ", "\t"])
    name = draw(st.sampled_from(["x", "k", "Speed_2", "s$", "ROBOT", "loop", "next", "If", "nan", "Mod"]))
    num = draw(st.sampled_from(["1", "0", "2.5", "1e3", ".5", "5.", "1e999", "007", "3E-2"]))
    form = draw(st.sampled_from(["assign", "op", "sleep", "end", "next", "loop", "else", "junk", "if"]))
    tail = draw(st.sampled_from(["", " ' note", "'x", " Rem r", " junk"]))
    if form == "assign":
        body = f"{name}{draw(sp)}={draw(sp)}{draw(st.sampled_from(['', '-', '+', '- ']))}{num}"
    elif form == "op":
        left = draw(st.sampled_from(["k", "x", "inf", "Then", "a$"]))
        body = f"{name} = {left}{draw(sp)}{draw(st.sampled_from(['+', '-', '*', '/']))}{draw(sp)}{num}"
    elif form == "sleep":
        body = f"{draw(st.sampled_from(['Sleep', 'SLEEP', 'sleep']))} {draw(st.sampled_from(['', '-']))}{num}"
    elif form == "end":
        body = f"{draw(st.sampled_from(['End', 'END', 'end']))}{draw(st.sampled_from([' ', '  ', chr(9)]))}" + \
            draw(st.sampled_from(["If", "While", "Sub", "Function", "Select", "With", "Try", "OnError",
                                  "OnEvent", "Iffy", "Program"]))
    elif form == "if":
        body = (f"{draw(st.sampled_from(['If', 'IF', 'if']))} {name}{draw(sp)}"
                f"{draw(st.sampled_from(['=', '<>', '<', '>', '<=', '>=', '=<']))}{draw(sp)}{num}"
                f"{draw(st.sampled_from([' Then', ' then', '  THEN', ' Then x = 1', 'Then']))}")
    elif form == "next":
        body = "Next" + draw(st.sampled_from(["", " i", " If", " i j", " I$"]))
    else:
        body = {"loop": "Loop", "else": "Else", "junk": name}[form]
    return draw(sp) + body + tail


@settings(max_examples=300, deadline=None)
@given(simple_line())
def test_fast_simple_lines_equal_the_grammar(raw):
    fast, slow = _fast_and_grammar(raw)
    if fast is not None:  # read by the fast path: exactly what the grammar reads
        assert _item(fast) == _item(slow), raw


def test_fast_simple_lines_on_the_test_programs():
    from pathlib import Path

    n = 0
    for path in sorted((Path(__file__).resolve().parents[1] / "rules" / "programs").glob("*.prg")):
        for raw in path.read_text(encoding="utf-8").splitlines():
            fast, slow = _fast_and_grammar(raw)
            if fast is not None:
                n += 1
                assert _item(fast) == _item(slow), raw
    assert n >= 10  # the forms are common in real programs (20 of the lines here)
