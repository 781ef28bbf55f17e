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
  path and the content hash (SHA-256) of the cell file, its workspace XML and URDF, with the
  robot model and collision scene built from them (``verify.make_context``): a thousand routes
  on one cell load its URDF once per worker.
* **Integrity** (``_Results``): the results file is locked for the whole run (a second batch
  on it is E704 at once), identified by inode (the jobs file itself or a hard link of it:
  E705), and a full disk is E708 with every whole result kept. ``--workers`` is capped by the
  CPUs and the available memory (``worker_cap``).
* **Per-job limits** (``JobLimits``): a job over its time or memory limit is stopped and is a
  ``failed`` row (E706 / E707); the batch goes on.
* **A job that kills its worker** is retried ``retries`` times (default 1) on a fresh worker,
  then reported ``failed`` (702); the batch goes on. The local engine streams results job by
  job, so it knows which job was running; the Ray engine sends small chunks and, when an actor
  dies, waits until Ray has restarted it (a readiness ping), then re-runs the jobs of the call
  one by one, each alone: a job that kills its actor alone ``retries`` + 1 times is ``failed``,
  the bystanders finish.
"""
from __future__ import annotations

import errno
import json
import math
import os
import signal
import socket
import sys
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from planner.io.atomic import check_output_target, file_identity
from planner.io.textfile import MAX_BYTES, MAX_LINE_CHARS, read_limited_text, split_lines
from planner.model.errors import CODES, Code, WspcError
from planner.batch.jobs import (JOB_KEYS, JOB_KINDS, BadLine, Job, cache_stats,
                                clear_cache, parse_job, run_job)

__all__ = ["Job", "BadLine", "BatchSummary", "JOB_KINDS", "JOB_KEYS", "TIMING_FIELDS",
           "read_jobs", "parse_job", "execute", "read_done", "run_batch", "result_key",
           "cache_stats", "clear_cache"]
#: Result fields that depend on where and when a job ran, not on the job.
TIMING_FIELDS = ("elapsed_s", "worker")
STATUSES = ("ok", "refused", "undecided", "no_route", "error", "failed")
#: Environment variable for the tests: a job whose id equals its value kills its worker.
CRASH_ENV = "WSPC_BATCH_TEST_CRASH"
#: Tests only: a job whose id equals the value hangs (sleeps) / allocates memory without end.
HANG_ENV = "WSPC_BATCH_TEST_HANG"
BALLOON_ENV = "WSPC_BATCH_TEST_BALLOON"
DEFAULT_RETRIES = 1
#: What one worker process needs (Pinocchio, FCL, OMPL and a cell's robot context loaded), bytes:
#: ``--workers`` is capped so that the workers fit the available memory.
WORKER_MEMORY = 512 * 2**20


@dataclass(frozen=True)
class JobLimits:
    """Per-job limits; a job over one is stopped (its worker killed and replaced) and becomes a
    ``failed`` row, E706 (time) or E707 (memory), and the batch goes on. Not retried: it would
    only hang or balloon again.

    time_s : float, wall-clock seconds one job may run (default 600: the slowest bundled route
        job takes well under a second; a hung job must not stop the batch for ever)
    memory_bytes : int, resident memory of the worker while it runs the job (default 4 GiB,
        the worker's own ~0.3 GiB of libraries included)
    """

    time_s: float = 600.0
    memory_bytes: int = 4 * 2**30


def _available_memory() -> int | None:
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def worker_cap(requested: int | None, n_jobs: int) -> tuple[int, str | None]:
    """The local engine's worker count: ``requested`` (default: the CPUs) capped by the CPUs
    this process may use, by the available memory (``WORKER_MEMORY`` each) and by the jobs;
    and a warning when a requested count was lowered. More workers than cores only adds
    processes (16 on 2 cores: 2.6x slower, 2.3 GB)."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cpus = os.cpu_count() or 1
    mem = _available_memory()
    by_mem = max(1, mem // WORKER_MEMORY) if mem is not None else cpus
    cap = max(1, min(cpus, by_mem))
    want = requested or cpus
    n = max(1, min(want, cap, n_jobs))
    why = None
    if requested and requested > cap:
        why = (f"--workers {requested} capped to {cap}: {cpus} CPU(s), "
               f"{'?' if mem is None else mem // 2**20} MiB available")
    return n, why


def _test_hooks(job) -> None:
    """Tests only (environment variables above): a job that kills its worker, hangs or balloons."""
    jid = str(job.id)
    if os.environ.get(CRASH_ENV) == jid:
        os._exit(86)
    if os.environ.get(HANG_ENV) == jid:
        time.sleep(10**6)
    if os.environ.get(BALLOON_ENV) == jid:
        hog = []
        while True:
            hog.append(bytearray(64 * 2**20))  # touched: bytearray zero-fills



def read_jobs(path) -> tuple[list[Job], list[BadLine]]:
    """The jobs of a JSON-lines file, and its lines that are not valid jobs (701), in order.
    Blank lines and lines starting with ``//`` are skipped. A later line with an id already
    seen is a ``BadLine`` (701 "duplicate id"). Raises ``WspcError`` 100 / 102 for the file."""
    path = Path(path)
    # the input boundary: a regular file (a FIFO or /dev/zero is E112 at once), bounded size,
    # UTF-8 without control bytes, a leading BOM stripped (it would break the first job)
    text = read_limited_text(path, MAX_BYTES["jobs file"], "jobs file")
    base = path.resolve().parent
    jobs: list[Job] = []
    bad: list[BadLine] = []
    first: dict = {}
    for n, raw in enumerate(split_lines(text), 1):
        s = raw.strip()
        if not s or s.startswith("//"):
            continue
        if len(s) > MAX_LINE_CHARS:  # a 15 MB line is not decoded: a 701 result, the batch goes on
            bad.append(BadLine(n, WspcError(Code.BATCH_BAD_JOB, f"the line is {len(s)} characters long, "
                                            f"more than the limit of {MAX_LINE_CHARS}", str(path), n)))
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
    _test_hooks(job)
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
    return _scan_done(data)


def _scan_done(data: bytes) -> tuple[set, int, list[str]]:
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


class _Results:
    """The results file, held for the whole run: opened once, locked, read, appended to.

    * **Lock.** ``flock(LOCK_EX | LOCK_NB)`` on the file itself, taken before anything is read:
      a second batch on the same file (by any name: the lock is the inode's) is refused with
      E704 at once instead of interleaving or truncating; the kernel drops the lock when the
      process dies, even by ``kill -9``, so there is no stale lock to clean up. (``filelock``'s
      Unix lock is the same ``flock`` on a separate ``.lock`` file; locking the results file
      itself leaves no litter and cannot lock a different file than the one written.)
    * **Identity by inode.** The target is the file a symbolic link leads to; when it is the
      jobs file itself (same device and inode: also a hard link), E705.
    * **Appends** are one ``os.write`` of a whole line each; a failed write (no space left:
      E708) cuts the file back to its last whole line, so the results so far stay intact.
    """

    def __init__(self, out_path: Path, jobs_path: Path):
        self.name = str(out_path)
        jobs_id = file_identity(jobs_path)
        if jobs_id is not None and file_identity(out_path) == jobs_id:
            raise WspcError(Code.BATCH_SAME_FILE, "the results file is the jobs file itself (the same "
                            "file, a link or a hard link): the results would be appended to the jobs",
                            file=self.name)
        target = check_output_target(out_path, what="results file")
        existed = os.path.lexists(target)
        try:
            self.fd = os.open(target, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC | os.O_NOCTTY, 0o666)
        except OSError as exc:
            raise WspcError(Code.FILE_UNREADABLE, f"cannot write the results file: {exc.strerror or exc}",
                            file=self.name) from None
        self.created = None if existed else target
        self.size = 0
        try:
            st = os.fstat(self.fd)
            if jobs_id is not None and (st.st_dev, st.st_ino) == jobs_id:
                raise WspcError(Code.BATCH_SAME_FILE, "the results file is the jobs file itself",
                                file=self.name)
            try:
                import fcntl

                fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                self.created = None  # it is the other batch's file now
                raise WspcError(Code.BATCH_LOCKED, "another batch is writing this results file; wait "
                                "for it to end (or use another --out)", file=self.name) from None
            chunks = []
            while True:
                chunk = os.read(self.fd, 2**20)
                if not chunk:
                    break
                chunks.append(chunk)
            self.done, keep, self.warnings = _scan_done(b"".join(chunks))
            if st.st_size > keep:
                os.ftruncate(self.fd, keep)  # the torn tail of an interrupted run
            self.size = keep
            os.lseek(self.fd, keep, os.SEEK_SET)
        except BaseException:
            self.discard()
            raise

    def write(self, result: dict) -> None:
        data = (json.dumps(result, allow_nan=False) + "\n").encode("utf-8")
        try:
            view = memoryview(data)
            while view:
                n = os.write(self.fd, view)
                view = view[n:]
        except OSError as exc:  # disk full, ...: the batch stops, what is written stays whole
            try:
                os.ftruncate(self.fd, self.size)
                os.lseek(self.fd, self.size, os.SEEK_SET)
            except OSError:
                pass
            if exc.errno in (errno.ENOSPC, errno.EDQUOT):
                raise WspcError(Code.BATCH_DISK_FULL, f"no space left for the results file after "
                                f"{self.size} bytes; the results so far are intact, rerun to go on",
                                file=self.name) from None
            raise WspcError(Code.FILE_UNREADABLE, f"cannot write the results file: {exc.strerror or exc}",
                            file=self.name) from None
        self.size += len(data)
        self.created = None

    def discard(self) -> None:
        """Close without a result written: a file this run created (empty) is removed again."""
        if self.created is not None and self.size == 0:
            try:
                os.unlink(self.created)
            except OSError:
                pass
        self.created = None
        self.close(sync=False)

    def close(self, sync: bool = True) -> None:
        if self.fd is None:
            return
        try:
            if sync:
                try:
                    os.fsync(self.fd)
                except OSError:
                    pass
        finally:
            os.close(self.fd)  # also drops the lock
            self.fd = None


# ---------------------------------------------------------------------------------------------
# Engines
# ---------------------------------------------------------------------------------------------

def _warm_up() -> None:
    """Import the heavy modules before the first job, so its time is the job's own."""
    try:
        import planner.rules.checker  # noqa: F401 - imported for its side effect: loaded once
        import planner.robot.verified_route  # noqa: F401
        import planner.routing.router  # noqa: F401
    except Exception:  # pragma: no cover - the job itself will report it
        pass


_READY = "ready"


def _worker_main(conn) -> None:  # pragma: no cover - runs in the spawned worker
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the driver's to handle
    _warm_up()
    try:
        conn.send(_READY)  # the job clock starts now, not while the libraries load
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


def _rss(pid: int) -> int | None:
    """Resident memory of process ``pid``, bytes (Linux ``/proc``; None elsewhere)."""
    try:
        with open(f"/proc/{pid}/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return None


def _limit_result(job: Job, code: int, message: str) -> dict:
    return {"id": job.id, "line": job.line, "kind": job.kind, "status": "failed",
            "error": {"code": code, "name": CODES[code][0], "message": message,
                      "file": None, "line": None},
            "elapsed_s": 0.0, "worker": None}


class _LocalEngine:
    """Worker processes (``spawn`` context) fed through pipes; results are streamed job by
    job, so when a worker dies the job it was running is known.

    The driver also watches the job each worker is running (the first unanswered one; it
    started when the previous result arrived, or when it was sent to an idle worker): over
    ``limits.time_s`` or with the worker's resident memory over ``limits.memory_bytes`` (polled
    every ``POLL_S``), the worker is killed and replaced and the job is a ``failed`` row with
    E706 / E707. Watching from the driver works even when the job is stuck in native code.

    Interrupted (Ctrl-C, SIGTERM, an error of the batch: ``close(abort=True)``), the driver
    kills the workers at once instead of waiting for their jobs: the results of jobs in flight
    would not be written anyway (they are redone on a rerun), and a hung job would otherwise
    hold the batch up to its time limit."""

    name = "local"
    POLL_S = 0.2

    def __init__(self, workers: int, start_method: str = "spawn", limits: JobLimits | None = None):
        import multiprocessing as mp

        self.mp = mp.get_context(start_method)
        self.n = workers
        self.limits = limits or JobLimits()
        self.slots: list = []
        try:
            for _ in range(workers):
                self.slots.append(self._spawn())
        except BaseException:  # Ctrl-C while the workers start: none is left behind
            self.close(abort=True)
            raise

    def _spawn(self):
        parent, child = self.mp.Pipe(duplex=True)
        proc = self.mp.Process(target=_worker_main, args=(child,), daemon=True,
                               name="wspc-batch-worker")
        proc.start()
        child.close()
        return {"proc": proc, "conn": parent, "pending": deque(), "since": time.monotonic(),
                "ready": False}

    def _over_limit(self, s) -> tuple[int, str] | None:
        if not s["pending"]:
            return None
        ran = time.monotonic() - s["since"]
        if s["ready"] and ran > self.limits.time_s:
            return Code.BATCH_JOB_TIMEOUT, (f"the job ran longer than the limit of {self.limits.time_s:g} s "
                                            "and was stopped")
        rss = _rss(s["proc"].pid)
        if rss is not None and rss > self.limits.memory_bytes:
            return Code.BATCH_JOB_MEMORY, (f"the worker used {rss / 2**20:.0f} MiB running the job, more "
                                           f"than the limit of {self.limits.memory_bytes / 2**20:.0f} MiB; "
                                           "the job was stopped")
        return None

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
                    if not s["pending"]:
                        s["since"] = time.monotonic()
                    s["pending"].append(job)
            busy = [s for s in self.slots if s["pending"]]
            handles = [s["conn"] for s in busy] + [s["proc"].sentinel for s in busy]
            ready = set(wait(handles, timeout=self.POLL_S)) if handles else set()
            for i, s in enumerate(self.slots):
                if i not in broken and s["pending"] and s["conn"] not in ready \
                        and s["proc"].sentinel not in ready:
                    over = self._over_limit(s)
                    if over is not None:
                        self._stop_job(i, queue, emit, *over)
                    continue
                if i not in broken and not s["pending"]:
                    continue
                dead = i in broken
                try:
                    while s["pending"] and s["conn"].poll():
                        res = s["conn"].recv()
                        if res == _READY:
                            s["ready"], s["since"] = True, time.monotonic()
                            continue
                        s["pending"].popleft()
                        s["since"] = time.monotonic()
                        emit(res)
                        if stop():
                            return
                except (EOFError, OSError):
                    dead = True
                if dead or (s["pending"] and not s["proc"].is_alive() and not s["conn"].poll()):
                    self._replace(i, queue, emit, retries, attempts)

    def _stop_job(self, i: int, queue: deque, emit, code: int, message: str) -> None:
        """Slot i's job is over a limit: kill the worker, fail the job (no retry), requeue the
        jobs behind it, start a fresh worker."""
        s = self.slots[i]
        s["proc"].kill()
        s["proc"].join(timeout=5)
        culprit = s["pending"].popleft()
        queue.extendleft(reversed(s["pending"]))
        emit(_limit_result(culprit, code, message))
        s["conn"].close()
        self.slots[i] = self._spawn()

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

    def close(self, abort: bool = False) -> None:
        """End the workers: an idle one is asked to exit (and killed if it does not within
        2 s); one with jobs in flight (``--limit`` reached), or any with ``abort``, is killed at
        once (see the class docstring)."""
        for s in self.slots:
            if abort or s["pending"]:
                s["proc"].kill()
                continue
            try:
                s["conn"].send(None)
            except (OSError, ValueError):
                pass
        for s in self.slots:
            s["proc"].join(timeout=1 if abort else 2)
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

    def close(self, abort: bool = False) -> None:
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
    two calls in flight per actor. Ray restarts an actor that dies (``max_restarts=-1``); the
    driver re-runs the calls itself (``run``), so that a death is counted against one job."""

    name = "ray"

    def __init__(self, address: str | None, workers: int | None, retries: int,
                 limits: JobLimits | None = None):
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
                    ray.init(address="local", num_cpus=worker_cap(workers, 10**9)[0],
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
        # at most one actor per CPU of the cluster: more only adds processes
        self.n = max(1, min(workers or cpus, max(cpus, 1)))
        lim = limits or JobLimits()
        # Ray restarts a dead actor, but does not retry its calls: the driver decides which job
        # killed it and runs that one again itself (``retries`` times, as the local engine).
        actor = ray.remote(num_cpus=min(1, cpus / self.n), max_restarts=-1,
                           max_task_retries=0)(_RayWorker)
        self.actors = [actor.remote(lim.time_s, lim.memory_bytes) for _ in range(self.n)]

    def run(self, queue: deque, emit, retries: int, stop) -> None:
        ray = self.ray
        inflight: dict = {}  # ObjectRef -> (actor index, jobs, alone); jobs None: a readiness ping
        load = [0] * self.n
        alone = [False] * self.n  # the actor runs a suspect and nothing else
        # An actor that died is restarted by Ray; a call sent while it restarts fails with
        # ActorUnavailableError without running. So after a death nothing is sent to the actor
        # until a ping has come back: every later failure is then the job's own doing.
        ready = [True] * self.n
        pings = [0] * self.n  # failed pings in a row
        # Jobs of a call whose actor died: the job that killed it, or a bystander queued on the
        # same actor. Each is run again alone on an idle actor; dying alone is its own doing.
        suspects: deque = deque()
        deaths: dict = {}  # id(job) -> times its actor died running it alone
        while (queue or suspects or inflight) and not stop():
            chunk = max(1, min(16, len(queue) // (4 * self.n)))
            for i in range(self.n):
                if load[i] == 0 and not ready[i]:
                    inflight[self.actors[i].ready.remote()] = (i, None, False)
                    load[i] += 1
                    continue
                if not ready[i]:
                    continue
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
            done, _ = ray.wait(list(inflight), num_returns=1, timeout=0.5)
            for ref in done:
                i, jobs, was_alone = inflight.pop(ref)
                load[i] -= 1
                try:
                    results = ray.get(ref)
                except Exception as exc:  # the actor died
                    ready[i] = False
                    if jobs is None:  # still restarting
                        pings[i] += 1
                        if pings[i] > self.MAX_PINGS:
                            raise WspcError(Code.BATCH_ENGINE, f"a Ray actor did not come back after "
                                                 f"its worker died ({type(exc).__name__})") from None
                        continue
                    alone[i] = False
                    self._after_death(jobs, was_alone, exc, queue, suspects, deaths, retries, emit)
                    continue
                if jobs is None:
                    ready[i], pings[i] = True, 0
                    continue
                alone[i] = False
                for res in results:
                    emit(res)
                    if stop():
                        return

    #: Readiness pings (0.5 s apart at least) an actor may fail while Ray restarts it.
    MAX_PINGS = 600

    @staticmethod
    def _after_death(jobs, was_alone, exc, queue, suspects, deaths, retries, emit) -> None:
        """The actor died running ``jobs``: a job its watchdog stopped is failed with the reason
        (no retry, as the local engine does), the others of a shared call go back to the queue;
        without a reason every job of a shared call becomes a suspect, and a job that killed its
        actor alone more than ``retries`` times is failed."""
        for k, job in enumerate(jobs):
            over = _kv_pop(_kv_key(job))  # stopped by its actor's watchdog?
            if over is not None:
                emit(_limit_result(job, *over))
                # the others are known to be innocent (their results died with the actor)
                queue.extendleft(reversed(jobs[:k] + jobs[k + 1:]))
                return
        if not was_alone:
            suspects.extend(jobs)
            return
        job = jobs[0]
        n = deaths[id(job)] = deaths.get(id(job), 0) + 1
        if n <= retries:
            suspects.appendleft(job)
        else:
            emit(_failed_result(job, f"the Ray worker died running this job alone "
                                     f"({type(exc).__name__}), {n} time(s)"))

    def close(self, abort: bool = False) -> None:
        # ``ray.kill`` ends an actor at once, its call in flight and all: the same either way
        for a in getattr(self, "actors", ()):
            try:
                self.ray.kill(a)
            except Exception:
                pass
        if self.own:
            self.ray.shutdown()


class _Watchdog:
    """In a Ray actor: a thread that ends the process (exit code ``EXIT_LIMIT``) when the job
    it watches runs over its time or memory limit. The actor dies, Ray restarts it, the driver
    runs the job again alone and then reports it ``failed`` (the driver cannot see inside a
    remote actor the way the local engine watches its workers)."""

    EXIT_LIMIT = 87

    def __init__(self, time_s: float, memory_bytes: int):
        import threading

        self.time_s, self.memory_bytes = time_s, memory_bytes
        self.since: float | None = None
        self.key: str | None = None
        threading.Thread(target=self._watch, daemon=True, name="wspc-watchdog").start()

    def _watch(self) -> None:
        while True:
            time.sleep(0.2)
            t, key = self.since, self.key
            if t is None:
                continue
            rss = _rss(os.getpid())
            over = None
            if time.monotonic() - t > self.time_s:
                over = (int(Code.BATCH_JOB_TIMEOUT), f"the job ran longer than the limit of {self.time_s:g} s "
                        "and was stopped")
            elif rss is not None and rss > self.memory_bytes:
                over = (int(Code.BATCH_JOB_MEMORY), f"the worker used {rss / 2**20:.0f} MiB running the job, "
                        f"more than the limit of {self.memory_bytes / 2**20:.0f} MiB; the job was stopped")
            if over is not None:
                _kv_put(key, json.dumps(over))  # the reason, for the driver's failed row
                sys.stderr.flush()
                os._exit(self.EXIT_LIMIT)


def _kv_key(job) -> str:
    return "wspc-limit:" + json.dumps(_job_key(job))


def _kv_put(key: str | None, value: str) -> None:
    if key is None:
        return
    try:
        from ray.experimental import internal_kv

        internal_kv._internal_kv_put(key, value, overwrite=True)
    except Exception:  # pragma: no cover - the row then says only that the worker died
        pass


def _kv_pop(key: str) -> tuple[int, str] | None:
    try:
        from ray.experimental import internal_kv

        raw = internal_kv._internal_kv_get(key)
        if raw is None:
            return None
        internal_kv._internal_kv_del(key)
        code, message = json.loads(raw)
        return int(code), str(message)
    except Exception:  # pragma: no cover - another Ray layout
        return None


class _RayWorker:
    """The body of a Ray actor: runs jobs with this process's cell cache, watched by a
    ``_Watchdog``; each result's ``worker`` names the Ray node it ran on."""

    def __init__(self, time_s: float = JobLimits.time_s, memory_bytes: int = JobLimits.memory_bytes):
        _warm_up()
        self.watchdog = _Watchdog(time_s, memory_bytes)
        try:
            import ray

            self.node = ray.get_runtime_context().get_node_id()[:12]
        except Exception:  # pragma: no cover - outside Ray
            self.node = None

    def run(self, jobs: list) -> list:
        out = []
        for j in jobs:
            self.watchdog.key = _kv_key(j)
            self.watchdog.since = time.monotonic()
            try:
                res = execute(j)
            finally:
                self.watchdog.since = None
            if self.node:
                res["worker"] = f"{self.node}/{res['worker']}"
            out.append(res)
        return out

    def stats(self) -> dict:
        return cache_stats()

    def ready(self) -> bool:
        """Answers once the actor is up (after a restart): the driver's readiness ping."""
        return True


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
              progress=None, on_result: Callable[[dict], None] | None = None,
              limits: "JobLimits | None" = None) -> BatchSummary:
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
    limits : per-job time and memory limits (``JobLimits``; local and Ray engines, not inline)

    Raises
    ------
    WspcError
        100/102/112 the jobs or results file; 704 another batch holds the results file; 705
        the results file is the jobs file; 703 the engine cannot start (before any work); 708
        no space left (the results so far are intact).
    """
    t0 = time.perf_counter()
    jobs_path, out_path = Path(jobs_path), Path(out_path)
    if engine not in ("local", "ray"):
        raise WspcError(Code.BATCH_ENGINE, f"unknown engine {engine!r} (expected local or ray)")
    if workers is not None and (workers < 0 or engine == "ray" and workers == 0):
        raise WspcError(Code.BATCH_ENGINE, f"workers must be >= 1 (or 0 for local: in this process), got {workers}")
    limits = limits or JobLimits()
    jobs, bad = read_jobs(jobs_path)
    store = _Results(out_path, jobs_path)  # locked from here on (E704 for a second batch)
    done, warnings = store.done, list(store.warnings)
    todo_bad = [b for b in bad if _job_key(b) not in done]
    todo = [j for j in jobs if _job_key(j) not in done]
    total = len(jobs) + len(bad)
    skipped = total - len(todo) - len(todo_bad)
    counts: dict = {}
    slowest: list = []
    n_done = 0
    eng = None
    try:
        if todo:
            if engine == "ray":
                eng = _RayEngine(address, workers, retries, limits)
            elif workers == 0:
                eng = _InlineEngine()
            else:
                n, why = worker_cap(workers, len(todo))
                if why:
                    warnings.append(why)
                eng = _LocalEngine(n, limits=limits)
    except BaseException:
        store.discard()  # an engine that cannot start leaves no results file behind
        raise
    bar = _Progress(len(todo) + len(todo_bad), progress)

    def stop() -> bool:
        return limit is not None and n_done >= limit

    def emit(res: dict) -> None:
        nonlocal n_done
        store.write(res)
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

    aborted = True  # until the run returns: Ctrl-C, SIGTERM or an error of the batch
    try:
        for b in todo_bad:
            if stop():
                break
            emit(_bad_result(b))
        if eng is not None and not stop():
            eng.run(deque(todo), emit, retries, stop)
        aborted = False
    finally:
        try:
            store.close()
        finally:
            bar.close()
            if eng is not None:
                eng.close(abort=aborted)
    slowest.sort(key=lambda t: -t[1])
    return BatchSummary(total, skipped, n_done, counts, slowest[:5], time.perf_counter() - t0,
                        "local" if eng is None else eng.name, 0 if eng is None else eng.n,
                        str(out_path), skipped + n_done == total, warnings)
