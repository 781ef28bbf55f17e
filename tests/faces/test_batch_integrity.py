"""Batch integrity (issue 16): never lose or duplicate a result.

Each test reproduces a defect found by hostile runs: two batches on one --out (588 results for
300 jobs, or a truncated file), a hard link between jobs and results, a cell cache that served
a replaced cell, a FIFO or hung job stopping the batch, a ballooning job, --workers without a
cap, a full disk (exit 4), kill -9 / SIGINT at random moments. The oracle is always the result
file itself, read in a fresh process or after a rerun: every id exactly once, and the same
results as an uninterrupted run."""
from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from planner.batch import engine as batch
from planner.batch.engine import (BALLOON_ENV, HANG_ENV, TIMING_FIELDS, JobLimits, run_batch,
                                  worker_cap)
from planner.model.errors import WspcError

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def folder(tmp_path):
    for name in ("spec_example.xml", "intersecting.xml"):
        shutil.copy(ROOT / "configs" / name, tmp_path / name)
    return tmp_path


def route_lines(n: int, seed: int = 1, prefix: str = "r") -> list[str]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        cell = ("spec_example.xml", "intersecting.xml")[int(rng.integers(2))]
        a, b = (int(x) for x in rng.integers(1, 4, size=2))
        out.append(json.dumps({"id": f"{prefix}{i:03d}", "kind": "route", "cell": cell, "from_ws": a,
                               "to_ws": b, "tcp_only": True}))
    return out


def write(folder: Path, lines, name="jobs.jsonl", prefix: bytes = b"") -> Path:
    p = folder / name
    p.write_bytes(prefix + ("\n".join(lines) + "\n").encode())
    return p


def results(path: Path) -> list[dict]:
    return [json.loads(x) for x in path.read_text().splitlines()]


def stripped(path: Path) -> list[str]:
    out = []
    for r in results(path):
        for k in TIMING_FIELDS:
            r.pop(k, None)
        out.append(json.dumps(r, sort_keys=True))
    return sorted(out)


def ids(path: Path) -> Counter:
    return Counter(r["id"] for r in results(path))


def _code(fn, *a, **kw) -> int:
    with pytest.raises(WspcError) as ei:
        fn(*a, **kw)
    return ei.value.code


def _cli(*argv, env=None, sigint: str = "default") -> subprocess.Popen:
    """``wspc`` in a new session, with SIGINT set explicitly: ``"default"`` as in a terminal, or
    ``"ignored"`` as a background job of a script inherits it (POSIX). Left to inheritance, a
    test run in the background (as CI was) passed SIGINT ignored on to the batch, which then ran
    to its end: the "rounds that ended by themselves" of session 6."""
    handler = {"default": "signal.default_int_handler", "ignored": "signal.SIG_IGN"}[sigint]
    code = (f"import signal, sys; signal.signal(signal.SIGINT, {handler}); "
            "from planner.cli import main; sys.exit(main(sys.argv[1:]))")
    return subprocess.Popen([sys.executable, "-c", code, *argv], start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            env={**os.environ, "PYTHONPATH": str(ROOT), **(env or {})})


def _alive_in_group(pgid: int) -> list[int]:
    """Processes of process group ``pgid`` that are still alive (zombies left out: a container
    whose init does not reap keeps the multiprocessing resource tracker's as one)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if int(fields[2]) == pgid and fields[0] != "Z":
            out.append(int(stat.parent.name))
    return out


def _wait_unlocked(path: Path, timeout: float = 30) -> None:
    """Until no process holds the batch's flock on ``path`` (or ``timeout`` s)."""
    import fcntl

    if not path.exists():
        return
    deadline = time.monotonic() + timeout
    with open(path, "rb") as f:
        while True:
            try:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                if time.monotonic() > deadline:
                    pytest.fail(f"{path.name} still locked {timeout} s after the batch was killed")
                time.sleep(0.02)
            else:
                fcntl.flock(f, fcntl.LOCK_UN)
                return


def _wait_lines(path: Path, n: int, proc, timeout: float = 120) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        if path.exists() and path.read_bytes().count(b"\n") >= n:
            return
        time.sleep(0.05)


# ---- the results file ------------------------------------------------------------------------

def test_second_batch_on_the_same_out_is_refused_e704(folder, monkeypatch):
    """A hang job keeps the first batch running for sure while the second one starts."""
    jobs = write(folder, route_lines(12) + [json.dumps({"id": "hang", "kind": "validate",
                                                         "cell": "spec_example.xml"})])
    out = folder / "out.jsonl"
    first = _cli("batch", str(jobs), "--out", str(out), "--workers", "1", env={HANG_ENV: "hang"})
    try:
        _wait_lines(out, 12, first)
        assert first.poll() is None, first.stderr.read()
        before = out.read_bytes()
        assert _code(run_batch, jobs, out, workers=1) == 704
        link = folder / "other-name.jsonl"
        os.link(out, link)  # the lock is the inode's, whatever the name
        assert _code(run_batch, jobs, link, workers=1) == 704
        assert out.read_bytes() == before  # neither truncated nor appended to
    finally:
        os.killpg(first.pid, signal.SIGKILL)
        first.wait(timeout=10)
    monkeypatch.setenv(HANG_ENV, "hang")
    s = run_batch(jobs, out, workers=1, limits=JobLimits(time_s=8.0))
    assert s.complete and sum(ids(out).values()) == 13 and set(ids(out).values()) == {1}
    assert {r["id"]: r for r in results(out)}["hang"]["error"]["code"] == 706


def test_hard_link_between_jobs_and_results_is_e705(folder):
    jobs = write(folder, route_lines(3))
    before = jobs.read_bytes()
    hard = folder / "results.jsonl"
    os.link(jobs, hard)
    soft = folder / "soft.jsonl"
    soft.symlink_to(jobs)
    for out in (hard, soft, jobs):
        assert _code(run_batch, jobs, out, workers=0) == 705
    assert jobs.read_bytes() == before


@pytest.mark.parametrize("kind", ["fifo", "device"])
def test_special_results_file_is_refused(folder, kind):
    jobs = write(folder, route_lines(2))
    if kind == "fifo":
        out = folder / "out.fifo"
        os.mkfifo(out)
    else:
        out = Path("/dev/null")
    assert _code(run_batch, jobs, out, workers=0) == 112


@pytest.mark.parametrize("special", ["fifo", "/dev/zero"])
def test_special_jobs_file_is_refused_at_once(folder, special):
    if special == "fifo":
        jobs = folder / "jobs.fifo"
        os.mkfifo(jobs)
    else:
        jobs = Path(special)
    out = folder / "out.jsonl"
    assert _code(run_batch, jobs, out, workers=0) == 112
    assert not out.exists()


def test_full_disk_is_e708_and_the_results_so_far_stay_whole(folder, monkeypatch):
    jobs = write(folder, route_lines(10))
    out = folder / "out.jsonl"
    real_write = os.write
    calls = {"n": 0}

    def full_after_four(fd, data):
        calls["n"] += 1
        if calls["n"] == 5:
            real_write(fd, bytes(data)[:7])  # half a line reaches the disk
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_write(fd, data)

    monkeypatch.setattr(batch.os, "write", full_after_four)
    assert _code(run_batch, jobs, out, workers=0) == 708
    monkeypatch.undo()
    assert len(results(out)) == 4 and out.read_bytes().endswith(b"}\n")
    s = run_batch(jobs, out, workers=0)
    assert s.skipped == 4 and s.done == 6 and set(ids(out).values()) == {1}


# ---- the jobs file and the jobs -------------------------------------------------------------

def test_bom_at_the_start_of_the_jobs_file_is_stripped(folder):
    jobs = write(folder, route_lines(2), prefix=b"\xef\xbb\xbf")
    out = folder / "out.jsonl"
    s = run_batch(jobs, out, workers=0)
    assert s.counts == {"ok": 2} and [r["line"] for r in results(out)] == [1, 2]


def test_u2028_inside_a_job_line_does_not_split_it(folder):
    line = '{"id": "a\u2028b\u0085c", "kind": "validate", "cell": "spec_example.xml"}'
    jobs = write(folder, [line, json.dumps({"id": "next", "kind": "validate", "cell": "spec_example.xml"})])
    out = folder / "out.jsonl"
    run_batch(jobs, out, workers=0)
    got = {r["id"]: r for r in results(out)}
    assert got["a\u2028b\u0085c"]["status"] == "ok" and got["next"]["line"] == 2


def test_overlong_job_line_is_a_701_result(folder):
    jobs = write(folder, ['{"id": "big", "kind": "validate", "cell": "' + "x" * (batch.MAX_LINE_CHARS + 10) + '"}',
                          json.dumps({"id": "ok", "kind": "validate", "cell": "spec_example.xml"})])
    out = folder / "out.jsonl"
    s = run_batch(jobs, out, workers=0)
    assert s.counts == {"ok": 1, "error": 1}
    assert [r["error"]["code"] for r in results(out) if r["status"] == "error"] == [701]


def test_fifo_cell_is_an_error_row_and_the_batch_goes_on(folder):
    os.mkfifo(folder / "cell.xml")
    jobs = write(folder, [json.dumps({"id": "fifo", "kind": "validate", "cell": "cell.xml"}),
                          json.dumps({"id": "prog", "kind": "check", "cell": "spec_example.xml",
                                      "program": "cell.xml"})] + route_lines(3))
    out = folder / "out.jsonl"
    s = run_batch(jobs, out, workers=1, limits=JobLimits(time_s=60))
    got = {r["id"]: r for r in results(out)}
    assert s.complete and got["fifo"]["error"]["code"] == 112 and got["prog"]["error"]["code"] == 112
    assert sum(r["status"] == "ok" for r in got.values()) == 3


def test_cell_cache_serves_a_replaced_cell_of_same_size_and_mtime_fresh(folder):
    cell = folder / "spec_example.xml"
    good = cell.read_text()
    assert 'x="100"' in good
    bad = good.replace('x="100"', 'x="-00"', 1)  # same size; a dimension that is not positive
    assert len(bad) == len(good)
    batch.clear_cache()
    job = batch.parse_job({"id": 1, "kind": "validate", "cell": "spec_example.xml"}, 1, folder)
    assert batch.execute(job)["status"] == "ok"
    st = cell.stat()
    cell.write_text(bad)
    os.utime(cell, ns=(st.st_atime_ns, st.st_mtime_ns))  # the (mtime, size) stamp is unchanged
    assert (cell.stat().st_mtime_ns, cell.stat().st_size) == (st.st_mtime_ns, st.st_size)
    assert batch.execute(job)["status"] == "error"


# ---- per-job limits and the worker cap ------------------------------------------------------

def test_hung_job_becomes_a_706_row_and_the_batch_goes_on(folder, monkeypatch):
    monkeypatch.setenv(HANG_ENV, "r002")
    jobs = write(folder, route_lines(6))
    out = folder / "out.jsonl"
    s = run_batch(jobs, out, workers=2, limits=JobLimits(time_s=8.0))
    got = {r["id"]: r for r in results(out)}
    assert s.complete and len(got) == 6
    assert got["r002"]["status"] == "failed" and got["r002"]["error"]["code"] == 706
    assert all(r["status"] == "ok" for k, r in got.items() if k != "r002")


def test_ballooning_job_becomes_a_707_row_and_the_batch_goes_on(folder, monkeypatch):
    monkeypatch.setenv(BALLOON_ENV, "r001")
    jobs = write(folder, route_lines(5))
    out = folder / "out.jsonl"
    s = run_batch(jobs, out, workers=1, limits=JobLimits(memory_bytes=1536 * 2**20))
    got = {r["id"]: r for r in results(out)}
    assert s.complete and len(got) == 5
    assert got["r001"]["status"] == "failed" and got["r001"]["error"]["code"] == 707
    assert all(r["status"] == "ok" for k, r in got.items() if k != "r001")


def test_workers_are_capped_by_cores_and_memory(folder):
    cpus = len(os.sched_getaffinity(0))
    n, why = worker_cap(16, 1000)
    assert n <= cpus and (why is not None) == (16 > cpus)
    assert worker_cap(None, 1000)[0] <= cpus and worker_cap(16, 1)[0] == 1
    jobs = write(folder, route_lines(4))
    s = run_batch(jobs, folder / "out.jsonl", workers=16)
    assert s.workers <= cpus and s.complete
    if cpus < 16:
        assert any("capped" in w for w in s.warnings)


# ---- Ctrl-C and SIGTERM: a prompt stop, nothing left behind ----------------------------------

def test_ctrl_c_does_not_wait_for_a_hung_job_in_flight(folder, monkeypatch):
    """Ctrl-C while a job hangs: ``run_batch`` ends at once (its workers are killed, not asked
    to finish: the results of jobs in flight are not written anyway, and the hung one held the
    batch 2 s per worker, up to the job's time limit before that), what was written is kept, and
    a rerun completes the file."""
    monkeypatch.setenv(HANG_ENV, "r001")
    jobs = write(folder, route_lines(6))
    out = folder / "out.jsonl"
    seen, when = [], []

    def ctrl_c(res):  # r000's result is written; r001 is in flight (two jobs per worker)
        seen.append(res)
        when.append(time.monotonic())
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_batch(jobs, out, workers=1, on_result=ctrl_c)
    # the old stop joined the hung worker for 2 s before killing it; a kill and an fsync take
    # milliseconds, so 1.5 s leaves room for a loaded 2-core machine and still tells them apart
    assert time.monotonic() - when[0] < 1.5
    worker = int(seen[0]["worker"].rsplit(":", 1)[1])
    with pytest.raises(ProcessLookupError):
        os.kill(worker, 0)  # killed and reaped
    assert [r["id"] for r in results(out)] == ["r000"]
    monkeypatch.delenv(HANG_ENV)
    s = run_batch(jobs, out, workers=1)
    assert s.complete and s.skipped == 1 and s.done == 5 and set(ids(out).values()) == {1}


@pytest.mark.parametrize("how", ["ctrl-c", "sigterm", "sigterm when SIGINT is ignored"])
def test_cli_batch_stops_on_ctrl_c_or_sigterm_and_leaves_no_process(folder, how):
    """``wspc batch`` with a hung job in flight: exit 130 ("interrupted") and no process of it
    left (SIGTERM used to end the driver alone: its worker in the hung job lived on with
    nothing to enforce the time limit), the result written kept. A batch that inherited SIGINT
    ignored (a script's background job: POSIX; how CI ran the tests in session 6) goes on
    through a SIGINT, and stops on SIGTERM."""
    jobs = write(folder, route_lines(6))
    out = folder / "out.jsonl"
    ignored = "ignored" in how
    proc = _cli("batch", str(jobs), "--out", str(out), "--workers", "1", env={HANG_ENV: "r001"},
                sigint="ignored" if ignored else "default")
    try:
        _wait_lines(out, 1, proc)
        assert proc.poll() is None, proc.stderr.read()
        if ignored:
            os.killpg(proc.pid, signal.SIGINT)
            with pytest.raises(subprocess.TimeoutExpired):
                proc.wait(timeout=1)
        if how == "ctrl-c":
            os.killpg(proc.pid, signal.SIGINT)  # a terminal's Ctrl-C: the whole group
        else:
            os.kill(proc.pid, signal.SIGTERM)  # `kill PID`: the driver alone
        rc = proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
        deadline = time.monotonic() + 10
        while _alive_in_group(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        left = _alive_in_group(proc.pid)
        for pid in left:  # before reading stderr: a live worker holds it open
            os.kill(pid, signal.SIGKILL)
    err = proc.stderr.read()
    assert rc == 130 and b"interrupted" in err and b"Traceback" not in err, (rc, err[-300:])
    assert not left, f"processes of the stopped batch still alive: {left}"
    assert [r["id"] for r in results(out)] == ["r000"]
    s = run_batch(jobs, out, workers=1)  # HANG_ENV is the stopped batch's only
    assert s.complete and s.skipped == 1 and s.done == 5 and set(ids(out).values()) == {1}


# ---- kill -9 and SIGINT at random moments, repeatedly, on both engines -----------------------

def _interrupt_repeatedly(folder: Path, engine: str, rounds: int, seed: int, n_jobs: int = 600,
                          hang_last: bool = False):
    # No round may finish the file before its kill. With ``hang_last`` the file's last job hangs
    # in the interrupted rounds (HANG_ENV), so that holds whatever the speed (two local workers
    # run up to ~6,000 TCP-only jobs a second); Ctrl-C and kill -9 stop a batch with a hung job
    # in flight at once. Ray's ~140 jobs/s keep 600 jobs ample without it.
    lines = route_lines(n_jobs, seed=seed)
    hang = {HANG_ENV: json.loads(lines[-1])["id"]} if hang_last else {}
    jobs = write(folder, lines, f"jobs_{engine}.jsonl")
    ref = folder / f"ref_{engine}.jsonl"
    run_batch(jobs, ref, workers=0)
    out = folder / f"out_{engine}.jsonl"
    rng = np.random.default_rng(seed)
    extra = ["--engine", "ray", "--workers", "2"] if engine == "ray" else ["--workers", "2"]
    interrupted, ended, kinds = 0, [], set()
    for k in range(rounds):
        have = out.read_bytes().count(b"\n") if out.exists() else 0
        proc = _cli("batch", str(jobs), "--out", str(out), *extra, env=hang)
        _wait_lines(out, have + 1 + int(rng.integers(0, 4)), proc)  # a random moment mid-batch
        time.sleep(float(rng.uniform(0, 0.3)))
        if proc.poll() is not None:  # ended by itself: kept for the message below
            ended.append((k, proc.returncode))
        else:
            interrupted += 1
            kinds.add("kill -9" if k % 2 == 0 else "SIGINT")
            if k % 2 == 0:
                os.killpg(proc.pid, signal.SIGKILL)
            else:
                os.killpg(proc.pid, signal.SIGINT)  # a terminal's Ctrl-C: the whole group
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
            pytest.fail("the batch did not end on SIGINT")
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # workers left behind by a kill -9 of the driver
        except ProcessLookupError:
            pass
        # The forked workers share the driver's flock on the results file until they are gone;
        # a batch started before that is refused with E704 (correctly: "another batch holds
        # the results file") and would end this round on its own. Wait for the lock to free.
        _wait_unlocked(out)
        err = proc.stderr.read()
        assert b"Traceback" not in err
        if ended and ended[-1][0] == k:
            ended[-1] += (err.decode(errors="replace")[-200:],)
        elif k % 2 == 0:
            assert proc.returncode == -signal.SIGKILL, (k, proc.returncode, err[-200:])
        else:  # stopped by the Ctrl-C, not run to its end
            assert proc.returncode == 130 and b"interrupted" in err, \
                (k, proc.returncode, err[-200:])
        assert set(ids(out).values()) <= {1}, f"round {k}: a duplicated result"
    # Every round must have hit a running batch, both kinds of interruption.
    assert kinds == {"kill -9", "SIGINT"} and interrupted == rounds, \
        f"interrupted {interrupted}; rounds that ended before their kill " \
        f"(round, exit, stderr): {ended}"
    final = _cli("batch", str(jobs), "--out", str(out), *extra)
    assert final.wait(timeout=300) == 0
    assert sum(ids(out).values()) == n_jobs and set(ids(out).values()) == {1}
    assert stripped(out) == stripped(ref)


def test_kill_9_and_sigint_at_random_moments_local(folder):
    _interrupt_repeatedly(folder, "local", rounds=4, seed=3, n_jobs=2_000, hang_last=True)


@pytest.mark.ray
@pytest.mark.xdist_group("ray")  # one Ray start at a time (see tests/faces/test_batch.py)
def test_kill_9_and_sigint_at_random_moments_ray(folder):
    pytest.importorskip("ray")
    _interrupt_repeatedly(folder, "ray", rounds=2, seed=4)  # one kill -9, one SIGINT


# ---- beyond one machine: a real multi-node Ray cluster ----------------------------------------

@pytest.mark.ray
@pytest.mark.xdist_group("ray")
def test_batch_on_a_two_node_ray_cluster_matches_the_local_engine(folder):
    """Ray's own ``cluster_utils.Cluster``: a head and a worker node (separate raylets, each with
    one CPU), joined by address like an existing cluster (``--address``). One actor per CPU, so
    the jobs must run on both nodes; the results equal the local engine's."""
    ray = pytest.importorskip("ray")
    from ray.cluster_utils import Cluster

    jobs = write(folder, route_lines(24, seed=9))
    ref = folder / "ref.jsonl"
    run_batch(jobs, ref, workers=1)
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
    try:
        cluster.add_node(num_cpus=1)
        cluster.wait_for_nodes()
        out = folder / "cluster.jsonl"
        s = run_batch(jobs, out, engine="ray", address=cluster.address)
        assert s.complete and s.engine == "ray" and s.workers == 2
        nodes = {r["worker"].split("/")[0] for r in results(out)}
        assert len(nodes) == 2 and nodes == {n.node_id[:12] for n in cluster.list_all_nodes()}
        assert stripped(out) == stripped(ref)
    finally:
        if ray.is_initialized():
            ray.shutdown()
        cluster.shutdown()


# The hung job on Ray is in tests/faces/test_batch.py, on the module's one local cluster.
