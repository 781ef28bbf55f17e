"""wspc batch: the same results on every engine, nothing lost on interruption, bad jobs and
dying workers reported while the batch goes on, coded errors for the batch itself."""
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
from planner.batch.engine import CRASH_ENV, TIMING_FIELDS, read_done, read_jobs, run_batch
from planner.cli import main

ROOT = Path(__file__).resolve().parents[2]
CELLS = ("spec_example.xml", "intersecting.xml", "ur5_cell.toml", "intersecting_cell.toml",
         "ur5_cell_blocked.toml")
ILLEGAL = ("Program\n Attach ROBOT\n Moves ROBOT #{500, 0, 0, 0, 0, 0}\n"
           " Moves ROBOT #{650, 150, 0, 0, 0, 0}\n Detach ROBOT\nEnd Program\n")
BROKEN = "Program\n Moves ROBOT #{1,2,3,4,5}\nEnd Program\n"  # 5 values: no robot model has them


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """The bundled cells, a few legal route programs (written by the router), an illegal and a
    broken one."""
    from planner.rules.validation import load_cell
    from planner.routing.program import emit_program
    from planner.routing.router import RouteOptions, plan_route

    d = tmp_path_factory.mktemp("batch")
    for name in CELLS + ("spec_example.xml", "intersecting.xml"):
        shutil.copy(ROOT / "configs" / name, d / name)
    cell = load_cell(d / "spec_example.xml")
    w = cell.workspaces
    for a, b in ((1, 2), (2, 3), (3, 1)):
        route = plan_route(cell, np.r_[w.centre(a), 0, 180, 0], np.r_[w.centre(b), 0, 180, 0],
                           RouteOptions(k=1))
        (d / f"legal_{a}{b}.prg").write_text(emit_program(route, robot_name="ROBOT"))
    (d / "illegal.prg").write_text(ILLEGAL)
    (d / "broken.prg").write_text(BROKEN)
    return d


def mixed_lines(n: int = 100, seed: int = 7, robot: bool = True) -> list[str]:
    """``n`` job lines: routes (robot-verified and TCP-only, some without a route, some bad),
    checks (legal, illegal, broken), validations, and lines that are not jobs at all.
    ``robot=False``: only the bare-XML cells (the tests of the engine's bookkeeping need many
    jobs, not the robot's checks, which cost ~1 s a route)."""
    cells = CELLS if robot else ("spec_example.xml", "intersecting.xml")
    rng = np.random.default_rng(seed)
    bad = [
        "{not json",
        json.dumps({"kind": "validate", "cell": "spec_example.xml"}),               # no id
        json.dumps({"id": "x-kind", "kind": "teleport", "cell": "spec_example.xml"}),
        json.dumps({"id": "x-key", "kind": "route", "cell": "spec_example.xml", "to_ws": 1,
                    "tcp-only": True}),
        json.dumps({"id": "x-type", "kind": "route", "cell": "spec_example.xml", "to_ws": "1"}),
        json.dumps({"id": "x-missing", "kind": "validate", "cell": "no_such_cell.toml"}),
        json.dumps({"id": "x-ws", "kind": "route", "cell": "spec_example.xml", "from_ws": 9,
                    "to_ws": 1}),
        json.dumps({"id": "x-prog", "kind": "check", "cell": "spec_example.xml",
                    "program": "broken.prg"}),
        json.dumps({"id": "x-noprog", "kind": "check", "cell": "spec_example.xml",
                    "program": "nothing_here.prg"}),
        "[1, 2, 3]",
        json.dumps({"id": "j0003", "kind": "validate", "cell": "spec_example.xml"}),  # duplicate
    ]
    lines = []
    for i in range(n - len(bad)):
        u = rng.random()
        cell = cells[int(rng.integers(len(cells)))]
        if u < 0.55:
            a, b = (int(x) for x in rng.integers(1, 4, size=2))
            job = {"kind": "route", "cell": cell, "from_ws": a, "to_ws": b, "k": int(rng.choice([1, 3]))}
            if rng.random() < 0.2:
                job["tcp_only"] = True
            if rng.random() < 0.1:
                job["active"] = [1, 3]
        elif u < 0.8:
            prog = str(rng.choice(["legal_12.prg", "legal_23.prg", "legal_31.prg", "illegal.prg"]))
            job = {"kind": "check", "cell": "spec_example.xml", "program": prog}
            if prog == "illegal.prg":
                job["start"] = "#{500, 0, 0, 0, 0, 0}"
        else:
            job = {"kind": "validate", "cell": cell}
        lines.append(json.dumps({"id": f"j{i:04d}", **job}))
    for k, line in enumerate(bad):
        lines.insert(5 + 8 * k, line)
    return lines


def write_jobs(folder: Path, lines, name="jobs.jsonl") -> Path:
    p = folder / name
    p.write_text("\n".join(lines) + "\n")
    return p


def results(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def stripped(path: Path) -> list[str]:
    out = []
    for r in results(path):
        for k in TIMING_FIELDS:
            r.pop(k)
        out.append(json.dumps(r, sort_keys=True))
    return sorted(out)


def keys(path: Path) -> Counter:
    return Counter(batch.result_key(r) for r in results(path))


@pytest.fixture(scope="module")
def local_run(folder):
    """The 100 mixed jobs on the local engine, run once for the tests that read them."""
    jobs = write_jobs(folder, mixed_lines())
    out = folder / "local.jsonl"
    summary = run_batch(jobs, out, engine="local", workers=2)
    return jobs, out, summary


def test_local_engine_every_job_has_a_result(local_run):
    jobs, out, summary = local_run
    assert summary.complete and summary.done == 100 and summary.skipped == 0
    res = results(out)
    assert len(res) == 100 and all(c == 1 for c in keys(out).values())
    statuses = Counter(r["status"] for r in res)
    assert statuses["ok"] > 50 and statuses["refused"] and statuses["no_route"]  # "illegal" before issue 13
    assert statuses["failed"] == 0
    assert summary.counts == dict(statuses)
    route = next(r for r in res if r["kind"] == "route" and r["status"] == "ok"
                 and r["workspaces"] == [1, 2, 3])
    assert route["length_mm"] > 0 and len(route["moves"]) >= 3 and route["worker"]
    legal = next(r for r in res if r["kind"] == "check" and r["status"] == "ok")
    assert legal["legal"] and legal["first_refused"] is None
    illegal = next(r for r in res if r["status"] == "refused")
    assert illegal["first_refused"]["line"] == 4 and "rule 13" in illegal["first_refused"]["reason"]
    valid = next(r for r in res if r["kind"] == "validate" and r["status"] == "ok")
    assert valid["workspaces"] == [1, 2, 3] and len(valid["links"]) == 4


def test_bad_jobs_get_coded_results(local_run):
    _, out, _ = local_run
    res = results(out)
    by_id = {r["id"]: r for r in res if r["id"] is not None}
    code = {k: by_id[k]["error"]["code"] for k in
            ("x-kind", "x-key", "x-type", "x-missing", "x-ws", "x-prog", "x-noprog")}
    assert code == {"x-kind": 701, "x-key": 701, "x-type": 701, "x-missing": 100, "x-ws": 503,
                    "x-prog": 405, "x-noprog": 100}
    assert "'tcp-only'" in by_id["x-key"]["error"]["message"]
    nulls = [r for r in res if r["id"] is None]
    assert len(nulls) == 4 and all(r["error"]["code"] == 701 for r in nulls)
    assert any("duplicate id 'j0003'" in r["error"]["message"] for r in nulls)
    assert by_id["j0003"]["kind"] == "route" and by_id["j0003"]["line"] == 4  # the first one ran
    assert all(r["status"] == "error" for r in by_id.values() if str(r["id"]).startswith("x-"))


def test_read_jobs_resolves_paths_and_flags_lines(tmp_path):
    p = write_jobs(tmp_path, [
        json.dumps({"id": 1, "kind": "check", "cell": "a.xml", "program": "p/q.prg"}),
        json.dumps({"id": "1", "kind": "validate", "cell": "/abs/b.xml"}),   # "1" is not 1
        "", "// a comment",
        json.dumps({"id": 1, "kind": "validate", "cell": "a.xml"}),
        json.dumps({"id": True, "kind": "validate", "cell": "a.xml"}),
        json.dumps({"id": "r", "kind": "route", "cell": "a.xml", "start": "#{1,2,3,0,0,0}"}),
        json.dumps({"id": "k", "kind": "route", "cell": "a.xml", "to_ws": 2, "k": 1.5}),
    ])
    jobs, bad = read_jobs(p)
    assert [j.id for j in jobs] == [1, "1"]
    assert jobs[0].cell == str(tmp_path / "a.xml")
    assert jobs[0].args["program"] == str(tmp_path / "p" / "q.prg")
    assert jobs[1].cell == "/abs/b.xml"
    assert [(b.line, b.error.code) for b in bad] == [(5, 701), (6, 701), (7, 701), (8, 701)]
    assert "duplicate id 1" in bad[0].error.message
    assert "needs \"goal\" or \"to_ws\"" in bad[2].error.message
    assert "'k' must be an integer" in bad[3].error.message


def test_resume_after_a_stop_runs_each_id_once(folder):
    jobs = write_jobs(folder, mixed_lines(80, seed=5, robot=False), "resume_jobs.jsonl")
    out = folder / "resume.jsonl"
    first = run_batch(jobs, out, workers=2, limit=23)
    assert not first.complete and first.done == 23 and len(results(out)) == 23
    second = run_batch(jobs, out, workers=2)
    assert second.complete and second.skipped == 23 and second.done == 57
    assert len(results(out)) == 80 and all(c == 1 for c in keys(out).values())
    third = run_batch(jobs, out, workers=2)  # nothing left: no worker is even started
    assert third.done == 0 and third.skipped == 80 and third.workers == 0


def test_torn_last_line_is_redone(folder, local_run):
    jobs, ref, _ = local_run
    out = folder / "torn.jsonl"
    data = ref.read_bytes()
    lines = data.splitlines(keepends=True)
    out.write_bytes(b"".join(lines[:-1]) + lines[-1][: len(lines[-1]) // 2])  # no newline
    done, keep, warnings = read_done(out)
    assert len(done) == 99 and keep == len(b"".join(lines[:-1])) and not warnings
    s = run_batch(jobs, out, workers=0)  # in this process: the resume logic is the driver's
    assert s.done == 1 and stripped(out) == stripped(ref)
    # a last line that ends in a newline but is not JSON is cut away just the same
    out.write_bytes(b"".join(lines[:-1]) + b'{"id": "j0\n')
    s = run_batch(jobs, out, workers=0)
    assert s.done == 1 and stripped(out) == stripped(ref)
    assert out.read_bytes().endswith(b"}\n")


def test_killed_batch_completes_on_rerun(folder):
    jobs = write_jobs(folder, mixed_lines(60, seed=11, robot=False), "kill_jobs.jsonl")
    out = folder / "killed.jsonl"
    code = ("import sys; from planner.cli import main; "
            "sys.exit(main(['batch', sys.argv[1], '--out', sys.argv[2], '--workers', '2']))")
    proc = subprocess.Popen([sys.executable, "-c", code, str(jobs), str(out)],
                            start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None:
            if out.exists() and out.read_bytes().count(b"\n") >= 25:
                break
            time.sleep(0.02)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)  # the driver and its workers, mid-batch
        proc.wait(timeout=10)
    got = out.read_bytes().count(b"\n")
    assert 25 <= got < 60, "the batch was not interrupted mid-way"
    s = run_batch(jobs, out, workers=2)
    assert s.complete and s.skipped + s.done == 60
    assert len(results(out)) == 60 and all(c == 1 for c in keys(out).values())


CRASH_LINES = [json.dumps({"id": f"c{i}", "kind": "route", "cell": "spec_example.xml",
                           "from_ws": 1 + i % 3, "to_ws": 1 + (i + 1) % 3}) for i in range(8)]
CRASH_LINES.insert(3, json.dumps({"id": "crash-me", "kind": "validate", "cell": "spec_example.xml"}))


def _check_crash_results(out: Path):
    res = {r["id"]: r for r in results(out)}
    assert len(res) == 9
    assert res["crash-me"]["status"] == "failed" and res["crash-me"]["error"]["code"] == 702
    assert "2 time(s)" in res["crash-me"]["error"]["message"]
    assert all(r["status"] == "ok" for k, r in res.items() if k != "crash-me")


def test_job_that_kills_its_worker_is_reported_local(folder, monkeypatch):
    monkeypatch.setenv(CRASH_ENV, "crash-me")
    jobs = write_jobs(folder, CRASH_LINES, "crash_jobs.jsonl")
    out = folder / "crash_local.jsonl"
    s = run_batch(jobs, out, workers=2, retries=1)
    assert s.complete and s.counts == {"ok": 8, "failed": 1}
    _check_crash_results(out)


def test_worker_cache_loads_a_cell_once(folder):
    batch.clear_cache()
    jobs, _ = read_jobs(write_jobs(folder, [
        json.dumps({"id": i, "kind": "route", "cell": "ur5_cell.toml", "from_ws": 1, "to_ws": 3,
                    "k": 1}) for i in range(3)], "cache_jobs.jsonl"))
    first = [batch.execute(j) for j in jobs]
    assert all(r["status"] == "ok" for r in first)
    assert batch.cache_stats() == {"hits": 2, "loads": 1, "robots": 1}
    path = folder / "ur5_cell.toml"
    # edited: loaded anew (issue 16: the cache is keyed by content, so the edit must change it)
    path.write_text(path.read_text() + "# edited\n")
    batch.execute(jobs[0])
    assert batch.cache_stats()["loads"] == 2


def test_cli_summary_and_quiet_stderr(folder, capsys):
    jobs = write_jobs(folder, mixed_lines(30, seed=3, robot=False)[:20], "cli_jobs.jsonl")
    out = folder / "cli.jsonl"
    assert main(["batch", str(jobs), "--out", str(out), "--workers", "1"]) == 0
    o, e = capsys.readouterr()
    assert e == ""  # no progress bar when stderr is not a terminal
    assert o.startswith("batch complete: 20 job(s) run") and "jobs/s on local" in o
    assert main(["batch", str(jobs), "--out", str(out), "--json"]) == 0
    o, e = capsys.readouterr()
    summary = json.loads(o)
    assert summary["skipped"] == 20 and summary["done"] == 0 and summary["complete"]


def test_bad_batch_input_exit_2(folder, capsys):
    code = main(["batch", str(folder / "nope.jsonl"), "--out", str(folder / "x.jsonl")])
    _, err = capsys.readouterr()
    assert code == 2 and "E100" in err and "Traceback" not in err
    code = main(["batch", str(folder / "cli_jobs.jsonl"), "--out", str(folder / "x.jsonl"),
                 "--address", "auto"])
    _, err = capsys.readouterr()
    assert code == 2 and "E703" in err and "--engine ray" in err


def test_ray_not_installed_is_703(folder, monkeypatch, capsys):
    jobs = write_jobs(folder, CRASH_LINES[:2], "noray_jobs.jsonl")
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    code = main(["batch", str(jobs), "--out", str(folder / "noray.jsonl"), "--engine", "ray"])
    _, err = capsys.readouterr()
    assert code == 2 and "E703" in err and "pip install 'wspc-planner[ray]'" in err
    assert not (folder / "noray.jsonl").exists()


def test_unreachable_ray_address_exit_2(folder):
    pytest.importorskip("ray")
    jobs = write_jobs(folder, CRASH_LINES[:2], "addr_jobs.jsonl")
    out = folder / "addr.jsonl"
    for address in ("127.0.0.1:9", "ray://127.0.0.1:9"):
        proc = subprocess.run([sys.executable, "-c", "from planner.cli import entry; entry()",
                               "batch", str(jobs), "--out", str(out), "--engine", "ray",
                               "--address", address], capture_output=True, text=True, timeout=60)
        assert proc.returncode == 2, proc.stderr
        assert "E703" in proc.stderr and "Traceback" not in proc.stderr + proc.stdout
        assert not out.exists()  # no work started


# --- Ray: one local cluster of two CPUs for the module (xdist_group: one worker runs these, so
# the suite starts the cluster once; every test that starts Ray is in the group "ray", so no two
# clusters start at once on 2 cores; `make test` uses --dist loadgroup) -------------------------

HANG_ID = "hang-me"


@pytest.fixture(scope="module")
def ray_local():
    ray = pytest.importorskip("ray")
    import logging

    # The workers inherit these: the job with the id CRASH_ENV names kills its worker, the one
    # HANG_ENV names never returns.
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False,
             logging_level=logging.WARNING,
             runtime_env={"env_vars": {CRASH_ENV: "crash-me", batch.HANG_ENV: HANG_ID}})
    try:
        yield ray
    finally:
        ray.shutdown()


@pytest.mark.ray
@pytest.mark.xdist_group("ray")
def test_ray_engine_same_results_as_local(folder, local_run, ray_local):
    jobs, ref, _ = local_run
    out = folder / "ray.jsonl"
    s = run_batch(jobs, out, engine="ray")
    assert s.complete and s.engine == "ray" and s.workers == 2
    assert stripped(out) == stripped(ref)  # the 100 mixed jobs: the same as local
    assert ray_local.is_initialized()  # a cluster it did not start is left running


@pytest.mark.ray
@pytest.mark.xdist_group("ray")
def test_job_that_kills_its_worker_is_reported_ray(folder, ray_local):
    crash_jobs = write_jobs(folder, CRASH_LINES, "crash_jobs_ray.jsonl")
    out = folder / "crash_ray.jsonl"
    s = run_batch(crash_jobs, out, engine="ray", retries=1)
    assert s.complete and s.counts == {"ok": 8, "failed": 1}
    _check_crash_results(out)


@pytest.mark.ray
@pytest.mark.xdist_group("ray")
def test_hung_job_on_ray_becomes_a_706_row(folder, ray_local):
    lines = [json.dumps({"id": jid, "kind": "route", "cell": "spec_example.xml", "from_ws": 1,
                         "to_ws": 3, "tcp_only": True}) for jid in ("r000", HANG_ID, "r002", "r003")]
    out = folder / "hang_ray.jsonl"
    s = run_batch(write_jobs(folder, lines, "hang_jobs_ray.jsonl"), out, engine="ray", workers=2,
                  retries=0, limits=batch.JobLimits(time_s=8.0))
    got = {r["id"]: r for r in results(out)}
    assert s.complete and len(got) == 4
    assert got[HANG_ID]["status"] == "failed" and got[HANG_ID]["error"]["code"] == 706
    assert all(r["status"] == "ok" for k, r in got.items() if k != HANG_ID), \
        [r["error"] for k, r in got.items() if k != HANG_ID and r["status"] != "ok"]
