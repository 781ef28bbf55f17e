"""Our router against the two published solvers for paths through collections of boxes.

``python -m benchmarks.peers [--quick]`` (needs the optional extra ``wspc-planner[peers]``:
``fastpathplanning`` and ``drake``). Writes its keys (``peer_*``) into ``benchmarks/out/results.json``
(the other keys are kept) and the plot ``benchmarks/out/peers.png``.

Problems: ``benchmarks.peer_problems`` — axis-aligned boxes from our own generator, no links,
start and goal in different boxes of one connected component; 8, 16, 64, 256, 1,000 boxes.

Solvers, and what their times are:

* **ours**: ``planner.routing.router`` with ``RouteOptions(k=K, max_workspaces=None,
  orientation="keep")``. *build* = ``route_graph`` on a fresh copy of the set (intersection
  test, representative crossing points, point graph); *query* = ``plan_route`` on the built
  graph (A* search, ``k`` alternatives, conic refinement of the crossing points with Clarabel,
  rounding to 0.001 mm, the legality re-check). K = 3 (the product default) is the headline;
  K = 1 (search + one refinement) is reported alongside.
* **fpp** (fastpathplanning, Marcucci et al.): its polygonal phase, as ``fpp.plan`` runs it
  before the smooth phase. *pre* = ``SafeSet(L, U)`` (box intersections, line graph,
  representative points by one SOCP through cvxpy/Clarabel); *query* = ``G.shortest_path(goal)``
  + the returned planner on the start + ``polygonal.iterative_planner`` (the box-sequence
  improvement loop, one cvxpy/Clarabel SOCP per iteration). The smooth (Bezier) phase is not
  run: it solves a different problem (smooth trajectories), not the shortest polyline.
* **gcs** (Drake ``GcsTrajectoryOptimization``): ``AddRegions(boxes, order=1)`` (edges from the
  pairwise intersections Drake computes), a ``Point`` source and target subgraph of order 0
  joined to the boxes by ``AddEdges``, ``AddPathLengthCost()``; *build* = all of that; *query*
  = ``SolvePath(source, target, options)`` with Drake's documented defaults made explicit —
  convex relaxation, preprocessing, 5 rounded paths — and Clarabel as the solver for every
  phase (the MOSEK wheel is installed with drake but has no licence here). Drake gets the boxes
  in metres (mm / 1000): in mm its relaxation + rounding returned clearly longer paths. The
  whole GCS program is per query (the start and goal are vertices), so its build is not
  reusable across queries the way ours and fpp's preprocessing are. It runs in a worker
  process, killed after ``GCS_CAP_S`` seconds; after a timeout the rest of that size and every
  larger size are skipped (recorded with the reason).

*total* = build + query (one query from nothing); *query-only* = the per-query cost once the
box set has been prepared (ours: graph built; fpp: SafeSet built; gcs: program built).
``peer_time_ratio_*`` = our total / the peer's total; ``peer_query_ratio_*`` = our query /
the peer's query; medians over the seeds of the per-problem ratios (< 1: we are faster).
``peer_length_ratio_N`` = our length / the shortest legal peer length, median over seeds
(``peer_length_ratio_worst_N``: the largest). Every path — ours and the peers' — is checked
(``peer_problems.path_violations``: ends at start and goal, every segment inside the union of
the boxes, exact test) before it is compared; an illegal path is counted and left out.
Small problems are timed best of 3 (noisy shared machine); 256 and 1,000 boxes once.
"""
from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from planner.plot.figures import save_figure
from planner.routing.router import RouteOptions, plan_route, route_graph
from planner.model.workspace import WorkspaceSet

from . import peer_problems as pp

HERE = Path(__file__).resolve().parent
#: Outputs go to the untracked benchmarks/out/ (the README table is updated from it by hand).
OUT = HERE / "out"
RESULTS = OUT / "results.json"
PNG = OUT / "peers.png"
SIZES = (8, 16, 64, 256, 1000)
#: The full run (not --quick) adds this size, one seed: ours, and fpp in a worker process killed
#: after FPP_CAP_S (its preprocessing took ~1 min at 1,000 boxes); GCS is skipped there.
LARGE = 10_000
FPP_CAP_S = 600.0
K = 3
GCS_SCALE = 1e-3  # mm -> m for Drake
GCS_ROUNDED_PATHS = 5


def _versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for name in ("fastpathplanning", "drake", "cvxpy", "clarabel", "wspc-planner"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = None
    return out


def _best(fn, repeat: int):
    """(best wall time s, result of the last call)."""
    best, res = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = fn()
        best = min(best, time.perf_counter() - t0)
    return best, res


# ---------------------------------------------------------------------------------------------
# ours
# ---------------------------------------------------------------------------------------------

def solve_ours(problem: pp.PeerProblem, k: int, repeat: int = 1) -> dict:
    opts = RouteOptions(k=k, max_workspaces=None, orientation="keep")
    base = problem.wset

    def build():
        w = WorkspaceSet(base.workspaces, base.convention, base.source)  # nothing cached yet
        route_graph(w, opts)
        return w

    t_build, wset = _best(build, repeat)
    s, g = problem.pose(problem.start), problem.pose(problem.goal)
    try:
        t_query, route = _best(lambda: plan_route(wset, s, g, opts), repeat)
    except Exception as exc:  # reported, never hidden
        return {"ok": False, "error": f"{type(exc).__name__}: {exc}", "build_s": t_build}
    P = np.array([route.moves[0].start[:3]] + [m.end[:3] for m in route.moves]) if route.moves \
        else np.array([s[:3], g[:3]])
    return {"ok": True, "build_s": t_build, "query_s": t_query, "points": P,
            "length": float(route.length_mm), "refined": bool(route.refined)}


# ---------------------------------------------------------------------------------------------
# fastpathplanning (polygonal phase)
# ---------------------------------------------------------------------------------------------

def solve_fpp(problem: pp.PeerProblem, repeat: int = 1) -> dict:
    return _fpp_solve(problem.lo, problem.hi, problem.start, problem.goal, repeat)


def _fpp_solve(lo, hi, start, goal, repeat: int = 1) -> dict:
    import fastpathplanning as fpp
    from fastpathplanning.polygonal import iterative_planner

    t_pre, S = _best(lambda: fpp.SafeSet(lo, hi, verbose=False), repeat)

    def query():
        planner, _ = S.G.shortest_path(goal)
        seq, _, _ = planner(start)
        if seq is None:
            raise RuntimeError("fpp's discrete planner found no box sequence")
        return iterative_planner(S.B, start, goal, seq, verbose=False)

    try:
        t_query, (seq, traj, length, _) = _best(query, repeat)
    except Exception as exc:
        return {"ok": False, "error": f"{type(exc).__name__}: {exc}", "build_s": t_pre}
    P = np.asarray(traj, dtype=float)
    return {"ok": True, "build_s": t_pre, "query_s": t_query, "points": P,
            "length": pp.polyline_length(P), "boxes_in_sequence": len(seq)}


# ---------------------------------------------------------------------------------------------
# Drake GCS (worker process, killed at the cap)
# ---------------------------------------------------------------------------------------------

def _gcs_solve(lo, hi, start, goal) -> dict:
    from pydrake.geometry.optimization import GraphOfConvexSetsOptions, HPolyhedron, Point
    from pydrake.planning import GcsTrajectoryOptimization
    from pydrake.solvers import ClarabelSolver

    s = GCS_SCALE
    t0 = time.perf_counter()
    gcs = GcsTrajectoryOptimization(3)
    boxes = gcs.AddRegions([HPolyhedron.MakeBox(l * s, u * s) for l, u in zip(lo, hi)], order=1)
    source = gcs.AddRegions([Point(np.asarray(start) * s)], order=0)
    target = gcs.AddRegions([Point(np.asarray(goal) * s)], order=0)
    gcs.AddEdges(source, boxes)
    gcs.AddEdges(boxes, target)
    gcs.AddPathLengthCost()
    t_build = time.perf_counter() - t0
    opts = GraphOfConvexSetsOptions()
    opts.convex_relaxation = True
    opts.preprocessing = True
    opts.max_rounded_paths = GCS_ROUNDED_PATHS
    opts.solver = ClarabelSolver()
    opts.restriction_solver = ClarabelSolver()
    opts.preprocessing_solver = ClarabelSolver()
    t0 = time.perf_counter()
    traj, result = gcs.SolvePath(source, target, opts)
    t_solve = time.perf_counter() - t0
    if not result.is_success():
        return {"ok": False, "error": f"SolvePath: {result.get_solution_result()}",
                "build_s": t_build, "query_s": t_solve}
    # Every control point of every segment, in order (order 1: the segment's two ends).
    P = np.vstack([np.asarray(traj.segment(i).control_points(), dtype=float).T
                   for i in range(traj.get_number_of_segments())]) / s
    return {"ok": True, "build_s": t_build, "query_s": t_solve, "points": P,
            "length": pp.polyline_length(P), "edges": len(boxes.Edges())}


def _gcs_worker(conn, solve=None) -> None:  # pragma: no cover - runs in the worker process
    if solve is None:
        import logging

        import pydrake.common  # noqa: F401  (installs the logging bridge first)

        logging.getLogger("drake").setLevel(logging.WARNING)
    solve = solve or _gcs_solve
    while True:
        job = conn.recv()
        if job is None:
            return
        try:
            conn.send(solve(*job))
        except Exception as exc:
            conn.send({"ok": False, "error": f"{type(exc).__name__}: {exc}"})


class GcsRunner:
    """One worker process running Drake (or ``solve``, e.g. ``_fpp_solve``); a job over the
    cap kills it (by its own pid) and the next job starts a new one."""

    def __init__(self, cap_s: float, solve=None):
        self.cap_s = cap_s
        self.solve_fn = solve
        self.ctx = mp.get_context("spawn")
        self.proc = None
        self.conn = None

    def _start(self) -> None:
        parent, child = self.ctx.Pipe()
        self.proc = self.ctx.Process(target=_gcs_worker, args=(child, self.solve_fn), daemon=True)
        self.proc.start()
        self.conn = parent
        # Warm up (imports, first solve) outside the timed jobs.
        self.conn.send((np.array([[0.0, 0, 0], [50, 0, 0]]), np.array([[100.0, 100, 100],
                        [150, 100, 100]]), np.array([10.0, 50, 50]), np.array([140.0, 50, 50])))
        if not self.conn.poll(120):
            raise RuntimeError("the Drake worker did not start within 120 s")
        self.conn.recv()

    def solve(self, problem: pp.PeerProblem) -> dict:
        if self.proc is None or not self.proc.is_alive():
            self._start()
        self.conn.send((problem.lo, problem.hi, problem.start, problem.goal))
        if self.conn.poll(self.cap_s):
            return self.conn.recv()
        self.close(kill=True)
        return {"ok": False, "timeout": True, "error": f"over the {self.cap_s:.0f} s cap"}

    def close(self, kill: bool = False) -> None:
        if self.proc is None:
            return
        if kill:
            self.proc.kill()
        else:
            try:
                self.conn.send(None)
            except OSError:
                pass
        self.proc.join(10)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join()
        self.proc = None


# ---------------------------------------------------------------------------------------------
# The run
# ---------------------------------------------------------------------------------------------

def _check(problem: pp.PeerProblem, res: dict) -> dict:
    if res.get("ok"):
        bad = pp.path_violations(problem, res["points"])
        res["legal"] = not bad
        if bad:
            res["violations"] = bad[:3]
    else:
        res["legal"] = False
    return res


def _warm_up() -> None:
    """First calls pay imports and cvxpy/Clarabel set-up: spend them outside the timings (and
    numba's start-up for our compiled search, as a long-running planning process would)."""
    from planner import routing

    routing.warm()  # every routing kernel: search, legality re-check, corner solver
    p = pp.make_problem(8, 999)
    solve_ours(p, K)
    solve_fpp(p)


def _med(xs):
    xs = [x for x in xs if x is not None]
    return statistics.median(xs) if xs else None


def _r(x, nd=3):
    return None if x is None else round(float(x), nd)


def run(quick: bool, log=print, png: Path = PNG) -> dict:
    sizes = SIZES if quick else SIZES + (LARGE,)
    seeds = {n: (2 if quick else 5) for n in sizes}
    seeds[LARGE] = 1
    if quick:
        seeds[1000] = 1
    cap = 30.0 if quick else 60.0
    _warm_up()
    gcs = GcsRunner(cap)
    gcs_skip: str | None = None
    table: dict = {}
    from .run import machine

    out: dict = {"peer_versions": _versions(), "peer_machine": machine(), "peer_k": K,
                 "peer_gcs_options": {"convex_relaxation": True, "preprocessing": True,
                                      "max_rounded_paths": GCS_ROUNDED_PATHS,
                                      "solver": "Clarabel", "units": "m",
                                      "cap_s": cap}}
    try:
        for n in sizes:
            rows = []
            for seed in range(seeds[n]):
                prob = pp.make_problem(n, seed)
                rep = 3 if n <= 64 else 1
                row = {"seed": seed, "component": prob.component, "hops": prob.hops}
                row["ours"] = _check(prob, solve_ours(prob, K, rep))
                row["ours_k1"] = _check(prob, solve_ours(prob, 1, rep))
                if n == LARGE:  # in a worker, killed at its cap (its own pid)
                    runner = GcsRunner(FPP_CAP_S, _fpp_solve)
                    try:
                        row["fpp"] = _check(prob, runner.solve(prob))
                    finally:
                        runner.close(kill=True)
                    if gcs_skip is None:
                        gcs_skip = f"not run at n={n} (ours and fpp only at this size)"
                else:
                    row["fpp"] = _check(prob, solve_fpp(prob, rep))
                if gcs_skip is None:
                    row["gcs"] = _check(prob, gcs.solve(prob))
                    if row["gcs"].get("timeout"):
                        gcs_skip = f"over the {cap:.0f} s cap at n={n} (seed {seed})"
                else:
                    row["gcs"] = {"ok": False, "skipped": gcs_skip, "legal": False}
                rows.append(row)
                log(_row_line(n, row))
            table[n] = rows
    finally:
        gcs.close()
    out.update(_summarise(table, gcs_skip))
    _plot(out["peer_table"], Path(png), gcs_skip)
    out["peers_png"] = Path(png).name
    return out


def _row_line(n, row) -> str:
    def f(r):
        if not r.get("ok"):
            return "skipped" if r.get("skipped") else ("TIMEOUT" if r.get("timeout") else "FAIL")
        flag = "" if r["legal"] else " ILLEGAL"
        return f"{r['length']:.2f} mm {1e3 * r['build_s']:.1f}+{1e3 * r['query_s']:.1f} ms{flag}"
    return (f"n={n:<4} seed={row['seed']} hops={row['hops']:<2} ours {f(row['ours'])} | k1 "
            f"{f(row['ours_k1'])} | fpp {f(row['fpp'])} | gcs {f(row['gcs'])}")


def _summarise(table: dict, gcs_skip) -> dict:
    out: dict = {}
    summary: dict = {}
    for n, rows in table.items():
        s: dict = {"problems": len(rows)}
        for who in ("ours", "ours_k1", "fpp", "gcs"):
            good = [r[who] for r in rows if r[who].get("ok") and r[who]["legal"]]
            s[f"{who}_illegal"] = sum(1 for r in rows if r[who].get("ok") and not r[who]["legal"])
            s[f"{who}_failed"] = sum(1 for r in rows if not r[who].get("ok")
                                     and not r[who].get("skipped") and not r[who].get("timeout"))
            s[f"{who}_timeouts"] = sum(1 for r in rows if r[who].get("timeout"))
            s[f"{who}_solved"] = len(good)
            s[f"{who}_build_ms"] = _r(_med([1e3 * g["build_s"] for g in good]))
            s[f"{who}_query_ms"] = _r(_med([1e3 * g["query_s"] for g in good]))
            s[f"{who}_total_ms"] = _r(_med([1e3 * (g["build_s"] + g["query_s"]) for g in good]))
        skipped = [r["gcs"]["skipped"] for r in rows if r["gcs"].get("skipped")]
        if skipped:
            s["gcs_skipped"] = skipped[0]
        for mine in ("ours", "ours_k1"):
            tr = {"fpp": [], "gcs": []}
            qr = {"fpp": [], "gcs": []}
            lr, lr_f, lr_g = [], [], []
            for r in rows:
                me = r[mine]
                if not (me.get("ok") and me["legal"]):
                    continue
                peers = {}
                for p in ("fpp", "gcs"):
                    q = r[p]
                    if q.get("ok") and q["legal"]:
                        peers[p] = q
                        tr[p].append((me["build_s"] + me["query_s"]) / (q["build_s"] + q["query_s"]))
                        qr[p].append(me["query_s"] / q["query_s"])
                if peers:
                    lr.append(me["length"] / min(q["length"] for q in peers.values()))
                if "fpp" in peers:
                    lr_f.append(me["length"] / peers["fpp"]["length"])
                if "gcs" in peers:
                    lr_g.append(me["length"] / peers["gcs"]["length"])
            tag = "" if mine == "ours" else "k1_"
            for p in ("fpp", "gcs"):
                s[f"{tag}time_ratio_{p}"] = _r(_med(tr[p]), 4)
                s[f"{tag}time_ratio_{p}_worst"] = _r(max(tr[p]), 4) if tr[p] else None
                s[f"{tag}query_ratio_{p}"] = _r(_med(qr[p]), 4)
            s[f"{tag}length_ratio"] = _r(_med(lr), 5)
            s[f"{tag}length_ratio_worst"] = _r(max(lr), 5) if lr else None
            s[f"{tag}length_ratio_best"] = _r(min(lr), 5) if lr else None
            s[f"{tag}length_ratio_fpp"] = _r(_med(lr_f), 5)
            s[f"{tag}length_ratio_gcs"] = _r(_med(lr_g), 5)
        summary[str(n)] = s
        out[f"peer_time_ratio_fpp_{n}"] = s["time_ratio_fpp"]
        out[f"peer_time_ratio_gcs_{n}"] = s["time_ratio_gcs"]
        out[f"peer_query_ratio_fpp_{n}"] = s["query_ratio_fpp"]
        out[f"peer_query_ratio_gcs_{n}"] = s["query_ratio_gcs"]
        out[f"peer_length_ratio_{n}"] = s["length_ratio"]
        out[f"peer_length_ratio_worst_{n}"] = s["length_ratio_worst"]
        out[f"peer_time_ratio_fpp_k1_{n}"] = s["k1_time_ratio_fpp"]
        out[f"peer_query_ratio_fpp_k1_{n}"] = s["k1_query_ratio_fpp"]
        out[f"peer_length_ratio_k1_{n}"] = s["k1_length_ratio"]
    out["peer_table"] = summary
    out["peer_gcs_skipped"] = gcs_skip
    out["peer_illegal_paths"] = {who: sum(s[f"{who}_illegal"] for s in summary.values())
                                 for who in ("ours", "ours_k1", "fpp", "gcs")}
    out["peer_failed_paths"] = {who: sum(s[f"{who}_failed"] for s in summary.values())
                                for who in ("ours", "ours_k1", "fpp", "gcs")}
    out["peer_gcs_timeouts"] = sum(s["gcs_timeouts"] for s in summary.values())
    return out


def _plot(summary: dict, path: Path, gcs_skip: str | None = None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), dpi=100)
    styles = {"ours": ("o-", f"ours (k={K})"), "ours_k1": ("o:", "ours (k=1)"),
              "fpp": ("s-", "fastpathplanning"), "gcs": ("^-", "Drake GCS")}
    for ax, what, title in ((axes[0], "total_ms", "one query from nothing (build + query)"),
                            (axes[1], "query_ms", "query only (set prepared)")):
        for who, (st, label) in styles.items():
            pts = [(int(n), s[f"{who}_{what}"]) for n, s in summary.items()
                   if s.get(f"{who}_{what}") is not None]
            if pts:
                ax.loglog(*zip(*pts), st, label=label)
        ax.set_xlabel("boxes")
        ax.set_ylabel("median time, ms")
        ax.set_title(title, fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
        if gcs_skip:
            ax.text(0.02, 0.98, f"Drake GCS: {gcs_skip}; larger sizes skipped",
                    transform=ax.transAxes, fontsize=7, va="top")
    fig.suptitle("Shortest path through axis-aligned boxes: ours vs fastpathplanning vs Drake GCS",
                 fontsize=10)
    fig.tight_layout()
    try:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        save_figure(fig, path, dpi=100)  # atomic, like every file we write
    finally:
        plt.close(fig)


def _print_table(out: dict) -> None:
    t = out["peer_table"]
    head = (f"{'boxes':>5} {'ours ms (b+q)':>16} {'fpp ms (p+q)':>18} {'gcs ms (b+s)':>18} "
            f"{'t/fpp':>7} {'t/gcs':>7} {'q/fpp':>7} {'q/gcs':>7} {'len/best':>9} {'worst':>8} "
            f"{'k1 q/fpp':>8} {'k1 len':>8} {'illegal o/f/g':>13}")
    print(head)
    print("-" * len(head))

    def ms(s, who):
        b, q = s[f"{who}_build_ms"], s[f"{who}_query_ms"]
        return "-" if b is None else f"{b:.1f}+{q:.1f}"

    def num(x, nd=3):
        return "-" if x is None else f"{x:.{nd}f}"

    for n, s in t.items():
        print(f"{n:>5} {ms(s, 'ours'):>16} {ms(s, 'fpp'):>18} {ms(s, 'gcs'):>18} "
              f"{num(s['time_ratio_fpp']):>7} {num(s['time_ratio_gcs']):>7} "
              f"{num(s['query_ratio_fpp']):>7} {num(s['query_ratio_gcs']):>7} "
              f"{num(s['length_ratio'], 4):>9} {num(s['length_ratio_worst'], 4):>8} "
              f"{num(s['k1_query_ratio_fpp']):>8} {num(s['k1_length_ratio'], 4):>8} "
              f"{s['ours_illegal']}/{s['fpp_illegal']}/{s['gcs_illegal']:>1}")
    if out.get("peer_gcs_skipped"):
        print(f"gcs skipped: {out['peer_gcs_skipped']}")
    print("t/x = our (build+query) / x's (build+query); q/x = query only; len/best = our length "
          f"/ shortest legal peer length (k={K}; k1 = the same with k=1); medians over seeds.")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer seeds, a few minutes")
    ap.add_argument("--out", default=str(RESULTS), help="results file to update (peer_* keys)")
    ap.add_argument("--png", default=None, help="plot file (default: peers.png next to --out)")
    args = ap.parse_args(argv)
    png = Path(args.png) if args.png else Path(args.out).resolve().parent / PNG.name
    t0 = time.perf_counter()
    out = run(args.quick, log=lambda s: print(s, file=sys.stderr, flush=True), png=png)
    out["peer_quick"] = args.quick
    out["peer_total_s"] = round(time.perf_counter() - t0, 1)
    _print_table(out)
    from planner.io.atomic import atomic_write_text

    path = Path(args.out)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        results = json.loads(path.read_text())
    except (OSError, ValueError):
        results = {}
    results = {k: v for k, v in results.items() if not k.startswith("peer_") and k != "peers_png"}
    results.update(out)
    atomic_write_text(path, json.dumps(results, indent=2) + "\n")
    print(f"wrote {path} ({len(out)} peer keys) and {png}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
