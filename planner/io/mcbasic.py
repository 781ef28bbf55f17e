"""Reading MC-Basic: the grammar (``mcbasic.lark``, LALR with lark) and the statements it gives.

MC-Basic is line-oriented and case-insensitive ("MC-Basic Language Fundamentals",
http://softmc.servotronix.com/wiki/MC-Basic_Language_Fundamentals). This module only *reads*:
it turns text into a tree of :class:`Node` statements with their line, column and source text,
and checks what can be checked without running the program (known commands, literal
locations, the Program block). The replay (values, control flow, motions) is
``planner.rules.checker``; the README's "MC-Basic programs" section lists what is modelled,
what is read but not modelled, and what is refused.

Expressions are tuples (``("num", 1.0)``, ``("var", "x")``, ``("bin", "+", a, b)``, ...; see
:func:`_Build`). Statements are :class:`Node` objects; ``node.kind`` is one of
``STATEMENT_KINDS``.

Errors, each located at its line (and column where the grammar knows it): E401 text that is
not MC-Basic (a syntax error), E402 valid MC-Basic the checker does not model (Goto, GoSub,
unknown commands and functions: named), E405 a literal location with a number of values no
robot model has (not 3, 4 or 6), E406 NaN/inf, E407 over 1,000,000 lines or 16 MiB, E409 the
Program block's structure.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from planner.model.errors import Code, WspcError
from planner.io.textfile import MAX_LINE_CHARS, read_limited_text, split_lines
from planner.model.numbers import MAX_ABS_ANGLE, MAX_ABS_COORDINATE, is_number_text

__all__ = [
    "parse_location", "parse_program", "read_program", "ProgramText", "Node",
    "WSPC_FUNCTIONS", "MOTION_COMMANDS", "COMMANDS_MODELLED", "COMMANDS_READ_ONLY",
    "BUILTIN_FUNCTIONS", "MAX_LINES", "MAX_BYTES", "MAX_WORKSPACE_NUMBER", "POINT_SIZES",
]

MAX_LINES = 1_000_000
MAX_BYTES = 16 * 1024 * 1024
MAX_WORKSPACE_NUMBER = 16  # rule 1
#: Values a point may have: XYZ, XYZR (SCARA), XYZ + yaw, pitch, roll.
POINT_SIZES = (3, 4, 6)

#: name -> number of arguments (the spec's function table).
WSPC_FUNCTIONS: dict[str, int] = {
    "WSPC_PARSE_XML": 2, "WSPC_GET_NUM": 1, "WSPC_ACTIVATE_ALL": 1, "WSPC_DEACTIVATE_ALL": 1,
    "WSPC_ACTIVATE": 2, "WSPC_DEACTIVATE": 2, "WSPC_GET_INDEX": 1, "WSPC_FIND_ENTRY": 4,
    "WSPC_FIND_EXIT": 4,
}
MOTION_COMMANDS = ("moves", "moveskd", "move", "circle", "jog")
#: Commands replayed with an effect on the check.
COMMANDS_MODELLED = MOTION_COMMANDS + ("attach", "detach", "waitformotion", "sleep")
#: Commands read (their arguments are evaluated) but without effect on motion legality here:
#: other tasks are not replayed, a Stop ends a motion somewhere on its already-checked path.
COMMANDS_READ_ONLY = ("stop", "proceed", "starttask", "killtask", "continuetask", "idletask",
                      "steptask", "loadtask", "unloadtask", "load", "unload", "import",
                      "reset", "throw", "wait", "record", "recordon", "recordoff", "power")
#: Built-in functions the replay computes (lower case) -> number of arguments.
BUILTIN_FUNCTIONS: dict[str, int] = {
    "abs": 1, "sin": 1, "cos": 1, "tan": 1, "atn": 1, "atan": 1, "sqrt": 1, "sqr": 1, "exp": 1,
    "log": 1, "ln": 1, "int": 1, "round": 1, "sgn": 1, "fix": 1, "left$": 2, "right$": 2,
    "mid$": 3, "len": 1, "bin$": 1, "hex$": 1, "str$": 1, "val": 1, "chr$": 1, "asc": 1,
    "ucase$": 1, "lcase$": 1, "min": 2, "max": 2, "acos": 1, "asin": 1, "atan2": 2,
}

_NONFINITE = {"nan", "inf", "infinity"}


# -- locations given as text (command lines, start poses) -------------------------------------------
_NUM_RE = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?\Z")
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
    parts = t.split(",")
    if parts == [""] or any(not p.strip() for p in parts):
        raise WspcError(Code.BAD_LOCATION, f"location: empty value in {{{t}}}", line=line)
    v = np.array([_number(p, line, "location") for p in parts], dtype=float)
    if v.shape != (6,):
        raise WspcError(Code.BAD_LOCATION, f"location {text.strip()!r} has {v.size} values; expected 6: "
                        "#{x, y, z, yaw, pitch, roll}", line=line)
    # the controller's ranges (planner.model.numbers): 1e308 deg once made a rotation's SVD fail
    for i, (x, lim) in enumerate(zip(v, (MAX_ABS_COORDINATE,) * 3 + (MAX_ABS_ANGLE,) * 3)):
        if abs(x) > lim:
            raise WspcError(Code.LOCATION_NOT_FINITE, f"location {text.strip()!r}: "
                            f"{'x y z yaw pitch roll'.split()[i]} = {x:g} is outside ±{lim:g}", line=line)
    return v


# -- the tree --------------------------------------------------------------------------------------
class Node:
    """One statement: ``kind``, ``line`` (1-based), ``col`` (1-based), ``text`` (its source line,
    stripped), and the fields of its kind (``cond``, ``body``, ``args``, ...)."""

    __slots__ = ("kind", "line", "col", "text", "f")

    def __init__(self, kind: str, line: int, col: int, **fields):
        self.kind, self.line, self.col, self.text, self.f = kind, line, col, "", fields

    def __getattr__(self, name):
        try:
            return self.f[name]
        except KeyError:
            raise AttributeError(name) from None

    def __repr__(self) -> str:
        return f"Node({self.kind!r}, line={self.line}, {self.f!r})"


STATEMENT_KINDS = ("program", "end_program", "sub", "dim", "if", "for", "while", "do", "select",
                   "with", "try", "onerror", "onevent", "event", "exit", "return", "goto",
                   "print", "call", "assign", "command")


@dataclass(frozen=True)
class ProgramText:
    """A parsed program: its top-level statements, its Subs/Functions by lower-case name, the
    number of lines, where it came from, whether it has a Program block."""

    statements: tuple
    subs: dict
    n_lines: int
    source: str | None = None
    has_program_block: bool = False
    lines: tuple = ()

    def __iter__(self) -> Iterator[Node]:
        return iter(self.statements)

    def walk(self) -> Iterator[Node]:
        """Every statement, nested ones included, in source order."""
        stack = list(reversed(self.statements))
        blocks = _BLOCK_KINDS
        while stack:
            n = stack.pop()
            yield n
            if n.kind in blocks:
                stack.extend(reversed(list(_children(n))))


_BLOCK_KINDS = {"sub", "for", "while", "do", "with", "onevent", "if", "select", "try", "onerror"}


def _children(n: Node):
    f = n.f
    if n.kind in ("sub", "for", "while", "do", "with", "onevent"):
        yield from f["body"]
    elif n.kind == "if":
        for _, body in f["branches"]:
            yield from body
        yield from f["orelse"] or ()
    elif n.kind == "select":
        for _, body in f["cases"]:
            yield from body
    elif n.kind == "try":
        yield from f["body"]
        for _, body in f["catches"]:
            yield from body
        yield from f["final"] or ()
    elif n.kind == "onerror":
        for _, body in f["catches"]:
            yield from body


# -- the parser ------------------------------------------------------------------------------------
_PARSER = None


def _parser():
    global _PARSER
    if _PARSER is None:
        import lark

        grammar = (Path(__file__).with_name("mcbasic.lark")).read_text(encoding="utf-8")
        _PARSER = lark.Lark(grammar, parser="lalr", lexer="contextual", maybe_placeholders=True,
                            transformer=_Build())
    return _PARSER


def _tok(t) -> str:
    return str(t)


def _make_build():
    from lark import Transformer

    def stmt(kind):
        def f(self, c):
            # The statement's place is its first token's (a kept keyword, a name or '=').
            first = next((x for x in c if _is_token(x)), None)
            m = _Pos(getattr(first, "line", 0), getattr(first, "column", 0))
            if c and _is_token(c[0]) and c[0].type in _LEAD:
                c = c[1:]
            c = [x for x in c if not (_is_token(x) and x.type.startswith("END_"))]
            return getattr(self, "_" + kind)(m, c)
        return f

    class Build(Transformer):
        """Tree -> Nodes and expression tuples (applied inline by the LALR parser)."""

        # expressions
        def num(self, c):
            v = float(c[0])
            if not math.isfinite(v):
                raise _Located(Code.LOCATION_NOT_FINITE, f"{c[0]} is too large to be a number", c[0])
            return ("num", v)

        def string(self, c):
            return ("str", str(c[0])[1:-1])

        def var(self, c):
            name = str(c[0])
            if name.lower() in _NONFINITE:
                raise _Located(Code.LOCATION_NOT_FINITE, f"{name!r} is not a finite number", c[0])
            return ("var", name.lower(), name)

        def prop(self, c):
            return ("prop", c[0], str(c[1]).lower(), str(c[1]))

        def index(self, c):
            return ("index", c[0], c[1])

        def fcall(self, c):
            return ("call", str(c[0]).lower(), tuple(x for x in c[1:] if x is not None), str(c[0]))

        def loc(self, c):
            return _point("loc", c)

        def vec(self, c):
            return _point("vec", c)

        def binop(self, c):
            a, op, b = c
            return ("bin", str(op).lower(), a, b)

        def unop(self, c):
            op, a = c
            o = str(op).lower()
            if o == "-" and a[0] == "num":
                return ("num", -a[1])
            if o == "+":
                return a
            return ("un", o, a)

        def compound(self, c):
            return ("cpd", c[0], c[1])

        def sprimary(self, c):
            sign, e = c
            if sign is None or str(sign) == "+":
                return e
            return ("num", -e[1]) if e[0] == "num" else ("un", "-", e)

        def cmdarg(self, c):
            e = c[0]
            for x in c[1:]:
                e = ("cpd", e, x)
            return e

        def cmdargs(self, c):
            return tuple(x for x in c if x is not None)

        def nodal(self, c):
            return (str(c[0]), c[2])

        def lv_name(self, c):
            return ("var", str(c[0]).lower(), str(c[0]))

        def lv_prop(self, c):
            return ("prop_part", str(c[0]))

        def lv_index(self, c):
            return ("index_part", c[0])

        def lv_path(self, c):
            e = ("var", str(c[0]).lower(), str(c[0]))
            for part in c[1:]:
                if part[0] == "prop_part":
                    e = ("prop", e, part[1].lower(), part[1])
                else:
                    e = ("index", e, part[1])
            return e

        def type(self, c):
            return tuple(str(x).lower() for x in c if x is not None)

        def dimvar(self, c):
            return (str(c[0]).lower(), str(c[0]), tuple(c[1:]))

        def params(self, c):
            return tuple(x for x in c if x is not None)

        def param(self, c):
            mode, name, _br, typ = c
            return ((str(mode).lower() if mode is not None else "byref"), str(name).lower(), typ)

        def brackets(self, c):
            return len(c)

        def case_value(self, c):
            return ("value", c[0])

        def case_range(self, c):
            return ("range", c[0], c[1])

        def case_is(self, c):
            return ("is", str(c[0]), c[1])

        def case_items(self, c):
            return tuple(c)

        def case_else(self, c):
            return None

        # the middles and ends of blocks (their bodies are joined by the block stack)
        def elseif(self, c):
            return _Part("elseif", 0, (c[0],))

        def else_line(self, c):
            return _Part("else", 0, ())

        def case(self, c):
            return _Part("case", 0, (c[0],))

        def catch(self, c):
            return _Part("catch", 0, (c[0],))

        def catch_all(self, c):
            return _Part("catch", 0, (None,))

        def finally_line(self, c):
            return _Part("finally", 0, ())

        def next_line(self, c):
            return _Part("next", 0, ())

        def loop_plain(self, c):
            return _Part("loop", 0, (None, None))

        def loop_post(self, c):
            return _Part("loop", 0, (str(c[0]).lower(), c[1]))

        def end_line(self, c):
            return _Part("end", 0, (c[0].type,))

        # statements (one line each) and the heads of blocks
        program = stmt("program")
        end_program = stmt("end_program")
        sub_head = stmt("sub_head")
        function_head = stmt("function_head")
        dim = stmt("dim")
        if_head = stmt("if_head")
        if_line = stmt("if_line")
        for_head = stmt("for_head")
        while_head = stmt("while_head")
        do_plain = stmt("do_plain")
        do_pre = stmt("do_pre")
        select_head = stmt("select_head")
        with_head = stmt("with_head")
        try_head = stmt("try_head")
        onerror_head = stmt("onerror_head")
        onevent_head = stmt("onevent_head")
        event_cmd = stmt("event_cmd")
        exit_stmt = stmt("exit_stmt")
        return_stmt = stmt("return_stmt")
        goto = stmt("goto")
        print = stmt("print")
        call = stmt("call")
        call_stmt = stmt("call_stmt")
        assign = stmt("assign")
        command = stmt("command")

        def _program(self, m, c):
            return Node("program", m.line, m.column, options=tuple(str(x) for x in c))

        def _end_program(self, m, c):
            return Node("end_program", m.line, m.column)

        def _sub_head(self, m, c):
            return _Part("sub", m.column, dict(name=str(c[-2]).lower(), orig=str(c[-2]), params=c[-1],
                                               function=False, rtype=None))

        def _function_head(self, m, c):
            return _Part("sub", m.column, dict(name=str(c[-3]).lower(), orig=str(c[-3]), params=c[-2],
                                               rtype=c[-1], function=True))

        def _dim(self, m, c):
            words = [str(x).lower() for x in c if _is_token(x) and x.type in _DIM_WORDS]
            rest = [x for x in c if not (_is_token(x) and x.type in _DIM_WORDS)]
            value = None
            if len(rest) >= 2 and _is_token(rest[-2]) and rest[-2].type == "EQ":
                value, rest = rest[-1], rest[:-2]
            kind = "shared" if "shared" in words else ("static" if "static" in words else "dim")
            return Node("dim", m.line, m.column, scope=kind, vars=tuple(rest[:-1]), type=rest[-1],
                        value=value)

        def _if_head(self, m, c):
            return _Part("if", m.column, dict(cond=c[0]))

        def _if_line(self, m, c):
            cond, then = c[0], c[1]
            other = c[2] if len(c) > 2 else None
            return Node("if", m.line, m.column, branches=((cond, (then,)),),
                        orelse=(other,) if other is not None else None, one_line=True)

        def _for_head(self, m, c):
            name, _eq, start, stop, step = c
            return _Part("for", m.column, dict(var=str(name).lower(), orig=str(name), start=start,
                                               stop=stop, step=step))

        def _while_head(self, m, c):
            return _Part("while", m.column, dict(cond=c[0]))

        def _do_plain(self, m, c):
            return _Part("do", m.column, dict(until=None, cond=None, pre=False))

        def _do_pre(self, m, c):
            return _Part("do", m.column, dict(until=str(c[0]).lower(), cond=c[1], pre=True))

        def _select_head(self, m, c):
            return _Part("select", m.column, dict(expr=c[0]))

        def _with_head(self, m, c):
            return _Part("with", m.column, dict(element=str(c[0])))

        def _try_head(self, m, c):
            return _Part("try", m.column, {})

        def _onerror_head(self, m, c):
            return _Part("onerror", m.column, {})

        def _onevent_head(self, m, c):
            cond = c[2] if len(c) > 2 and _is_token(c[1]) and c[1].type == "EQ" else None
            rest = c[3:] if cond is not None else c[1:]
            return _Part("onevent", m.column, dict(name=str(c[0]), cond=cond, options=tuple(rest)))

        def _event_cmd(self, m, c):
            return Node("event", m.line, m.column, on=str(c[0]).lower() == "eventon", name=str(c[1]))

        def _exit_stmt(self, m, c):
            return Node("exit", m.line, m.column, what=str(c[0]).lower() if c[0] is not None else "")

        def _return_stmt(self, m, c):
            return Node("return", m.line, m.column)

        def _goto(self, m, c):
            return Node("goto", m.line, m.column, word=str(c[0]), label=str(c[1]))

        def _print(self, m, c):
            return Node("print", m.line, m.column, items=tuple(x for x in c if x is not None and _is_expr(x)))

        def _call(self, m, c):
            return Node("call", m.line, m.column, name=str(c[0]).lower(), orig=str(c[0]),
                        args=tuple(x for x in c[1:] if x is not None))

        def _call_stmt(self, m, c):
            return self._call(m, c)

        def _assign(self, m, c):
            return Node("assign", m.line, m.column, target=c[0], value=c[2])

        def _command(self, m, c):
            return Node("command", m.line, m.column, name=str(c[0]).lower(), orig=str(c[0]),
                        args=c[1], nodal=tuple(c[2:]))

    return Build


_LEAD = {"PROGRAM", "SUB", "FUNCTION", "IF", "FOR", "WHILE", "DO", "SELECT", "WITH", "TRY",
         "ONERROR", "ONEVENT", "EXIT", "RETURN", "CALL", "PRINT", "QMARK"}


@dataclass(frozen=True)
class _Pos:
    line: int
    column: int


_DIM_WORDS = {"DIM", "SHARED", "COMMON", "STATIC"}


def _is_token(x) -> bool:
    return isinstance(x, str) and hasattr(x, "type")


def _is_expr(x) -> bool:
    return isinstance(x, tuple) and bool(x) and isinstance(x[0], str) and x[0] in _EXPR_KINDS


_EXPR_KINDS = {"num", "str", "var", "prop", "index", "call", "loc", "vec", "bin", "un", "cpd"}


class _Located(Exception):
    """An error found while building the tree, at a token."""

    def __init__(self, code, message, token):
        super().__init__(message)
        self.code, self.message = code, message
        self.line = getattr(token, "line", None)
        self.column = getattr(token, "column", None)


def _point(kind: str, c) -> tuple:
    items = tuple(x for x in c if x is not None)
    if len(c) == 1 and c[0] is None:
        items = ()
    return (kind, items)


def _Build():
    """The transformer (its class is made on first use: importing this module stays cheap)."""
    return _make_build()()


# -- static checks ----------------------------------------------------------------------------------
def _err(code, msg, node: Node) -> WspcError:
    return WspcError(code, f"column {node.col}: {msg}" if node.col else msg, line=node.line)


def _check_points(e, node: Node) -> None:
    """E405/E406 for literal points with a value count no robot model has."""
    if not isinstance(e, tuple):
        return
    k = e[0]
    if k in ("loc", "vec"):
        items = e[1]
        if k == "loc" and len(items) not in POINT_SIZES:
            raise _err(Code.BAD_LOCATION, f"a location has {len(items)} values; expected 3 (XYZ), "
                       "4 (XYZR) or 6 (XYZ yaw pitch roll)", node)
        if k == "vec" and not items:
            raise _err(Code.BAD_LOCATION, "an empty point {}", node)
        for x in items:
            _check_points(x, node)
    elif k in ("bin",):
        _check_points(e[2], node)
        _check_points(e[3], node)
    elif k in ("un",):
        _check_points(e[2], node)
    elif k == "cpd":
        _check_points(e[1], node)
        _check_points(e[2], node)
    elif k == "call":
        for x in e[2]:
            _check_points(x, node)
    elif k in ("prop", "index"):
        _check_points(e[1], node)


def _node_exprs(n: Node):
    f = n.f
    for key in ("cond", "value", "expr", "start", "stop", "step", "target"):
        v = f.get(key)
        if isinstance(v, tuple) and _is_expr(v):
            yield v
    for key in ("args", "items"):
        for v in f.get(key) or ():
            yield v
    for _, v in f.get("nodal") or ():
        yield v
    for cond, _ in f.get("branches") or ():
        yield cond


def _known_calls(prog_subs: dict, e, node: Node) -> None:
    """E402 for a function the replay does not know (WSPC_*, built-ins, the program's own)."""
    if not isinstance(e, tuple) or not e:
        return
    if e[0] == "call":
        name = e[1]
        if name.upper() in WSPC_FUNCTIONS:
            if len(e[2]) != WSPC_FUNCTIONS[name.upper()]:
                raise _err(Code.PROGRAM_SYNTAX, f"{e[3]} takes {WSPC_FUNCTIONS[name.upper()]} arguments, "
                           f"got {len(e[2])}", node)
        elif name.upper().startswith("WSPC_"):
            raise _err(Code.PROGRAM_UNKNOWN_STATEMENT, f"unknown WSPC function {e[3]} (known: "
                       f"{', '.join(WSPC_FUNCTIONS)})", node)
        elif name not in BUILTIN_FUNCTIONS and name not in prog_subs:
            pass  # may be an array read a(i) or a function of another library: decided when replayed
        for x in e[2]:
            _known_calls(prog_subs, x, node)
    elif e[0] in ("bin",):
        _known_calls(prog_subs, e[2], node)
        _known_calls(prog_subs, e[3], node)
    elif e[0] == "un":
        _known_calls(prog_subs, e[2], node)
    elif e[0] in ("loc", "vec"):
        for x in e[1]:
            _known_calls(prog_subs, x, node)
    elif e[0] == "cpd":
        _known_calls(prog_subs, e[1], node)
        _known_calls(prog_subs, e[2], node)


def _static_checks(prog: ProgramText) -> None:
    subs = prog.subs
    done = set()  # the fields of statements checked: identical lines share them (see _relocate)
    for n in prog.walk():
        f = n.f
        if "fast" in f or id(f) in done:
            continue  # read by the fast path (a known command with literal numbers), or the same
            # statement as one checked above (its error, if any, was raised there: source order)
        done.add(id(f))
        for e in _node_exprs(n):
            if id(e) not in done:  # a block's expressions are shared by identical lines too
                done.add(id(e))
                _check_points(e, n)
                _known_calls(subs, e, n)
        if n.kind == "goto":
            raise _err(Code.PROGRAM_UNKNOWN_STATEMENT, f"{n.word} {n.label}: jumps to labels are not "
                       "modelled (use Sub/Call, loops)", n)
        if n.kind == "command":
            name = n.name
            if name == "end":
                raise _err(Code.PROGRAM_SYNTAX, f"{n.text!r} closes no open block", n)
            if name not in COMMANDS_MODELLED and name not in COMMANDS_READ_ONLY and name not in subs \
                    and name.upper() not in WSPC_FUNCTIONS:
                raise _err(Code.PROGRAM_UNKNOWN_STATEMENT, f"unknown command {n.orig!r} (not a command the "
                           "checker models, nor a Sub of this program)", n)
            if name.upper() in WSPC_FUNCTIONS and len(n.args) != WSPC_FUNCTIONS[name.upper()]:
                # a bare ``WSPC_ACTIVATE_ALL`` once reached the replay without its argument
                raise _err(Code.PROGRAM_SYNTAX, f"{n.orig} takes {WSPC_FUNCTIONS[name.upper()]} "
                           f"arguments, got {len(n.args)}", n)
        if n.kind == "call":
            if n.name.upper().startswith("WSPC_"):
                if n.name.upper() not in WSPC_FUNCTIONS:
                    raise _err(Code.PROGRAM_UNKNOWN_STATEMENT, f"unknown WSPC function {n.orig} (known: "
                               f"{', '.join(WSPC_FUNCTIONS)})", n)
                if len(n.args) != WSPC_FUNCTIONS[n.name.upper()]:
                    raise _err(Code.PROGRAM_SYNTAX, f"{n.orig} takes {WSPC_FUNCTIONS[n.name.upper()]} "
                               f"arguments, got {len(n.args)}", n)
            elif n.name not in subs and n.name not in BUILTIN_FUNCTIONS:
                raise _err(Code.PROGRAM_UNKNOWN_STATEMENT, f"Call {n.orig}: no Sub or Function of that name "
                           "in this program (libraries are not read)", n)


def _structure(prog: ProgramText, nested: Node | None) -> bool:
    """E409 for the Program block and a straight-line Attach/Detach balance inside it.
    ``nested``: the first Program / End Program statement inside a block (the block stack
    notes it), or None."""
    top = prog.statements
    starts = [s for s in top if s.kind == "program"]
    ends = [s for s in top if s.kind == "end_program"]
    if nested is not None:
        raise _err(Code.PROGRAM_STRUCTURE, "Program / End Program inside a block", nested)
    if len(starts) > 1:
        raise _err(Code.PROGRAM_STRUCTURE, "a second Program block (one Program ... End Program per file)", starts[1])
    if not starts:
        if ends:
            raise _err(Code.PROGRAM_STRUCTURE, "End Program without Program", ends[0])
        return False
    if not ends or top.index(ends[0]) < top.index(starts[0]):
        where = ends[0] if ends else top[-1]
        raise WspcError(Code.PROGRAM_STRUCTURE, "Program without End Program" if not ends
                        else "End Program without Program", line=where.line if ends else prog.n_lines)
    if len(ends) > 1:
        raise _err(Code.PROGRAM_STRUCTURE, "End Program without Program", ends[1])
    i0, i1 = top.index(starts[0]), top.index(ends[0])
    for s in top[:i0] + top[i1 + 1:]:
        if s.kind not in ("dim", "sub", "onevent", "onerror"):
            raise _err(Code.PROGRAM_STRUCTURE, "a statement outside Program ... End Program (only "
                       "declarations, Subs, Functions and event blocks may stand there)", s)
    attached: dict[str, int] = {}
    for s in top[i0 + 1:i1]:
        if s.kind != "command" or s.name not in ("attach", "detach"):
            continue
        elem = s.args[0][2].lower() if s.args and s.args[0][0] == "var" else None
        if s.name == "attach":
            key = elem or "<default>"
            if key in attached:
                raise _err(Code.PROGRAM_STRUCTURE, f"{key} is already attached (line {attached[key]})", s)
            attached[key] = s.line
        elif elem is None:
            if not attached:
                raise _err(Code.PROGRAM_STRUCTURE, "Detach with nothing attached", s)
            attached.clear()
        elif attached.pop(elem, None) is None:
            raise _err(Code.PROGRAM_STRUCTURE, f"Detach {s.args[0][2]} without Attach", s)
    if attached:
        name, at = next(iter(attached.items()))
        raise _err(Code.PROGRAM_STRUCTURE, f"{name} attached at line {at} is not detached before End Program",
                   ends[0])
    return True


def _syntax_error(err, raw_lines, line_no: int) -> WspcError:
    """A lark error in one line's text (``raw_lines`` = [that line]) -> E401 at ``line_no``."""
    import lark

    line = getattr(err, "line", None)
    col = getattr(err, "column", None)
    lines = raw_lines
    if isinstance(err, lark.UnexpectedCharacters):
        ch = lines[line - 1][col - 1] if line and col and line <= len(lines) and col <= len(lines[line - 1]) else "?"
        if ch == '"':
            msg = f"column {col}: unterminated string"
        else:
            msg = f"column {col}: unexpected character {ch!r}"
    elif isinstance(err, lark.UnexpectedToken):
        tok = err.token
        if tok.type == "$END":
            msg = "the line ends too early"
        elif tok.type == "_NL":
            msg = f"column {col}: the line ends too early"
        else:
            msg = f"column {col}: unexpected {str(tok).strip()!r}"
    elif isinstance(err, lark.UnexpectedEOF):
        msg = "the line ends too early"
    else:
        msg = str(err).splitlines()[0]
    return WspcError(Code.PROGRAM_SYNTAX, msg, line=line_no)


def parse_program(text: str, source: str | None = None) -> ProgramText:
    """Parse MC-Basic text. Raises ``WspcError`` (4xx) located at its line (and ``source``)."""
    if len(text) > MAX_BYTES:
        raise WspcError(Code.PROGRAM_TOO_LARGE, f"the program is larger than {MAX_BYTES // (1024 * 1024)} MiB", file=source)
    lines = split_lines(text)
    if len(lines) > MAX_LINES:
        raise WspcError(Code.PROGRAM_TOO_LARGE, f"the program has {len(lines)} lines (limit {MAX_LINES})", file=source)
    try:
        for i, raw in enumerate(lines, start=1):
            if "\x00" in raw:
                raise WspcError(Code.NOT_TEXT, "the program holds NUL bytes", line=i)
        prog = _parse(lines, source)
    except RecursionError:
        raise WspcError(Code.PROGRAM_SYNTAX, "blocks or expressions are nested too deeply to be read",
                        file=source) from None
    except WspcError as err:
        raise err.with_source(file=source) from None
    return prog


# -- the fast path: simple motion lines --------------------------------------------------------------
# Most lines of generated and long programs are ``Moves ROBOT #{x, y, z, yaw, pitch, roll}
# VTran = 250``. Such a line is read by one regular expression into exactly the Node the grammar
# gives (tests/io/test_mcbasic.py compares the two on random lines), without lark.
_N = r"[ \t]*[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?[ \t]*"
_FAST_RE = re.compile(
    r"([ \t]*)(moves|moveskd|move)[ \t]+([a-z_][a-z0-9_]*)[ \t]*#[ \t]*\{((?:" + _N + r",){2,5}" + _N + r")\}"
    r"((?:[ \t]+[a-z_][a-z0-9_]*[ \t]*=" + _N + r")*)[ \t]*(?:'[^\n]*)?\Z", re.IGNORECASE)
_NODAL_RE = re.compile(r"[ \t]*([a-z_][a-z0-9_]*)[ \t]*=(" + _N + r")", re.IGNORECASE)
#: Words the grammar reserves: a fast line naming one of them is left to the grammar.
_KEYWORDS = {"program", "end", "public", "sub", "function", "byval", "byref", "as", "of", "dim",
             "shared", "common", "static", "if", "then", "elseif", "else", "for", "to", "step",
             "next", "while", "until", "do", "loop", "select", "case", "is", "with", "try", "catch",
             "finally", "onerror", "onevent", "eventon", "eventoff", "exit", "return", "call", "goto",
             "gosub", "print", "mod", "shl", "shr", "or", "xor", "bor", "and", "band", "not", "bnot",
             "rem"}


# Other common lines, each read by one regular expression into exactly what the grammar gives
# (tests/io/test_mcbasic.py compares the two on random lines and on every line of the test
# programs): ``x = 5``, ``k = k + 1`` (one operator, a number on the right), ``Sleep 100``,
# ``If k < 3 Then``, and the ends and middles of blocks (End If, End While, ..., Next [i], Loop, Else). These
# Nodes carry no "fast" mark: they get the static checks like any statement.
_NUMBER = r"(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?"
_NAME = r"[a-z_][a-z0-9_]*\$?"
_TAIL = r"[ \t]*(?:'.*)?\Z"
_ASSIGN_RE = re.compile(r"([ \t]*" + _NAME + r"[ \t]*)=[ \t]*(?:([+-]?)[ \t]*(" + _NUMBER + r")|("
                        + _NAME + r")[ \t]*([-+*/])[ \t]*(" + _NUMBER + r"))" + _TAIL, re.IGNORECASE | re.DOTALL)
_IF_RE = re.compile(r"([ \t]*)(if)[ \t]+(" + _NAME + r")[ \t]*(<>|<=|>=|=|<|>)[ \t]*(" + _NUMBER
                    + r")[ \t]+then" + _TAIL, re.IGNORECASE | re.DOTALL)
_SLEEP_RE = re.compile(r"([ \t]*)(sleep)[ \t]+(" + _NUMBER + r")" + _TAIL, re.IGNORECASE | re.DOTALL)
_END_RE = re.compile(r"[ \t]*(?:end[ \t]+(sub|function|if|while|select|with|try|onerror|onevent)"
                     r"(?![a-z0-9_$])|(next)(?:[ \t]+(" + _NAME + r"))?|(loop)|(else))" + _TAIL,
                     re.IGNORECASE | re.DOTALL)


def _fast_simple(raw: str, line: int):
    """A Node or _Part for the lines above, or None (the grammar reads the line)."""
    m = _END_RE.match(raw)
    if m:
        end, nxt, var, loop, other = m.groups()
        if end:
            return _Part("end", 0, ("END_" + end.upper(),))
        if nxt:
            return None if var is not None and var.lower() in _KEYWORDS else _Part("next", 0, ())
        return _Part("loop", 0, (None, None)) if loop else _Part("else", 0, ())
    m = _ASSIGN_RE.match(raw)
    if m:
        head, sign, num, left, op, num2 = m.groups()
        name = head.strip()
        if name.lower() in _KEYWORDS or (left and (left.lower() in _KEYWORDS or left.lower() in _NONFINITE)):
            return None
        v = float(num if num is not None else num2)
        if not math.isfinite(v):
            return None  # the grammar gives the error
        if left is None:
            value = ("num", -v if sign == "-" else v)
        else:
            value = ("bin", op, ("var", left.lower(), left), ("num", v))
        # the grammar places an assignment at its '=' (its first kept token)
        node = Node("assign", line, len(head) + 1, target=("var", name.lower(), name), value=value)
        node.text = raw.strip()
        return node
    m = _IF_RE.match(raw)
    if m:  # If k < 3 Then (a block's head)
        indent, _kw, left, op, num = m.groups()
        v = float(num)
        if left.lower() in _KEYWORDS or left.lower() in _NONFINITE or not math.isfinite(v):
            return None
        return _Part("if", len(indent) + 1, {"cond": ("bin", op, ("var", left.lower(), left), ("num", v))})
    m = _SLEEP_RE.match(raw)
    if m:
        v = float(m.group(3))
        if not math.isfinite(v):
            return None
        node = Node("command", line, len(m.group(1)) + 1, name="sleep", orig=m.group(2),
                    args=(("num", v),), nodal=())
        node.text = raw.strip()
        return node
    return None


def _fast_node(m, line: int, raw: str) -> Node | None:
    indent, cmd, elem, nums, tail = m.groups()
    if elem.lower() in _KEYWORDS:
        return None
    vals = [float(x) for x in nums.split(",")]
    if len(vals) not in POINT_SIZES or not math.isfinite(sum(vals)):
        return None  # the grammar path gives the error
    nodal = ()
    if tail:
        nodal = []
        for name, v in _NODAL_RE.findall(tail):
            v = float(v)
            if name.lower() in _KEYWORDS or not math.isfinite(v):
                return None
            nodal.append((name, ("num", v)))
        nodal = tuple(nodal)
    node = Node("command", line, len(indent) + 1, name=cmd.lower(), orig=cmd,
                args=(("var", elem.lower(), elem), ("loc", tuple([("num", v) for v in vals]))),
                nodal=nodal, fast=True)
    node.text = raw.strip()
    return node


class _Part:
    """A line that is part of a block: its head (``kind`` the block's Node kind, ``fields`` the
    Node's fields but the bodies), a middle (elseif, else, case, catch, finally: ``fields`` a
    tuple) or an end (next, loop, end). ``col`` is the head's first token's column (0 for
    middles and ends: they begin at the line's first character)."""

    __slots__ = ("kind", "col", "fields")

    def __init__(self, kind: str, col: int, fields):
        self.kind, self.col, self.fields = kind, col, fields


#: Which end line closes each block (the END_ token's type, or "next" / "loop").
_END_OF = {"sub": ("END_SUB", "END_FUNCTION"), "if": ("END_IF",), "for": ("next",),
           "while": ("END_WHILE",), "do": ("loop",), "select": ("END_SELECT",),
           "with": ("END_WITH",), "try": ("END_TRY",), "onerror": ("END_ONERROR",),
           "onevent": ("END_ONEVENT",)}
_WORD_RE = re.compile(r"end[ \t]+[a-z]+|[a-z_][a-z0-9_]*\$?|\S", re.IGNORECASE)


class _Open:
    """A block being read: its head, the line it began on, its parts so far (each a list of
    statements), and where it is (``phase``: "body", "elseif", "else", "case", "catch",
    "finally", or "none" before a Select's first Case / an OnError's first Catch)."""

    __slots__ = ("head", "line", "text", "parts", "first", "body", "phase")

    def __init__(self, head: _Part, line: int, text: str):
        self.head, self.line, self.text = head, line, text
        self.first: list = []  # the body after the head
        self.body = self.first  # the body statements go to now
        self.parts: list = []  # (middle Part, its body list)
        self.phase = "none" if head.kind in ("select", "onerror") else "body"

    def node(self, end: _Part) -> Node:
        """The block's Node, with the same fields the whole-program grammar gave."""
        h, f = self.head, dict(self.head.fields)
        k = h.kind
        body = tuple(self.first)
        if k in ("sub", "for", "while", "with", "onevent"):
            f["body"] = body
        elif k == "do":
            if end.fields[0] is not None:  # Loop Until/While <cond>
                f["until"], f["cond"] = end.fields
            f["body"] = body
        elif k == "if":
            branches = [(f.pop("cond"), body)]
            orelse = None
            for part, b in self.parts:
                if part.kind == "elseif":
                    branches.append((part.fields[0], tuple(b)))
                else:
                    orelse = tuple(b)
            f["branches"], f["orelse"] = tuple(branches), orelse
        elif k == "select":
            f["cases"] = tuple((part.fields[0], tuple(b)) for part, b in self.parts)
        elif k == "try":
            f["body"] = body
            f["catches"] = tuple((part.fields[0], tuple(b)) for part, b in self.parts
                                 if part.kind == "catch")
            f["final"] = next((tuple(b) for part, b in self.parts if part.kind == "finally"), None)
        elif k == "onerror":
            f["catches"] = tuple((part.fields[0], tuple(b)) for part, b in self.parts)
        n = Node(k, self.line, h.col)
        n.f = f
        n.text = self.text
        return n


def _unexpected(raw: str, line: int, fast: bool = False) -> WspcError:
    """The LALR parser's message for a line that cannot stand where it is."""
    if fast:
        return WspcError(Code.PROGRAM_SYNTAX, "a motion statement where the block above it is not complete",
                         line=line)
    col = len(raw) - len(raw.lstrip(" \t")) + 1
    m = _WORD_RE.match(raw, col - 1)
    return WspcError(Code.PROGRAM_SYNTAX, f"column {col}: unexpected {m.group(0) if m else ''!r}", line=line)


class _Blocks:
    """The line-level block stack: statements and block lines in source order -> the top-level
    statements, every block a Node with its bodies (BLOCKS in mcbasic.lark)."""

    def __init__(self):
        self.top: list = []
        self.stack: list[_Open] = []

    def add(self, item: _Part, line: int, raw: str, stripped: str) -> None:
        """A block's head, middle or end line (statements go into ``stack[-1].body``, or
        ``top`` at the top level, directly: see _parse)."""
        stack = self.stack
        cur = stack[-1] if stack else None
        k = item.kind
        if k in _END_OF:  # a head
            if cur is not None and cur.phase == "none":
                raise _unexpected(raw, line)
            stack.append(_Open(item, line, stripped))
            return
        if cur is None:
            raise _unexpected(raw, line)
        ph, bk = cur.phase, cur.head.kind
        if k in ("next", "loop", "end"):
            want = item.fields[0] if k == "end" else k
            ends = _END_OF[bk]
            if bk == "sub":
                ends = ("END_FUNCTION",) if cur.head.fields["function"] else ("END_SUB",)
            if want not in ends:
                raise _unexpected(raw, line)
            if k == "loop" and item.fields[0] is not None and cur.head.fields["pre"]:
                col = len(raw) - len(raw.lstrip(" \t")) + 1
                m = re.compile(r"loop[ \t]*", re.IGNORECASE).match(raw, col - 1)
                w = _WORD_RE.match(raw, m.end())
                raise WspcError(Code.PROGRAM_SYNTAX, f"column {m.end() + 1}: unexpected {w.group(0)!r}",
                                line=line)
            stack.pop()
            node = cur.node(item)
            (stack[-1].body if stack else self.top).append(node)
            return
        ok = ((k == "elseif" or k == "else") and bk == "if" and ph in ("body", "elseif")
              or k == "case" and bk == "select"
              or k == "catch" and (bk == "onerror" or bk == "try" and ph in ("body", "catch"))
              or k == "finally" and bk == "try" and ph in ("body", "catch"))
        if not ok:
            raise _unexpected(raw, line)
        cur.phase = k
        cur.body = []
        cur.parts.append((item, cur.body))

    def finish(self, n_lines: int) -> tuple:
        if self.stack:
            raise WspcError(Code.PROGRAM_SYNTAX, "the program ends inside an unclosed block (If, For, "
                            "While, Do, Select, With, Try, Sub, ...)", line=n_lines)
        return tuple(self.top)


_BLANK_RE = re.compile(r"[ \t]*(?:'.*|rem(?![a-z0-9_$]).*)?\Z", re.IGNORECASE | re.DOTALL)


_MISS = object()
_new = object.__new__


def _relocate(item, line: int, text: str):
    """A statement read from an identical line earlier in the same parse, placed at ``line``.
    The fields are shared (they are never changed after parsing); a one-line If's statements
    are Nodes of their own and are placed too."""
    n = _new(Node)
    n.kind, n.line, n.col, n.text = item.kind, line, item.col, text
    if item.kind == "if":  # a one-line If: its then/else statements sit on the same line
        f = dict(item.f)
        (cond, then), = f["branches"]
        f["branches"] = ((cond, (_relocate(then[0], line, text),)),)
        if f["orelse"] is not None:
            f["orelse"] = (_relocate(f["orelse"][0], line, text),)
        n.f = f
    else:
        n.f = item.f
    return n


def _read_line(raw: str, line: int, parser, fast: bool):
    """One line -> a Node, a _Part, or None (blank or a comment). Its line is ``line``."""
    if fast:
        if "#" in raw:
            m = _FAST_RE.match(raw)
            if m:
                node = _fast_node(m, line, raw)
                if node is not None:
                    return node
        item = _fast_simple(raw, line)
        if item is not None:
            return item
    import lark

    try:
        item = parser.parse(raw + "\n")
    except lark.exceptions.VisitError as e:  # an error raised by the tree builder
        inner = e.orig_exc
        if isinstance(inner, _Located):
            raise WspcError(inner.code, inner.message, line=line) from None
        raise
    except _Located as e:
        raise WspcError(e.code, e.message, line=line) from None
    except lark.exceptions.LarkError as e:
        raise _syntax_error(e, [raw], line) from None
    item = item.children[0] if item.children else None
    if isinstance(item, Node):  # read as line 1 of its own text
        item = _relocate(item, line, raw.strip())
    return item


def _parse(lines: list[str], source: str | None, fast: bool = True) -> ProgramText:
    """Read ``lines`` one by one (each with the one-line grammar; the fast path first for simple
    motion lines when ``fast``) into the block stack. Identical lines are read once: the cache
    lives for this call only (no state is kept between parses)."""
    parser = _parser()
    blocks = _Blocks()
    add, stack, top = blocks.add, blocks.stack, blocks.top
    blank = _BLANK_RE.match
    cache: dict = {}  # line text -> its statement or block part (None: blank or a comment)
    stripped = []
    nested = None  # the first Program / End Program inside a block (E409 in _structure)
    for i, raw in enumerate(lines, start=1):
        text = raw.strip()
        stripped.append(text)
        item = cache.get(raw, _MISS)
        if item is _MISS:
            item = None if blank(raw) else _read_line(raw, i, parser, fast)
            if len(cache) < 100_000:
                cache[raw] = item
        elif item is not None and item.__class__ is Node:
            item = _relocate(item, i, text)
        if item is None:
            continue
        if item.__class__ is Node:  # a statement: into the open block's body (inline: most lines)
            if not stack:
                top.append(item)
                continue
            cur = stack[-1]
            if cur.phase == "none":
                raise _unexpected(raw, i, "fast" in item.f)
            cur.body.append(item)
            if nested is None and item.kind in ("program", "end_program"):
                nested = item
        else:
            add(item, i, raw, text)
    stmts = blocks.finish(len(lines))
    subs = {}
    for s in stmts:
        if s.kind == "sub":
            if s.name in subs:
                raise _err(Code.PROGRAM_STRUCTURE, f"{s.orig} is defined twice (line {subs[s.name].line})", s)
            subs[s.name] = s
    stripped = tuple(stripped)
    prog = ProgramText(stmts, subs, len(lines), source, False, stripped)
    has_block = _structure(prog, nested)
    _static_checks(prog)
    return ProgramText(stmts, subs, len(lines), source, has_block, stripped)


def read_program(path) -> ProgramText:
    """Read and parse a program file (UTF-8, at most 16 MiB and 1,000,000 lines)."""
    text = read_limited_text(path, MAX_BYTES, "program", too_large_code=407,
                             max_line_chars=MAX_LINE_CHARS)  # a 15 MB line once took 2.3 GB
    return parse_program(text.removeprefix("\ufeff"), source=str(path))
