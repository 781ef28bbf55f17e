"""A reader for the MC-Basic programs the checker replays: a tokenizer and a line parser.

MC-Basic is line-oriented and case-insensitive ("MC-Basic Language Fundamentals",
http://softmc.servotronix.com/wiki/MC-Basic_Language_Fundamentals: ``< >`` fields, ``{ }``
optional, except that ``{ }`` is also the vector notation; node properties such as
VelocityCruise are optional parts of a motion command). What this reader supports:

* ``Program`` ... ``End Program`` (a task; "MC-Basic:PROGRAMCONTEXT" shows the form). A file
  without any ``Program`` line is read as a terminal script. One Program block per file.
* comments: ``'`` to the end of the line (outside strings) and ``Rem`` lines.
* ``Attach <element>`` / ``Detach [<element>]``: "a group must be attached in order to be moved
  from within a task" (wiki, MC-Basic:CIRCLE, Limitations) — inside a Program a motion of a
  robot that is not attached is an E409, as are Attach twice, Detach without Attach and an
  element still attached at ``End Program``.
* ``Moves <robot> <target> {<Property> = <value>}*`` and ``MovesKD`` likewise; ``Move <robot>
  <target> {...}`` (joint-interpolated); single-axis ``Move A<n> <value> {...}`` (rule 14; axes
  are A1, A2, ... as in "Basic Motion Elements"). The wiki's examples: ``MOVES SCARA {1,2,3,4}
  armcmd=1``, ``MOVE SCARA {1,2,3,4} armcmd=1`` (MC-Basic:robot.ARMCMD).
  A target is a location ``#{x, y, z, yaw, pitch, roll}`` (Cartesian, mm/deg), a joint vector
  ``{j1, ..., jn}`` (deg), or a location variable. ``Abs = 0`` (or ``Absolute = 0``) makes a
  location relative to the current pose (default ``Abs = 1``, absolute); every other
  ``Name = value`` property (VelocityCruise, Vcruise, VelocityFinal, ArmCmd, ...) is accepted
  and recorded.
* ``Circle <robot> CirclePoint = <pt> TargetPoint = <pt> {...}`` or ``Circle <robot> Angle =
  <deg> CircleCenter = <pt> {CirclePlane = 0|1|2} {...}`` (MC-Basic:CIRCLE,
  http://softmc.servotronix.com/index.php?title=MC-Basic%3ACIRCLE: "Circle XYTable Angle = 90
  CircleCenter = {20,10} Vcruise = 500", "Circle XYtable CirclePoint = {10,20} TargetPoint =
  {100,200}").
* ``Jog <axis> <velocity> {TimeJog = <ms>} {...}`` (MC-Basic:JOG,
  http://softmc.servotronix.com/wiki/MC-Basic:JOG: "Jog X-axis 200 TimeJog=20").
* the ``WSPC_*`` functions of the spec, as a call statement (``WSPC_ACTIVATE_ALL(ROBOT.ElementID)``,
  ``Call WSPC_...``), printed (``?WSPC_GET_INDEX(1)``, ``Print ...``), or as the right side of
  an assignment or a ``Dim`` (``Dim x as long = WSPC_ACTIVATE_ALL(ROBOT.ElementID)``, ``x =
  WSPC_PARSE_XML(ROBOT.ElementID, "cell.xml")``). The robot argument is ``<robot>.ElementID``,
  a number, or a variable holding one. Workspace numbers given as literals must be 1..16
  (E404). FIND_ENTRY / FIND_EXIT write their fourth argument, a location variable.
* ``Dim <name> [Shared] As <type> [Of <type>] [= <value>]``, ``<name> = <value>`` (numbers,
  strings, locations, joint vectors, ``<robot>.ElementID``, WSPC calls), property assignments
  ``<element>.<property> = <value>`` (``<robot>.Abs`` sets the default for later motions;
  ``<robot>.En`` / ``.Enable`` powers the robot on and off — rules 4 and 5), ``Sleep <ms>``.

Everything else — control flow (If, For, While, Goto, Sub, Function, OnEvent, ...), Select,
expressions — is E402, reported, never skipped: the checker replays straight-line programs.

Errors: E401 syntax (with its line), E402 unknown statement, E404 workspace number out of range,
E405 bad location (not six numbers), E406 NaN/inf, E407 more than 1,000,000 lines or 16 MiB,
E409 Program/Attach structure. E403 (unknown robot) is raised by the checker, which knows the
cell. Time and memory are linear in the program's size.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Iterator

import numpy as np

from planner.model.errors import Code, WspcError
from planner.io.textfile import MAX_LINE_CHARS, read_limited_text, split_lines
from planner.model.numbers import MAX_ABS_ANGLE, MAX_ABS_COORDINATE, is_number_text

__all__ = [
    "parse_location",
    "parse_program",
    "read_program",
    "tokenize_line",
    "Token",
    "ProgramText",
    "Statement",
    "ProgramStart",
    "ProgramEnd",
    "Attach",
    "Detach",
    "MotionStmt",
    "WspcCall",
    "Assign",
    "PropertySet",
    "NoOp",
    "WSPC_FUNCTIONS",
    "MAX_LINES",
    "MAX_BYTES",
]

MAX_LINES = 1_000_000
MAX_BYTES = 16 * 1024 * 1024

#: name -> (number of arguments, indices of workspace-number arguments)
WSPC_FUNCTIONS: dict[str, tuple[int, tuple[int, ...]]] = {
    "WSPC_PARSE_XML": (2, ()),
    "WSPC_GET_NUM": (1, ()),
    "WSPC_ACTIVATE_ALL": (1, ()),
    "WSPC_DEACTIVATE_ALL": (1, ()),
    "WSPC_ACTIVATE": (2, (1,)),
    "WSPC_DEACTIVATE": (2, (1,)),
    "WSPC_GET_INDEX": (1, ()),
    "WSPC_FIND_ENTRY": (4, (1, 2)),
    "WSPC_FIND_EXIT": (4, (1, 2)),
}
MAX_WORKSPACE_NUMBER = 16  # rule 1

_CONTROL_FLOW = {
    "if", "then", "else", "elseif", "for", "next", "while", "wend", "do", "loop", "goto",
    "gosub", "return", "sub", "function", "select", "case", "onevent", "eventon", "eventoff",
    "onerror", "onsystemerror", "exit", "try", "catch", "with",
}

# -- locations -----------------------------------------------------------------------------------
_NUM_RE = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?\Z")
_NONFINITE_RE = re.compile(r"[+-]?(?:nan|inf|infinity|1\.#inf|1\.#ind)\Z", re.IGNORECASE)


def _number(text: str, line: int | None, what: str) -> float:
    t = text.strip()
    if is_number_text(t):  # the one numeric grammar: ASCII digits only ("１００" is E405)
        v = float(t)
        if not math.isfinite(v):
            raise WspcError(Code.LOCATION_NOT_FINITE, f"{what}: {t!r} is too large to be a number", line=line)
        return v
    if _NONFINITE_RE.match(t):
        raise WspcError(Code.LOCATION_NOT_FINITE, f"{what}: {t!r} is not a finite number", line=line)
    raise WspcError(Code.BAD_LOCATION, f"{what}: {t!r} is not a number", line=line)


def _vector(body: str, line: int | None, what: str) -> np.ndarray:
    parts = body.split(",")
    if parts == [""] or any(not p.strip() for p in parts):
        raise WspcError(Code.BAD_LOCATION, f"{what}: empty value in {{{body}}}", line=line)
    return np.array([_number(p, line, what) for p in parts], dtype=float)


def parse_location(text: str, *, line: int | None = None) -> np.ndarray:
    """``"#{x, y, z, yaw, pitch, roll}"`` -> (6,) float (mm, deg).

    The ``#`` and the braces may be left out (``"1, 2, 3, 0, 0, 0"``) for command lines.
    Raises E405 for anything but six numbers (5 or 7 values, words, empty), E406 for NaN/inf.
    """
    if not isinstance(text, str):
        raise WspcError(Code.BAD_LOCATION, f"a location must be text like #{{x,y,z,yaw,pitch,roll}}, got {type(text).__name__}")
    t = text.strip()
    if t.startswith("#"):
        t = t[1:].strip()
        if not t.startswith("{"):
            raise WspcError(Code.BAD_LOCATION, f"location {text!r}: expected '{{' after '#'", line=line)
    if t.startswith("{") or t.endswith("}"):
        if not (t.startswith("{") and t.endswith("}")):
            raise WspcError(Code.BAD_LOCATION, f"location {text!r}: unbalanced braces", line=line)
        t = t[1:-1]
    v = _vector(t, line, "location")
    if v.shape != (6,):
        raise WspcError(Code.BAD_LOCATION, f"location {text.strip()!r} has {v.size} values; expected 6: "
                        "#{x, y, z, yaw, pitch, roll}", line=line)
    # the controller's ranges (planner.model.numbers): 1e308 deg once made a rotation's SVD fail
    for i, (x, lim) in enumerate(zip(v, (MAX_ABS_COORDINATE,) * 3 + (MAX_ABS_ANGLE,) * 3)):
        if abs(x) > lim:
            raise WspcError(Code.LOCATION_NOT_FINITE, f"location {text.strip()!r}: "
                            f"{'x y z yaw pitch roll'.split()[i]} = {x:g} is outside ±{lim:g}", line=line)
    return v


# -- tokens --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Token:
    """kind: NUM, ID, STR, LOC (``#{...}``, value = the text inside), VEC (``{...}``), OP."""

    kind: str
    value: str
    col: int


_TOKEN_RE = re.compile(r"""
    (?P<ws>[ \t\r\f\v]+)
  | (?P<comment>')
  | (?P<LOC>\#[ \t]*\{(?P<locbody>[^{}]*)\})
  | (?P<VEC>\{(?P<vecbody>[^{}]*)\})
  | (?P<NUM>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)
  | (?P<ID>[A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*)*)
  | (?P<STR>"[^"]*")
  | (?P<OP><>|<=|>=|[=(),?+\-*/<>])
""", re.VERBOSE)


def tokenize_line(text: str, line: int) -> list[Token]:
    """The tokens of one line (comments dropped). E401 on a character MC-Basic has no use for."""
    out: list[Token] = []
    pos, n = 0, len(text)
    match = _TOKEN_RE.match
    while pos < n:
        m = match(text, pos)
        if m is None:
            ch = text[pos]
            if ch == '"':
                raise WspcError(Code.PROGRAM_SYNTAX, f"unterminated string at column {pos + 1}", line=line)
            if ch in "#{}":
                raise WspcError(Code.BAD_LOCATION if ch != "}" else 401,
                                f"unbalanced or nested braces at column {pos + 1}", line=line)
            raise WspcError(Code.PROGRAM_SYNTAX, f"unexpected character {ch!r} at column {pos + 1}", line=line)
        kind = m.lastgroup
        if kind in ("locbody", "vecbody"):  # lastgroup names the innermost group
            kind = "LOC" if kind == "locbody" else "VEC"
        if kind == "comment":
            break
        if kind != "ws":
            if kind == "LOC":
                out.append(Token("LOC", m.group("locbody"), pos))
            elif kind == "VEC":
                out.append(Token("VEC", m.group("vecbody"), pos))
            else:
                out.append(Token(kind, m.group(kind), pos))
        pos = m.end()
    return out


# -- statements ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Statement:
    line: int
    text: str


@dataclass(frozen=True)
class ProgramStart(Statement):
    pass


@dataclass(frozen=True)
class ProgramEnd(Statement):
    pass


@dataclass(frozen=True)
class Attach(Statement):
    element: str


@dataclass(frozen=True)
class Detach(Statement):
    element: str | None


#: A value in a statement: ("num", float) | ("str", s) | ("loc", (6,)) | ("vec", (n,)) |
#: ("var", name) | ("elementid", robot) | ("call", WspcCall)
Value = tuple


@dataclass(frozen=True, eq=False)
class MotionStmt(Statement):
    """kind: MOVES, MOVESKD, MOVE, MOVE_AXIS, CIRCLE, JOG. ``element`` is the robot (or the axis
    name for MOVE_AXIS / JOG on an axis); ``target`` a Value; ``options`` lower-case name ->
    Value (original spelling in ``option_names``)."""

    kind: str
    element: str
    target: Value | None = None
    axis: int | None = None
    options: dict = field(default_factory=dict)
    option_names: tuple[str, ...] = ()

    def absolute(self, default: bool = True) -> bool:
        for key in ("abs", "absolute"):
            if key in self.options:
                return bool(self.options[key][1])
        return default


@dataclass(frozen=True, eq=False)
class WspcCall(Statement):
    """A WSPC function call. ``result`` is the variable it is assigned to (None: a call
    statement or a print); ``printed`` for ``?``/``Print``."""

    function: str
    args: tuple
    result: str | None = None
    printed: bool = False


@dataclass(frozen=True, eq=False)
class Assign(Statement):
    name: str
    value: Value | None  # None: a declaration without a value


@dataclass(frozen=True, eq=False)
class PropertySet(Statement):
    element: str
    prop: str
    value: Value


@dataclass(frozen=True)
class NoOp(Statement):
    what: str


@dataclass(frozen=True)
class ProgramText:
    """A parsed program: its statements in order, the number of lines, where it came from."""

    statements: tuple[Statement, ...]
    n_lines: int
    source: str | None = None
    has_program_block: bool = False

    def __iter__(self) -> Iterator[Statement]:
        return iter(self.statements)


# -- the parser ----------------------------------------------------------------------------------
_AXIS_RE = re.compile(r"[Aa](\d+)\Z")
_MOTIONS = {"moves": "MOVES", "moveskd": "MOVESKD", "move": "MOVE", "circle": "CIRCLE", "jog": "JOG"}


class _Line:
    """A cursor over the tokens of one line."""

    __slots__ = ("toks", "i", "line")

    def __init__(self, toks: list[Token], line: int):
        self.toks, self.i, self.line = toks, 0, line

    def peek(self, k: int = 0) -> Token | None:
        j = self.i + k
        return self.toks[j] if j < len(self.toks) else None

    def next(self, what: str) -> Token:
        t = self.peek()
        if t is None:
            raise WspcError(Code.PROGRAM_SYNTAX, f"expected {what} at the end of the line", line=self.line)
        self.i += 1
        return t

    def at_end(self) -> bool:
        return self.i >= len(self.toks)

    def expect_op(self, op: str) -> None:
        t = self.next(f"'{op}'")
        if t.kind != "OP" or t.value != op:
            raise WspcError(Code.PROGRAM_SYNTAX, f"expected '{op}', found {t.value!r} at column {t.col + 1}",
                            line=self.line)

    def end(self) -> None:
        t = self.peek()
        if t is not None:
            raise WspcError(Code.PROGRAM_SYNTAX, f"unexpected {t.value!r} at column {t.col + 1}", line=self.line)

    def ident(self, what: str) -> str:
        t = self.next(what)
        if t.kind != "ID":
            raise WspcError(Code.PROGRAM_SYNTAX, f"expected {what}, found {t.value!r} at column {t.col + 1}",
                            line=self.line)
        return t.value


def _value(c: _Line, what: str) -> Value:
    """A simple value: signed number, string, location, vector, variable, X.ElementID, WSPC call."""
    t = c.next(what)
    line = c.line
    if t.kind == "OP" and t.value in "+-":
        u = c.next("a number")
        if u.kind == "NUM":
            return ("num", _number(t.value + u.value, line, what))
        if u.kind == "ID" and _NONFINITE_RE.match(u.value):
            raise WspcError(Code.LOCATION_NOT_FINITE, f"{what}: {u.value!r} is not a finite number", line=line)
        raise WspcError(Code.PROGRAM_SYNTAX, f"expected a number after {t.value!r}", line=line)
    if t.kind == "NUM":
        return ("num", _number(t.value, line, what))
    if t.kind == "STR":
        return ("str", t.value[1:-1])
    if t.kind == "LOC":
        return ("loc", parse_location("{" + t.value + "}", line=line))
    if t.kind == "VEC":
        return ("vec", _vector(t.value, line, what))
    if t.kind == "ID":
        nxt = c.peek()
        if t.value.upper().startswith("WSPC_") and nxt is not None and nxt.value == "(":
            return ("call", _call_args(c, t.value, line))
        if _NONFINITE_RE.match(t.value):
            raise WspcError(Code.LOCATION_NOT_FINITE, f"{what}: {t.value!r} is not a finite number", line=line)
        head, _, tail = t.value.rpartition(".")
        if head and tail.lower() == "elementid":
            return ("elementid", head)
        return ("var", t.value)
    raise WspcError(Code.PROGRAM_SYNTAX, f"expected {what}, found {t.value!r} at column {t.col + 1}", line=line)


def _call_args(c: _Line, name: str, line: int) -> tuple[str, tuple]:
    fn = name.upper()
    if fn not in WSPC_FUNCTIONS:
        raise WspcError(Code.PROGRAM_UNKNOWN_STATEMENT, f"unknown WSPC function {name} (known: {', '.join(WSPC_FUNCTIONS)})",
                        line=line)
    c.expect_op("(")
    args: list[Value] = []
    if not (c.peek() is not None and c.peek().value == ")"):
        while True:
            args.append(_value(c, f"an argument of {fn}"))
            t = c.next("',' or ')'")
            if t.kind == "OP" and t.value == ")":
                break
            if not (t.kind == "OP" and t.value == ","):
                raise WspcError(Code.PROGRAM_SYNTAX, f"expected ',' or ')' in {fn}(...), found {t.value!r}", line=line)
    else:
        c.next("')'")
    nargs, ws_args = WSPC_FUNCTIONS[fn]
    if len(args) != nargs:
        raise WspcError(Code.PROGRAM_SYNTAX, f"{fn} takes {nargs} argument(s), got {len(args)}", line=line)
    for j in ws_args:
        kind, v = args[j]
        if kind == "num" and (v != int(v) or not 1 <= v <= MAX_WORKSPACE_NUMBER):
            raise WspcError(Code.PROGRAM_BAD_WORKSPACE, f"{fn}: workspace number {v:g} is out of range 1..{MAX_WORKSPACE_NUMBER}",
                            line=line)
        if kind not in ("num", "var"):
            raise WspcError(Code.PROGRAM_SYNTAX, f"{fn}: a workspace number must be a number or a variable", line=line)
    if fn in ("WSPC_FIND_ENTRY", "WSPC_FIND_EXIT") and args[3][0] != "var":
        raise WspcError(Code.PROGRAM_SYNTAX, f"{fn}: the fourth argument must be a location variable", line=line)
    if fn == "WSPC_PARSE_XML" and args[1][0] not in ("str", "var"):
        raise WspcError(Code.PROGRAM_SYNTAX, f"{fn}: the second argument must be a file name string", line=line)
    return fn, tuple(args)


def _options(c: _Line) -> tuple[dict, tuple[str, ...]]:
    opts: dict = {}
    names: list[str] = []
    while not c.at_end():
        name = c.ident("a property name (Name = value)")
        c.expect_op("=")
        v = _value(c, f"the value of {name}")
        if v[0] == "call":
            raise WspcError(Code.PROGRAM_SYNTAX, f"a WSPC call cannot be the value of {name}", line=c.line)
        key = name.lower()
        if key in opts:
            raise WspcError(Code.PROGRAM_SYNTAX, f"property {name} is given twice", line=c.line)
        if key in ("abs", "absolute") and not (v[0] == "num" and v[1] in (0.0, 1.0)):
            raise WspcError(Code.PROGRAM_SYNTAX, f"{name} must be 0 or 1", line=c.line)
        opts[key] = v
        names.append(name)
    return opts, tuple(names)


def _motion(c: _Line, word: str, line: int, text: str) -> MotionStmt:
    kind = _MOTIONS[word]
    element = c.ident("a robot or axis name")
    axis_m = _AXIS_RE.match(element)
    if kind == "MOVE" and axis_m:
        value = _value(c, "the axis position")
        if value[0] not in ("num", "var"):
            raise WspcError(Code.PROGRAM_SYNTAX, f"Move {element}: the axis position must be a number", line=line)
        opts, names = _options(c)
        return MotionStmt(line, text, "MOVE_AXIS", element, value, int(axis_m.group(1)), opts, names)
    if kind == "JOG":
        value = _value(c, "the jog velocity")
        if value[0] not in ("num", "var"):
            raise WspcError(Code.PROGRAM_SYNTAX, "Jog: the velocity must be a number", line=line)
        opts, names = _options(c)
        return MotionStmt(line, text, "JOG", element, value,
                          int(axis_m.group(1)) if axis_m else None, opts, names)
    if kind == "CIRCLE":
        opts, names = _options(c)
        has3 = "circlepoint" in opts and "targetpoint" in opts
        hasc = "angle" in opts and "circlecenter" in opts
        if has3 == hasc:
            raise WspcError(Code.PROGRAM_SYNTAX, "Circle needs CirclePoint = <point> TargetPoint = <point>, or "
                            "Angle = <deg> CircleCenter = <point>", line=line)
        for key in ("circlepoint", "targetpoint", "circlecenter"):
            if key in opts and opts[key][0] not in ("loc", "vec", "var"):
                raise WspcError(Code.PROGRAM_SYNTAX, f"Circle: {key} must be a point", line=line)
        if "angle" in opts and opts["angle"][0] not in ("num", "var"):
            raise WspcError(Code.PROGRAM_SYNTAX, "Circle: Angle must be a number", line=line)
        if "circleplane" in opts and not (opts["circleplane"][0] == "num"
                                          and opts["circleplane"][1] in (0.0, 1.0, 2.0)):
            raise WspcError(Code.PROGRAM_SYNTAX, "Circle: CirclePlane must be 0 (XY), 1 (XZ) or 2 (YZ)", line=line)
        return MotionStmt(line, text, "CIRCLE", element, None, None, opts, names)
    if axis_m:
        raise WspcError(Code.PROGRAM_SYNTAX, f"{word.capitalize()} {element}: a single axis moves only with Move "
                        f"{element} <value>", line=line)
    target = _value(c, "the target (#{x,y,z,yaw,pitch,roll}, {joints} or a location variable)")
    if target[0] not in ("loc", "vec", "var"):
        raise WspcError(Code.PROGRAM_SYNTAX, f"{word.capitalize()}: the target must be a location, a joint vector "
                        "or a location variable", line=line)
    opts, names = _options(c)
    return MotionStmt(line, text, kind, element, target, None, opts, names)


def _statement(toks: list[Token], line: int, text: str) -> Statement:
    c = _Line(toks, line)
    first = c.peek()
    word = first.value.lower() if first.kind == "ID" else first.value
    if first.kind == "OP" and first.value == "?":
        c.next("?")
        return _print(c, line, text)
    if first.kind != "ID":
        raise WspcError(Code.PROGRAM_SYNTAX, f"a statement cannot start with {first.value!r}", line=line)
    if word == "rem":
        return NoOp(line, text, "comment")
    if word == "program":
        c.next("Program")
        while not c.at_end():  # Program Continue / a name: accepted
            c.ident("Program's options")
        return ProgramStart(line, text)
    if word == "while":
        return _wait_start(c, line, text)
    if word == "end":
        c.next("End")
        what = c.ident("'Program'") if not c.at_end() else ""
        if what.lower() == "program":
            c.end()
            return ProgramEnd(line, text)
        if what.lower() == "while":
            c.end()
            return NoOp(line, text, "wait-end")
        raise WspcError(Code.PROGRAM_UNKNOWN_STATEMENT, f"'End {what}' is not supported (control flow, subroutines)", line=line)
    if word in ("attach", "detach"):
        c.next(word)
        name = None if c.at_end() else c.ident("an element name")
        c.end()
        if word == "attach":
            if name is None:
                raise WspcError(Code.PROGRAM_SYNTAX, "Attach needs an element name", line=line)
            return Attach(line, text, name)
        return Detach(line, text, name)
    if word in _MOTIONS:
        c.next(word)
        return _motion(c, word, line, text)
    if word == "print":
        c.next("Print")
        return _print(c, line, text)
    if word == "call":
        c.next("Call")
        t = c.peek()
        if t is None or t.kind != "ID" or not t.value.upper().startswith("WSPC_"):
            raise WspcError(Code.PROGRAM_UNKNOWN_STATEMENT, "only WSPC_* functions can be called", line=line)
        v = _value(c, "a WSPC call")
        c.end()
        return WspcCall(line, text, v[1][0], v[1][1])
    if word == "sleep":
        c.next("Sleep")
        v = _value(c, "the sleep time")
        if v[0] not in ("num", "var"):
            raise WspcError(Code.PROGRAM_SYNTAX, "Sleep needs a time in ms", line=line)
        c.end()
        return NoOp(line, text, "sleep")
    if word == "dim":
        c.next("Dim")
        if c.peek() is not None and c.peek().kind == "ID" and c.peek().value.lower() == "shared":
            c.next("Shared")
        name = c.ident("a variable name")
        if "." in name:
            raise WspcError(Code.PROGRAM_SYNTAX, f"Dim {name}: a variable name has no '.'", line=line)
        t = c.peek()
        if t is not None and t.kind == "ID" and t.value.lower() == "as":
            c.next("As")
            c.ident("a type")
            t = c.peek()
            if t is not None and t.kind == "ID" and t.value.lower() == "of":
                c.next("Of")
                c.ident("a point type")
        if c.at_end():
            return Assign(line, text, name, None)
        c.expect_op("=")
        return _assignment(c, name, line, text)
    if word.upper().startswith("WSPC_"):
        v = _value(c, "a WSPC call")
        if v[0] != "call":
            raise WspcError(Code.PROGRAM_SYNTAX, f"{first.value}: expected '(' and arguments", line=line)
        c.end()
        return WspcCall(line, text, v[1][0], v[1][1])
    if word in _CONTROL_FLOW:
        raise WspcError(Code.PROGRAM_UNKNOWN_STATEMENT, f"'{first.value}' (control flow) is not supported: the checker replays "
                        "straight-line programs", line=line)
    nxt = c.peek(1)
    if nxt is not None and nxt.kind == "OP" and nxt.value == "=":
        name = c.ident("a name")
        c.expect_op("=")
        if "." in name:
            element, _, prop = name.rpartition(".")
            v = _value(c, f"the value of {name}")
            if v[0] == "call":
                raise WspcError(Code.PROGRAM_SYNTAX, f"a WSPC call cannot be assigned to the property {name}", line=line)
            c.end()
            return PropertySet(line, text, element, prop, v)
        return _assignment(c, name, line, text)
    raise WspcError(Code.PROGRAM_UNKNOWN_STATEMENT, f"unknown statement {first.value!r}", line=line)


def _wait_start(c: _Line, line: int, text: str) -> Statement:
    """``While <element>.IsMoving > 0`` (or ``<> 0``): the idiom that waits for a motion to end
    before the next one starts (MC-Basic motion commands return at once). The checker replays
    motions one after the other, so the wait is what makes that replay faithful; any other
    While loop is control flow (E402). Only Sleep and comments may stand inside (``_structure``)."""
    c.next("While")
    t = c.peek()
    cond = c.ident("a condition") if t is not None and t.kind == "ID" else ""
    if cond.lower().endswith(".ismoving") and not c.at_end():
        op = c.next("'>'")
        if op.kind == "OP" and op.value in (">", "<>"):
            if c.peek(1) is None and _value(c, "0") == ("num", 0.0):
                return NoOp(line, text, "wait-start")
    raise WspcError(Code.PROGRAM_UNKNOWN_STATEMENT, "'While' (control flow) is not supported: the checker replays "
                    "straight-line programs (only 'While <axis>.IsMoving > 0 ... End While', "
                    "waiting for a motion to end, is understood)", line=line)


def _assignment(c: _Line, name: str, line: int, text: str) -> Statement:
    v = _value(c, f"the value of {name}")
    c.end()
    if v[0] == "call":
        return WspcCall(line, text, v[1][0], v[1][1], result=name)
    return Assign(line, text, name, v)


def _print(c: _Line, line: int, text: str) -> Statement:
    t = c.peek()
    if t is not None and t.kind == "ID" and t.value.upper().startswith("WSPC_"):
        v = _value(c, "a WSPC call")
        c.end()
        return WspcCall(line, text, v[1][0], v[1][1], printed=True)
    # Anything else printed has no effect on motion; the rest of the line is not interpreted.
    return NoOp(line, text, "print")


def _structure(statements: list[Statement], n_lines: int) -> bool:
    """E409 checks of Program/End Program and Attach/Detach. Returns whether a block exists."""
    has_block = any(isinstance(s, ProgramStart) for s in statements)
    state = "before" if has_block else "script"
    attached: dict[str, int] = {}
    waiting: int | None = None  # line of an open "While x.IsMoving > 0"
    for s in statements:
        if waiting is not None:
            if isinstance(s, NoOp) and s.what == "wait-end":
                waiting = None
            elif not (isinstance(s, NoOp) and s.what in ("sleep", "comment")):
                raise WspcError(Code.PROGRAM_UNKNOWN_STATEMENT, f"only Sleep may stand inside the motion wait of line "
                                     f"{waiting} (other loops are not supported)", line=s.line)
            continue
        if isinstance(s, NoOp) and s.what == "wait-start":
            waiting = s.line
            continue
        if isinstance(s, NoOp) and s.what == "wait-end":
            raise WspcError(Code.PROGRAM_UNKNOWN_STATEMENT, "End While without a motion wait 'While <axis>.IsMoving > 0'",
                            line=s.line)
        if isinstance(s, ProgramStart):
            if state != "before":
                raise WspcError(Code.PROGRAM_STRUCTURE, "a second Program block (one Program ... End Program per file)",
                                line=s.line)
            state = "in"
        elif isinstance(s, ProgramEnd):
            if state != "in":
                raise WspcError(Code.PROGRAM_STRUCTURE, "End Program without Program", line=s.line)
            if attached:
                name, at = next(iter(attached.items()))
                raise WspcError(Code.PROGRAM_STRUCTURE, f"{name} attached at line {at} is not detached before End Program",
                                line=s.line)
            state = "after"
        elif isinstance(s, (NoOp, Assign)) and state in ("before", "after"):
            continue  # declarations and comments may sit outside the block
        elif state in ("before", "after"):
            raise WspcError(Code.PROGRAM_STRUCTURE, "a statement outside Program ... End Program", line=s.line)
        elif isinstance(s, Attach):
            key = s.element.lower()
            if key in attached:
                raise WspcError(Code.PROGRAM_STRUCTURE, f"{s.element} is already attached (line {attached[key]})", line=s.line)
            attached[key] = s.line
        elif isinstance(s, Detach):
            if s.element is None:
                if not attached:
                    raise WspcError(Code.PROGRAM_STRUCTURE, "Detach with nothing attached", line=s.line)
                attached.clear()
            elif attached.pop(s.element.lower(), None) is None:
                raise WspcError(Code.PROGRAM_STRUCTURE, f"Detach {s.element} without Attach", line=s.line)
    if waiting is not None:
        raise WspcError(Code.PROGRAM_STRUCTURE, f"the While of line {waiting} has no End While", line=n_lines)
    if state == "in":
        raise WspcError(Code.PROGRAM_STRUCTURE, "Program without End Program", line=n_lines)
    return has_block


def parse_program(text: str, source: str | None = None) -> ProgramText:
    """Parse MC-Basic text. Raises ``WspcError`` (4xx) located at its line (and ``source``)."""
    if len(text) > MAX_BYTES:
        raise WspcError(Code.PROGRAM_TOO_LARGE, f"the program is larger than {MAX_BYTES // (1024 * 1024)} MiB", file=source)
    n_lines = text.count("\n") + 1
    if n_lines > MAX_LINES:
        raise WspcError(Code.PROGRAM_TOO_LARGE, f"the program has {n_lines} lines (limit {MAX_LINES})", file=source)
    statements: list[Statement] = []
    try:
        for i, raw in enumerate(split_lines(text), start=1):
            if "\x00" in raw:
                raise WspcError(Code.NOT_TEXT, "the program holds NUL bytes", line=i)
            toks = tokenize_line(raw, i)
            if toks:
                statements.append(_statement(toks, i, raw.strip()))
        has_block = _structure(statements, n_lines)
    except WspcError as err:
        raise err.with_source(file=source) from None
    return ProgramText(tuple(statements), n_lines, source, has_block)


def read_program(path) -> ProgramText:
    """Read and parse a program file (UTF-8, at most 16 MiB and 1,000,000 lines)."""
    text = read_limited_text(path, MAX_BYTES, "program", too_large_code=407,
                             max_line_chars=MAX_LINE_CHARS)  # a 15 MB line once took 2.3 GB
    return parse_program(text.removeprefix("\ufeff"), source=str(path))
