"""The line-by-line reader (planner.io.mcbasic) gives exactly the statements of the session-2
whole-program LALR parse (tests/mcbasic_reference/parser.py, kept verbatim): on every test
program, on random programs of every block kind, and the same error (code, line) on random
damaged ones."""
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mcbasic_reference.parser as old
from planner.io import mcbasic as mb
from planner.model.errors import WspcError

PROGRAMS = sorted((Path(__file__).resolve().parents[1] / "rules" / "programs").glob("*.prg"))


def canon(x):
    """A Node tree as plain tuples (kind, line, column, text, fields), for ==."""
    if isinstance(x, (mb.Node, old.Node)):
        return (x.kind, x.line, x.col, x.text, tuple(sorted((k, canon(v)) for k, v in x.f.items())))
    if isinstance(x, tuple):
        return tuple(canon(v) for v in x)
    if isinstance(x, dict):
        return tuple(sorted((k, canon(v)) for k, v in x.items()))
    return x


def outcome(module, text, fast=True):
    """The program's statements, subs and flags, or the error's (code, line)."""
    try:
        if fast:
            p = module.parse_program(text)
        else:
            p = module._parse(text.split("\n")[:-1], None, fast=False)
    except WspcError as e:
        return ("error", e.code, e.line)
    return (canon(p.statements), sorted(p.subs), p.n_lines, p.has_program_block, p.lines)


@pytest.mark.parametrize("path", PROGRAMS, ids=lambda p: p.name)
def test_test_programs_read_the_same(path):
    text = path.read_text(encoding="utf-8")
    new = outcome(mb, text)
    assert new[0] != "error"
    assert new == outcome(old, text)


# -- random programs ---------------------------------------------------------------------------
_SIMPLE = [
    "x = 1", "x = x + 2 * (y - 1) / 3", "y = -x Mod 3", "s = LEFT$(\"abc\", 2) + \"d\"",
    "Moves ROBOT #{500, 0, 0, 0, 180, 0} VTran = 250", "Moves ROBOT #{510, -10, 5, 0, 180, 0}",
    "MovesKD ROBOT #{1, 2, 3, 0, 0, 0} Abs = 0", "Move A1 10", "Move ROBOT {0, -90, 90, 0, 0, 0}",
    "Moves #{1, 2, 3}", "Moves ROBOT #{480 + x * 2, -10, 0, 0, 180, 0}", "Sleep 10",
    "Print \"a\"; x", "? x", "Call S(1)", "S(2)", "If x > 1 Then x = 2 Else x = 3",
    "If System.DIn[1] = 1 Then Exit Sub", "Dim k as Long", "Dim p as Location of XYZR = #{1, 2, 3, 4}",
    "ROBOT.VTran = 100", "A1.Abs = 0", "a[1] = 2", "WaitForMotion ROBOT", "' a comment",
    "Rem a remark", "", "   ", "r = WSPC_GET_NUM(ROBOT.ElementID)", "EventOn EV1",
    "Moves ROBOT O:#{0, 10, 0, 0, 0, 0}", "StartTask t1.prg", "x = 1 ' with a comment",
    "Circle Angle = 90 CircleCenter = {20, 10}", "Jog A1 200 TimeJog = 20",
]


def _case(draw, word):
    return draw(st.sampled_from([word, word.upper(), word.lower()]))


@st.composite
def body(draw, depth=0):
    n = draw(st.integers(0, 4))
    out = []
    for _ in range(n):
        if depth < 3 and draw(st.integers(0, 3)) == 0:
            out += draw(block(depth + 1))
        else:
            out.append(draw(st.sampled_from(_SIMPLE)))
    return out


@st.composite
def block(draw, depth):
    kind = draw(st.sampled_from(["if", "for", "while", "do", "dopre", "dopost", "select", "with",
                                 "try"]))
    b = lambda: draw(body(depth))  # noqa: E731
    if kind == "if":
        out = [_case(draw, "If") + " x = 1 Then"] + b()
        for _ in range(draw(st.integers(0, 2))):
            out += ["ElseIf y < 2 Then"] + b()
        if draw(st.booleans()):
            out += [_case(draw, "Else")] + b()
        return out + [_case(draw, "End If")]
    if kind == "for":
        return ["For i = 1 To 5" + draw(st.sampled_from(["", " Step 2"]))] + b() + \
            [draw(st.sampled_from(["Next", "Next i", "next I"]))]
    if kind == "while":
        return ["While k < 3"] + b() + [_case(draw, "End While")]
    if kind == "do":
        return ["Do"] + b() + ["Loop"]
    if kind == "dopre":
        return ["Do " + draw(st.sampled_from(["While", "Until"])) + " k > 2"] + b() + ["Loop"]
    if kind == "dopost":
        return ["Do"] + b() + ["Loop " + draw(st.sampled_from(["While", "Until"])) + " k >= 2"]
    if kind == "select":
        out = ["Select Case x"]
        for item in draw(st.lists(st.sampled_from(["1", "1, 2", "3 To 5", "Is >= 7", "Else"]), max_size=3)):
            out += ["Case " + item] + b()
        return out + ["End Select"]
    if kind == "with":
        return ["With ROBOT"] + b() + ["End With"]
    out = ["Try"] + b()
    for c in draw(st.lists(st.sampled_from(["Catch 3001", "Catch Else", "Catch"]), max_size=2)):
        out += [c] + b()
    if draw(st.booleans()):
        out += ["Finally"] + b()
    return out + ["End Try"]


@st.composite
def program(draw):
    lines = ["Dim Shared x as Double", "Program", "  Dim i as Long", "  Attach ROBOT"]
    lines += draw(body(0))
    lines += ["  Detach ROBOT", "End Program", "Sub S(ByVal j as Long)"] + draw(body(1)) + ["End Sub"]
    if draw(st.booleans()):
        lines += ["OnError", "  Catch 3001", "    Print \"e\"", "  Catch Else", "End OnError"]
    indent = draw(st.sampled_from(["", "  ", "\t"]))
    return "\n".join(indent + ln if ln.strip() else ln for ln in lines) + "\n"


@settings(max_examples=120, deadline=None)
@given(program())
def test_random_programs_read_the_same(text):
    new = outcome(mb, text)
    assert new == outcome(old, text)
    assert outcome(mb, text, fast=False) == outcome(old, text, fast=False)


def _damage(text, data):
    lines = text.split("\n")[:-1]
    how = data.draw(st.sampled_from(["drop", "dup", "swap"]))
    i = data.draw(st.integers(0, len(lines) - 1))
    if how == "drop":
        del lines[i]
    elif how == "dup":
        lines.insert(i, lines[i])
    else:
        j = data.draw(st.integers(0, len(lines) - 1))
        lines[i], lines[j] = lines[j], lines[i]
    return "\n".join(lines) + "\n"


_BLOCK_WORDS = ("end", "next", "loop", "else", "elseif", "case", "catch", "finally")


@settings(max_examples=150, deadline=None)
@given(program(), st.data())
def test_damaged_programs_fail_the_same(text, data):
    """The same error at the same line, with one intended difference: a block's middle or end
    where no such block is open (``End Sub`` after End Program, ``Next`` in a While) was read by
    the whole-program parser as a command named End/Next/... (E402 unknown command, or E409 a
    statement outside Program, or, that command accepted, another error elsewhere); read line
    by line it is E401 "unexpected 'End Sub'" at that line. Both refuse the program."""
    bad = _damage(text, data)
    new, ref = outcome(mb, bad), outcome(old, bad)
    if new != ref and new[0] == ref[0] == "error" and new[1] == 401:
        word = bad.split("\n")[new[2] - 1].split()[0].lower()
        assert word in _BLOCK_WORDS, (new, ref, bad)
        return
    assert new == ref, bad
