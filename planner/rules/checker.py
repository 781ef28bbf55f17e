"""Check an MC-Basic program against a cell: replay it, with its own control flow, through the
controller emulation, and give one of three verdicts.

* **legal** — every motion on every path the program can take is allowed;
* **refused** — some path reaches a motion the controller refuses: its line, column, command,
  reason, and the path's conditions (which branch each unknown condition took);
* **undecided** — no refusal, but some motion cannot be judged offline (its start or target is
  not known: no start pose, a target from an input, an axis move without a robot model), or
  the exploration budget ran out. Each reason has its line.

Bad input (text that is not MC-Basic, a location with 5 values, an unknown robot) is a
``WspcError``, not a verdict.

How the replay works (README "MC-Basic programs" and "The controller's rules, as emulated")
--------------------------------------------------------------------------------------------
* Values the program determines are computed: numbers, strings, points, arrays, Sub and
  Function calls (ByVal / ByRef), For / While / Do / Select / If / With. Modal element
  properties (``A1.Abs``, ``ROBOT.Abs``, ``ROBOT.VTran``, ``ROBOT.En``) are kept per element.
* What only the running controller knows is *unknown*: inputs and other system properties,
  ``.IsMoving``, a Common Shared (or Dim Shared) variable before this task assigns it, a variable
  an OnEvent/OnError block writes. A condition on an unknown value is a **branch point**: every
  branch is explored. Paths are re-run from the start with the branch decisions of a prefix
  (a depth-first search); a path that reaches a branch point or a loop head in a state seen
  before (same place, same variables, same robot state) is dropped — whatever follows was, or
  will be, explored from that state. That is what ends ``While ROBOT.IsMoving ... End While``.
* Budgets (``CheckOptions``): statements per check, paths, call depth. Running out is an
  *undecided* reason, never a silent pass.
* Try: the body runs; each Catch is explored as "an error occurred at the end of the body".
  OnEvent / OnError bodies are not run at a time we could know: a motion inside one makes the
  check undecided (line named).
* Straight moves whose start is known are checked in batches (numpy over moves x boxes).
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from planner.io import mcbasic as mb
from planner.model import geometry as geo
from planner.model.cell import Cell
from planner.model.errors import Code, WspcError
from planner.model.workspace import WorkspaceSet
from planner.rules import legality as leg
from planner.rules.controller import Controller, Motion

__all__ = ["check_program", "CheckResult", "CheckOptions", "Refusal", "Undecided", "CallRecord",
           "parse_joints", "parse_location", "read_program", "VERDICTS"]

parse_location = mb.parse_location
read_program = mb.read_program
VERDICTS = ("legal", "refused", "undecided")


# -- results ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Refusal:
    """The first refused motion: where, what, why, and the path's conditions (line, condition
    text, branch taken). Unpacks as ``line, command, reason`` (the old 3-tuple)."""

    line: int
    command: str
    reason: str
    column: int = 0
    conditions: tuple = ()

    def __iter__(self):
        return iter((self.line, self.command, self.reason))

    def to_json(self) -> dict:
        return {"line": self.line, "column": self.column, "command": self.command,
                "reason": self.reason,
                "conditions": [{"line": ln, "condition": c, "taken": t} for ln, c, t in self.conditions]}


@dataclass(frozen=True)
class Undecided:
    line: int
    reason: str

    def to_json(self) -> dict:
        return {"line": self.line, "reason": self.reason}


@dataclass(frozen=True)
class CallRecord:
    line: int
    text: str
    function: str
    value: int


@dataclass(frozen=True)
class CheckOptions:
    """Budgets of one check. max_statements: statements executed over all paths; max_paths:
    paths explored; max_depth: Sub/Function call depth; max_reasons: undecided reasons kept."""

    max_statements: int = 2_000_000
    max_paths: int = 512
    max_depth: int = 64
    max_reasons: int = 50
    batch: int = 1024


@dataclass
class CheckResult:
    """The outcome of replaying a program. ``verdict`` in VERDICTS; ``legal`` is
    ``verdict == "legal"`` (kept for older callers)."""

    verdict: str
    first_refused: Refusal | None
    motions_checked: int
    motions_total: int
    undecided: list = field(default_factory=list)
    calls: list = field(default_factory=list)
    assumptions: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    final_pose: np.ndarray | None = None
    robot: str = ""
    program_robot: str | None = None
    source: str | None = None
    paths: int = 1
    statements: int = 0

    @property
    def legal(self) -> bool:
        return self.verdict == "legal"

    def summary(self) -> str:
        if self.verdict == "legal":
            many = f" on {self.paths} paths" if self.paths > 1 else ""
            return (f"legal: {self.motions_checked} motion(s) checked{many}, all allowed by the "
                    f"workspace rules ({len(self.calls)} WSPC call(s) replayed)")
        if self.verdict == "refused":
            r = self.first_refused
            path = ""
            if r.conditions:
                path = " [on the path: " + "; ".join(
                    f"line {ln}: {c} -> {'true' if t is True else 'false' if t is False else t}"
                    for ln, c, t in r.conditions[:8]) + (" ..." if len(r.conditions) > 8 else "") + "]"
            return f"line {r.line}: {r.command}: {r.reason}{path}"
        u = self.undecided[0]
        more = f" (+{len(self.undecided) - 1} more)" if len(self.undecided) > 1 else ""
        return f"undecided: line {u.line}: {u.reason}{more}"

    def to_json(self) -> dict:
        return {
            "verdict": self.verdict,
            "legal": self.legal,
            "first_refused": None if self.first_refused is None else self.first_refused.to_json(),
            "undecided": [u.to_json() for u in self.undecided],
            "motions_checked": self.motions_checked,
            "motions_total": self.motions_total,
            "calls": [c.__dict__ for c in self.calls],
            "assumptions": list(self.assumptions),
            "warnings": list(self.warnings),
            "final_pose": None if self.final_pose is None else [float(v) for v in self.final_pose],
            "robot": self.robot,
            "program_robot": self.program_robot,
            "source": self.source,
            "paths": self.paths,
            "statements": self.statements,
        }

    def to_json_text(self) -> str:
        return json.dumps(self.to_json(), indent=2)


def parse_joints(text, n: int | None = None, *, file: str | None = None,
                 line: int | None = None) -> np.ndarray:
    """``"a1,...,a6"`` (deg) or a sequence -> float array; E408 on a bad length or value."""
    where = {"file": file, "line": line}
    try:
        if isinstance(text, str):
            parts = [p for p in text.replace("{", "").replace("}", "").split(",")]
            for p in parts:
                if p.strip() and not mb._NUM_RE.match(p.strip()):
                    raise ValueError(p)
            q = np.array([float(p) for p in parts], dtype=float)
        else:
            q = np.asarray(text, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise WspcError(Code.BAD_JOINTS, f"joints {text!r}: expected comma-separated numbers in degrees",
                        **where) from None
    if not np.all(np.isfinite(q)):
        raise WspcError(Code.BAD_JOINTS, f"joints {text!r}: NaN or infinite value", **where)
    if q.size == 0 or (n is not None and q.size != n):
        raise WspcError(Code.BAD_JOINTS, f"joints {text!r}: expected {n or 'some'} values, got {q.size}", **where)
    return q


# -- values ----------------------------------------------------------------------------------------
class Unknown:
    """A value only the running controller knows. All unknowns are equal (for state merging);
    ``why`` says where the first one came from."""

    __slots__ = ("why",)

    def __init__(self, why: str):
        self.why = why

    def __eq__(self, other):
        return isinstance(other, Unknown)

    def __hash__(self):
        return 7

    def __repr__(self):
        return f"Unknown({self.why!r})"


@dataclass(frozen=True)
class Pt:
    """A point value: kind "loc" (``#{}``: Cartesian x, y, z [, r | yaw, pitch, roll]) or
    "vec" (``{}``: joints, or a point in a circle's plane); ``v`` the numbers."""

    kind: str
    v: tuple


@dataclass(frozen=True)
class Elem:
    """A motion element named in the program: the robot (``axis`` None) or its axis n."""

    name: str
    axis: int | None = None


_WSPC_LOWER = {n.lower() for n in mb.WSPC_FUNCTIONS}
_CONSTANTS = {"on": 1.0, "off": 0.0, "true": 1.0, "false": 0.0, "pi": math.pi}
_LOC_FIELDS = {"x": 0, "y": 1, "z": 2, "yaw": 3, "pitch": 4, "roll": 5, "r": 3}
_SYSTEM = {"system", "sys", "task", "program", "thistask"}
_POSE_PROPS = {"here", "setpoint", "setpointpos", "pos", "position"}


#: Loop heads are compared with seen states only after this many rounds of one loop: short
#: loops end by themselves, and merging at branch points does not need them; a loop that goes
#: round in a repeating state is still caught (its state recurs a period later).
_VISIT_AFTER = 32


class _Fail(Exception):
    """Ends the current path: ``kind`` "refused", "prune", "budget", "end"."""

    def __init__(self, kind: str, info=None):
        self.kind, self.info = kind, info


class _Exit(Exception):
    def __init__(self, what: str):
        self.what = what


class _Decide(Exception):
    pass


def _num(v, what, node, rp) -> float | Unknown:
    if isinstance(v, Unknown):
        return v
    if isinstance(v, bool):
        return float(v)
    if isinstance(v, float):
        return v
    raise rp.err(Code.PROGRAM_SYNTAX, f"{what} must be a number, got {_show(v)}", node)


def _show(v) -> str:
    if isinstance(v, Pt):
        return ("#" if v.kind == "loc" else "") + "{" + ", ".join(f"{x:g}" for x in v.v) + "}"
    if isinstance(v, str):
        return repr(v)
    if isinstance(v, Elem):
        return f"element {v.name}"
    return repr(v)


# -- one run along one path ----------------------------------------------------------------------------
class _Run:
    """One replay of the program with a fixed prefix of branch decisions."""

    def __init__(self, chk: "_Checker", prefix: list):
        self.chk = chk
        self.prog = chk.prog
        self.opts = chk.opts
        self.prefix = prefix
        self.decisions: list = []  # (line, text, taken, alternatives)
        self.ctrl = chk.new_controller()
        self.robot = chk.robot
        self.st = self.ctrl.robot(self.robot)
        self.globals: dict = {}
        self.frames: list = []
        self.abs: dict = {}
        self.props: dict = {}
        self.attached: set = set()
        self.with_stack: list = []
        self.calls: list = []
        self.undecided: list = []
        self.checked = 0
        self.pending: list = []  # (target (6,), node, kd)
        self.last_joints = None if self.st.joints is None else self.st.joints.copy()
        self.stack_ids: tuple = ()
        self.conditions: tuple = ()
        self.dispatch = {k: getattr(self, "x_" + k) for k in mb.STATEMENT_KINDS}
        self.compiled = chk.compiled

    # -- errors and reporting --------------------------------------------------------------------
    def err(self, code, msg, node) -> WspcError:
        col = f"column {node.col}: " if getattr(node, "col", 0) else ""
        return WspcError(code, col + msg, file=self.prog.source, line=node.line)

    def undecide(self, node, reason: str) -> None:
        self.flush()
        self.undecided.append(Undecided(node.line, reason))

    def tick(self, node) -> None:
        if self.chk.statements > self.opts.max_statements:
            raise _Fail("budget", Undecided(node.line, f"the statement budget ({self.opts.max_statements}) "
                                             "ran out here: a loop that does not end offline, or too "
                                             "many paths (raise CheckOptions.max_statements)"))

    # -- state keys (merging) ------------------------------------------------------------------------
    def key(self, node, extra=None):
        st = self.st
        pose = tuple(st.pose.tolist()) if st.pose is not None else None
        if self.pending:
            pose = tuple(self.pending[-1][0].tolist())
        joints = tuple(st.joints.tolist()) if st.joints is not None else None
        return (id(node), extra, self.stack_ids, _freeze(self.globals),
                tuple(_freeze(f) for f in self.frames), pose, joints, st.active.tobytes(),
                st.enabled, st.workspaces is not None and id(st.workspaces),
                tuple(sorted(self.abs.items())), tuple(sorted(self.attached)),
                tuple(self.with_stack))

    def visit(self, node, extra=None) -> None:
        """A loop head: drop the path if this state was seen before (see the module doc)."""
        if len(self.decisions) < len(self.prefix):
            return  # replaying a known prefix: the states were seen by the path it came from
        k = self.key(node, extra)
        if k in self.chk.seen:
            self.flush()
            raise _Fail("prune")
        self.chk.seen.add(k)

    def decide(self, node, text: str, options: tuple = (True, False)):
        """A branch point: the prefix's decision, or the first option (others queued)."""
        i = len(self.decisions)
        if i < len(self.prefix):
            taken = self.prefix[i]
        else:
            taken = options[0]
        if i >= len(self.prefix):  # a new decision: drop the path if its state was seen
            k = self.key(node, ("decide", text, taken))
            if k in self.chk.seen:
                self.flush()
                raise _Fail("prune")
            self.chk.seen.add(k)
        alts = options[1:] if i >= len(self.prefix) else ()
        self.decisions.append((node.line, text, taken, alts))
        self.conditions = self.conditions + ((node.line, text, taken),)
        return taken

    # -- variables -----------------------------------------------------------------------------------
    def scope_of(self, name):
        if self.frames and name in self.frames[-1]:
            return self.frames[-1]
        if name in self.globals:
            return self.globals
        return None

    def read_var(self, e, node):
        name = e[1]
        sc = self.scope_of(name)
        if sc is not None:
            if name in self.chk.volatile:
                return Unknown(f"{e[2]} may be set by the event or error handler at line "
                               f"{self.chk.volatile[name]}")
            return sc[name]
        if name in _CONSTANTS:
            return _CONSTANTS[name]
        el = self.element_or_none(e[2])
        if el is not None:
            return el
        if name in self.prog.subs and self.prog.subs[name].function:
            return self.call_sub(self.prog.subs[name], (), node)
        return Unknown(f"{e[2]} is not declared in this program (a name from Config.prg or another "
                       "task)")

    # -- elements --------------------------------------------------------------------------------------
    def element_or_none(self, name: str, bind: bool = False) -> Elem | None:
        chk = self.chk
        el = chk.elements.get(name)
        if el is not None:
            return el  # the robot, its alias or an axis, named the same way before
        low = name.lower()
        if low == chk.robot.lower() or (chk.alias is not None and low == chk.alias.lower()):
            el = chk.elements[name] = Elem(chk.robot)
            return el
        if len(low) > 1 and low[0] == "a" and low[1:].isdigit():
            el = chk.elements[name] = Elem(chk.robot, int(low[1:]))
            return el
        if bind and chk.alias is None and low not in _SYSTEM:
            chk.alias = name
            return Elem(chk.robot)
        return None

    def element(self, e, node) -> Elem:
        """The element named by an argument: a name (robot, alias, axis) or a variable holding one."""
        if e[0] == "var":
            sc = self.scope_of(e[1])
            if sc is not None and isinstance(sc[e[1]], Elem):
                return sc[e[1]]
            if sc is None:
                el = self.element_or_none(e[2], bind=True)
                if el is not None:
                    return self.check_axis(el, node)
                if self.chk.alias is not None:
                    raise self.err(Code.PROGRAM_UNKNOWN_ROBOT, f"the program names a second robot group "
                                   f"{e[2]!r} (it already uses {self.chk.alias!r} for the cell's one robot "
                                   f"{self.chk.robot!r})", node)
        raise self.err(Code.PROGRAM_SYNTAX, "expected a motion element (robot group or axis)", node)

    def check_axis(self, el: Elem, node) -> Elem:
        if el.axis is not None and not 1 <= el.axis <= self.chk.n_axes:
            raise self.err(Code.PROGRAM_UNKNOWN_ROBOT, f"the robot has no axis A{el.axis} (it has "
                           f"{self.chk.n_axes} axes: A1..A{self.chk.n_axes})", node)
        return el

    def default_element(self, node) -> Elem:
        if self.with_stack:
            return self.with_stack[-1]
        return self.chk.robot_elem

    # -- expressions -------------------------------------------------------------------------------------
    def ev(self, e, node):
        """The value of expression ``e`` (in the statement ``node``): its compiled closure
        (``_compile``, made once per expression per check)."""
        c = self.compiled.get(id(e))
        if c is None or c[0] is not e:
            c = self.chk.compile(e)
        return c[1](self, node)

    def ev_generic(self, e, node):
        """The reference evaluation of one expression node (what every compiled closure does,
        the uncommon kinds by calling this)."""
        k = e[0]
        if k == "num":
            return e[1]
        if k == "var":
            return self.read_var(e, node)
        if k == "bin":
            return self.binop(e[1], self.ev(e[2], node), self.ev(e[3], node), node)
        if k == "loc" or k == "vec":
            c = self.chk.consts.get(id(e))
            if c is not None:
                return c
            vals = []
            for x in e[1]:
                v = self.ev(x, node)
                if isinstance(v, Unknown):
                    return Unknown(f"a point value: {v.why}")
                if not isinstance(v, float):
                    raise self.err(Code.BAD_LOCATION, f"a point holds {_show(v)}, not a number", node)
                vals.append(v)
            pt = Pt(k, tuple(vals))
            if all(x[0] == "num" for x in e[1]):
                self.chk.consts[id(e)] = pt  # a literal: the same value every time
            return pt
        if k == "str":
            return e[1]
        if k == "un":
            v = self.ev(e[2], node)
            if isinstance(v, Unknown):
                return v
            if e[1] == "-":
                if isinstance(v, Pt):
                    return Pt(v.kind, tuple(-x for x in v.v))
                return -_num(v, "'-'", node, self)
            n = _num(v, e[1], node, self)
            return 0.0 if n else 1.0 if e[1] == "not" else float(~int(n))
        if k == "prop":
            return self.read_prop(e, node)
        if k == "index":
            return self.read_index(e, node)
        if k == "call":
            return self.fcall(e, node)
        if k == "cpd":
            return self.compound(self.ev(e[1], node), self.ev(e[2], node), node)
        raise self.err(Code.PROGRAM_SYNTAX, f"cannot evaluate {k}", node)

    def binop(self, op, a, b, node):
        if isinstance(a, Unknown):
            return a
        if isinstance(b, Unknown):
            return b
        if isinstance(a, str) or isinstance(b, str):
            if op == "+" and isinstance(a, str) and isinstance(b, str):
                return a + b
            if op in ("=", "<>", "<", ">", "<=", ">=") and isinstance(a, str) and isinstance(b, str):
                return 1.0 if _cmp(op, a, b) else 0.0
            raise self.err(Code.PROGRAM_SYNTAX, f"'{op}' between {_show(a)} and {_show(b)}", node)
        if isinstance(a, Pt) or isinstance(b, Pt):
            return self.point_op(op, a, b, node)
        if isinstance(a, Elem) or isinstance(b, Elem):
            raise self.err(Code.PROGRAM_SYNTAX, f"'{op}' on a motion element", node)
        if op == "+":
            r = a + b
        elif op == "-":
            r = a - b
        elif op == "*":
            r = a * b
        elif op == "/":
            if b == 0:
                return Unknown(f"division by zero at line {node.line} (a run-time error)")
            r = a / b
        elif op in ("=", "<>", "<", ">", "<=", ">="):
            return 1.0 if _cmp(op, a, b) else 0.0
        elif op in ("and", "or", "xor"):
            x, y = bool(a), bool(b)
            return 1.0 if (x and y if op == "and" else x or y if op == "or" else x != y) else 0.0
        elif op == "mod":
            if b == 0:
                return Unknown(f"Mod by zero at line {node.line}")
            r = math.fmod(a, b)
        elif op in ("band", "bor", "shl", "shr"):
            ia, ib = int(a), int(b)
            if op in ("shl", "shr") and not 0 <= ib < 64:
                return Unknown(f"a shift by {ib}")
            r = float(ia & ib if op == "band" else ia | ib if op == "bor" else ia << ib if op == "shl" else ia >> ib)
        elif op == "^":
            try:
                r = float(a) ** float(b)
            except (OverflowError, ZeroDivisionError):
                return Unknown(f"{a:g} ^ {b:g} is out of range")
            if isinstance(r, complex):
                return Unknown(f"{a:g} ^ {b:g} is not a real number")
        else:
            raise self.err(Code.PROGRAM_SYNTAX, f"unknown operator {op}", node)
        if not math.isfinite(r):
            raise self.err(Code.LOCATION_NOT_FINITE, f"the value of an expression overflows ({op})", node)
        return r

    def point_op(self, op, a, b, node):
        if op in ("+", "-") and isinstance(a, Pt) and isinstance(b, Pt):
            n = max(len(a.v), len(b.v))
            va, vb = list(a.v) + [0.0] * (n - len(a.v)), list(b.v) + [0.0] * (n - len(b.v))
            return Pt(a.kind, tuple(x + y if op == "+" else x - y for x, y in zip(va, vb)))
        if op in ("*", "/") and isinstance(a, Pt) and isinstance(b, float):
            if op == "/" and b == 0:
                return Unknown("division by zero")
            return Pt(a.kind, tuple(x * b if op == "*" else x / b for x in a.v))
        if op == "*" and isinstance(b, Pt) and isinstance(a, float):
            return Pt(b.kind, tuple(x * a for x in b.v))
        if op in ("=", "<>") and isinstance(a, Pt) and isinstance(b, Pt):
            return 1.0 if (a.v == b.v) == (op == "=") else 0.0
        raise self.err(Code.PROGRAM_SYNTAX, f"'{op}' between {_show(a)} and {_show(b)}", node)

    def compound(self, a, b, node):
        """``O:#{...}``: b given in O's frame (the spec's L = O:#{0,WSCPL,0,0,0,0})."""
        if isinstance(a, Unknown):
            return a
        if isinstance(b, Unknown):
            return b
        if not (isinstance(a, Pt) and isinstance(b, Pt)):
            raise self.err(Code.PROGRAM_SYNTAX, "the compound ':' joins two locations", node)
        pa, pb = _pose6(a.v), _pose6(b.v)
        Ra = geo.rotation_from_euler(pa[3:], self.chk.convention)
        Rb = geo.rotation_from_euler(pb[3:], self.chk.convention)
        p = pa[:3] + Ra @ pb[:3]
        ypr = geo.euler_from_rotation(Ra @ Rb, self.chk.convention)
        return Pt("loc", tuple(float(x) for x in np.r_[p, ypr]))

    def read_prop(self, e, node):
        base, prop = e[1], e[2]
        if base[0] == "var" and self.scope_of(base[1]) is None:
            head = base[1]
            if head in _SYSTEM:
                return Unknown(f"{base[2]}.{e[3]} is known only on the running controller")
            el = self.element_or_none(base[2], bind=prop in ("elementid", "here", "setpoint", "en", "abs"))
            if el is not None:
                return self.element_prop(el, prop, e[3], node)
            return Unknown(f"{base[2]}.{e[3]}: {base[2]} is not declared in this program")
        v = self.ev(base, node)
        if isinstance(v, Unknown):
            return v
        if isinstance(v, Elem):
            return self.element_prop(v, prop, e[3], node)
        if isinstance(v, Pt) and prop in _LOC_FIELDS:
            i = _LOC_FIELDS[prop] if not (prop == "r" and len(v.v) != 4) else 5
            return v.v[i] if i < len(v.v) else 0.0
        return Unknown(f"property .{e[3]} of {_show(v)} is not modelled")

    def element_prop(self, el: Elem, prop: str, orig: str, node):
        st = self.st
        if prop == "elementid":
            return float(st.element_id)
        if prop in ("en", "enable"):
            return 1.0 if st.enabled else 0.0
        if prop in ("abs", "absolute"):
            return 1.0 if self.abs.get(el, True) else 0.0
        if prop in _POSE_PROPS and el.axis is None:
            self.flush()
            if st.pose is None:
                return Unknown(f"{el.name}.{orig}: the TCP position is not known")
            return Pt("loc", tuple(float(x) for x in st.pose))
        if prop in _POSE_PROPS and el.axis is not None:
            if st.joints is None:
                return Unknown(f"A{el.axis}.{orig}: the joint positions are not known")
            return float(st.joints[el.axis - 1])
        if prop in self.props.get(el, {}):
            return self.props[el][prop]
        return Unknown(f"{el.name if el.axis is None else 'A' + str(el.axis)}.{orig} is known only on "
                       "the running controller")

    def read_index(self, e, node):
        arr = self.ev(e[1], node)
        i = self.ev(e[2], node)
        if isinstance(arr, Unknown):
            return arr
        if isinstance(i, Unknown):
            return Unknown(f"an array index: {i.why}")
        if isinstance(arr, dict):
            return arr.get(_idx(i, node, self), arr.get("__default__", 0.0))
        return Unknown("an indexed value the replay does not know")

    def fcall(self, e, node):
        name = e[1]
        up = name.upper()
        if up in mb.WSPC_FUNCTIONS:
            return float(self.wspc(up, e[2], node))
        sc = self.scope_of(name)
        if sc is not None and isinstance(sc[name], dict):  # an array read a(i)
            return self.read_index(("index", ("var", name, e[3]), e[2][0]), node)
        if name in self.prog.subs:
            return self.call_sub(self.prog.subs[name], e[2], node)
        if name in mb.BUILTIN_FUNCTIONS:
            args = [self.ev(a, node) for a in e[2]]
            if len(args) != mb.BUILTIN_FUNCTIONS[name]:
                raise self.err(Code.PROGRAM_SYNTAX, f"{e[3]} takes {mb.BUILTIN_FUNCTIONS[name]} argument(s)", node)
            for a in args:
                if isinstance(a, Unknown):
                    return a
            return _builtin(name, args, node, self)
        raise self.err(Code.PROGRAM_UNKNOWN_STATEMENT, f"unknown function {e[3]} (not a built-in the "
                       "checker models, nor a Function of this program)", node)

    def truth(self, e, node, text=None):
        v = self.ev(e, node)
        if isinstance(v, Unknown):
            return self.decide(node, f"{text or node.text} ({v.why})")
        if isinstance(v, float):
            return v != 0.0
        raise self.err(Code.PROGRAM_SYNTAX, f"a condition must be a number, got {_show(v)}", node)

    # -- assignment -----------------------------------------------------------------------------------------
    def assign(self, target, value, node) -> None:
        k = target[0]
        if k == "var":
            name = target[1]
            sc = self.scope_of(name)
            if sc is None:
                if self.element_or_none(target[2]) is not None:
                    raise self.err(Code.PROGRAM_SYNTAX, f"{target[2]} is a motion element, not a variable", node)
                sc = self.frames[-1] if self.frames else self.globals  # MC-Basic would refuse; be lenient
            sc[name] = value
            return
        if k == "prop":
            base, prop = target[1], target[2]
            if base[0] == "var" and self.scope_of(base[1]) is None:
                if base[1] in _SYSTEM:
                    return
                el = self.element_or_none(base[2], bind=True)
                if el is None:
                    return
                self.set_prop(self.check_axis(el, node), prop, target[3], value, node)
                return
            sc = self.scope_of(base[1]) if base[0] == "var" else None
            cur = sc[base[1]] if sc is not None else None
            if isinstance(cur, Elem):
                self.set_prop(cur, prop, target[3], value, node)
            elif isinstance(cur, Pt) and prop in _LOC_FIELDS:
                vals = list(_pose6(cur.v)) if len(cur.v) != 4 else list(cur.v)
                i = _LOC_FIELDS[prop] if not (prop == "r" and len(vals) != 4) else 5
                v = _num(value, prop, node, self)
                if isinstance(v, Unknown):
                    sc[base[1]] = Unknown(v.why)
                    return
                vals[min(i, len(vals) - 1)] = v
                sc[base[1]] = Pt(cur.kind, tuple(vals))
            return
        if k == "index":
            arr_e, idx_e = target[1], target[2]
            if arr_e[0] != "var":
                return
            sc = self.scope_of(arr_e[1])
            if sc is None or not isinstance(sc[arr_e[1]], dict):
                return  # a system array (System.DOut[3]): an output, no effect here
            i = self.ev(idx_e, node)
            arr = dict(sc[arr_e[1]])
            if isinstance(i, Unknown):
                arr = {"__default__": Unknown(f"an element of {arr_e[2]} written at an unknown index")}
            else:
                arr[_idx(i, node, self)] = value
            sc[arr_e[1]] = arr
            return
        raise self.err(Code.PROGRAM_SYNTAX, "cannot assign to this", node)

    def set_prop(self, el: Elem, prop: str, orig: str, value, node) -> None:
        if prop in ("en", "enable"):
            v = _num(value, orig, node, self)
            if isinstance(v, Unknown):
                self.undecide(node, f"{orig} is set to an unknown value: whether the robot is powered "
                              "is not known (rules 4, 5)")
                return
            self.flush()
            self.ctrl.set_enabled(self.robot, bool(v))
        elif prop in ("abs", "absolute"):
            v = _num(value, orig, node, self)
            if isinstance(v, Unknown):
                self.abs[el] = None
                return
            if v not in (0.0, 1.0):
                raise self.err(Code.PROGRAM_SYNTAX, f"{orig} must be 0 or 1", node)
            self.abs[el] = bool(v)
        else:
            self.props.setdefault(el, {})[prop] = value

    # -- statements ---------------------------------------------------------------------------------------------
    def block(self, stmts) -> None:
        chk, limit, run = self.chk, self.opts.max_statements, self.dispatch
        i, n = 0, len(stmts)
        while i < n:
            s = stmts[i]
            kind = s.kind
            if kind == "command":
                f = s.f
                if "fast" in f and f["name"] != "move":
                    j = self.straight_run(stmts, i)
                    if j > i:
                        i = j
                        continue
            chk.statements += 1
            if chk.statements > limit:
                self.tick(s)
            run[kind](s)
            i += 1

    def straight_run(self, stmts, i: int) -> int:
        """Consecutive simple absolute MOVES/MOVESKD of the robot (read by the parser's fast
        path) queued at once: the same effect as one by one, without the per-statement work.
        Returns the index after the run (``i`` when statement i does not qualify)."""
        chk = self.chk
        robot = chk.robot_elem
        if self.with_stack or self.base_pose() is None or self.abs.get(robot, True) is not True:
            return i
        low, alias = chk.robot_low, chk.alias.lower() if chk.alias else None
        sizes = chk.point_sizes
        poses = chk.poses
        j, n = i, len(stmts)
        while j < n:
            s = stmts[j]
            f = s.f
            if s.kind != "command" or "fast" not in f or f["name"] == "move":
                break
            name = f["args"][0][1]
            if name != low and name != alias:
                break
            if f["nodal"] and any(k.lower() in ("abs", "absolute") or v[1] <= 0 for k, v in f["nodal"]):
                break
            target = f["args"][1]
            t = poses.get(id(target))
            if t is None:
                if len(target[1]) not in sizes or len(target[1]) != 6:
                    break
                t = poses[id(target)] = np.array([x[1] for x in target[1]], dtype=float)
            if j == i:
                self.need_attached(robot, s)
            self.pending.append((t, s, s.name == "moveskd"))
            j += 1
        k = j - i
        if k:
            chk.statements += k
            self.checked += k
            if chk.statements > self.opts.max_statements:
                self.tick(stmts[j - 1])
            if len(self.pending) >= self.opts.batch:
                self.flush()
        return j

    def x_program(self, s):
        pass

    def x_end_program(self, s):
        raise _Fail("end")

    def x_sub(self, s):
        pass  # definitions run only when called

    def x_onevent(self, s):
        pass  # see the module doc: checked statically in _Checker

    def x_onerror(self, s):
        pass

    def x_event(self, s):
        pass

    def x_dim(self, s):
        scope = self.globals if (s.scope == "shared" or not self.frames) else self.frames[-1]
        typ = s.type
        for name, orig, dims in s.vars:
            if s.value is not None:
                v = self.ev(s.value, s)
            elif dims:
                v = {"__default__": _default(typ, s.scope, orig)}
            else:
                v = _default(typ, s.scope, orig)
            if s.scope == "static" and name in scope:
                continue
            scope[name] = v

    def x_assign(self, s):
        f = s.f
        target = f["target"]
        value = self.ev(f["value"], s)
        if target[0] == "var" and self.frames and target[1] == self.frames[-1].get("__fn__"):
            self.frames[-1]["__ret__"] = value
            self.frames[-1][target[1]] = value
            return
        self.assign(target, value, s)

    def x_if(self, s):
        f = s.f
        branches = f["branches"]
        for cond, body in branches:
            if self.truth(cond, s, None if len(branches) == 1 else f"ElseIf at line {s.line}"):
                self.block(body)
                return
        if f["orelse"]:
            self.block(f["orelse"])

    def x_for(self, s):
        f = s.f
        var = f["var"]
        start = _num(self.ev(f["start"], s), "For's start", s, self)
        stop = _num(self.ev(f["stop"], s), "For's end", s, self)
        step = _num(self.ev(f["step"], s), "Step", s, self) if f["step"] is not None else 1.0
        if isinstance(step, float) and step == 0:
            raise self.err(Code.PROGRAM_SYNTAX, "For with Step 0 never ends", s)
        sc = self.frames[-1] if self.frames and (var in self.frames[-1] or not self.scope_of(var)) \
            else (self.scope_of(var) or self.globals)
        sc[var] = start
        known = not isinstance(stop, Unknown) and not isinstance(step, Unknown)
        rounds = 0
        while True:
            rounds += 1
            if rounds > _VISIT_AFTER:
                self.visit(s)
            i = sc[var]
            if not known or isinstance(i, Unknown):
                go = self.decide(s, f"For {f['orig']}: whether the loop goes on (an unknown bound)")
            else:
                go = i <= stop if step > 0 else i >= stop
            if not go:
                break
            if not self._body(s, "for"):
                break
            i = sc[var]
            sc[var] = i if isinstance(i, Unknown) or isinstance(step, Unknown) else i + step

    def _body(self, s, loop: str) -> bool:
        """Run a loop's body once; False when an ``Exit <loop>`` in it left the loop."""
        try:
            self.block(s.f["body"])
        except _Exit as x:
            if x.what == loop:
                return False
            raise
        return True

    def x_while(self, s):
        rounds = 0
        while True:
            rounds += 1
            if rounds > _VISIT_AFTER:
                self.visit(s)
            if not self.truth(s.f["cond"], s):
                break
            if not self._body(s, "while"):
                break

    def x_do(self, s):
        rounds = 0
        while True:
            rounds += 1
            if rounds > _VISIT_AFTER:
                self.visit(s)
            if s.pre:
                t = self.truth(s.cond, s)
                if (t if s.until == "while" else not t) is False:
                    break
            if not self._body(s, "do"):
                break
            if not s.pre and s.cond is not None:
                t = self.truth(s.cond, s, f"Loop {s.until.capitalize()} at line {s.line}")
                if (t if s.until == "while" else not t) is False:
                    break

    def x_select(self, s):
        v = self.ev(s.expr, s)
        for ci, (items, body) in enumerate(s.cases, 1):
            if items is None:
                self.block(body)
                return
            hit = 0.0
            for it in items:
                if it[0] == "value":
                    r = self.binop("=", v, self.ev(it[1], s), s)
                elif it[0] == "range":
                    lo, hi = self.ev(it[1], s), self.ev(it[2], s)
                    r = self.binop("and", self.binop(">=", v, lo, s), self.binop("<=", v, hi, s), s)
                else:
                    r = self.binop(it[1], v, self.ev(it[2], s), s)
                if isinstance(r, Unknown):
                    if self.decide(s, f"Select Case at line {s.line}: its Case number {ci} ({r.why})"):
                        hit = 1.0
                        break
                elif r:
                    hit = 1.0
                    break
            if hit:
                self.block(body)
                return

    def x_with(self, s):
        el = self.element(("var", s.element.lower(), s.element), s)
        self.with_stack.append(el)
        try:
            self.block(s.body)
        finally:
            self.with_stack.pop()

    def x_try(self, s):
        self.block(s.body)
        if s.catches:
            options = (None,) + tuple(range(len(s.catches)))
            taken = self.decide(s, f"Try at line {s.line}: an error in its body", options)
            if taken is not None:
                self.block(s.catches[taken][1])
        if s.final:
            self.block(s.final)

    def x_exit(self, s):
        raise _Exit(s.what or "sub")

    def x_return(self, s):
        raise _Exit("sub")

    def x_goto(self, s):
        raise self.err(Code.PROGRAM_UNKNOWN_STATEMENT, "Goto/GoSub are not modelled", s)

    def x_print(self, s):
        for e in s.items:
            self.ev(e, s)  # a print may call a WSPC function

    def x_call(self, s):
        name = s.f["name"]
        if name in _WSPC_LOWER:
            self.wspc(name.upper(), s.args, s)
            return
        if name in self.prog.subs:
            self.call_sub(self.prog.subs[name], s.f["args"], s)
            return
        if name in mb.BUILTIN_FUNCTIONS:
            self.fcall(("call", name, s.args, s.orig), s)
            return
        raise self.err(Code.PROGRAM_UNKNOWN_STATEMENT, f"Call {s.orig}: no Sub of that name", s)

    def call_sub(self, sub, args, node):
        sf = sub.f
        params = sf["params"]
        if len(args) != len(params):
            raise self.err(Code.PROGRAM_SYNTAX, f"{sub.orig} takes {len(params)} argument(s), got "
                           f"{len(args)}", node)
        if len(self.frames) >= self.opts.max_depth:
            raise _Fail("budget", Undecided(node.line, f"calls nested deeper than {self.opts.max_depth} "
                                             "(recursion that does not end offline)"))
        frame = {}
        byref = []
        for (mode, pname, _typ), a in zip(params, args):
            frame[pname] = self.ev(a, node)
            if mode == "byref" and a[0] == "var":
                byref.append((pname, a))
        if sf["function"]:
            frame["__fn__"] = sub.name
            frame[sub.name] = 0.0
        self.frames.append(frame)
        saved = self.stack_ids
        self.stack_ids = saved + (id(node),)
        try:
            self.block(sf["body"])
        except _Exit as x:
            if x.what not in ("sub", "function"):
                raise self.err(Code.PROGRAM_STRUCTURE, f"Exit {x.what} outside its loop", node)
        finally:
            self.stack_ids = saved
            self.frames.pop()
        for pname, a in byref:
            if self.scope_of(a[1]) is not None:
                self.scope_of(a[1])[a[1]] = frame.get(pname)
        return frame.get("__ret__", frame.get(sub.name, 0.0)) if sf["function"] else 0.0

    def x_command(self, s):
        name = s.f["name"]
        if name in ("moves", "moveskd"):
            return self.straight(s)
        if name in mb.MOTION_COMMANDS:
            return self.motion(s)
        if name == "attach" or name == "detach":
            return self.attach(s)
        if name.upper() in mb.WSPC_FUNCTIONS:
            self.wspc(name.upper(), s.args, s)
            return
        if name in self.prog.subs:
            self.call_sub(self.prog.subs[name], s.args, s)
            return
        if name == "sleep" or name == "waitformotion" or name in mb.COMMANDS_READ_ONLY:
            for a in s.args:
                if a[0] not in ("var", "prop"):
                    self.ev(a, s)
            return
        raise self.err(Code.PROGRAM_UNKNOWN_STATEMENT, f"unknown command {s.orig!r}", s)

    def attach(self, s):
        if len(s.args) > 1:
            raise self.err(Code.PROGRAM_SYNTAX, f"{s.orig} takes at most one element", s)
        el = self.element(s.args[0], s) if s.args else self.default_element(s)
        key = el.name.lower() if el.axis is None else f"a{el.axis}"
        if s.name == "attach":
            self.attached.add(key)
        elif s.args:
            self.attached.discard(key)
        else:
            self.attached.clear()

    # -- motions ----------------------------------------------------------------------------------------------
    def split_motion(self, s):
        """(element, target expression or None, nodal dict lower -> (orig, expr))."""
        nodal = {}
        f = s.f
        args = f["args"]
        if not f["nodal"] and len(args) == 2:
            return self.element(args[0], s), args[1], nodal
        for n, e in s.nodal:
            k = n.lower()
            if k in nodal:
                raise self.err(Code.PROGRAM_SYNTAX, f"property {n} is given twice", s)
            nodal[k] = (n, e)
        args = s.args
        if len(args) > 2:
            raise self.err(Code.PROGRAM_SYNTAX, f"{s.orig}: unexpected {len(args) - 2} more argument(s); "
                           "properties are written Name = value", s)
        if len(args) == 2:
            return self.element(args[0], s), args[1], nodal
        if len(args) == 1:
            a = args[0]
            if a[0] == "var" and self.scope_of(a[1]) is None and self.element_or_none(a[2]) is not None \
                    or (a[0] == "var" and self.scope_of(a[1]) is None and s.name == "circle"):
                el = self.element(a, s)
                return el, None, nodal
            return self.default_element(s), a, nodal
        return self.default_element(s), None, nodal

    def need_attached(self, el: Elem, s) -> None:
        if not self.prog.has_program_block:
            return
        robot = self.chk.robot_low
        if robot in self.attached or (el.axis is not None and f"a{el.axis}" in self.attached):
            return
        what = self.chk.alias or self.chk.robot
        if el.axis is not None:
            raise self.err(Code.PROGRAM_STRUCTURE, f"axis A{el.axis} is moved but neither it nor {what} is "
                           "attached", s)
        raise self.err(Code.PROGRAM_STRUCTURE, f"{what} is moved but not attached (Attach {what} first)", s)

    def absolute(self, el: Elem, nodal, s):
        if "abs" in nodal or "absolute" in nodal:
            orig, e = nodal.get("abs") or nodal.get("absolute")
            v = self.ev(e, s)
            if isinstance(v, Unknown):
                return None
            if v not in (0.0, 1.0):
                raise self.err(Code.PROGRAM_SYNTAX, f"{orig} must be 0 or 1", s)
            return bool(v)
        return self.abs.get(el, True)

    def nodal_values(self, nodal, s):
        for k, (orig, e) in nodal.items():
            if k in ("abs", "absolute"):
                continue
            v = self.ev(e, s)
            if k in ("vtran", "velocitytrans", "vcruise", "velocitycruise") and isinstance(v, float) and v <= 0:
                raise self.err(Code.PROGRAM_SYNTAX, f"{orig} must be positive", s)

    def pose_of(self, v, s, absolute, base):
        """A Cartesian target (6,) from a point value, or a str reason it cannot be had."""
        if isinstance(v, Unknown):
            return f"the target is not known offline ({v.why})"
        if not isinstance(v, Pt):
            raise self.err(Code.PROGRAM_SYNTAX, f"the target of {s.orig} must be a location, a joint vector "
                           f"or a location variable, got {_show(v)}", s)
        if v.kind == "vec":
            return self.joint_pose(v, s, absolute)
        n = len(v.v)
        if n not in self.chk.point_sizes:
            raise self.err(Code.BAD_LOCATION, f"a location with {n} values (expected "
                           f"{self.chk.point_sizes_text})", s)
        if absolute is None:
            return "whether the target is absolute or relative (Abs) is not known"
        if not absolute:
            if base is None:
                return "a relative move (Abs=0) from an unknown position"
            return base + _delta6(v.v)
        p = _pose6(v.v)
        if n == 3 and base is not None:
            p[3:] = base[3:]
        return p

    def joint_pose(self, v: Pt, s, absolute):
        kin = self.chk.kin
        if len(v.v) != self.chk.n_axes:
            raise self.err(Code.BAD_JOINTS, f"a joint vector with {len(v.v)} values for a robot with "
                           f"{self.chk.n_axes} axes", s)
        if kin is None:
            return "a target given as joints needs a robot model"
        if absolute is False:
            return "a relative joint target is not supported"
        try:
            return np.asarray(kin.tcp_pose(np.asarray(v.v)), dtype=float)
        except WspcError as err:
            raise err.with_source(self.prog.source, s.line) from None

    def base_pose(self):
        if self.pending:
            return self.pending[-1][0]
        return self.st.pose

    def straight(self, s):
        el, target, nodal = self.split_motion(s)
        if el.axis is not None:
            raise self.err(Code.PROGRAM_SYNTAX, f"{s.orig} A{el.axis}: a single axis moves only with Move "
                           f"A{el.axis} <value>", s)
        if target is None:
            raise self.err(Code.PROGRAM_SYNTAX, f"{s.orig} needs a target", s)
        self.need_attached(el, s)
        if nodal:
            self.nodal_values(nodal, s)
            absolute = self.absolute(el, nodal, s)
        else:
            absolute = self.abs.get(el, True)
        base = self.base_pose()
        t = self.chk.poses.get(id(target)) if absolute else None
        if t is None:
            v = self.ev(target, s)
            t = self.pose_of(v, s, absolute, base)
            if absolute and id(target) in self.chk.consts and isinstance(v, Pt) and len(v.v) == 6:
                self.chk.poses[id(target)] = t  # a literal absolute target: the same every time
        self.checked += 1
        if isinstance(t, str):
            self.flush()
            if self.st.checking:
                self.undecided.append(Undecided(s.line, f"{s.orig}: {t}"))
            self.st.pose, self.st.joints = None, None
            return
        if base is None:
            self.flush()
            if self.st.checking:
                self.undecided.append(Undecided(s.line, f"{s.orig}: the start of the move is not known "
                                                "(give a start pose or joints)"))
            self.st.pose, self.st.joints = t.copy(), None
            return
        self.pending.append((t, s, s.name == "moveskd"))
        if len(self.pending) >= self.opts.batch:
            self.flush()

    def flush(self) -> None:
        """Check the pending straight moves in one batch; a refusal ends the path."""
        if not self.pending:
            return
        pend, self.pending = self.pending, []
        st = self.st
        T = np.array([p[0] for p in pend])
        kind, _ = self.ctrl.check_straight_batch(self.robot, T)
        bad = np.flatnonzero(kind == leg.KIND_REFUSED)
        k = int(bad[0]) if len(bad) else len(T)
        if k > 0:
            st.pose, st.joints = T[k - 1].copy(), None
        if k == len(T):
            return
        node = pend[k][1]
        self.checked -= len(T) - k - 1
        verdict = self.ctrl.check_motion(self.robot, Motion.moves(T[k], pend[k][2]))
        raise _Fail("refused", Refusal(node.line, node.text, verdict.reason, node.col, self.conditions))

    def motion(self, s):
        self.flush()
        el, target, nodal = self.split_motion(s)
        self.need_attached(el, s)
        self.nodal_values(nodal, s)
        self.checked += 1
        st = self.st
        absolute = self.absolute(el, nodal, s)
        m = self.build(s, el, target, nodal, absolute)
        if isinstance(m, str):
            if st.checking:
                self.undecided.append(Undecided(s.line, f"{s.orig}: {m}"))
            st.pose, st.joints = None, None
            return
        verdict = self.ctrl.execute(self.robot, m)
        if verdict.legal:
            if st.joints is not None:
                self.last_joints = st.joints.copy()
            return
        if verdict.kind == "unknown":
            self.undecided.append(Undecided(s.line, f"{s.orig}: {verdict.reason}"))
            st.pose, st.joints = None, None
            return
        raise _Fail("refused", Refusal(s.line, s.text, verdict.reason, s.col, self.conditions))

    def point(self, nodal, key, s, base, absolute):
        orig, e = nodal[key]
        v = self.ev(e, s)
        if isinstance(v, Unknown):
            return f"{orig} is not known offline ({v.why})"
        if not isinstance(v, Pt):
            raise self.err(Code.PROGRAM_SYNTAX, f"{orig} must be a point, got {_show(v)}", s)
        n = len(v.v)
        if key == "circlecenter":
            if n not in (2, 3, 4, 6):
                raise self.err(Code.BAD_LOCATION, f"{orig} has {n} value(s); a centre has 2 (in the circle's "
                               "plane), 3, 4 or 6", s)
            p = np.array(v.v[:3] if n >= 3 else v.v, dtype=float)
            if absolute is False:
                if base is None:
                    return "a relative CIRCLE from an unknown position"
                p = p + (base[:3] if n >= 3 else 0.0)
            return p
        if n not in self.chk.point_sizes:
            raise self.err(Code.BAD_LOCATION, f"{orig} has {n} values; expected {self.chk.point_sizes_text}", s)
        p = _pose6(v.v)
        if absolute is False:
            if base is None:
                return "a relative CIRCLE from an unknown position"
            p = base + _delta6(v.v)
        return p

    def build(self, s, el: Elem, target, nodal, absolute):
        """A controller Motion, or a str reason it cannot be known offline."""
        st = self.st
        base = st.pose
        if absolute is None:
            return "whether the target is absolute or relative (Abs) is not known"
        name = s.name
        if name == "move" and el.axis is not None:
            if target is None:
                raise self.err(Code.PROGRAM_SYNTAX, f"Move A{el.axis} needs a position", s)
            v = _num(self.ev(target, s), "the axis position", s, self)
            if isinstance(v, Unknown):
                return f"the axis position is not known offline ({v.why})"
            self.solve_joints()
            if not absolute:
                if st.joints is None:
                    return f"a relative move of A{el.axis} from unknown joints"
                v += float(st.joints[el.axis - 1])
            return Motion.single_axis(el.axis, v)
        if name == "move":
            if target is None:
                raise self.err(Code.PROGRAM_SYNTAX, "Move needs a target", s)
            v = self.ev(target, s)
            if isinstance(v, Pt) and v.kind == "vec":
                if len(v.v) != self.chk.n_axes:
                    raise self.err(Code.BAD_JOINTS, f"a joint vector with {len(v.v)} values for a robot "
                                   f"with {self.chk.n_axes} axes", s)
                if not absolute:
                    if st.joints is None:
                        return "a relative joint move from unknown joints"
                    return Motion.move(joints=st.joints + np.asarray(v.v))
                return Motion.move(joints=np.asarray(v.v, dtype=float))
            t = self.pose_of(v, s, absolute, base)
            return t if isinstance(t, str) else Motion.move(target=t)
        if name == "circle":
            if el.axis is not None:
                raise self.err(Code.PROGRAM_SYNTAX, "Circle moves a robot group, not an axis", s)
            if target is not None:
                raise self.err(Code.PROGRAM_SYNTAX, "Circle takes CirclePoint = .. TargetPoint = .. or "
                               "Angle = .. CircleCenter = ..", s)
            has3 = "circlepoint" in nodal and "targetpoint" in nodal
            hasc = "angle" in nodal and "circlecenter" in nodal
            if has3 == hasc:
                raise self.err(Code.PROGRAM_SYNTAX, "Circle needs CirclePoint = <point> TargetPoint = <point>, "
                               "or Angle = <deg> CircleCenter = <point>", s)
            if has3:
                via = self.point(nodal, "circlepoint", s, base, absolute)
                tgt = self.point(nodal, "targetpoint", s, base, absolute)
                for p in (via, tgt):
                    if isinstance(p, str):
                        return p
                return Motion.circle(via, tgt)
            c = self.point(nodal, "circlecenter", s, base, absolute)
            if isinstance(c, str):
                return c
            ang = _num(self.ev(nodal["angle"][1], s), "Angle", s, self)
            if isinstance(ang, Unknown):
                return f"the Angle is not known offline ({ang.why})"
            plane = 0.0
            if "circleplane" in nodal:
                plane = _num(self.ev(nodal["circleplane"][1], s), "CirclePlane", s, self)
                if isinstance(plane, Unknown):
                    return "the CirclePlane is not known offline"
                if plane not in (0.0, 1.0, 2.0):
                    raise self.err(Code.PROGRAM_SYNTAX, "CirclePlane must be 0 (XY), 1 (XZ) or 2 (YZ)", s)
            return Motion.circle_center(c, ang, int(plane))
        # Jog
        if target is None:
            raise self.err(Code.PROGRAM_SYNTAX, "Jog needs a velocity", s)
        vel = _num(self.ev(target, s), "the jog velocity", s, self)
        if isinstance(vel, Unknown):
            vel = 0.0
        return Motion.jog(el.axis, vel)

    def solve_joints(self):
        st = self.st
        kin = self.chk.kin
        if st.joints is None and st.pose is not None and kin is not None and hasattr(kin, "solve_ik"):
            # Joints are solved lazily, only when a single-axis move needs them.
            q = kin.solve_ik(st.pose, self.last_joints)
            if q is not None:
                st.joints = np.asarray(q, dtype=float)

    # -- WSPC functions ------------------------------------------------------------------------------------------
    def robot_of(self, e, node):
        v = self.ev(e, node)
        if isinstance(v, Unknown):
            return None, v
        if isinstance(v, Elem):
            return self.robot, None
        if isinstance(v, float):
            # <element>.ElementID: an id the controller does not have names no robot.
            return (self.robot if v == self.st.element_id else None), None
        raise self.err(Code.PROGRAM_SYNTAX, "the robot argument must be <robot>.ElementID", node)

    def wspc(self, fn: str, args, node) -> int:
        self.flush()
        c = self.ctrl
        robot, unknown = self.robot_of(args[0], node)
        if unknown is not None:
            self.undecide(node, f"{fn}: the robot id is not known offline ({unknown.why})")
            return -1
        if fn == "WSPC_PARSE_XML":
            v = self.ev(args[1], node)
            if isinstance(v, Unknown):
                self.undecide(node, f"{fn}: the file name is not known offline")
                return -1
            if not isinstance(v, str):
                raise self.err(Code.PROGRAM_SYNTAX, f"{fn} needs a file name string", node)
            path = Path(v)
            if not path.is_absolute() and (self.chk.base_dir / path).exists():
                path = self.chk.base_dir / path
            value = c.parse_xml(robot if robot is not None else "?", str(path))
        elif fn in ("WSPC_GET_NUM", "WSPC_ACTIVATE_ALL", "WSPC_DEACTIVATE_ALL", "WSPC_GET_INDEX"):
            f = {"WSPC_GET_NUM": c.get_num, "WSPC_ACTIVATE_ALL": c.activate_all,
                 "WSPC_DEACTIVATE_ALL": c.deactivate_all, "WSPC_GET_INDEX": c.get_index}[fn]
            value = f(robot if robot is not None else "?")
        elif fn in ("WSPC_ACTIVATE", "WSPC_DEACTIVATE"):
            ws = self.ws_number(args[1], node, fn)
            if isinstance(ws, Unknown):
                return -1
            f = c.activate if fn == "WSPC_ACTIVATE" else c.deactivate
            value = f(robot if robot is not None else "?", ws)
        else:
            ws = self.ws_number(args[1], node, fn)
            linked = self.ws_number(args[2], node, fn)
            if isinstance(ws, Unknown) or isinstance(linked, Unknown):
                return -1
            target = args[3]
            if target[0] != "var":
                raise self.err(Code.PROGRAM_SYNTAX, f"{fn}: the fourth argument must be a location variable", node)
            finder = c.find_entry if fn == "WSPC_FIND_ENTRY" else c.find_exit
            value, loc = finder(robot if robot is not None else "?", ws, linked)
            if value == 0:
                self.assign(target, Pt("loc", tuple(float(x) for x in loc)), node)
        value = int(value)
        self.calls.append(CallRecord(node.line, node.text, fn, value))
        return value

    def ws_number(self, e, node, fn):
        v = self.ev(e, node)
        if isinstance(v, Unknown):
            self.undecide(node, f"{fn}: the workspace number is not known offline ({v.why})")
            return v
        if not isinstance(v, float):
            raise self.err(Code.PROGRAM_SYNTAX, f"{fn}: a workspace number must be a number", node)
        # Out of range or not a whole number: the controller's failure value, not an error.
        return int(v) if v == int(v) and abs(v) < 2 ** 31 else -1


def _cmp(op, a, b) -> bool:
    return (a == b if op == "=" else a != b if op == "<>" else a < b if op == "<" else
            a > b if op == ">" else a <= b if op == "<=" else a >= b)


def _idx(i, node, run):
    if isinstance(i, float) and i == int(i):
        return int(i)
    raise run.err(Code.PROGRAM_SYNTAX, f"an array index must be a whole number, got {_show(i)}", node)


def _pose6(v) -> np.ndarray:
    v = tuple(v)
    if len(v) == 6:
        return np.array(v, dtype=float)
    if len(v) == 4:  # SCARA XYZR: the roll about z
        return np.array([v[0], v[1], v[2], v[3], 0.0, 0.0], dtype=float)
    out = np.zeros(6)
    out[:min(len(v), 6)] = v[:6]
    return out


def _delta6(v) -> np.ndarray:
    return _pose6(v)


def _default(typ: tuple, scope: str, orig: str):
    t = typ[-1] if typ else "long"
    if scope == "shared":
        return Unknown(f"the shared variable {orig} may be set by another task before this one assigns it")
    if t in ("string", "utf8"):
        return ""
    if t in ("location", "joint", "point"):
        return Unknown(f"the location {orig} is declared but not assigned")
    if t in ("axis", "group", "semaphore"):
        return Unknown(f"{orig} ({' '.join(typ)}) is set only on the controller")
    return 0.0


def _freeze(v):
    if isinstance(v, dict):
        return tuple(sorted((str(k), _freeze(x)) for k, x in v.items()))
    if isinstance(v, list):
        return tuple(_freeze(x) for x in v)
    return v


def _builtin(name, a, node, run):
    try:
        if name == "abs":
            return abs(_num(a[0], name, node, run))
        if name in ("sin", "cos", "tan"):
            x = math.radians(_num(a[0], name, node, run))  # MC-Basic trigonometry is in degrees
            return getattr(math, name)(x)
        if name in ("atn", "atan"):
            return math.degrees(math.atan(_num(a[0], name, node, run)))
        if name in ("asin", "acos"):
            return math.degrees(getattr(math, name)(_num(a[0], name, node, run)))
        if name == "atan2":
            return math.degrees(math.atan2(_num(a[0], name, node, run), _num(a[1], name, node, run)))
        if name in ("sqrt", "sqr"):
            return math.sqrt(_num(a[0], name, node, run))
        if name == "exp":
            return math.exp(_num(a[0], name, node, run))
        if name in ("log", "ln"):
            return math.log(_num(a[0], name, node, run))
        if name in ("int", "fix"):
            x = _num(a[0], name, node, run)
            return float(math.floor(x) if name == "int" else math.trunc(x))
        if name == "round":
            return float(round(_num(a[0], name, node, run)))
        if name == "sgn":
            x = _num(a[0], name, node, run)
            return float((x > 0) - (x < 0))
        if name in ("min", "max"):
            return (min if name == "min" else max)(_num(a[0], name, node, run), _num(a[1], name, node, run))
        if name == "len":
            return float(len(_text(a[0], node, run)))
        if name in ("left$", "right$"):
            s, n = _text(a[0], node, run), int(_num(a[1], name, node, run))
            n = max(0, n)
            return s[:n] if name == "left$" else (s[-n:] if n else "")
        if name == "mid$":
            s = _text(a[0], node, run)
            i, n = int(_num(a[1], name, node, run)), int(_num(a[2], name, node, run))
            return s[max(i - 1, 0):max(i - 1, 0) + max(n, 0)]
        if name in ("bin$", "hex$"):
            x = int(_num(a[0], name, node, run))
            return format(x, "b" if name == "bin$" else "X")
        if name == "str$":
            return f"{_num(a[0], name, node, run):g}"
        if name == "val":
            t = _text(a[0], node, run).strip()
            return float(t) if mb._NUM_RE.match(t) else 0.0
        if name == "chr$":
            return chr(int(_num(a[0], name, node, run)) % 256)
        if name == "asc":
            t = _text(a[0], node, run)
            return float(ord(t[0])) if t else 0.0
        if name in ("ucase$", "lcase$"):
            t = _text(a[0], node, run)
            return t.upper() if name == "ucase$" else t.lower()
    except (ValueError, OverflowError):
        return Unknown(f"{name} of a value out of its domain (a run-time error)")
    raise run.err(Code.PROGRAM_UNKNOWN_STATEMENT, f"the built-in {name} is not modelled", node)


def _text(v, node, run) -> str:
    if isinstance(v, str):
        return v
    raise run.err(Code.PROGRAM_SYNTAX, f"expected a string, got {_show(v)}", node)


# -- compiled expressions ----------------------------------------------------------------------------
# Each expression tuple is turned once per check into a closure ``f(run, node) -> value`` that
# does what ``_Run.ev_generic`` does for it: numbers and literal points are constants, variables
# read the innermost frame or the globals directly, arithmetic and comparisons on two floats are
# done inline; anything else (strings, points, unknowns, calls, properties...) goes to the same
# methods as before, in the same order. tests/rules/test_checker_equivalence.py compares the
# verdicts with the session-2 replay.
def _compile(e, chk):
    k = e[0]
    if k == "num" or k == "str":
        v = e[1]
        return lambda run, node: v
    slow = _compile_exact(e, chk)
    if k != "var" and _is_float_expr(e, chk):
        return _generate([e], chk, slow)
    if (k == "loc" or k == "vec") and e[1] and all(_is_float_expr(x, chk) for x in e[1]) \
            and not all(x[0] == "num" for x in e[1]):
        return _generate(list(e[1]), chk, slow, point=k)
    return slow


def _compile_exact(e, chk):
    k = e[0]
    if k == "var":
        return _compile_var(e, chk)
    if k == "bin":
        return _compile_bin(e, chk)
    if k == "loc" or k == "vec":
        return _compile_point(e, chk)
    return lambda run, node: run.ev_generic(e, node)


# Expressions of numbers and variables joined by + - * and comparisons (most of a program's
# arithmetic: 480 + j * dx, k < 3) are also generated as one Python function that computes the
# value straight away when every variable holds a float and every intermediate result is finite;
# otherwise (a variable not in scope, a string, a point, an unknown, an overflow) it returns what
# the exact closures above return, by calling them.
def _is_float_expr(e, chk) -> bool:
    k = e[0]
    if k == "num":
        return True
    if k == "var":
        return e[1] not in chk.volatile
    if k == "bin":
        return e[1] in _FLOAT_OPS and _is_float_expr(e[2], chk) and _is_float_expr(e[3], chk)
    return False


_PY_OPS = {"+": "+", "-": "-", "*": "*", "=": "==", "<>": "!=", "<": "<", ">": ">", "<=": "<=",
           ">=": ">="}


def _generate(roots: list, chk, slow, point: str | None = None):
    """One function computing ``roots[0]`` (or, with ``point`` "loc"/"vec", the point of the
    ``roots``) on floats, calling ``slow`` (the exact closure) in every other case."""
    names: list = []
    lines: list = []
    consts: dict = {}

    def emit(x) -> str:
        k = x[0]
        if k == "num":
            c = f"c{len(consts)}"
            consts[c] = x[1]
            return c
        if k == "var":
            if x[1] not in names:
                names.append(x[1])
                i = names.index(x[1])
                lines.append(f"    v{i} = fr.get(n{i}, M)")
                lines.append(f"    if v{i} is M: v{i} = g.get(n{i}, M)")
                lines.append(f"    if v{i}.__class__ is not float: return slow(run, node)")
            return f"v{names.index(x[1])}"
        a, b = emit(x[2]), emit(x[3])
        t = f"t{len(lines)}"
        op = x[1]
        if op in ("+", "-", "*"):
            lines.append(f"    {t} = {a} {op} {b}")
            lines.append(f"    if {t} - {t} != 0.0: return slow(run, node)")
        else:
            lines.append(f"    {t} = 1.0 if {a} {_PY_OPS[op]} {b} else 0.0")
        return t

    outs = [emit(x) for x in roots]
    out = f"Pt({point!r}, ({', '.join(outs)},))" if point else outs[0]
    src = ("def f(run, node):\n    frames = run.frames\n    fr = frames[-1] if frames else E\n"
           "    g = run.globals\n" + "\n".join(lines) + f"\n    return {out}\n")
    env = {"slow": slow, "M": _MISSING, "E": {}, "Pt": Pt, **consts,
           **{f"n{i}": n for i, n in enumerate(names)}}
    exec(compile(src, "<mc-basic expression>", "exec"), env)  # noqa: S102 - our own generated code
    return env["f"]


_MISSING = object()


def _sub(e, chk):
    c = chk.compiled.get(id(e))
    if c is None or c[0] is not e:
        c = chk.compile(e)
    return c[1]


def _compile_var(e, chk):
    name = e[1]
    if name in chk.volatile:
        return lambda run, node: run.read_var(e, node)

    def var(run, node):
        frames = run.frames
        if frames:
            fr = frames[-1]
            if name in fr:
                return fr[name]
        g = run.globals
        if name in g:
            return g[name]
        return run.read_var(e, node)
    return var


def _compile_bin(e, chk):
    op, ca, cb = e[1], _sub(e[2], chk), _sub(e[3], chk)
    fast = _FLOAT_OPS.get(op)
    if fast is None:
        return lambda run, node: run.binop(op, ca(run, node), cb(run, node), node)

    def binop(run, node):
        a = ca(run, node)
        b = cb(run, node)
        if a.__class__ is float and b.__class__ is float:
            r = fast(a, b)
            if r - r == 0.0:  # finite (inf - inf and nan - nan are nan): else the error path
                return r
        return run.binop(op, a, b, node)
    return binop


_FLOAT_OPS = {
    "+": lambda a, b: a + b, "-": lambda a, b: a - b, "*": lambda a, b: a * b,
    "=": lambda a, b: 1.0 if a == b else 0.0, "<>": lambda a, b: 1.0 if a != b else 0.0,
    "<": lambda a, b: 1.0 if a < b else 0.0, ">": lambda a, b: 1.0 if a > b else 0.0,
    "<=": lambda a, b: 1.0 if a <= b else 0.0, ">=": lambda a, b: 1.0 if a >= b else 0.0,
}


def _compile_point(e, chk):
    k, items = e[0], e[1]
    if all(x[0] == "num" for x in items):
        pt = Pt(k, tuple(x[1] for x in items))
        chk.consts[id(e)] = pt  # a literal: the same value every time
        return lambda run, node: pt
    subs = [_sub(x, chk) for x in items]

    def point(run, node):
        vals = []
        for c in subs:
            v = c(run, node)
            if v.__class__ is not float:
                if isinstance(v, Unknown):
                    return Unknown(f"a point value: {v.why}")
                if not isinstance(v, float):
                    raise run.err(Code.BAD_LOCATION, f"a point holds {_show(v)}, not a number", node)
            vals.append(v)
        return Pt(k, tuple(vals))
    return point


# -- the search over paths ------------------------------------------------------------------------------
class _Checker:
    def __init__(self, cell: Cell, prog: mb.ProgramText, kin, start_pose, start_joints,
                 opts: CheckOptions, controller_options: dict):
        self.cell, self.prog, self.kin, self.opts = cell, prog, kin, opts
        self.robot = cell.robot_name
        self.alias: str | None = None
        self.convention = cell.convention
        self.start_pose, self.start_joints = start_pose, start_joints
        self.controller_options = controller_options
        self.statements = 0
        self.seen: set = set()
        self.compiled: dict = {}  # id(expression) -> (expression, closure(run, node))
        self.elements: dict = {}  # a name as written -> the Elem it names (robot, alias, axis)
        self.robot_low = self.robot.lower()
        self.robot_elem = Elem(self.robot)
        self.consts: dict = {}  # id(literal point expression) -> Pt
        self.poses: dict = {}  # id(literal 6-value location) -> its pose (6,)
        self.base_dir = Path(prog.source).parent if prog.source else Path(".")
        self.n_axes = _axis_count(cell, kin, start_joints)
        events, self.motions_total = [], 0
        for s in prog.walk():  # one pass: the motions, the OnEvent / OnError blocks
            if s.kind == "command":
                if s.f["name"] in mb.MOTION_COMMANDS:
                    self.motions_total += 1
            elif s.kind == "onevent" or s.kind == "onerror":
                events.append(s)
        self.volatile = _volatile_names(events)
        self.event_reasons = _event_motions(events)
        # A cell with a robot model: its Cartesian model is x, y, z, yaw, pitch, roll. A bare
        # workspace set may stand for an XYZ table or a SCARA (XYZR) as well.
        self.point_sizes = (6,) if cell.robot is not None else mb.POINT_SIZES
        self.point_sizes_text = ("6 (x, y, z, yaw, pitch, roll) for this robot" if cell.robot is not None
                                 else "3 (XYZ), 4 (XYZR) or 6 (XYZ yaw pitch roll)")

    def compile(self, e):
        """(e, closure) for expression ``e``, kept for this check (the tuple ``e`` is kept
        alive with it, so its id is not reused)."""
        c = (e, _compile(e, self))
        self.compiled[id(e)] = c
        return c

    def new_controller(self) -> Controller:
        ctrl = Controller(**self.controller_options)
        ctrl.add_robot(self.robot, self.cell.workspaces, active="all", kinematics=self.kin,
                       convention=self.cell.convention)
        if self.start_joints is not None:
            ctrl.set_joints(self.robot, self.start_joints)
        if self.start_pose is not None:
            ctrl.set_pose(self.robot, self.start_pose)
        return ctrl

    def run(self):
        """Depth-first over branch decisions. Returns (refused run | None, runs, reasons)."""
        stack = [[]]
        completed = []
        reasons: list = []
        refused = None
        n_paths = 0
        while stack:
            prefix = stack.pop()
            n_paths += 1
            if n_paths > self.opts.max_paths:
                reasons.append(Undecided(0, f"more than {self.opts.max_paths} paths: the exploration "
                                         "stopped (raise CheckOptions.max_paths)"))
                break
            r = _Run(self, prefix)
            outcome = self.one(r)
            reasons.extend(r.undecided)
            if outcome[0] == "refused":
                refused = (r, outcome[1])
                break
            if outcome[0] == "budget":
                reasons.append(outcome[1])
                completed.append(r)
                break
            if outcome[0] != "prune":
                completed.append(r)
            # alternatives of the new decisions, deepest first popped last (DFS)
            base = [d[2] for d in r.decisions]
            for i in range(len(r.decisions) - 1, len(prefix) - 1, -1):
                for alt in reversed(r.decisions[i][3]):
                    stack.append(base[:i] + [alt])
        return refused, completed, reasons, n_paths

    def one(self, r: _Run):
        try:
            try:
                r.block(self.prog.statements)
            except _Exit as x:
                raise r.err(Code.PROGRAM_STRUCTURE, f"Exit {x.what} outside its block", self.prog.statements[0]) \
                    from None
            r.flush()
            return ("end", None)
        except _Fail as f:
            if f.kind == "end":
                try:
                    r.flush()
                except _Fail as g:
                    return (g.kind, g.info)
                return ("end", None)
            return (f.kind, f.info)


def _axis_count(cell: Cell, kin, start_joints) -> int:
    if start_joints is not None:
        return len(start_joints)
    n = getattr(kin, "n_axes", None)  # first: a lazily loaded model answers it without loading
    if isinstance(n, int):
        return n
    nq = getattr(getattr(kin, "robot", None), "nq", None)
    if isinstance(nq, int):
        return nq
    return 6  # a bare workspace set: a six-axis robot is assumed for the names A1..A6


def _volatile_names(events: list) -> dict:
    """Variables written inside OnEvent / OnError blocks (``events``, in source order): their
    value is never known."""
    out = {}
    for s in events:
        if s.kind in ("onevent", "onerror"):
            inner = mb.ProgramText(tuple(s.body) if s.kind == "onevent" else
                                   tuple(x for _, b in s.catches for x in b), {}, 0)
            for n in inner.walk():
                if n.kind == "assign" and n.target[0] == "var":
                    out.setdefault(n.target[1], n.line)
    return out


def _event_motions(events: list) -> list:
    out = []
    for s in events:
        if s.kind in ("onevent", "onerror"):
            body = tuple(s.body) if s.kind == "onevent" else tuple(x for _, b in s.catches for x in b)
            for n in mb.ProgramText(body, {}, 0).walk():
                if n.kind == "command" and n.name in mb.MOTION_COMMANDS:
                    kind = "OnEvent" if s.kind == "onevent" else "OnError"
                    out.append(Undecided(n.line, f"{n.text}: a motion in the {kind} block of line {s.line} "
                                         "runs when the event fires, which only the controller knows; "
                                         "it is not replayed"))
    return out


def _as_program(program) -> mb.ProgramText:
    if isinstance(program, mb.ProgramText):
        return program
    if isinstance(program, Path):
        return mb.read_program(program)
    if isinstance(program, str):
        if "\n" not in program and (os.path.isfile(program)
                                    or program.lower().endswith((".prg", ".bas", ".txt", ".lib"))):
            return mb.read_program(program)
        return mb.parse_program(program)
    raise TypeError(f"program must be text, a path or a ProgramText, not {type(program).__name__}")


def _first_motion_assumption(prog: mb.ProgramText):
    """The first motion, when it is an absolute MOVES/MOVESKD/MOVE to a literal location."""
    for s in prog.walk():
        if s.kind == "assign" and s.target[0] == "prop" and s.target[2] in ("abs", "absolute"):
            return None  # a modal Abs before the first motion: do not guess
        if s.kind == "command" and s.name in mb.MOTION_COMMANDS:
            if s.name not in ("moves", "moveskd", "move") or not s.args:
                return None
            t = s.args[-1]
            if t[0] != "loc" or len(t[1]) != 6 or any(x[0] != "num" for x in t[1]):
                return None
            if any(n.lower() in ("abs", "absolute") and e != ("num", 1.0) for n, e in s.nodal):
                return None
            return s, np.array([x[1] for x in t[1]], dtype=float)
        if s.kind in ("if", "for", "while", "do", "select", "try", "with"):
            continue
    return None


def check_program(cell, program, start_pose=None, start_joints=None, kinematics=None, *,
                  controller_options: dict | None = None,
                  options: CheckOptions | None = None) -> CheckResult:
    """Replay ``program`` (text, path or ``ProgramText``) against ``cell`` (a ``Cell`` or a bare
    ``WorkspaceSet``) and return a :class:`CheckResult` with its verdict.

    start_pose : (6,) mm/deg, optional. start_joints : (n,) deg, optional (needs ``kinematics``).
    kinematics : an object with ``tcp_pose`` and ``tcp_positions`` (see
    ``planner.rules.controller.Kinematics``). options : budgets (:class:`CheckOptions`).
    Raises ``WspcError`` for bad input (4xx); a refused or undecided motion is a result.
    """
    if isinstance(cell, WorkspaceSet):
        cell = Cell(cell)
    prog = _as_program(program)
    opts = options or CheckOptions()
    if start_joints is not None:
        start_joints = parse_joints(start_joints)
        if kinematics is None:
            if cell.robot is None:
                raise WspcError(Code.NO_ROBOT_MODEL, "the cell has no robot model (a bare workspace XML): "
                                "joints cannot be turned into a TCP position")
            raise WspcError(Code.NO_ROBOT_MODEL, "joints need the robot model: pass kinematics= "
                            "(planner.check_program builds it from the cell's robot)")
    if start_pose is not None:
        if isinstance(start_pose, str):
            start_pose = mb.parse_location(start_pose)
        start_pose = np.asarray(start_pose, dtype=float).reshape(-1)
        if start_pose.shape != (6,):
            raise WspcError(Code.BAD_LOCATION, f"the start pose must have 6 values, got {start_pose.size}")
        if not np.all(np.isfinite(start_pose)):
            raise WspcError(Code.LOCATION_NOT_FINITE, "the start pose holds NaN or infinity")
    assumptions: list[str] = []
    chk = _Checker(cell, prog, kinematics, start_pose, start_joints, opts, controller_options or {})
    if start_joints is not None and start_pose is None:
        pose = chk.new_controller().robot(cell.robot_name).pose
        if pose is not None:
            assumptions.append("start: TCP from the start joints " + _fmt_pose(pose))
    if start_pose is None and start_joints is None:
        first = _first_motion_assumption(prog)
        if first is not None:
            chk.start_pose = first[1]
            assumptions.append(f"no start given: the TCP is assumed at the first motion's target "
                               f"{_fmt_pose(first[1])} (line {first[0].line})")
        else:
            assumptions.append("no start given and the first motion is not an absolute move to "
                               "a location: the TCP start is unknown")
    try:
        refused, completed, reasons, n_paths = chk.run()
    except RecursionError:
        raise WspcError(Code.PROGRAM_SYNTAX, "blocks, calls or expressions are nested too deeply to be "
                        "replayed", file=prog.source) from None
    reasons = chk.event_reasons + reasons
    seen_r, uniq = set(), []
    for u in reasons:
        if (u.line, u.reason) not in seen_r:
            seen_r.add((u.line, u.reason))
            uniq.append(u)
    uniq = uniq[:opts.max_reasons]
    main = refused[0] if refused is not None else (completed[0] if completed else None)
    if refused is not None:
        verdict, first = "refused", refused[1]
    else:
        verdict, first = ("undecided" if uniq else "legal"), None
    st = main.st if main is not None else None
    warnings = []
    calls = main.calls if main is not None else []
    for c in calls:
        failed = c.value != 0 if c.function not in ("WSPC_GET_NUM", "WSPC_GET_INDEX") else c.value < 0
        if failed:
            hint = ""
            if c.function in ("WSPC_PARSE_XML", "WSPC_ACTIVATE_ALL", "WSPC_ACTIVATE", "WSPC_DEACTIVATE_ALL",
                              "WSPC_DEACTIVATE") and main.ctrl.robot(cell.robot_name).enabled:
                hint = " (the robot is enabled: rules 4 and 5)"
            warnings.append(f"line {c.line}: {c.function} returned {c.value} (failed){hint}")
    total = chk.motions_total
    return CheckResult(
        verdict=verdict, first_refused=first, motions_checked=main.checked if main else 0,
        motions_total=total, undecided=uniq, calls=list(calls), assumptions=assumptions,
        warnings=warnings, final_pose=None if st is None or st.pose is None else st.pose.copy(),
        robot=cell.robot_name, program_robot=chk.alias, source=prog.source, paths=n_paths,
        statements=chk.statements)


def _fmt_pose(p) -> str:
    # Rounded to the program's 0.001 first, so FK noise (1e-14 deg) does not show.
    return "#{" + ", ".join(f"{v:.6g}" for v in np.round(np.asarray(p, dtype=float), 3) + 0.0) + "}"
