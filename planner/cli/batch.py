"""``wspc batch JOBS.jsonl --out RESULTS.jsonl [--engine local|ray] [--address ADDR] [--workers N]``

Runs many validate / check / route / recover jobs (one JSON object per line; see ``planner.batch.engine`` and
README "Batch jobs") and appends one result per line to ``--out``: each is the
command's ``--json`` answer plus ``id``, ``line``, ``elapsed_s`` and ``worker``. A rerun with the same
``--out`` runs only the jobs without a result. A progress bar goes to stderr when it is a
terminal; the summary (counts by status, the slowest jobs, jobs/s) to stdout, as JSON with
``--json``. Exit 0 when every job has a result (whatever its status: statuses are data), 2 for
bad input of the batch itself (unreadable jobs file, a Ray cluster that cannot be reached:
E703, before any work), 130 when interrupted (the results so far are kept).

Ctrl-C (SIGINT) or SIGTERM stops the batch at once: the results written so far are kept, the
jobs in flight are abandoned (their workers killed, not waited for) and run again by a rerun
(with ``--engine ray``, ``ray.init`` replaces the SIGTERM handler with Ray's own).
A batch started in the background of a script inherits SIGINT ignored (POSIX): stop it with
SIGTERM (``kill PID``).
"""
from __future__ import annotations

import json
import signal
import sys
import threading

from . import EXIT_OK, add_command, output

__all__ = ["add_parser", "run"]


def add_parser(sub):
    p = add_command(sub, "batch", "run many validate / check / route / recover jobs from a JSONL file",
                    __doc__.split("\n\n", 1)[1])
    p.add_argument("jobs", metavar="JOBS.jsonl", help="one job per line (JSON)")
    p.add_argument("--out", required=True, metavar="RESULTS.jsonl",
                   help="results, one per line; appended to, and read to skip jobs already done")
    p.add_argument("--engine", choices=("local", "ray"), default="local",
                   help="local: a process pool (default); ray: a Ray cluster")
    p.add_argument("--address", metavar="ADDR",
                   help="ray: a running cluster (auto, host:6379, ray://host:10001); "
                        "default: start a local one")
    p.add_argument("--workers", type=int, metavar="N",
                   help="worker processes / Ray actors (default: the CPUs)")
    p.add_argument("--retries", type=int, default=1, metavar="R",
                   help="times a job whose worker died is run again before it is 'failed' (default 1)")
    p.add_argument("--limit", type=int, metavar="N",
                   help="stop after N new results (rerun to go on)")
    p.add_argument("--json", action="store_true", help="the summary as JSON on stdout")
    return p


def run(args) -> int:
    from planner.batch.engine import run_batch
    from planner.model.errors import Code, WspcError

    if args.address and args.engine != "ray":
        raise WspcError(Code.BATCH_ENGINE, "--address needs --engine ray")
    if args.retries < 0:
        raise WspcError(Code.BATCH_ENGINE, f"--retries must be >= 0, got {args.retries}")
    with _sigterm_interrupts():
        summary = run_batch(args.jobs, args.out, engine=args.engine, address=args.address,
                            workers=args.workers, retries=args.retries, limit=args.limit,
                            progress=sys.stderr)
    if args.json:
        output.write(json.dumps(summary.to_json(), allow_nan=False) + "\n")
    elif not args.quiet:
        output.write(summary.text() + "\n")
    return EXIT_OK


def _interrupt(signum, frame):
    raise KeyboardInterrupt  # the same stop as Ctrl-C: results kept, workers killed, exit 130


class _sigterm_interrupts:
    """While a batch runs, SIGTERM (``kill PID``, a job scheduler, ``timeout``) stops it the
    way Ctrl-C does. Without this the driver died at once: no fsync, and a worker in a hung job
    lived on unwatched (nothing was left to enforce its time limit). Only in the main thread,
    and only when SIGTERM is at its default (an ignored one stays ignored)."""

    def __enter__(self):
        self.old = None
        if threading.current_thread() is threading.main_thread() \
                and signal.getsignal(signal.SIGTERM) == signal.SIG_DFL:
            self.old = signal.signal(signal.SIGTERM, _interrupt)
        return self

    def __exit__(self, *exc):
        if self.old is not None:
            signal.signal(signal.SIGTERM, self.old)
        return False
