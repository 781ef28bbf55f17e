"""Check an MC-Basic program against a cell: replay it through the controller emulation and
report the first motion the controller would refuse, with its line and reason.

Decisions (README "Checking a program")
---------------------------------------
* **State at the program's start.** The cell's workspace set is loaded and *all* its
  workspaces are active, the robot is disabled (powered off) and not tracking a conveyor. The
  program's own calls are then replayed faithfully: ``WSPC_DEACTIVATE_ALL`` switches checking
  off, ``WSPC_PARSE_XML`` loads a new set (with none active, rule 5), an activation after
  ``<robot>.En = 1`` fails and returns 1 (rule 5), and so on. Every call's return value is
  recorded in ``CheckResult.calls``; a failed call is also listed in ``warnings``.
* **The start pose.** ``start_pose`` (6,) or ``start_joints`` (with a robot model) gives it.
  With neither, and when the program's first motion is an absolute MOVES / MOVESKD / MOVE to a
  location, the TCP is *assumed* to be at that location (the first move is then a zero-length
  move, legal when the point is inside an active workspace); the assumption is reported in
  ``CheckResult.assumptions``. Otherwise the start is unknown, and the first motion that needs
  it is refused with a reason that says so.
* **Robot names.** The cell has one robot. A program may name its robot group by any name: the
  first group name that is not the cell's robot name becomes an alias of it (reported); naming a
  second, different group is E403. Element ids written as numbers alias the same way. Axes are
  ``A1`` ... ``An`` of that robot.
* **Inside a Program block** a robot must be attached to be moved (E409 otherwise); a file with
  no ``Program`` line is a terminal script and needs no Attach.
* ``WSPC_PARSE_XML`` file names are relative to the program file's folder (else the current
  folder).
* Replay stops at the first refused motion (the controller would stop the task there).
* **Speed.** Consecutive straight moves whose start is known are checked in one batched call to
  ``planner.rules.legality.straight_verdicts`` (numpy over moves x boxes); only a refused move is
  re-checked alone to word its reason.
"""
from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np

from planner.rules import legality as leg
from planner.io import mcbasic as mb
from planner.model.cell import Cell
from planner.rules.controller import Controller, Motion, Verdict
from planner.model.errors import Code, WspcError
from planner.model.workspace import WorkspaceSet

__all__ = ["check_program", "CheckResult", "Refusal", "CallRecord",
           "parse_joints"]

_AXIS_RE = re.compile(r"[Aa](\d+)\Z")
_SYSTEM = {"system", "sys", "task", "program"}


class Refusal(NamedTuple):
    line: int
    command: str
    reason: str


@dataclass(frozen=True)
class CallRecord:
    line: int
    text: str
    function: str
    value: int


@dataclass
class CheckResult:
    """The outcome of replaying a program. ``legal``: every motion replayed was legal."""

    legal: bool
    first_refused: Refusal | None
    motions_checked: int
    motions_total: int
    calls: list[CallRecord] = field(default_factory=list)
    assumptions: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    final_pose: np.ndarray | None = None
    robot: str = ""
    program_robot: str | None = None
    source: str | None = None

    def summary(self) -> str:
        if self.legal:
            return (f"legal: {self.motions_checked} motion(s) checked, all allowed by the "
                    f"workspace rules ({len(self.calls)} WSPC call(s) replayed)")
        r = self.first_refused
        return f"line {r.line}: {r.command}: {r.reason}"

    def to_json(self) -> dict:
        return {
            "legal": self.legal,
            "first_refused": None if self.first_refused is None else self.first_refused._asdict(),
            "motions_checked": self.motions_checked,
            "motions_total": self.motions_total,
            "calls": [c.__dict__ for c in self.calls],
            "assumptions": list(self.assumptions),
            "warnings": list(self.warnings),
            "final_pose": None if self.final_pose is None else [float(v) for v in self.final_pose],
            "robot": self.robot,
            "program_robot": self.program_robot,
            "source": self.source,
        }

    def to_json_text(self) -> str:
        return json.dumps(self.to_json(), indent=2)


def parse_joints(text, n: int | None = None) -> np.ndarray:
    """``"a1,...,a6"`` (deg) or a sequence -> float array; E408 on a bad length or value."""
    try:
        if isinstance(text, str):
            parts = [p for p in text.replace("{", "").replace("}", "").split(",")]
            q = np.array([float(p) for p in parts], dtype=float)
        else:
            q = np.asarray(text, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise WspcError(Code.BAD_JOINTS, f"joints {text!r}: expected comma-separated numbers in degrees") from None
    if not np.all(np.isfinite(q)):
        raise WspcError(Code.BAD_JOINTS, f"joints {text!r}: NaN or infinite value")
    if q.size == 0 or (n is not None and q.size != n):
        raise WspcError(Code.BAD_JOINTS, f"joints {text!r}: expected {n or 'some'} values, got {q.size}")
    return q


def _no_kinematics(cell: Cell) -> WspcError:
    if cell.robot is None:
        return WspcError(Code.NO_ROBOT_MODEL, "the cell has no robot model (a bare workspace XML): joints cannot "
                         "be turned into a TCP position")
    return WspcError(Code.NO_ROBOT_MODEL, "joints need the robot model: pass kinematics= (planner.check_program "
                     "builds it from the cell's robot)")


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


class _Replay:
    def __init__(self, cell: Cell, prog: mb.ProgramText, kinematics, ctrl: Controller):
        self.cell, self.prog, self.ctrl = cell, prog, ctrl
        self.robot = cell.robot_name
        self.alias: str | None = None
        self.id_alias: float | None = None
        self.vars: dict[str, tuple] = {}
        self.attached: set[str] = set()
        self.need_attach = prog.has_program_block
        self.abs_default = True
        self.calls: list[CallRecord] = []
        self.warnings: list[str] = []
        self.checked = 0
        self.kin = kinematics
        st = ctrl.robot(cell.robot_name)
        self.last_joints = None if st.joints is None else st.joints.copy()
        self.base_dir = Path(prog.source).parent if prog.source else Path(".")

    # -- names ----------------------------------------------------------------------------------
    def err(self, code: int, msg: str, s: mb.Statement) -> WspcError:
        return WspcError(code, msg, file=self.prog.source, line=s.line)

    def bind(self, name: str, s: mb.Statement) -> str:
        low = name.lower()
        if low == self.robot.lower() or (self.alias is not None and low == self.alias.lower()):
            return self.robot
        if self.alias is None:
            self.alias = name
            return self.robot
        raise self.err(Code.PROGRAM_UNKNOWN_ROBOT, f"the program names a second robot group {name!r} (it already uses "
                       f"{self.alias!r} for the cell's one robot {self.robot!r})", s)

    def bind_id(self, value: float, s: mb.Statement) -> str:
        if self.id_alias is None:
            self.id_alias = value
        elif value != self.id_alias:
            raise self.err(Code.PROGRAM_UNKNOWN_ROBOT, f"element id {value:g} names a second robot (the program already "
                           f"uses {self.id_alias:g} for {self.robot!r})", s)
        return self.robot

    def robot_arg(self, v: tuple, s: mb.Statement) -> str:
        kind, val = v
        if kind == "var":
            got = self.vars.get(val.lower())
            if got is None:
                raise self.err(Code.PROGRAM_SYNTAX, f"variable {val} is not defined (expected a robot ElementID)", s)
            kind, val = got
        if kind == "elementid":
            return self.bind(val, s)
        if kind == "num":
            return self.bind_id(val, s)
        raise self.err(Code.PROGRAM_SYNTAX, "the robot argument must be <robot>.ElementID or a number", s)

    def num_arg(self, v: tuple, s: mb.Statement, what: str) -> float:
        kind, val = v
        if kind == "var":
            got = self.vars.get(val.lower())
            if got is None or got[0] != "num":
                raise self.err(Code.PROGRAM_SYNTAX, f"variable {val} is not a defined number ({what})", s)
            val = got[1]
        elif kind != "num":
            raise self.err(Code.PROGRAM_SYNTAX, f"{what} must be a number", s)
        return float(val)

    def ws_arg(self, v: tuple, s: mb.Statement) -> int:
        n = self.num_arg(v, s, "a workspace number")
        if n != int(n) or not 1 <= n <= mb.MAX_WORKSPACE_NUMBER:
            raise self.err(Code.PROGRAM_BAD_WORKSPACE, f"workspace number {n:g} is out of range 1..{mb.MAX_WORKSPACE_NUMBER}", s)
        return int(n)

    def resolve(self, v: tuple, s: mb.Statement) -> tuple:
        if v[0] == "var":
            got = self.vars.get(v[1].lower())
            if got is None:
                raise self.err(Code.PROGRAM_SYNTAX, f"variable {v[1]} is not defined", s)
            return got
        return v

    def motion_robot(self, s: mb.MotionStmt) -> None:
        m = _AXIS_RE.match(s.element)
        if m:
            if self.need_attach and self.robot.lower() not in self.attached \
                    and s.element.lower() not in self.attached:
                raise self.err(Code.PROGRAM_STRUCTURE, f"axis {s.element} is moved but neither it nor "
                               f"{self.alias or self.robot} is attached", s)
            return
        self.bind(s.element, s)
        if self.need_attach and self.robot.lower() not in self.attached:
            raise self.err(Code.PROGRAM_STRUCTURE, f"{s.element} is moved but not attached (Attach {s.element} first)", s)

    # -- motions ------------------------------------------------------------------------------
    def st(self):
        return self.ctrl.robot(self.robot)

    def pose_target(self, s: mb.MotionStmt, v: tuple, base):
        """An absolute (6,) pose from a target value, or a str reason when it cannot be had."""
        v = self.resolve(v, s)
        absolute = s.absolute(self.abs_default)
        if v[0] == "loc":
            if absolute:
                return v[1]
            if base is None:
                return "a relative move (Abs=0) from an unknown position"
            return base + v[1]
        if v[0] == "vec":
            if self.kin is None:
                return "a target given as joints needs a robot model"
            if not absolute:
                return "a relative joint target is not supported"
            return np.asarray(self.kin.tcp_pose(v[1]), dtype=float)
        raise self.err(Code.PROGRAM_SYNTAX, f"the target of {s.kind} must be a location", s)

    def point(self, s: mb.MotionStmt, key: str, base) -> np.ndarray | str:
        v = self.resolve(s.options[key], s)
        if v[0] not in ("loc", "vec"):
            raise self.err(Code.PROGRAM_SYNTAX, f"{key} must be a point", s)
        p = np.asarray(v[1], dtype=float)
        if v[0] == "vec" and key != "circlecenter":
            if p.size < 3:
                raise self.err(Code.BAD_LOCATION, f"{key}: a robot's circle point needs x, y, z", s)
            p = np.concatenate([p[:3], base[3:] if base is not None else np.zeros(3)])
        if not s.absolute(self.abs_default):
            if base is None:
                return "a relative CIRCLE from an unknown position"
            p = p + (base[: p.size] if p.size <= 6 else base)
        return p

    def build(self, s: mb.MotionStmt) -> Motion | str:
        st = self.st()
        base = st.pose
        if s.kind in ("MOVES", "MOVESKD"):
            t = self.pose_target(s, s.target, base)
            return t if isinstance(t, str) else Motion.moves(t, kd=s.kind == "MOVESKD")
        if s.kind == "MOVE":
            v = self.resolve(s.target, s)
            if v[0] == "vec":
                if not s.absolute(self.abs_default):
                    if st.joints is None:
                        return "a relative joint move from unknown joints"
                    return Motion.move(joints=st.joints + v[1])
                return Motion.move(joints=v[1])
            t = self.pose_target(s, v, base)
            return t if isinstance(t, str) else Motion.move(target=t)
        if s.kind == "MOVE_AXIS":
            val = self.num_arg(s.target, s, "the axis position")
            if not s.absolute(self.abs_default):
                if st.joints is None:
                    return f"a relative move of A{s.axis} from unknown joints"
                if s.axis > len(st.joints):
                    return f"the robot has no axis A{s.axis}"
                val += float(st.joints[s.axis - 1])
            return Motion.single_axis(s.axis, val)
        if s.kind == "CIRCLE":
            if "circlepoint" in s.options:
                via = self.point(s, "circlepoint", base)
                tgt = self.point(s, "targetpoint", base)
                for p in (via, tgt):
                    if isinstance(p, str):
                        return p
                return Motion.circle(via, tgt)
            c = self.point(s, "circlecenter", base)
            if isinstance(c, str):
                return c
            ang = self.num_arg(s.options["angle"], s, "Angle")
            plane = int(self.num_arg(s.options.get("circleplane", ("num", 0.0)), s, "CirclePlane"))
            return Motion.circle_center(c, ang, plane)
        vel = self.num_arg(s.target, s, "the jog velocity")
        return Motion.jog(s.axis, vel)

    def straight_run(self, stmts, i: int):
        """Batch consecutive straight moves from statement i. Returns (next index, refusal)."""
        st = self.st()
        n = len(stmts)
        j = i
        targets = []
        base = st.pose
        while j < n:
            s = stmts[j]
            if not (isinstance(s, mb.MotionStmt) and s.kind in ("MOVES", "MOVESKD")):
                break
            self.motion_robot(s)
            t = self.pose_target(s, s.target, base)
            if isinstance(t, str):
                break  # handled one by one (it will be refused with this reason)
            targets.append(t)
            base = t
            j += 1
        if not targets:
            return None
        T = np.array(targets)
        kind, _ = self.ctrl.check_straight_batch(self.robot, T)
        bad = np.flatnonzero(kind == leg.KIND_REFUSED)
        k = int(bad[0]) if len(bad) else len(T)
        if k > 0:
            st.pose, st.joints = T[k - 1].copy(), None
        self.checked += k
        if k == len(T):
            return j, None
        s = stmts[i + k]
        self.checked += 1
        verdict = self.ctrl.check_motion(self.robot, Motion.moves(T[k], s.kind == "MOVESKD"))
        return i + k + 1, Refusal(s.line, s.text, verdict.reason)

    def motion(self, s: mb.MotionStmt) -> Refusal | None:
        self.motion_robot(s)
        self.checked += 1
        st = self.st()
        if s.kind == "MOVE_AXIS" and st.joints is None and st.pose is not None \
                and self.kin is not None and hasattr(self.kin, "solve_ik"):
            # Joints are solved lazily, only when a single-axis move needs them.
            q = self.kin.solve_ik(st.pose, self.last_joints)
            if q is not None:
                st.joints = np.asarray(q, dtype=float)
        m = self.build(s)
        if isinstance(m, str):
            if not st.checking:
                st.pose, st.joints = None, None  # nothing checked; where it went is not known
                return None
            return Refusal(s.line, s.text, f"cannot check {s.kind}: {m}")
        verdict: Verdict = self.ctrl.execute(self.robot, m)
        if verdict.legal:
            if st.joints is not None:
                self.last_joints = st.joints.copy()
            return None
        return Refusal(s.line, s.text, verdict.reason)

    # -- other statements -----------------------------------------------------------------------
    def call(self, s: mb.WspcCall) -> None:
        fn, a, c = s.function, s.args, self.ctrl
        robot = self.robot_arg(a[0], s)
        if fn == "WSPC_PARSE_XML":
            v = self.resolve(a[1], s)
            if v[0] != "str":
                raise self.err(Code.PROGRAM_SYNTAX, "WSPC_PARSE_XML needs a file name string", s)
            path = Path(v[1])
            if not path.is_absolute() and (self.base_dir / path).exists():
                path = self.base_dir / path
            value = c.parse_xml(robot, str(path))
        elif fn == "WSPC_GET_NUM":
            value = c.get_num(robot)
        elif fn == "WSPC_ACTIVATE_ALL":
            value = c.activate_all(robot)
        elif fn == "WSPC_DEACTIVATE_ALL":
            value = c.deactivate_all(robot)
        elif fn == "WSPC_ACTIVATE":
            value = c.activate(robot, self.ws_arg(a[1], s))
        elif fn == "WSPC_DEACTIVATE":
            value = c.deactivate(robot, self.ws_arg(a[1], s))
        elif fn == "WSPC_GET_INDEX":
            value = c.get_index(robot)
        else:
            finder = c.find_entry if fn == "WSPC_FIND_ENTRY" else c.find_exit
            value, loc = finder(robot, self.ws_arg(a[1], s), self.ws_arg(a[2], s))
            self.vars[a[3][1].lower()] = ("loc", loc)
        value = int(value)
        self.calls.append(CallRecord(s.line, s.text, fn, value))
        failed = value != 0 if fn not in ("WSPC_GET_NUM", "WSPC_GET_INDEX") else value < 0
        if failed:
            st = self.st()
            hint = " (the robot is enabled: rules 4 and 5)" if st.enabled and fn in (
                "WSPC_PARSE_XML", "WSPC_ACTIVATE_ALL", "WSPC_ACTIVATE", "WSPC_DEACTIVATE_ALL",
                "WSPC_DEACTIVATE") else ""
            self.warnings.append(f"line {s.line}: {fn} returned {value} (failed){hint}")
        if s.result is not None:
            self.vars[s.result.lower()] = ("num", float(value))

    def prop(self, s: mb.PropertySet) -> None:
        head = s.element.lower()
        if head in _SYSTEM or _AXIS_RE.match(s.element) or head in self.vars:
            return
        self.bind(s.element, s)
        p = s.prop.lower()
        if p in ("en", "enable"):
            self.ctrl.set_enabled(self.robot, bool(self.num_arg(s.value, s, s.prop)))
        elif p in ("abs", "absolute"):
            v = self.num_arg(s.value, s, s.prop)
            if v not in (0.0, 1.0):
                raise self.err(Code.PROGRAM_SYNTAX, f"{s.prop} must be 0 or 1", s)
            self.abs_default = bool(v)

    def run(self) -> Refusal | None:
        stmts = self.prog.statements
        i, n = 0, len(stmts)
        while i < n:
            s = stmts[i]
            if isinstance(s, mb.MotionStmt):
                if s.kind in ("MOVES", "MOVESKD") and self.st().pose is not None:
                    got = self.straight_run(stmts, i)
                    if got is not None:
                        i, refusal = got
                        if refusal is not None:
                            return refusal
                        continue
                refusal = self.motion(s)
                if refusal is not None:
                    return refusal
            elif isinstance(s, mb.WspcCall):
                self.call(s)
            elif isinstance(s, mb.Assign):
                if s.value is not None:
                    v = self.resolve(s.value, s) if s.value[0] == "var" else s.value
                    self.vars[s.name.lower()] = v
            elif isinstance(s, mb.PropertySet):
                self.prop(s)
            elif isinstance(s, mb.Attach):
                if not _AXIS_RE.match(s.element):
                    self.bind(s.element, s)
                    self.attached.add(self.robot.lower())
                else:
                    self.attached.add(s.element.lower())
            elif isinstance(s, mb.Detach):
                if s.element is None:
                    self.attached.clear()
                elif _AXIS_RE.match(s.element):
                    self.attached.discard(s.element.lower())
                else:
                    self.bind(s.element, s)
                    self.attached.discard(self.robot.lower())
            i += 1
        return None


def _first_motion_assumption(prog: mb.ProgramText):
    for s in prog.statements:
        if isinstance(s, mb.MotionStmt):
            if s.kind in ("MOVES", "MOVESKD", "MOVE") and s.target is not None \
                    and s.target[0] == "loc" and s.absolute(True):
                return s
            return None
        if isinstance(s, mb.PropertySet) and s.prop.lower() in ("abs", "absolute"):
            return None  # a modal Abs before the first motion: do not guess
    return None


def check_program(cell, program, start_pose=None, start_joints=None, kinematics=None, *,
                  controller_options: dict | None = None) -> CheckResult:
    """Replay ``program`` (text, path or ``ProgramText``) against ``cell`` (a ``Cell`` or a bare
    ``WorkspaceSet``) and return a :class:`CheckResult`.

    start_pose : (6,) mm/deg, optional. start_joints : (n,) deg, optional (needs ``kinematics``
    or a cell with a robot model). kinematics : an object with ``tcp_pose`` and
    ``tcp_positions`` (see ``planner.rules.controller.Kinematics``); None builds one from the cell only
    when ``start_joints`` is given. Raises ``WspcError`` for bad input (4xx); an illegal
    motion is a result, not an error.
    """
    if isinstance(cell, WorkspaceSet):
        cell = Cell(cell)
    prog = _as_program(program)
    if start_joints is not None:
        start_joints = parse_joints(start_joints)
        if kinematics is None:
            raise _no_kinematics(cell)
    if start_pose is not None:
        if isinstance(start_pose, str):
            start_pose = mb.parse_location(start_pose)
        start_pose = np.asarray(start_pose, dtype=float).reshape(-1)
        if start_pose.shape != (6,):
            raise WspcError(Code.BAD_LOCATION, f"the start pose must have 6 values, got {start_pose.size}")
        if not np.all(np.isfinite(start_pose)):
            raise WspcError(Code.LOCATION_NOT_FINITE, "the start pose holds NaN or infinity")
    ctrl = Controller(**(controller_options or {}))
    ctrl.add_robot(cell.robot_name, cell.workspaces, active="all", kinematics=kinematics,
                   convention=cell.convention)
    assumptions: list[str] = []
    if start_joints is not None:
        ctrl.set_joints(cell.robot_name, start_joints)
        if start_pose is None:
            assumptions.append("start: TCP from the start joints " +
                               _fmt_pose(ctrl.robot(cell.robot_name).pose))
    if start_pose is not None:
        ctrl.set_pose(cell.robot_name, start_pose)
    if start_pose is None and start_joints is None:
        first = _first_motion_assumption(prog)
        if first is not None:
            ctrl.set_pose(cell.robot_name, first.target[1])
            assumptions.append(f"no start given: the TCP is assumed at the first motion's target "
                               f"{_fmt_pose(first.target[1])} (line {first.line})")
        else:
            assumptions.append("no start given and the first motion is not an absolute move to "
                               "a location: the TCP start is unknown")
    replay = _Replay(cell, prog, kinematics, ctrl)
    refusal = replay.run()
    total = sum(1 for s in prog.statements if isinstance(s, mb.MotionStmt))
    st = ctrl.robot(cell.robot_name)
    return CheckResult(
        legal=refusal is None, first_refused=refusal, motions_checked=replay.checked,
        motions_total=total, calls=replay.calls, assumptions=assumptions,
        warnings=replay.warnings, final_pose=None if st.pose is None else st.pose.copy(),
        robot=cell.robot_name, program_robot=replay.alias, source=prog.source)


def _fmt_pose(p) -> str:
    # Rounded to the program's 0.001 first, so FK noise (1e-14 deg) does not show.
    return "#{" + ", ".join(f"{v:.6g}" for v in np.round(np.asarray(p, dtype=float), 3) + 0.0) + "}"
