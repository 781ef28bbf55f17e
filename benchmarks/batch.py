"""Batch throughput: the same job list on the local process pool and on a local Ray cluster.

The jobs are what a batch user sends: robot-verified routes (FCL + IK) between the workspaces
of the bundled UR5 cells, TCP-only routes on the bare XML sets, program checks and validations,
in a fixed seeded mix.

* ``batch_jobs_per_s_local`` / ``_ray``: jobs / wall time of the whole ``run_batch``, worker
  (and, for Ray, cluster) start-up included: what a user waits for.
* ``*_steady``: jobs / time from the first tenth of the results to the last, start-up
  excluded: the engine's own overhead against ``batch_jobs_per_s_ideal`` = workers * 1000 / ``batch_job_ms_mean``
  (the mean time a job spends in its worker).
* ``batch_results_identical``: both engines gave the same results (timing fields ignored).

Ray not installed: its figures are None.
"""
from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CELLS = {"ur5_cell.toml": 3, "intersecting_cell.toml": 3, "spec_example.xml": 3,
         "intersecting.xml": 3}


def _programs(folder: Path) -> list[str]:
    """A few legal route programs on the spec example (written by the router)."""
    from planner.rules.validation import load_cell
    from planner.routing.program import emit_program
    from planner.routing.router import RouteOptions, plan_route

    cell = load_cell(folder / "spec_example.xml")
    names = []
    for a, b in ((1, 2), (2, 3), (3, 1), (1, 3)):
        w = cell.workspaces
        route = plan_route(cell, np.r_[w.centre(a), 0, 180, 0], np.r_[w.centre(b), 0, 180, 0],
                           RouteOptions(k=1))
        name = f"route_{a}_{b}.prg"
        (folder / name).write_text(emit_program(route, robot_name=cell.robot_name))
        names.append(name)
    return names


def make_jobs(folder: Path, n: int, seed: int = 0) -> Path:
    """Write ``n`` valid mixed jobs (about 60 % routes, 25 % checks, 15 % validations) and the
    cells they use into ``folder``; returns the jobs file."""
    for name in list(CELLS) + ["ur5_cell_blocked.toml"]:
        shutil.copy(ROOT / "configs" / name, folder / name)
    progs = _programs(folder)
    rng = np.random.default_rng(seed)
    lines = []
    for i in range(n):
        u = rng.random()
        cell = list(CELLS)[int(rng.integers(len(CELLS)))]
        if u < 0.6:
            a, b = (int(x) for x in rng.integers(1, CELLS[cell] + 1, size=2))
            job = {"kind": "route", "cell": cell, "from_ws": a, "to_ws": b, "k": int(rng.choice([1, 3]))}
        elif u < 0.85:
            job = {"kind": "check", "cell": "spec_example.xml", "program": str(rng.choice(progs))}
        else:
            job = {"kind": "validate", "cell": cell}
        lines.append(json.dumps({"id": f"j{i:05d}", **job}))
    path = folder / "jobs.jsonl"
    path.write_text("\n".join(lines) + "\n")
    return path


def _strip(path: Path) -> list[str]:
    from planner.batch.engine import TIMING_FIELDS

    out = []
    for line in path.read_text().splitlines():
        r = json.loads(line)
        for k in TIMING_FIELDS:
            r.pop(k, None)
        out.append(json.dumps(r, sort_keys=True))
    return sorted(out)


def _steady(stamps: list[float]) -> float | None:
    """Jobs per second over the results after the first tenth (start-up and the first chunks,
    which Ray returns in bursts, excluded)."""
    k = len(stamps) // 10
    if len(stamps) - k < 2 or stamps[-1] <= stamps[k]:
        return None
    return round((len(stamps) - 1 - k) / (stamps[-1] - stamps[k]), 1)


def run(quick: bool) -> dict:
    from planner.batch.engine import run_batch

    n = 150 if quick else 1000
    workers = min(os.cpu_count() or 1, 4)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        jobs = make_jobs(folder, n)
        out_local = folder / "local.jsonl"
        t0 = time.perf_counter()
        stamps: list[float] = []
        s_local = run_batch(jobs, out_local, engine="local", workers=workers,
                            on_result=lambda r: stamps.append(time.perf_counter()))
        t_local = time.perf_counter() - t0
        steady_local = _steady(stamps)
        job_ms = [json.loads(x)["elapsed_s"] * 1000 for x in out_local.read_text().splitlines()]
        res = {"batch_jobs": n, "batch_workers": workers,
               "batch_jobs_per_s_local": round(n / t_local, 1),
               "batch_jobs_per_s_local_steady": steady_local,
               "batch_job_ms_mean": round(float(np.mean(job_ms)), 2),
               "batch_jobs_per_s_ideal": round(workers * 1000 / float(np.mean(job_ms)), 1),
               "batch_jobs_per_s_ray": None, "batch_jobs_per_s_ray_steady": None,
               "batch_results_identical": None}
        assert s_local.complete
        try:
            import ray  # noqa: F401
        except ImportError:
            return res
        out_ray = folder / "ray.jsonl"
        t0 = time.perf_counter()
        stamps = []
        s_ray = run_batch(jobs, out_ray, engine="ray", workers=workers,
                          on_result=lambda r: stamps.append(time.perf_counter()))
        t_ray = time.perf_counter() - t0
        assert s_ray.complete
        res["batch_jobs_per_s_ray"] = round(n / t_ray, 1)
        res["batch_jobs_per_s_ray_steady"] = _steady(stamps)
        res["batch_results_identical"] = _strip(out_local) == _strip(out_ray)
        return res


if __name__ == "__main__":  # pragma: no cover
    print(json.dumps(run(quick=os.environ.get("QUICK", "1") == "1"), indent=2))
