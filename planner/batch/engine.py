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
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from planner.io.textfile import split_lines
from planner.model.errors import CODES, Code, WspcError
from planner.batch.jobs import (JOB_KEYS, JOB_KINDS, BadLine, Job, cache_stats,
                                clear_cache, parse_job, run_job)

__all__ = ["Job", "BadLine", "BatchSummary", "JOB_KINDS", "JOB_KEYS", "TIMING_FIELDS",
           "read_jobs", "parse_job", "execute", "read_done", "run_batch", "result_key",
           "cache_stats", "clear_cache"]
#: Result fields that depend on where and when a job ran, not on the job.
TIMING_FIELDS = ("elapsed_s", "worker")
STATUSES = ("ok", "illegal", "no_route", "error", "failed")
#: Environment variable for the tests: a job whose id equals its value kills its worker.
CRASH_ENV = "WSPC_BATCH_TEST_CRASH"
DEFAULT_RETRIES = 1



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
        body = run_job(job)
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
