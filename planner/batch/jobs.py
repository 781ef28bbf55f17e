"""What a batch job *does*, per kind: checking a decoded job object (``parse_job``) and running
it in a worker (``run_job``), with the worker's cache of cells and robot contexts.

``planner.batch.engine`` is the scheduling and result-file machinery around these: it reads
the jobs file, hands ``Job`` objects to workers, adds ``id``/``line``/``kind``/timing to the
dict ``run_job`` returns and appends it to the results file.
"""
from __future__ import annotations

import json
import math
import os
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from planner.model.errors import Code, WspcError

__all__ = ["Job", "BadLine", "JOB_KINDS", "JOB_KEYS", "parse_job", "run_job",
           "cache_stats", "clear_cache"]


JOB_KINDS = ("validate", "check", "route")
#: Keys a job of each kind may have besides ``id``, ``kind`` and ``cell``.
JOB_KEYS: dict[str, frozenset] = {
    "validate": frozenset({"max_workspaces"}),
    "check": frozenset({"program", "start", "joints"}),
    "route": frozenset({"start", "from_ws", "goal", "to_ws", "k", "orientation", "active",
                        "velocity", "joints", "tcp_only", "margin", "program"}),
}


# ---------------------------------------------------------------------------------------------
# Jobs: reading and checking the jobs file (in the driver)
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Job:
    """One checked job: ``args`` holds the job's keys with paths made absolute."""

    id: str | int
    line: int
    kind: str
    cell: str
    args: dict = field(default_factory=dict, hash=False, compare=False)
    cell_text: str = ""  # the cell as the job names it (for the program's header)


@dataclass(frozen=True)
class BadLine:
    """A jobs-file line that is not a job at all (its result has ``"id": null``), or a job whose
    keys are wrong (``id`` known)."""

    line: int
    error: WspcError
    id: str | int | None = None
    kind: str | None = None


def _bad(msg: str, line: int) -> WspcError:
    return WspcError(Code.BATCH_BAD_JOB, msg, line=line)


def _typed(v, types) -> bool:
    """isinstance, except that a JSON true/false is not a number."""
    types = types if isinstance(types, tuple) else (types,)
    if isinstance(v, bool):
        return bool in types
    return isinstance(v, types)


def parse_job(obj, line: int, base: Path) -> Job:
    """Check one decoded job object; paths become absolute (relative to ``base``).
    Raises ``WspcError`` 701 naming the problem."""
    if not isinstance(obj, dict):
        raise _bad(f"a job must be a JSON object, got {type(obj).__name__}", line)
    jid = obj.get("id")
    if isinstance(jid, bool) or not isinstance(jid, (str, int)) or jid == "":
        raise _bad("a job needs an \"id\": a non-empty string or an integer", line)
    kind = obj.get("kind")
    if kind not in JOB_KINDS:
        raise _bad(f"job {jid!r}: unknown kind {kind!r} (expected one of {', '.join(JOB_KINDS)})", line)
    allowed = JOB_KEYS[kind] | {"id", "kind", "cell"}
    unknown = sorted(set(obj) - allowed)
    if unknown:
        raise _bad(f"job {jid!r}: unknown key(s) {', '.join(map(repr, unknown))} for a {kind} job "
                   f"(allowed: {', '.join(sorted(JOB_KEYS[kind]))})", line)
    if not isinstance(obj.get("cell"), str) or not obj["cell"]:
        raise _bad(f"job {jid!r}: \"cell\" must be a path (string)", line)
    args = {k: v for k, v in obj.items() if k not in ("id", "kind", "cell")}
    for key, types, what in (("max_workspaces", int, "an integer"), ("start", str, "a location string"),
                             ("goal", str, "a location string"), ("from_ws", int, "an integer"),
                             ("to_ws", int, "an integer"), ("k", int, "an integer"),
                             ("orientation", str, '"keep" or "interpolate"'),
                             ("velocity", (int, float), "a number"), ("margin", (int, float), "a number"),
                             ("tcp_only", bool, "true or false"),
                             ("joints", (str, list), "a list of degrees or \"a1,...,a6\""),
                             ("active", (str, list), "a list of workspace numbers")):
        if key in args and not _typed(args[key], types):
            raise _bad(f"job {jid!r}: {key!r} must be {what}, got {json.dumps(args[key])}", line)
    if kind == "check":
        if not isinstance(args.get("program"), str) or not args["program"]:
            raise _bad(f"job {jid!r}: a check job needs \"program\": a path", line)
        if "start" in args and "joints" in args:
            raise _bad(f"job {jid!r}: give \"start\" or \"joints\", not both", line)
        args["program"] = str(base / args["program"])
    if kind == "route":
        if "program" in args and not isinstance(args["program"], bool):
            raise _bad(f"job {jid!r}: \"program\" must be true or false (include the program text)", line)
        for a, b in (("start", "from_ws"), ("goal", "to_ws")):
            if a in args and b in args:
                raise _bad(f"job {jid!r}: give {a!r} or {b!r}, not both", line)
        if "goal" not in args and "to_ws" not in args:
            raise _bad(f"job {jid!r}: a route job needs \"goal\" or \"to_ws\"", line)
    return Job(jid, line, kind, str(base / obj["cell"]), args, obj["cell"])


# ---------------------------------------------------------------------------------------------
# Running one job (in a worker): the per-process cache of cells and robot contexts
# ---------------------------------------------------------------------------------------------

class _Entry:
    """A loaded cell and what is built from it, lazily."""

    def __init__(self, stamps, cell, errors):
        self.stamps = stamps
        self.cell = cell
        self.errors = errors
        self._kin = None
        self._ctx: dict = {}

    def kinematics(self):
        if self._kin is None:
            from planner.robot.context import kinematics_for_cell

            self._kin = kinematics_for_cell(self.cell)
            _STATS["robots"] += 1
        return self._kin

    def context(self, margin: float | None):
        if margin not in self._ctx:
            from dataclasses import replace

            from planner.robot.context import VerifyOptions, make_context

            vopts = VerifyOptions()
            if margin is not None:
                c = vopts.collision
                vopts = replace(vopts, collision=replace(c, margin_mm=margin,
                                                         tolerance_mm=min(c.tolerance_mm, margin / 2)))
            self._ctx[margin] = make_context(self.cell, vopts)
            _STATS["robots"] += 1
        return self._ctx[margin]


_CACHE: "OrderedDict[str, _Entry]" = OrderedDict()
_CACHE_SIZE = 32
_STATS = {"hits": 0, "loads": 0, "robots": 0}


def cache_stats() -> dict:
    """This process's cache counters: ``hits``, ``loads`` (cells read), ``robots`` (robot
    models and contexts built)."""
    return dict(_STATS)


def clear_cache() -> None:
    _CACHE.clear()
    for k in _STATS:
        _STATS[k] = 0


def _stamp(path: str):
    """The cache key of one file: the SHA-256 of its content (through the input boundary, so a
    FIFO cannot hang the worker). (mtime, size) once served a replaced cell of the same size
    written within the same clock tick; hashing a cell, its XML and URDF costs well under a ms."""
    import hashlib

    from planner.io.textfile import MAX_BYTES, read_limited_bytes

    try:
        return hashlib.sha256(read_limited_bytes(path, MAX_BYTES["workspace file"], "file")).hexdigest()
    except WspcError:
        return None


def _entry(path: str) -> _Entry:
    from planner.rules.validation import read_cell

    path = os.path.abspath(path)
    e = _CACHE.get(path)
    if e is not None and all(_stamp(p) == s for p, s in e.stamps):
        _CACHE.move_to_end(path)
        _STATS["hits"] += 1
        return e
    before = _stamp(path)
    cell, errors = read_cell(path)  # WspcError: not a cell at all (not cached)
    deps = {path: before}
    for extra in (cell.workspaces.source, cell.robot.urdf if cell.robot is not None else None):
        if extra:
            p = os.path.abspath(extra)
            deps.setdefault(p, _stamp(p))
    e = _Entry(tuple(deps.items()), cell, errors)
    _CACHE[path] = e
    _STATS["loads"] += 1
    while len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return e


def _loaded(path: str) -> _Entry:
    e = _entry(path)
    if e.errors:
        raise e.errors[0]
    return e


def _r3(x):
    return None if x is None or not math.isfinite(x) else round(float(x), 3)


def _do_validate(job: Job) -> dict:
    from planner.rules.validation import read_cell
    from planner.model.workspace import MAX_WORKSPACES

    limit = job.args.get("max_workspaces", MAX_WORKSPACES)
    if limit == MAX_WORKSPACES:
        e = _entry(job.cell)
        cell, errors = e.cell, e.errors
    else:
        cell, errors = read_cell(job.cell, max_workspaces=limit)
    if errors:
        return {"status": "error", "error": errors[0].to_json(),
                "errors": [x.to_json() for x in errors]}
    ws = cell.workspaces
    return {"status": "ok", "robot": cell.robot_name, "robot_model": cell.robot is not None,
            "workspaces": len(ws), "links": len(ws.links),
            "intersecting": len(ws.intersecting_pairs), "obstacles": len(cell.obstacles)}


def _do_check(job: Job) -> dict:
    from planner.rules.checker import check_program, parse_joints
    from planner.io.mcbasic import parse_location, read_program

    e = _loaded(job.cell)
    a = job.args
    start = parse_location(a["start"]) if "start" in a else None
    joints = kin = None
    if "joints" in a:
        joints = parse_joints(a["joints"])
        kin = e.kinematics()
    result = check_program(e.cell, read_program(a["program"]), start_pose=start,
                           start_joints=joints, kinematics=kin)
    r = result.first_refused
    return {"status": "ok" if result.legal else "illegal", "legal": result.legal,
            "motions_checked": result.motions_checked, "motions_total": result.motions_total,
            "first_refused": None if r is None else {"line": r.line, "command": r.command,
                                                      "reason": r.reason}}


def _location(text: str, what: str):
    import numpy as np

    from planner.io.mcbasic import parse_location

    try:
        return np.asarray(parse_location(text), dtype=float)
    except WspcError as err:
        raise WspcError(err.code, f"{what}: {err.message}") from None


def _centre(wset, n: int, what: str):
    import numpy as np

    if n not in wset:
        raise WspcError(Code.UNKNOWN_WORKSPACE, f"{what} {n}: no such workspace (the set has {list(wset.numbers)})")
    return np.asarray(wset.centre(n), dtype=float)


def _poses(a: dict, wset, start_text: str | None):
    """Start and goal (6,) as ``wspc route`` makes them from --start/--from-ws/--goal/--to-ws."""
    import numpy as np

    from planner.model.conventions import DEFAULT_ORIENTATION

    if start_text is None and "from_ws" not in a:
        raise WspcError(Code.BAD_ROUTE_OPTION, "give the start: \"start\", \"from_ws\" or \"joints\"")
    if start_text is not None:
        start = _location(start_text, "start")
    else:
        start = np.r_[_centre(wset, a["from_ws"], "from_ws"), DEFAULT_ORIENTATION]
    if "goal" in a:
        goal = _location(a["goal"], "goal")
    else:
        goal = np.r_[_centre(wset, a["to_ws"], "to_ws"), start[3:]]
    return start, goal


def _active(v):
    if v is None:
        return None
    try:
        if isinstance(v, str):
            from planner.model.numbers import parse_int  # ASCII digits only: "１" is refused
            return tuple(parse_int(x, "active") for x in v.split(",") if x.strip())
        if any(isinstance(x, bool) or not isinstance(x, int) for x in v):
            raise ValueError
        return tuple(v)
    except (ValueError, WspcError):
        raise WspcError(Code.BAD_ROUTE_OPTION, f"active: expected workspace numbers like [1, 2, 3], got {v!r}") from None


def _do_route(job: Job) -> dict:
    import numpy as np

    from planner.routing.router import NoRoute, RouteOptions, plan_route

    e = _loaded(job.cell)
    cell, a = e.cell, job.args
    velocity, margin = a.get("velocity"), a.get("margin")
    if velocity is not None and not (math.isfinite(velocity) and velocity > 0):
        raise WspcError(Code.BAD_ROUTE_OPTION, f"velocity must be a positive number, got {velocity}")
    if margin is not None and not (math.isfinite(margin) and margin >= 0):
        raise WspcError(Code.BAD_ROUTE_OPTION, f"margin must be a number of mm >= 0, got {margin}")
    options = RouteOptions(k=a.get("k", 3), orientation=a.get("orientation", "interpolate"),
                           active=_active(a.get("active")))
    robot_checks = cell.robot is not None and not a.get("tcp_only", False)
    if not robot_checks and ("joints" in a or margin is not None):
        raise WspcError(Code.NO_ROBOT_MODEL, "joints and margin need the robot checks: a cell with a robot, "
                             "without tcp_only")
    verified = None
    try:
        if robot_checks:
            from planner.rules.checker import parse_joints
            from planner.robot.kinematics import tcp_pose
            from planner.robot.verified_route import plan_verified_route

            ctx = e.context(margin)
            q0, start_text = None, a.get("start")
            if "joints" in a:
                q0 = parse_joints(a["joints"], ctx.robot.nq)
                if start_text is None and "from_ws" not in a:
                    start_text = "#{" + ", ".join(f"{v:.6f}" for v in tcp_pose(ctx.robot, q0)) + "}"
            start, goal = _poses(a, cell.workspaces, start_text)
            if q0 is not None:
                at = tcp_pose(ctx.robot, q0)
                off = float(np.linalg.norm(at[:3] - start[:3]))
                if off > 0.5:
                    raise WspcError(Code.BAD_ROUTE_OPTION, f"joints put the TCP at {np.round(at[:3], 3).tolist()}, "
                                         f"{off:.1f} mm from the start")
            verified = plan_verified_route(cell, start, goal, options, ctx=ctx, q_start=q0)
            route = verified.route
        else:
            start, goal = _poses(a, cell.workspaces, a.get("start"))
            route = plan_route(cell, start, goal, options)
    except NoRoute as nr:
        return {"status": "no_route", "reason": nr.reason}
    out = {"status": "ok", "robot": route.robot_name, "workspaces": list(route.workspaces),
           "length_mm": round(route.length_mm, 3), "moves": len(route.moves),
           "transfers": sum(1 for m in route.moves if m.kind == "transfer"),
           "clearance_mm": None if verified is None else _r3(verified.min_clearance_mm),
           "detoured": 0 if verified is None else len(verified.detoured)}
    if a.get("program"):
        from planner.routing.program import emit_program

        out["program"] = emit_program(route, robot_name=cell.robot_name, cell_name=job.cell_text,
                                      velocity_cruise=velocity)
    return out


_HANDLERS: dict[str, Callable[[Job], dict]] = {
    "validate": _do_validate, "check": _do_check, "route": _do_route}


def run_job(job: Job) -> dict:
    """The kind's answer for one job: a dict with ``status`` and the kind's figures (without
    ``id``/``line``/``kind``/timing). Raises ``WspcError`` for bad input."""
    return _HANDLERS[job.kind](job)
