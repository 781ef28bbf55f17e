"""What a batch job *does*, per kind: checking a decoded job object (``parse_job``), making it
the command's request (``planner.requests``) and answering it in a worker (``run_job``), with
the worker's cache of cells and robot contexts. A job's keys are the command's options
(``from_ws`` for ``--from-ws``); its result is the command's ``--json`` answer.

``planner.batch.engine`` is the scheduling and result-file machinery around these: it reads
the jobs file, hands ``Job`` objects to workers, adds ``id``/``line``/``kind``/timing to the
dict ``run_job`` returns and appends it to the results file.
"""
from __future__ import annotations

import json
import os
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path

from planner.model.errors import Code, WspcError
from planner.requests import (
    CheckRequest,
    LoadedCell,
    RecoverRequest,
    RouteRequest,
    ValidateRequest,
    answer,
    load,
)

__all__ = [
    "JOB_KEYS",
    "JOB_KINDS",
    "BadLine",
    "Job",
    "cache_stats",
    "cached_load",
    "clear_cache",
    "parse_job",
    "request_of",
    "run_job",
]


JOB_KINDS = ("validate", "check", "route", "recover")
#: Keys a job of each kind may have besides ``id``, ``kind`` and ``cell``.
JOB_KEYS: dict[str, frozenset] = {
    "validate": frozenset({"max_workspaces"}),
    "check": frozenset({"program", "start", "joints"}),
    "route": frozenset({"start", "from_ws", "goal", "to_ws", "k", "orientation", "active",
                        "velocity", "joints", "tcp_only", "margin", "program", "from_point",
                        "to_point", "joint_path"}),
    "recover": frozenset({"joints", "active"}),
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
                             ("tcp_only", bool, "true or false"), ("joint_path", bool, "true or false"),
                             ("from_point", str, "a teach point name"), ("to_point", str, "a teach point name"),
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
        if "goal" not in args and "to_ws" not in args and "to_point" not in args:
            raise _bad(f"job {jid!r}: a route job needs \"goal\" or \"to_ws\" or \"to_point\"", line)
    if kind == "recover" and "joints" not in args:
        raise _bad(f"job {jid!r}: a recover job needs \"joints\"", line)
    return Job(jid, line, kind, str(base / obj["cell"]), args, obj["cell"])



# ---------------------------------------------------------------------------------------------
# Running one job (in a worker): the per-process cache of cells and robot contexts
# ---------------------------------------------------------------------------------------------

_CACHE: OrderedDict[str, tuple[tuple, LoadedCell]] = OrderedDict()
_CACHE_SIZE = 32
_STATS = {"hits": 0, "loads": 0, "robots": 0}


def cache_stats() -> dict:
    """This process's cache counters: ``hits``, ``loads`` (cells read), ``robots`` (robot
    models and contexts built)."""
    robots = _STATS["robots"] + sum(e.built for _, e in _CACHE.values())
    return {"hits": _STATS["hits"], "loads": _STATS["loads"], "robots": robots}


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


def cached_load(path: str) -> LoadedCell:
    """The worker's ``LoadedCell`` for a path, reloaded when the cell file, its workspace XML
    or its URDF changed (mtime, size)."""
    path = os.path.abspath(path)
    hit = _CACHE.get(path)
    if hit is not None and all(_stamp(p) == s for p, s in hit[0]):
        _CACHE.move_to_end(path)
        _STATS["hits"] += 1
        return hit[1]
    if hit is not None:
        _STATS["robots"] += hit[1].built
    before = _stamp(path)
    entry = load(path)  # WspcError: not a cell at all (not cached)
    cell = entry.cell
    deps = {path: before}
    for extra in (cell.workspaces.source, cell.robot.urdf if cell.robot is not None else None):
        if extra:
            p = os.path.abspath(extra)
            deps.setdefault(p, _stamp(p))
    _CACHE[path] = (tuple(deps.items()), entry)
    _STATS["loads"] += 1
    while len(_CACHE) > _CACHE_SIZE:
        _STATS["robots"] += _CACHE.popitem(last=False)[1][1].built
    return entry


def request_of(job: Job):
    """The command's request for a job: the job's keys are the command's options."""
    a = job.args
    if job.kind == "validate":
        return ValidateRequest(job.cell, **{k: a[k] for k in ("max_workspaces",) if k in a})
    if job.kind == "check":
        return CheckRequest(job.cell, a["program"], a.get("start"), a.get("joints"))
    if job.kind == "recover":
        return RecoverRequest(job.cell, a["joints"], a.get("active"))
    keys = {k: a[k] for k in ("start", "from_ws", "from_point", "goal", "to_ws", "to_point", "joints",
                              "k", "orientation", "active", "velocity", "margin", "tcp_only",
                              "joint_path") if k in a}
    return RouteRequest(job.cell, **keys, include_program=a.get("program", True),
                        cell_name=job.cell_text)


def run_job(job: Job) -> dict:
    """The command's ``--json`` answer for one job (``kind``, ``status`` and its figures;
    the engine adds ``id``, ``line`` and the timing). Bad input is an ``error`` answer."""
    return answer(request_of(job), cached_load).to_json()
