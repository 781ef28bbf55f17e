"""Robot checks on the UR5 example cell: warm-started IK, leg verification, end to end.

* ``ik_us_per_sample``: ``kinematics.ik_along_segment`` (warm start, linear extrapolation) over
  the legs, per sample (best of 5 passes), with the compiled loops (``planner.robot.warm()``: this is
  a long-running process); ``ik_interpreted_us_per_sample`` the same with the interpreted
  (Pinocchio) loop that a one-off command uses; baseline: ``solve_ik`` cold (full restart loop,
  seeded by the previous sample so that it stays on the same branch) at the same samples.
* ``verify_speedup_vs_naive``: ``verify.verify_leg`` (warm IK every 2 mm / 2 deg + continuous
  FCL with a proven bound) vs the naive check: IK from scratch every 1 mm / 1 deg and discrete
  FCL distance at every such sample (joint steps, manipulability and margin checked alike).
  Same legs; verdicts compared (``verify_verdict_disagreements``).
* ``route_full_ms_example``: ``configs/ur5_cell.toml`` end to end — parse the cell, build the
  graph (cache cleared), search, refine, IK + FCL on every move (``plan_verified_route``) and
  emit the program — median over the ordered pairs of workspace centres. The robot model and
  FCL scene (``make_context``, a URDF load) are built once per cell and timed apart
  (``robot_context_ms``). Baseline: ``plan_route`` and the naive leg check on each of its
  moves, joints chained (moves it refuses are counted, ``route_full_naive_moves_refused``).
* ``route_verify_ms_mesh`` / ``route_verify_ms_capsule`` / ``route_verify_ms_dense``: the
  robot checks alone (IK along the move + the collision check) of the moves of those verified
  routes, per route (median over the ordered pairs): the real-mesh check of the product, the
  capsule check it replaced (``baselines/capsule_check.py``, 357bc88) and the naive dense check
  (cold IK every 1 mm / 1 deg, exact mesh distances at every sample), on the same legs, the
  three interleaved in one run. ``mesh_over_capsule`` is their ratio (target <= 2), and
  ``route_full_ms_capsule`` / ``route_full_mesh_over_capsule`` the same end to end: the same
  ``plan_verified_route`` with the capsule check swapped in for the run.
"""
from __future__ import annotations

import statistics
import time
from pathlib import Path

import numpy as np

from planner import robot
from planner.robot import ik_kernel
from planner.robot import kinematics as kin
from planner.routing import router as routing
from planner.rules.validation import load_cell
from planner.model.errors import WspcError
from planner.robot.collision import clearance
from planner.routing.program import emit_program
from planner.robot.context import make_context, start_joints, verify_leg

from .baselines import capsule_check
from .harness import best_time

ROOT = Path(__file__).resolve().parents[1]
CELL = ROOT / "configs" / "ur5_cell.toml"
BLOCKED = ROOT / "configs" / "ur5_cell_blocked.toml"
DOWN = np.array([0.0, 180.0, 0.0])


def naive_verify(ctx, pose_from, pose_to, q_start, *, q_end: bool = False):
    """Baseline leg check: cold IK every 1 mm / 1 deg, discrete FCL at every sample.
    Returns the verdict (or, with ``q_end``, the last joints, None when refused)."""
    ko = ctx.options.kinematics
    fine = kin.KinematicsOptions(eef_step_mm=1.0, eef_step_deg=1.0)
    _, P, R = kin.segment_samples(pose_from, pose_to, ctx.robot.convention, fine)
    conv = ctx.robot.convention
    from planner.model import geometry as geo

    ypr = geo.euler_from_rotation(R, conv)
    q_prev = np.asarray(q_start, dtype=float)
    margin = ctx.options.collision.margin_mm
    for p, a in zip(P, ypr):
        q = kin.solve_ik(ctx.robot, np.r_[p, a], q_prev, ko)
        if q is None or np.abs(q - q_prev).max() > ko.max_joint_step_deg \
                or kin.manipulability(ctx.robot, q) < ko.min_manipulability \
                or clearance(ctx.scene, ctx.robot, q) < margin:
            return None if q_end else False
        q_prev = q
    return q_prev if q_end else True


def _legs(ctx, rng, n_random: int):
    """(pose_from, pose_to, q_start) legs: random straight legs inside each workspace."""
    wset = ctx.cell.workspaces
    legs = []
    for k in range(n_random):
        w = wset.numbers[k % len(wset)]
        i = wset.position_of(w)
        a = wset.to_world(w, rng.uniform(0.15, 0.85, 3) * wset.dims[i])
        b = wset.to_world(w, rng.uniform(0.15, 0.85, 3) * wset.dims[i])
        pa = np.r_[a, DOWN]
        pb = np.r_[b, DOWN + rng.uniform(-10, 10, 3)]
        try:
            q0 = start_joints(ctx, pa)
        except Exception:
            continue
        legs.append((pa, pb, q0))
    return legs


def _route_legs(ctx):
    """The moves of the verified routes between every ordered pair of workspace centres."""
    from planner.robot.verified_route import plan_verified_route

    legs = []
    for s, g in _centre_pairs(ctx.cell.workspaces):
        try:
            vr = plan_verified_route(ctx.cell, s, g, routing.RouteOptions(), ctx=ctx)
        except Exception:
            continue
        for m, leg in zip(vr.route.moves, vr.legs):
            legs.append((np.asarray(m.start), np.asarray(m.end), leg.q_path[0]))
    return legs


def _centre_pairs(wset):
    """(start, goal) poses, tool down, between the centres of every ordered pair of workspaces."""
    for a in wset.numbers:
        for b in wset.numbers:
            if a != b:
                yield np.r_[wset.centre(a), DOWN], np.r_[wset.centre(b), DOWN]


def _unchecked_route_legs(ctx):
    """The moves of plain ``plan_route`` routes (no robot checks) between the workspace
    centres: on the blocked cell some of them collide, so refusals are compared too."""
    legs = []
    for s, g in _centre_pairs(ctx.cell.workspaces):
        route = routing.plan_route(ctx.cell, s, g, routing.RouteOptions())
        try:
            q = start_joints(ctx, s)
        except WspcError:  # a start the robot cannot take without collision
            continue
        for m in route.moves:
            legs.append((np.asarray(m.start), np.asarray(m.end), q))
            rep = verify_leg(ctx, np.asarray(m.start), np.asarray(m.end), q)
            if not rep.ok:
                break
            q = rep.q_end
    return legs


def _end_to_end(cell_path, ctx, pairs, naive: bool):
    from planner.robot.verified_route import plan_verified_route

    ts = []
    refused = 0
    for a, b in pairs:
        t0 = time.perf_counter()
        cell = load_cell(cell_path)
        wset = cell.workspaces
        routing._CACHE.clear()
        s = np.r_[wset.centre(a), DOWN]
        g = np.r_[wset.centre(b), DOWN]
        if naive:  # the same route, each move checked the naive way, joints chained
            route = routing.plan_route(cell, s, g, routing.RouteOptions())
            q = start_joints(ctx, s)
            for m in route.moves:
                q_next = naive_verify(ctx, np.asarray(m.start), np.asarray(m.end), q, q_end=True)
                refused += q_next is None
                q = kin.solve_ik(ctx.robot, np.asarray(m.end), q) if q_next is None else q_next
        else:
            route = plan_verified_route(cell, s, g, routing.RouteOptions(), ctx=ctx).route
        emit_program(route, cell_name=cell_path.name)
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), refused


def run(quick: bool) -> dict:
    robot.warm()  # a long-running process: the compiled IK and collision loops (loaded once, ~1 s)
    rng = np.random.default_rng(5)
    t0 = time.perf_counter()
    ctx = make_context(load_cell(CELL))
    t_ctx = time.perf_counter() - t0
    ctx_b = make_context(load_cell(BLOCKED))
    legs = [(ctx, *leg) for leg in _route_legs(ctx)]
    if quick:
        legs = legs[:6]
    legs += [(ctx_b, *leg) for leg in _legs(ctx_b, rng, 4 if quick else 24)]
    legs += [(ctx_b, *leg) for leg in _unchecked_route_legs(ctx_b)][:6 if quick else None]
    # IK alone: warm-started vs cold at the same samples (one warm-up leg first: the first call
    # pays one-time costs that would weigh on the few legs of a quick run).
    c, pa, pb, q0 = legs[0]
    kin.ik_along_segment(c.robot, pa, pb, q0, c.options.kinematics)
    n_samples, t_ik, t_cold, n_cold = 0, 0.0, 0.0, 0
    n_samples = sum(len(kin.ik_along_segment(c.robot, pa, pb, q0, c.options.kinematics).s)
                    for c, pa, pb, q0 in legs)

    def all_legs():
        return [kin.ik_along_segment(c.robot, pa, pb, q0, c.options.kinematics) for c, pa, pb, q0 in legs]

    kernel, ik_kernel._KERNEL = ik_kernel._KERNEL, None  # the interpreted loop, for comparison
    try:
        t_interp = best_time(all_legs, repeat=5)
    finally:
        ik_kernel._KERNEL = kernel
    t_ik = best_time(all_legs, repeat=5)
    for c, pa, pb, q0 in legs:
        s, P, R = kin.segment_samples(pa, pb, c.robot.convention, c.options.kinematics)
        from planner.model import geometry as geo

        ypr = geo.euler_from_rotation(R, c.robot.convention)
        step = 4 if quick else 1  # the cold baseline is slow: every 4th sample in quick mode
        q_prev = np.asarray(q0, float)
        t1 = time.perf_counter()
        for p, a in list(zip(P, ypr))[::step]:
            q = kin.solve_ik(c.robot, np.r_[p, a], q_prev, c.options.kinematics)
            q_prev = q if q is not None else q_prev
            n_cold += 1
        t_cold += time.perf_counter() - t1
    us_ik = t_ik / max(n_samples, 1) * 1e6
    us_interp = t_interp / max(n_samples, 1) * 1e6
    us_cold = t_cold / max(n_cold, 1) * 1e6
    # Leg verification: ours vs naive, verdicts compared.
    t_ours = t_naive = 0.0
    disagree = refused = 0
    for c, pa, pb, q0 in legs:
        t1 = time.perf_counter()
        ok = verify_leg(c, pa, pb, q0).ok
        t_ours += time.perf_counter() - t1
        t1 = time.perf_counter()
        ok_naive = naive_verify(c, pa, pb, q0)
        t_naive += time.perf_counter() - t1
        disagree += ok != ok_naive
        refused += not ok
    wset = ctx.cell.workspaces
    pairs = [(a, b) for a in wset.numbers for b in wset.numbers if a != b]
    t_full, _ = _end_to_end(CELL, ctx, pairs, naive=False)
    mesh_vs_capsule = _mesh_vs_capsule(ctx, pairs, rounds=1 if quick else 3)
    t_full_naive, naive_refused = _end_to_end(CELL, ctx, pairs[:2] if quick else pairs, naive=True)
    return {
        "ik_us_per_sample": round(us_ik, 1),
        "ik_cold_us_per_sample": round(us_cold, 1),
        "ik_speedup_vs_cold": round(us_cold / us_ik, 1),
        "ik_interpreted_us_per_sample": round(us_interp, 1),
        "ik_interpreted_speedup_vs_cold": round(us_cold / us_interp, 1),
        "verify_ms_per_leg": round(t_ours / len(legs) * 1e3, 2),
        "verify_naive_ms_per_leg": round(t_naive / len(legs) * 1e3, 2),
        "verify_speedup_vs_naive": round(t_naive / t_ours, 1),
        "verify_legs": len(legs),
        "verify_legs_refused": refused,
        "verify_verdict_disagreements": disagree,
        "robot_context_ms": round(t_ctx * 1e3, 1),
        "route_full_ms_example": round(t_full * 1e3, 1),
        "route_full_naive_ms_example": round(t_full_naive * 1e3, 1),
        "route_full_speedup_vs_naive": round(t_full_naive / t_full, 1),
        "route_full_naive_moves_refused": naive_refused,
        "route_full_uses": "plan_verified_route",
        **mesh_vs_capsule,
    }


def _mesh_vs_capsule(ctx, pairs, rounds: int) -> dict:
    """The mesh check against the capsule check it replaced and the naive dense check, on the
    same moves, interleaved (module doc)."""
    from planner.robot.verified_route import plan_verified_route

    wset = ctx.cell.workspaces
    per = {"mesh": [], "capsule": [], "dense": [], "full_mesh": [], "full_capsule": []}
    for _ in range(rounds):
        for a, b in pairs:
            s, g = np.r_[wset.centre(a), DOWN], np.r_[wset.centre(b), DOWN]
            routing._CACHE.clear()
            t0 = time.perf_counter()
            vr = plan_verified_route(ctx.cell, s, g, routing.RouteOptions(), ctx=ctx)
            per["full_mesh"].append(time.perf_counter() - t0)
            with capsule_check.capsule_checks(ctx) as cap:
                routing._CACHE.clear()
                t0 = time.perf_counter()
                plan_verified_route(ctx.cell, s, g, routing.RouteOptions(), ctx=cap)
                per["full_capsule"].append(time.perf_counter() - t0)
            legs = [(np.asarray(m.start), np.asarray(m.end), leg.q_path[0])
                    for m, leg in zip(vr.route.moves, vr.legs)]
            t0 = time.perf_counter()
            for pa, pb, q0 in legs:
                verify_leg(ctx, pa, pb, q0)
            per["mesh"].append(time.perf_counter() - t0)
            with capsule_check.capsule_checks(ctx) as cap:
                t0 = time.perf_counter()
                for pa, pb, q0 in legs:
                    verify_leg(cap, pa, pb, q0)
                per["capsule"].append(time.perf_counter() - t0)
            if len(per["dense"]) < len(pairs):  # the dense check is slow: one round
                t0 = time.perf_counter()
                for pa, pb, q0 in legs:
                    naive_verify(ctx, pa, pb, q0)
                per["dense"].append(time.perf_counter() - t0)
    med = {k: statistics.median(v) * 1e3 for k, v in per.items()}
    return {
        "route_verify_ms_mesh": round(med["mesh"], 1),
        "route_verify_ms_capsule": round(med["capsule"], 1),
        "route_verify_ms_dense": round(med["dense"], 1),
        "mesh_over_capsule": round(med["mesh"] / med["capsule"], 2),
        "dense_over_mesh": round(med["dense"] / med["mesh"], 1),
        "route_full_ms_mesh": round(med["full_mesh"], 1),
        "route_full_ms_capsule": round(med["full_capsule"], 1),
        "route_full_mesh_over_capsule": round(med["full_mesh"] / med["full_capsule"], 2),
    }
