"""A detour inside one workspace when the straight move between two poses collides (OMPL).

The planning space is the TCP position in the box's own frame, ``[0, W] x [0, L] x [0, H]``
shrunk by ``inset_mm`` (``RealVectorStateSpace(3)``); the orientation is interpolated along the
straight line from pose_from to pose_to, by the state's projection on it (so a detour keeps the
same orientation profile as the direct move). A state is valid when IK solves it, warm-started
from the nearest state already solved, and the arm and tool are at least ``margin_mm`` from the
obstacles. RRTConnect finds a path, OMPL's simplifier shortens it, and every resulting straight
segment is re-verified as a MOVES leg (IK along the segment + the continuous collision check),
so the returned waypoints are as trustworthy as any other leg. Because the box is convex and
every waypoint is inside it, the whole detour stays inside the workspace.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from planner.model import geometry as geo
from planner.robot.collision import clearance
from planner.robot.kinematics import solve_ik
from planner.robot.context import LegReport, RobotContext, verify_leg

__all__ = ["DetourOptions", "DetourResult", "plan_detour"]


@dataclass(frozen=True)
class DetourOptions:
    """Options of the detour planner."""

    #: Wall-clock budget of one OMPL solve, seconds.
    time_limit_s: float = 1.0
    #: How far inside the workspace walls the TCP must stay, mm.
    inset_mm: float = 1.0
    #: Spacing of OMPL's discrete motion checks between states, mm (the final segments are
    #: checked continuously anyway).
    motion_resolution_mm: float = 10.0
    #: OMPL random seed (runs are deterministic for a given seed and a single thread).
    seed: int = 1
    #: Solve attempts (each with a new seed) when a simplified path fails re-verification.
    attempts: int = 3


@dataclass(frozen=True, eq=False)
class DetourResult:
    """``waypoints`` (m, 6) poses mm/deg from pose_from to pose_to inclusive; ``legs`` the
    verification report of each of the m - 1 straight segments; ``ok`` / ``reason``."""

    ok: bool
    waypoints: np.ndarray
    legs: tuple[LegReport, ...] = ()
    reason: str = ""
    plan_time_s: float = 0.0

    @property
    def q_end(self):
        return self.legs[-1].q_end if self.ok and self.legs else None


_SEEDED: list[int] = []


def _seed_once(ou, seed: int) -> None:
    # OMPL's global seed can be set only before its first random number; later calls warn.
    if not _SEEDED:
        ou.RNG.setSeed(int(seed))
        _SEEDED.append(int(seed))


def plan_detour(ctx: RobotContext, box, pose_from, pose_to, q_start,
                options: DetourOptions | None = None) -> DetourResult:
    """Plan a collision-free polyline from pose_from to pose_to inside ``box``.

    box: ``(o (3,), R (3, 3), d (3,))`` mm — one workspace (``WorkspaceSet.origins[i]``,
    ``rotations[i]``, ``dims[i]``). pose_from, pose_to: (6,) mm / deg, both inside the box.
    q_start: joints (deg) at pose_from. Returns a ``DetourResult`` (``ok=False`` with a reason
    when no verified detour is found within the budget).
    """
    import ompl.base as ob
    import ompl.geometric as og
    import ompl.util as ou

    options = options or DetourOptions()
    ou.setLogLevel(ou.LogLevel.LOG_WARN)
    t_start = time.perf_counter()
    o, R, d = (np.asarray(x, float) for x in box)
    a = np.asarray(pose_from, float)
    b = np.asarray(pose_to, float)
    conv = ctx.robot.convention
    robot, scene = ctx.robot, ctx.scene
    kin = ctx.options.kinematics
    margin = ctx.options.collision.margin_mm
    inset = np.minimum(options.inset_mm, d / 2 - 1e-6)
    ua, ub = geo.world_to_local(a[:3], o, R), geo.world_to_local(b[:3], o, R)
    lo, hi = inset, d - inset
    for name, u in (("start", ua), ("goal", ub)):
        # The ends may lie on a wall (an exit or entry point): OMPL starts from the end pulled
        # into the shrunk box, and the short first/last segment stays in the box (convexity).
        if np.any(u < -1e-6 * d.max()) or np.any(u > d * (1 + 1e-6)):
            return DetourResult(False, np.stack([a, b]), reason=f"the {name} is not inside the box")
    q0 = np.asarray(q_start, float)

    rots = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([geo.rotation_from_euler(a[3:], conv),
                                                            geo.rotation_from_euler(b[3:], conv)])))
    axis = ub - ua
    L2 = float(axis @ axis)

    def pose_at(u: np.ndarray) -> np.ndarray:
        t = 0.0 if L2 < 1e-12 else float(np.clip((u - ua) @ axis / L2, 0.0, 1.0))
        ypr = geo.euler_from_rotation(rots(t).as_matrix(), conv)
        return np.concatenate([geo.local_to_world(u, o, R), ypr])

    solved_u = [ua]
    solved_q = [q0]

    def valid(state) -> bool:
        u = np.array([state[0], state[1], state[2]])
        k = int(np.argmin(np.linalg.norm(np.asarray(solved_u) - u, axis=1)))
        pose = pose_at(u)
        q = solve_ik(robot, pose, solved_q[k], kin, warm=True)
        if q is None:
            return False
        if float(np.max(np.abs(q - solved_q[k]))) > 90.0:  # a branch flip: not a neighbour
            return False
        if clearance(scene, robot, q) < margin:
            return False
        solved_u.append(u)
        solved_q.append(q)
        return True

    space = ob.RealVectorStateSpace(3)
    bounds = ob.RealVectorBounds(3)
    for i in range(3):
        bounds.setLow(i, float(lo[i]))
        bounds.setHigh(i, float(hi[i]))
    space.setBounds(bounds)
    extent = float(np.linalg.norm(hi - lo))
    last_reason = "no path found"
    for attempt in range(max(1, options.attempts)):
        _seed_once(ou, options.seed)
        ss = og.SimpleSetup(space)
        ss.setStateValidityChecker(valid)
        si = ss.getSpaceInformation()
        si.setStateValidityCheckingResolution(min(1.0, options.motion_resolution_mm / max(extent, 1e-9)))
        s0, s1 = space.allocState(), space.allocState()
        for i in range(3):
            s0[i] = float(np.clip(ua[i], lo[i], hi[i]))
            s1[i] = float(np.clip(ub[i], lo[i], hi[i]))
        ss.setStartAndGoalStates(s0, s1)
        ss.setPlanner(og.RRTConnect(si))
        budget = options.time_limit_s - (time.perf_counter() - t_start)
        if budget <= 0:
            break
        solved = ss.solve(budget)
        if not solved or not ss.haveExactSolutionPath():
            last_reason = f"OMPL found no path within {options.time_limit_s:g} s"
            continue
        ss.simplifySolution(max(0.05, min(0.5, budget / 4)))
        path = ss.getSolutionPath()
        U = np.array([[path.getState(i)[j] for j in range(3)] for i in range(path.getStateCount())])
        U[0], U[-1] = ua, ub
        W = np.stack([pose_at(u) for u in U])
        W[0], W[-1] = a, b
        legs = []
        q = q0
        ok = True
        for i in range(len(W) - 1):
            rep = verify_leg(ctx, W[i], W[i + 1], q)
            legs.append(rep)
            if not rep.ok:
                ok = False
                last_reason = f"segment {i + 1} of the detour failed re-verification: {rep.reason}"
                break
            q = rep.q_end
        if ok:
            W, legs = _shortcut(ctx, W, legs, q0)
            return DetourResult(True, W, tuple(legs), "", time.perf_counter() - t_start)
    return DetourResult(False, np.stack([a, b]), reason=last_reason,
                        plan_time_s=time.perf_counter() - t_start)


def _shortcut(ctx: RobotContext, W: np.ndarray, legs: list, q0: np.ndarray):
    """Greedy shortcutting of a verified detour: from each kept waypoint, jump to the farthest
    later waypoint whose straight leg verifies (OMPL's simplifier works on its own coarse
    validity checks and leaves close, nearly collinear corners). Every kept leg is verified."""
    keep, out_legs = [0], []
    i, q = 0, q0
    n = len(W)
    while i < n - 1:
        for j in range(n - 1, i, -1):
            if j == i + 1:
                rep = legs[i] if np.allclose(q, legs[i].q_path[0]) else verify_leg(ctx, W[i], W[j], q)
            else:
                rep = verify_leg(ctx, W[i], W[j], q)
            if rep.ok:
                break
        if not rep.ok:  # pragma: no cover - the unshortened leg was verified from this q
            return W, legs
        keep.append(j)
        out_legs.append(rep)
        i, q = j, rep.q_end
    return W[keep], out_legs
