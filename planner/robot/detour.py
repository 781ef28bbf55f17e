"""A detour inside one workspace when the straight move between two poses collides (OMPL).

The planning space is the TCP position in the box's own frame, ``[0, W] x [0, L] x [0, H]``
shrunk by ``inset_mm`` (``RealVectorStateSpace(3)``); the orientation is interpolated along the
straight line from pose_from to pose_to, by the state's projection on it (so a detour keeps the
same orientation profile as the direct move). A state is valid when IK solves it, started from
the joints at pose_from (a pure function of the state: no warm start from earlier calls), and
every pair keeps its margin (obstacles with ``margin_mm + plan_margin_extra_mm``, so that the
straight segments between states pass re-verification, and self-collision). RRTConnect finds a
path, a greedy shortcut shortens it, and every resulting straight segment is re-verified as a
MOVES leg (IK along the segment + the continuous collision check), so the returned waypoints are
as trustworthy as any other leg. Because the box is convex and every waypoint is inside it, the
whole detour stays inside the workspace.

Reproducible: OMPL's random generator is re-seeded before every solve with a seed derived from
the request (a hash of the box, the two poses, the start joints and the attempt), and a solve
stops after a fixed number of planner iterations (``iterations``), never on the clock. The same
request gives the same detour in any process, whatever ran before.
"""
from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from planner.model import geometry as geo
from planner.robot.collision import conflict
from planner.robot.kinematics import KinematicsOptions, solve_ik
from planner.robot.context import LegReport, RobotContext, verify_leg

__all__ = ["DetourOptions", "DetourResult", "plan_detour"]


@dataclass(frozen=True)
class DetourOptions:
    """Options of the detour planner."""

    #: Planner iterations of one OMPL solve (a deterministic budget, not seconds).
    iterations: int = 400
    #: Extra obstacle clearance the planner's states keep beyond the verification margin, mm:
    #: room for the straight segments between states.
    plan_margin_extra_mm: float = 5.0
    #: How far inside the workspace walls the TCP must stay, mm.
    inset_mm: float = 1.0
    #: Spacing of OMPL's discrete motion checks between states, mm (the final segments are
    #: checked continuously anyway).
    motion_resolution_mm: float = 10.0
    #: Mixed into the per-request seed (change it to get another, equally reproducible, detour).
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


def request_seed(*parts) -> int:
    """A 31-bit seed from the request's numbers (rounded to 1e-6): the same request, the same
    seed, in any process."""
    h = hashlib.sha256()
    for p in parts:
        h.update(np.round(np.asarray(p, float), 6).tobytes())
    return int.from_bytes(h.digest()[:4], "little") & 0x7FFFFFFF or 1


def _reseed(ou, seed: int) -> None:
    # OMPL's generator is process-wide; re-seeding it before every solve makes each solve a
    # function of its request. OMPL logs an error-level note on every re-seed after the first
    # ("changing seed now will not lead to deterministic sampling": true only for threads
    # that already hold generators; our solves are single-threaded and build a fresh planner),
    # so its log is muted for the call.
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    try:
        ou.RNG.setSeed(int(seed))
    finally:
        ou.setLogLevel(level)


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
    seed0 = request_seed(box[0], box[1], box[2], pose_from, pose_to, q_start, [options.seed])
    t_start = time.perf_counter()
    o, R, d = (np.asarray(x, float) for x in box)
    a = np.asarray(pose_from, float)
    b = np.asarray(pose_to, float)
    conv = ctx.robot.convention
    robot, scene = ctx.robot, ctx.scene
    kin = ctx.options.kinematics
    # a state is solved from the start joints alone: more Newton steps than a sample's warm start
    kin_state = KinematicsOptions(**{**kin.__dict__, "max_iter_warm": max(kin.max_iter_warm, 60)})
    plan_margin = scene.margin + np.where(scene.is_self, 0.0, options.plan_margin_extra_mm)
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

    def valid(state) -> bool:
        # A pure function of the state: IK from the start joints, then every pair's margin.
        u = np.array([state[0], state[1], state[2]])
        q = solve_ik(robot, pose_at(u), q0, kin_state, warm=True)
        if q is None:
            return False
        if float(np.max(np.abs(q - q0))) > 120.0:  # another IK branch: not the same posture
            return False
        return conflict(scene, robot, q, plan_margin) is None

    space = ob.RealVectorStateSpace(3)
    bounds = ob.RealVectorBounds(3)
    for i in range(3):
        bounds.setLow(i, float(lo[i]))
        bounds.setHigh(i, float(hi[i]))
    space.setBounds(bounds)
    extent = float(np.linalg.norm(hi - lo))
    last_reason = "no path found"
    for attempt in range(max(1, options.attempts)):
        _reseed(ou, (seed0 + 7919 * attempt) & 0x7FFFFFFF or 1)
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
        count = [0]

        def stop() -> bool:  # the planner asks once per iteration: an iteration budget
            count[0] += 1
            return count[0] > options.iterations

        solved = ss.solve(ob.PlannerTerminationCondition(stop))
        if not solved or not ss.haveExactSolutionPath():
            last_reason = f"OMPL found no path within {options.iterations} iterations"
            continue
        path = ss.getSolutionPath()
        U = np.array([[path.getState(i)[j] for j in range(3)] for i in range(path.getStateCount())])
        U[0], U[-1] = ua, ub
        W = np.stack([pose_at(u) for u in U])
        W[0], W[-1] = a, b
        W, legs, why = _shortcut(ctx, W, q0)
        if legs is not None:
            return DetourResult(True, W, tuple(legs), "", time.perf_counter() - t_start)
        last_reason = why
    return DetourResult(False, np.stack([a, b]), reason=last_reason,
                        plan_time_s=time.perf_counter() - t_start)


def _shortcut(ctx: RobotContext, W: np.ndarray, q0: np.ndarray):
    """Greedy shortcutting of the planner's polyline: from each kept waypoint, jump to the
    farthest later waypoint whose straight leg verifies. Returns ``(W, legs, "")`` with every
    kept leg verified, or ``(W, None, reason)`` when a consecutive leg fails re-verification."""
    keep, out_legs = [0], []
    i, q = 0, q0
    n = len(W)
    while i < n - 1:
        rep = None
        for j in range(n - 1, i, -1):
            rep = verify_leg(ctx, W[i], W[j], q)
            if rep.ok:
                break
        if not rep.ok:
            return W, None, f"segment {i + 1} of the detour failed re-verification: {rep.reason}"
        keep.append(j)
        out_legs.append(rep)
        i, q = j, rep.q_end
    return W[keep], out_legs, ""
