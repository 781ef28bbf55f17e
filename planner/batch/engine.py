"""Batch jobs: many ``validate`` / ``check`` / ``route`` queries from a JSON-lines file, run on
a local process pool or a Ray cluster, with results appended to a JSON-lines file.

A **job** is one JSON object per line::

    {"id": "r1", "kind": "route", "cell": "configs/ur5_cell.toml", "from_ws": 1, "to_ws": 3}

``id`` (a string or an integer, unique in the file), ``kind`` and ``cell`` are required; the
other keys are the single commands' options (``JOB_KEYS`` lists them). Paths are relative to
the jobs file's folder. A **result** is one JSON object per line: ``id``, ``line`` (of the job
in the jobs file), ``kind``, ``status`` — ``"ok"``, ``"illegal"`` (check), ``"no_route"``
(route), ``"error"`` (bad input: ``error`` holds ``code``, ``name``, ``message``, ``file``,
``line``) or ``"failed"`` (the worker died, code 702, or a bug, code null) — then the kind's
figures, and ``elapsed_s`` / ``worker`` (``TIMING_FIELDS``: where and how long; everything
else is a function of the job alone, whatever the engine).

Decisions (README "Batch jobs")
-------------------------------
* **Nothing lost.** Each result is appended and flushed as one line as soon as it arrives
  (completion order, not job order) and the file is fsynced at the end. A rerun with the same
  output skips the jobs that already have a result; a torn last line (no newline, or not JSON)
  is cut away first and its job redone. Lines that are not jobs (bad JSON, no id, a duplicate
  id) get a result with ``"id": null`` and their ``line``, keyed by that line on reruns.
* **Bad input never stops the batch**: a bad job line is a 701 result, a missing cell file a
  100 result, and so on. Only what stops every job is an error of the batch itself: an
  unreadable jobs file (100), an engine that cannot start (703, before any work).
* **Workers** are separate processes (``spawn``: Pinocchio, FCL and OMPL do not survive a
  ``fork`` of a process that has loaded them). Each caches its cells, keyed by the absolute
  path and the (mtime, size) of the cell file, its workspace XML and URDF, together with the
  robot model and collision scene built from them (``verify.make_context``): a thousand routes
  on one cell load its URDF once per worker.
* **A job that kills its worker** is retried ``retries`` times (default 1) on a fresh worker,
  then reported ``failed`` (702); the batch goes on. The local engine streams results job by
  job, so it knows which job was running; the Ray engine sends small chunks and, when an actor
  dies (after Ray's own ``max_task_retries``), re-runs the jobs of its calls one by one, each
  alone on an idle actor: a job that dies alone is ``failed``, the bystanders finish.
"""
from __future__ import annotations

import json
import math
import os
import socket
import sys
import time
from collections import OrderedDict, deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from planner.io.textfile import split_lines
from planner.model.errors import CODES, Code, WspcError

__all__ = ["Job", "BadLine", "BatchSummary", "JOB_KINDS", "JOB_KEYS", "TIMING_FIELDS",
           "read_jobs", "parse_job", "execute", "read_done", "run_batch", "result_key",
           "cache_stats", "clear_cache"]

JOB_KINDS = ("validate", "check", "route")
#: Keys a job of each kind may have besides ``id``, ``kind`` and ``cell``.
JOB_KEYS: dict[str, frozenset] = {
    "validate": frozenset({"max_workspaces"}),
    "check": frozenset({"program", "start", "joints"}),
    "route": frozenset({"start", "from_ws", "goal", "to_ws", "k", "orientation", "active",
                        "velocity", "joints", "tcp_only", "margin", "program"}),
}
#: Result fields that depend on where and when a job ran, not on the job.
TIMING_FIELDS = ("elapsed_s", "worker")
STATUSES = ("ok", "illegal", "no_route", "error", "failed")
#: Environment variable for the tests: a job whose id equals its value kills its worker.
CRASH_ENV = "WSPC_BATCH_TEST_CRASH"
DEFAULT_RETRIES = 1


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


def read_jobs(path) -> tuple[list[Job], list[BadLine]]:
    """The jobs of a JSON-lines file, and its lines that are not valid jobs (701), in order.
    Blank lines and lines starting with ``//`` are skipped. A later line with an id already
    seen is a ``BadLine`` (701 "duplicate id"). Raises ``WspcError`` 100 / 102 for the file."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise WspcError(Code.FILE_UNREADABLE, f"cannot read the jobs file: {exc.strerror or exc}", file=str(path)) from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise WspcError(Code.NOT_TEXT, f"the jobs file is not UTF-8 text ({exc.reason} at byte {exc.start})",
                        file=str(path)) from None
    base = path.resolve().parent
    jobs: list[Job] = []
    bad: list[BadLine] = []
    first: dict = {}
    for n, raw in enumerate(split_lines(text), 1):
        s = raw.strip()
        if not s or s.startswith("//"):
            continue
        try:
            obj = json.loads(s)
        except (ValueError, RecursionError) as exc:
            bad.append(BadLine(n, WspcError(Code.BATCH_BAD_JOB, f"not a JSON object: {str(exc)[:120]}",
                                            str(path), n)))
            continue
        d = obj if isinstance(obj, dict) else {}
        jid = d.get("id")
        kind = d.get("kind") if isinstance(d.get("kind"), str) else None
        key = (type(jid).__name__, jid) if isinstance(jid, (str, int)) and not isinstance(jid, bool) else None
        if key is not None and key in first:
            bad.append(BadLine(n, WspcError(Code.BATCH_BAD_JOB, f"duplicate id {jid!r} (first on line {first[key]})",
                                            str(path), n), None, kind))
            continue
        try:
            job = parse_job(obj, n, base)
        except WspcError as err:
            if key is not None:
                first[key] = n
            bad.append(BadLine(n, err.with_source(file=str(path)), jid if key else None, kind))
            continue
        first[key] = n
        jobs.append(job)
    return jobs, bad


def result_key(result: dict):
    """What identifies a result across reruns: its job id, or its line for a line that is not
    a job (``"id": null``)."""
    jid = result.get("id")
    if jid is None:
        return ("line", result.get("line"))
    return ("id", type(jid).__name__, jid)


def _job_key(job) -> tuple:
    if isinstance(job, BadLine) and job.id is None:
        return ("line", job.line)
    return ("id", type(job.id).__name__, job.id)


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
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (st.st_mtime_ns, st.st_size)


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
            return tuple(int(x) for x in v.split(",") if x.strip())
        if any(isinstance(x, bool) or not isinstance(x, int) for x in v):
            raise ValueError
        return tuple(v)
    except ValueError:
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
_WORKER = f"{socket.gethostname()}:{os.getpid()}"


def execute(job: Job) -> dict:
    """Run one job in this process and return its result (never raises: bad input is an
    ``error`` result, a bug a ``failed`` one)."""
    global _WORKER
    if os.environ.get(CRASH_ENV) and str(job.id) == os.environ[CRASH_ENV]:
        os._exit(86)  # tests only: a job that kills its worker
    _WORKER = f"{socket.gethostname()}:{os.getpid()}"
    t0 = time.perf_counter()
    head = {"id": job.id, "line": job.line, "kind": job.kind}
    try:
        body = _HANDLERS[job.kind](job)
    except WspcError as err:
        body = {"status": "error", "error": err.to_json()}
    except Exception as exc:  # a bug: reported, and the batch goes on
        body = {"status": "failed", "error": {
            "code": None, "name": "internal-error", "file": None, "line": None,
            "message": f"internal error: {type(exc).__name__}: {exc} (please report it)"}}
    out = {**head, **body, "elapsed_s": round(time.perf_counter() - t0, 6), "worker": _WORKER}
    try:
        json.dumps(out, allow_nan=False)
    except (TypeError, ValueError) as exc:  # a bug: a figure that JSON cannot hold
        out = {**head, "status": "failed", "error": {
            "code": None, "name": "internal-error", "file": None, "line": None,
            "message": f"internal error: the result is not JSON ({exc}) (please report it)"},
            "elapsed_s": out["elapsed_s"], "worker": _WORKER}
    return out


def _bad_result(b: BadLine) -> dict:
    return {"id": b.id, "line": b.line, "kind": b.kind, "status": "error",
            "error": b.error.to_json(), "elapsed_s": 0.0, "worker": None}


def _failed_result(job: Job, message: str) -> dict:
    return {"id": job.id, "line": job.line, "kind": job.kind, "status": "failed",
            "error": {"code": 702, "name": CODES[702][0], "message": message,
                      "file": None, "line": None},
            "elapsed_s": 0.0, "worker": None}


# ---------------------------------------------------------------------------------------------
# The results file
# ---------------------------------------------------------------------------------------------

def read_done(path) -> tuple[set, int, list[str]]:
    """Keys of the results already in ``path`` (``result_key``), the byte length of its sound
    part (a torn last line — no newline, or not a JSON object — is not), and warnings."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return set(), 0, []
    except OSError as exc:
        raise WspcError(Code.FILE_UNREADABLE, f"cannot read the results file: {exc.strerror or exc}",
                        file=str(path)) from None
    done: set = set()
    warnings: list[str] = []
    good = 0
    pos = 0
    lines = data.split(b"\n")
    for i, raw in enumerate(lines):
        last = i == len(lines) - 1
        if last:  # text after the final newline: a torn line (or nothing)
            break
        end = pos + len(raw) + 1
        try:
            obj = json.loads(raw.decode("utf-8"))
            if not isinstance(obj, dict) or "status" not in obj:
                raise ValueError("not a result")
        except ValueError:
            if raw.strip() and i < len(lines) - 2:
                warnings.append(f"results line {i + 1} is not a result: ignored (its job is redone)")
            elif raw.strip():  # the last complete line is broken: cut it away like a torn one
                break
            pos = end
            good = end
            continue
        done.add(result_key(obj))
        pos = good = end
    return done, good, warnings


class _Writer:
    """Appends one result per line to the results file, flushed at once."""

    def __init__(self, path: Path, keep: int):
        self.path = path
        try:
            self.fh = open(path, "ab")
            if self.fh.tell() > keep:
                self.fh.truncate(keep)  # the torn tail of an interrupted run
                self.fh.seek(keep)
        except OSError as exc:
            raise WspcError(Code.FILE_UNREADABLE, f"cannot write the results file: {exc.strerror or exc}",
                            file=str(path)) from None

    def write(self, result: dict) -> None:
        try:
            self.fh.write((json.dumps(result, allow_nan=False) + "\n").encode("utf-8"))
            self.fh.flush()
        except OSError as exc:  # disk full, ...: the batch stops, what is written stays
            raise WspcError(Code.FILE_UNREADABLE, f"cannot write the results file: {exc.strerror or exc}",
                            file=str(self.path)) from None

    def close(self) -> None:
        try:
            self.fh.flush()
            os.fsync(self.fh.fileno())
        finally:
            self.fh.close()


# ---------------------------------------------------------------------------------------------
# Engines
# ---------------------------------------------------------------------------------------------

def _warm_up() -> None:
    """Import the heavy modules before the first job, so its time is the job's own."""
    try:
        from planner.rules import checker  # noqa: F401
        from planner.routing import router as routing
        from planner.robot import verified_route
    except Exception:  # pragma: no cover - the job itself will report it
        pass


def _worker_main(conn) -> None:  # pragma: no cover - runs in the spawned worker
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the driver's to handle
    _warm_up()
    try:
        while True:
            try:
                jobs = conn.recv()
            except (EOFError, OSError):
                break
            if jobs is None:
                break
            for job in jobs:
                conn.send(execute(job))
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(0)  # no interpreter teardown: OMPL's nanobind bindings print "leaked" noise


class _LocalEngine:
    """Worker processes (``spawn`` context) fed through pipes; results are streamed job by
    job, so when a worker dies the job it was running is known."""

    name = "local"

    def __init__(self, workers: int, start_method: str = "spawn"):
        import multiprocessing as mp

        self.mp = mp.get_context(start_method)
        self.n = workers
        self.slots = [self._spawn() for _ in range(workers)]

    def _spawn(self):
        parent, child = self.mp.Pipe(duplex=True)
        proc = self.mp.Process(target=_worker_main, args=(child,), daemon=True,
                               name="wspc-batch-worker")
        proc.start()
        child.close()
        return {"proc": proc, "conn": parent, "pending": deque()}

    def run(self, queue: deque, emit, retries: int, stop) -> None:
        from multiprocessing.connection import wait

        attempts: dict = {}
        depth = 2  # jobs queued per worker beyond the one running: hides the pipe latency
        while (queue or any(s["pending"] for s in self.slots)) and not stop():
            broken = set()
            for i, s in enumerate(self.slots):
                while queue and len(s["pending"]) < depth:
                    job = queue.popleft()
                    try:
                        s["conn"].send([job])
                    except OSError:  # the worker is gone: handled below
                        queue.appendleft(job)
                        broken.add(i)
                        break
                    s["pending"].append(job)
            busy = [s for s in self.slots if s["pending"]]
            handles = [s["conn"] for s in busy] + [s["proc"].sentinel for s in busy]
            ready = set(wait(handles, timeout=0.5)) if handles else set()
            for i, s in enumerate(self.slots):
                if i not in broken and (not s["pending"] or (
                        s["conn"] not in ready and s["proc"].sentinel not in ready)):
                    continue
                dead = i in broken
                try:
                    while s["pending"] and s["conn"].poll():
                        res = s["conn"].recv()
                        s["pending"].popleft()
                        emit(res)
                        if stop():
                            return
                except (EOFError, OSError):
                    dead = True
                if dead or (s["pending"] and not s["proc"].is_alive() and not s["conn"].poll()):
                    self._replace(i, queue, emit, retries, attempts)

    def _replace(self, i: int, queue: deque, emit, retries: int, attempts: dict) -> None:
        """Slot i's worker died: its running job (the first unanswered) is retried or failed,
        the jobs queued behind it go back to the queue, and a fresh worker takes the slot."""
        s = self.slots[i]
        s["proc"].join(timeout=1)
        code = s["proc"].exitcode
        if s["pending"]:
            culprit = s["pending"].popleft()
            queue.extendleft(reversed(s["pending"]))
            n = attempts.get(id(culprit), 0) + 1
            attempts[id(culprit)] = n
            if n <= retries:
                queue.appendleft(culprit)
            else:
                how = f"signal {-code}" if code is not None and code < 0 else f"exit code {code}"
                emit(_failed_result(culprit, f"the worker process died ({how}) running this "
                                             f"job, {n} time(s)"))
        s["conn"].close()
        self.slots[i] = self._spawn()

    def close(self) -> None:
        for s in self.slots:
            try:
                s["conn"].send(None)
            except (OSError, ValueError):
                pass
        for s in self.slots:
            s["proc"].join(timeout=2)
            if s["proc"].is_alive():
                s["proc"].kill()
                s["proc"].join(timeout=1)
            s["conn"].close()


class _InlineEngine:
    """``workers=0``: every job in the driver process (no isolation; for debugging)."""

    name = "inline"
    n = 0

    def run(self, queue: deque, emit, retries: int, stop) -> None:
        while queue and not stop():
            emit(execute(queue.popleft()))

    def close(self) -> None:
        pass


def _probe(address: str, timeout: float = 3.0) -> None:
    """Fail fast (703) when a ``host:port`` / ``ray://host:port`` address does not answer:
    Ray itself may retry for a minute before it gives up."""
    a = address.removeprefix("ray://")
    if address == "auto" or "://" in a or ":" not in a:
        return
    host, _, port = a.rpartition(":")
    try:
        port_n = int(port)
    except ValueError:
        raise WspcError(Code.BATCH_ENGINE, f"Ray address {address!r}: the port is not a number") from None
    try:
        with socket.create_connection((host.strip("[]"), port_n), timeout=timeout):
            pass
    except OSError as exc:
        raise WspcError(Code.BATCH_ENGINE, f"cannot reach the Ray cluster at {address!r}: "
                             f"{exc.strerror or exc}") from None


def _ray_module():
    try:
        import ray
    except ImportError:
        raise WspcError(Code.BATCH_ENGINE, "the ray engine needs Ray: pip install 'wspc-planner[ray]'") from None
    return ray


def _quiet_raylet_messages() -> None:
    """Keep the raylet's error messages ("A worker died ...") off the driver's stdout.

    Ray prints them from a background thread through ``print_to_stdstream`` even with
    ``log_to_driver=False``; a worker that dies is already a ``failed`` result, and the raylet's
    words stay in the cluster's logs (and this module's logger at DEBUG). A Ray without that
    hook is left alone."""
    import logging

    try:
        from ray._private import worker as ray_worker
    except Exception:  # pragma: no cover - another Ray layout
        return
    original = getattr(ray_worker, "print_to_stdstream", None)
    if original is None or getattr(original, "_wspc_quiet", False):
        return
    log = logging.getLogger(__name__)

    def quiet(data, *args, **kwargs):
        if isinstance(data, dict) and data.get("pid") == "raylet":
            log.debug("raylet: %s", " ".join(map(str, data.get("lines", ()))))
            return None
        return original(data, *args, **kwargs)

    quiet._wspc_quiet = True
    ray_worker.print_to_stdstream = quiet


class _RayEngine:
    """One Ray actor per worker, each with its own cell cache; small chunks of jobs per call,
    two calls in flight per actor. Actors restart when they die (``max_restarts=-1``) and
    calls are retried (``max_task_retries=retries``)."""

    name = "ray"

    def __init__(self, address: str | None, workers: int | None, retries: int):
        import logging

        ray = self.ray = _ray_module()
        self.own = False
        if not ray.is_initialized():
            kwargs = dict(log_to_driver=False, logging_level=logging.WARNING,
                          configure_logging=True)
            # Ray Client streams the server's own log records (warnings about its threads) to
            # the driver: they are the cluster's, not ours, and stay in its logs.
            logging.getLogger("ray.util.client.logsclient").addFilter(
                lambda record: record.levelno >= logging.ERROR)
            address = address or os.environ.get("RAY_ADDRESS") or None
            try:
                if address:
                    _probe(address)
                    ray.init(address=address, **kwargs)
                else:  # "local": a new cluster, even when `ray start` left one on this machine
                    ray.init(address="local", num_cpus=workers or os.cpu_count() or 1,
                             include_dashboard=False, **kwargs)
            except WspcError:
                raise
            except Exception as exc:
                raise WspcError(Code.BATCH_ENGINE, f"cannot start or reach Ray"
                                     f"{f' at {address!r}' if address else ''}: "
                                     f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}") from None
            self.own = True
        _quiet_raylet_messages()
        try:
            cpus = int(ray.cluster_resources().get("CPU", 1))
        except Exception as exc:
            raise WspcError(Code.BATCH_ENGINE, f"the Ray cluster does not answer: {exc}") from None
        self.n = max(1, workers or cpus)
        actor = ray.remote(num_cpus=min(1, cpus / self.n), max_restarts=-1,
                           max_task_retries=retries)(_RayWorker)
        self.actors = [actor.remote() for _ in range(self.n)]

    def run(self, queue: deque, emit, retries: int, stop) -> None:
        ray = self.ray
        inflight: dict = {}  # ObjectRef -> (actor index, jobs, alone)
        load = [0] * self.n
        alone = [False] * self.n  # the actor runs a suspect and nothing else
        # Jobs of a call whose actor died: the job that killed it, or a bystander queued on the
        # same actor. Each is run again alone on an idle actor; dying alone is its own doing.
        suspects: deque = deque()
        while (queue or suspects or inflight) and not stop():
            chunk = max(1, min(16, len(queue) // (4 * self.n)))
            for i in range(self.n):
                if suspects and load[i] == 0:
                    jobs = [suspects.popleft()]
                    alone[i] = True
                elif alone[i] or load[i] >= 2 or not queue:
                    continue
                else:
                    jobs = [queue.popleft() for _ in range(min(chunk, len(queue)))]
                ref = self.actors[i].run.remote(jobs)
                inflight[ref] = (i, jobs, alone[i])
                load[i] += 1
            ready, _ = ray.wait(list(inflight), num_returns=1, timeout=0.5)
            for ref in ready:
                i, jobs, was_alone = inflight.pop(ref)
                load[i] -= 1
                alone[i] = False
                try:
                    results = ray.get(ref)
                except Exception as exc:  # the actor died (after Ray's own retries)
                    if not was_alone:
                        suspects.extend(jobs)
                        continue
                    emit(_failed_result(jobs[0], f"the Ray worker died running this job alone "
                                                 f"({type(exc).__name__}), {retries + 1} time(s)"))
                    continue
                for res in results:
                    emit(res)
                    if stop():
                        return

    def close(self) -> None:
        for a in getattr(self, "actors", ()):
            try:
                self.ray.kill(a)
            except Exception:
                pass
        if self.own:
            self.ray.shutdown()


class _RayWorker:
    """The body of a Ray actor: runs jobs with this process's cell cache."""

    def __init__(self):
        _warm_up()

    def run(self, jobs: list) -> list:
        return [execute(j) for j in jobs]

    def stats(self) -> dict:
        return cache_stats()


# ---------------------------------------------------------------------------------------------
# The driver
# ---------------------------------------------------------------------------------------------

@dataclass
class BatchSummary:
    """What one ``run_batch`` did. ``counts``: results of this run by status; ``skipped``:
    jobs that already had a result; ``slowest``: (id, seconds) of the 5 slowest jobs."""

    jobs: int
    skipped: int
    done: int
    counts: dict
    slowest: list
    elapsed_s: float
    engine: str
    workers: int
    out: str
    complete: bool
    warnings: list = field(default_factory=list)

    @property
    def jobs_per_s(self) -> float:
        return self.done / self.elapsed_s if self.elapsed_s > 0 else 0.0

    def to_json(self) -> dict:
        return {"jobs": self.jobs, "skipped": self.skipped, "done": self.done,
                "counts": self.counts, "slowest": [{"id": i, "elapsed_s": t} for i, t in self.slowest],
                "elapsed_s": round(self.elapsed_s, 3), "jobs_per_s": round(self.jobs_per_s, 2),
                "engine": self.engine, "workers": self.workers, "out": self.out,
                "complete": self.complete, "warnings": list(self.warnings)}

    def text(self) -> str:
        counts = ", ".join(f"{self.counts.get(s, 0)} {s}" for s in STATUSES if self.counts.get(s))
        lines = [f"batch {'complete' if self.complete else 'stopped'}: {self.done} job(s) run"
                 f" ({counts or 'none'}), {self.skipped} already done, of {self.jobs};"
                 f" {self.elapsed_s:.2f} s, {self.jobs_per_s:.1f} jobs/s on {self.engine}"
                 f" ({self.workers} worker(s)); results in {self.out}"]
        if self.slowest:
            lines.append("slowest: " + ", ".join(f"{i} {t * 1000:.0f} ms" for i, t in self.slowest))
        lines += [f"warning: {w}" for w in self.warnings]
        return "\n".join(lines)


class _Progress:
    """A one-line bar on a terminal; nothing when the stream is not one."""

    def __init__(self, total: int, stream):
        self.total, self.stream = total, stream
        self.on = stream is not None and hasattr(stream, "isatty") and stream.isatty()
        self.first: tuple[float, int] | None = None
        self.last = 0.0

    def update(self, done: int, failed: int, force: bool = False) -> None:
        if not self.on:
            return
        now = time.perf_counter()
        if not force and now - self.last < 0.1:
            return
        self.last = now
        if self.first is None:
            self.first = (now, done)
        # the rate since the first result: the workers' start-up is not the batch's pace
        t1, d1 = self.first
        rate = (done - d1) / (now - t1) if now > t1 and done > d1 else 0.0
        eta = (self.total - done) / rate if rate > 0 else float("inf")
        width = 30
        fill = int(width * done / self.total) if self.total else width
        eta_s = f"{eta:.0f} s" if math.isfinite(eta) else "?"
        self.stream.write(f"\r[{'#' * fill}{'.' * (width - fill)}] {done}/{self.total}"
                          f" done, {failed} failed, {rate:.1f} jobs/s, ETA {eta_s}  ")
        self.stream.flush()

    def close(self) -> None:
        if self.on:
            self.stream.write("\n")
            self.stream.flush()


def run_batch(jobs_path, out_path, *, engine: str = "local", address: str | None = None,
              workers: int | None = None, retries: int = DEFAULT_RETRIES, limit: int | None = None,
              progress=None, on_result: Callable[[dict], None] | None = None) -> BatchSummary:
    """Run every job of ``jobs_path`` that has no result in ``out_path`` yet; append results.

    Parameters
    ----------
    jobs_path, out_path : paths of the jobs file (JSON lines) and the results file
    engine : "local" (process pool) or "ray"
    address : Ray only: a running cluster (``"auto"``, ``"host:6379"``, ``"ray://host:10001"``);
        None starts a local Ray with ``workers`` CPUs (or uses the one ``ray.init`` already made)
    workers : worker processes / actors (default: the CPUs); ``0`` with "local" runs the jobs
        in this process (no isolation)
    retries : how many times a job whose worker died is run again before it is ``failed``
    limit : stop after this many new results (the rest is left for a rerun)
    progress : a stream for the progress bar (shown only when it is a terminal)
    on_result : called with every result dict written

    Raises
    ------
    WspcError
        100/102 the jobs or results file; 703 the engine cannot start (before any work).
    """
    t0 = time.perf_counter()
    jobs_path, out_path = Path(jobs_path), Path(out_path)
    if engine not in ("local", "ray"):
        raise WspcError(Code.BATCH_ENGINE, f"unknown engine {engine!r} (expected local or ray)")
    if workers is not None and (workers < 0 or engine == "ray" and workers == 0):
        raise WspcError(Code.BATCH_ENGINE, f"workers must be >= 1 (or 0 for local: in this process), got {workers}")
    if jobs_path.resolve() == out_path.resolve():
        raise WspcError(Code.FILE_UNREADABLE, "the results file must not be the jobs file", file=str(out_path))
    jobs, bad = read_jobs(jobs_path)
    done, keep, warnings = read_done(out_path)
    todo_bad = [b for b in bad if _job_key(b) not in done]
    todo = [j for j in jobs if _job_key(j) not in done]
    total = len(jobs) + len(bad)
    skipped = total - len(todo) - len(todo_bad)
    counts: dict = {}
    slowest: list = []
    n_done = 0
    eng = None
    if todo:
        if engine == "ray":
            eng = _RayEngine(address, workers, retries)
        elif workers == 0:
            eng = _InlineEngine()
        else:
            eng = _LocalEngine(min(workers or os.cpu_count() or 1, len(todo)))
    writer = _Writer(out_path, keep)
    bar = _Progress(len(todo) + len(todo_bad), progress)

    def stop() -> bool:
        return limit is not None and n_done >= limit

    def emit(res: dict) -> None:
        nonlocal n_done
        writer.write(res)
        n_done += 1
        counts[res["status"]] = counts.get(res["status"], 0) + 1
        if res.get("id") is not None:
            slowest.append((res["id"], res.get("elapsed_s") or 0.0))
            if len(slowest) > 20:
                slowest.sort(key=lambda t: -t[1])
                del slowest[5:]
        if on_result is not None:
            on_result(res)
        bar.update(n_done, counts.get("failed", 0) + counts.get("error", 0))

    try:
        for b in todo_bad:
            if stop():
                break
            emit(_bad_result(b))
        if eng is not None and not stop():
            eng.run(deque(todo), emit, retries, stop)
    finally:
        try:
            writer.close()
        finally:
            bar.close()
            if eng is not None:
                eng.close()
    slowest.sort(key=lambda t: -t[1])
    return BatchSummary(total, skipped, n_done, counts, slowest[:5], time.perf_counter() - t0,
                        "local" if eng is None else eng.name, 0 if eng is None else eng.n,
                        str(out_path), skipped + n_done == total, warnings)
