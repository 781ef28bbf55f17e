"""Rule 14: bring the robot into a workspace from anywhere, by single-axis moves.

"To move a robot to a WorkSpace area from random location without using WorkSpace paths, one
need to issuing separate axis movements: ``Move A1 10`` / ``Move A2 -40`` ...".

Algorithm. Workspaces are tried nearest first (distance from the TCP to the box). For each, a
few target TCP poses inside it (the point of the box nearest to the TCP pushed ``inset_mm``
inwards, then the box centre; current orientation, then tool pointing down) are solved with IK
seeded at the current joints, keeping the target that is collision-free with the margin and
needs the least joint travel. Each axis then moves, one at a time, from its current value to
its target; the order matters (raising the arm first clears a table). The set of axes already
moved determines the configuration, so the search is over the 2^n subsets (64 for six axes):
a depth-first search tries the heuristic order first (shoulder lift, elbow, base, wrists) and
backtracks, each single-axis sweep checked continuously with ``collision.check_leg`` (a
single-axis move is exactly a straight joint-space path, for which the bound of the collision
module is proven). Moves that change an axis by less than ``min_move_deg`` are dropped.
Axis values are the robot's public joint units: degrees, and mm for a prismatic axis (a linear
track), so ``Move A7 850`` moves a rail to 850 mm.

Program text (``recovery_program``): SoftMC names axes A1..A32 and a MOVE given an axis and
a target moves that axis alone, absolute by default; a task must attach an element before it
moves it. We attach the robot's axes one by one (``Attach A1``), not the robot group: rule 14
asks for separate axis movements, and the group is not what moves. After each move the task
waits until the axis stops (``While A1.IsMoving > 0`` / ``End While``, the wiki's idiom), so no
two sweeps overlap.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.model import geometry as geo
from planner.robot.collision import CollisionOptions, check_leg, conflict
from planner.model.errors import Code, WspcError
from planner.robot.kinematics import KinematicsOptions, solve_ik, tcp_pose, tcp_positions
from planner.robot.context import RobotContext
from planner.model.workspace import WorkspaceSet

__all__ = ["RecoveryOptions", "RecoveryPlan", "plan_recovery", "recovery_program"]

#: Axis orders tried first (1-based): shoulder lift up, elbow, base, wrists; then the others.
_PREFERRED = (2, 3, 1, 4, 5, 6)


@dataclass(frozen=True)
class RecoveryOptions:
    """Options of the recovery planner."""

    #: The target TCP is at least this far inside the workspace walls, mm.
    inset_mm: float = 10.0
    #: Axis changes smaller than this are not emitted, degrees (mm on a prismatic axis).
    min_move_deg: float = 1e-3
    #: How many workspaces (nearest first) are tried.
    max_workspaces: int = 16
    #: Decimals of the emitted targets (degrees, mm on a prismatic axis).
    decimals: int = 3


@dataclass(frozen=True, eq=False)
class RecoveryPlan:
    """``moves``: ((axis 1..n, target deg or mm), ...); ``q_path`` (m+1, n) the configuration before
    and after each move; ``workspace`` the number reached; ``tcp_end`` (6,) mm/deg."""

    moves: tuple[tuple[int, float], ...]
    q_path: np.ndarray
    workspace: int
    tcp_end: np.ndarray


def _targets(ctx: RobotContext, wset: WorkspaceSet, numbers, q: np.ndarray, opts: RecoveryOptions):
    """Candidate (workspace, pose) pairs, nearest workspace first."""
    pose = tcp_pose(ctx.robot, q)
    p = pose[:3]
    cand = []
    for n in numbers:
        i = wset.position_of(n)
        o, R, d = wset.origins[i], wset.rotations[i], wset.dims[i]
        u = geo.world_to_local(p, o, R)
        inset = np.minimum(opts.inset_mm, d / 2)
        near = np.clip(u, inset, d - inset)
        dist = float(np.linalg.norm(np.clip(u, 0, d) - u))
        cand.append((dist, n, [geo.local_to_world(near, o, R), wset.centre(n)]))
    cand.sort(key=lambda c: c[0])
    down = np.array([0.0, 180.0, 0.0])  # tool z pointing down in either supported convention
    for _, n, points in cand[:opts.max_workspaces]:
        for pt in points:
            for ypr in (pose[3:], down):
                yield n, np.concatenate([pt, ypr])


def _search(ctx: RobotContext, q0: np.ndarray, target: np.ndarray, copts: CollisionOptions,
            min_move: float):
    """DFS over the subsets of axes already moved. Returns the list of axes (0-based) or None."""
    n = len(q0)
    axes = [a - 1 for a in _PREFERRED if a <= n] + [a for a in range(n) if a + 1 not in _PREFERRED]
    todo = [a for a in axes if abs(target[a] - q0[a]) > min_move]
    dead: set[frozenset] = set()
    cache: dict[tuple[frozenset, int], bool] = {}

    def config(done: frozenset) -> np.ndarray:
        q = q0.copy()
        for a in done:
            q[a] = target[a]
        return q

    def sweep_ok(done: frozenset, a: int) -> bool:
        key = (done, a)
        if key not in cache:
            qa = config(done)
            qb = qa.copy()
            qb[a] = target[a]
            cache[key] = check_leg(ctx.scene, ctx.robot, np.stack([qa, qb]), None, copts).ok
        return cache[key]

    def dfs(done: frozenset, order: list[int]):
        if len(done) == len(todo):
            return order
        if done in dead:
            return None
        for a in todo:
            if a in done or not sweep_ok(done, a):
                continue
            res = dfs(done | {a}, order + [a])
            if res is not None:
                return res
        dead.add(done)
        return None

    return dfs(frozenset(), [])


def plan_recovery(ctx: RobotContext, wset: WorkspaceSet | None, q_deg, active=None,
                  options: RecoveryOptions | None = None) -> RecoveryPlan:
    """Single-axis moves from joints ``q_deg`` (deg, mm on a prismatic axis) that end with the TCP inside a workspace.

    ``active``: workspace numbers to consider (None: all). Returns a ``RecoveryPlan`` (no moves
    when the TCP is already inside). Raises ``WspcError`` 408 (bad joints), 603 (the start
    collides), 503 (unknown workspace) or 604 (no collision-free way in was found).
    """
    options = options or RecoveryOptions()
    wset = wset if wset is not None else ctx.cell.workspaces
    robot = ctx.robot
    q0 = np.asarray(q_deg, dtype=float).reshape(-1) if np.ndim(q_deg) else np.array([q_deg], float)
    if q0.shape != (robot.nq,) or not np.all(np.isfinite(q0)):
        raise WspcError(Code.BAD_JOINTS, f"joints must be {robot.nq} finite numbers (degrees, mm for a prismatic joint), got {np.asarray(q_deg).tolist()}")
    if np.any(q0 < robot.lower_deg - 1e-9) or np.any(q0 > robot.upper_deg + 1e-9):
        raise WspcError(Code.BAD_JOINTS, "joints outside the robot's limits "
                             f"[{robot.lower_deg.round(1).tolist()}, {robot.upper_deg.round(1).tolist()}]")
    numbers = tuple(wset.numbers) if active is None else tuple(active)
    for n in numbers:
        if n not in wset:
            raise WspcError(Code.UNKNOWN_WORKSPACE, f"workspace {n} does not exist (have {list(wset.numbers)})")
    if not numbers:
        raise WspcError(Code.UNREACHABLE, "no active workspace to recover into")
    copts = ctx.options.collision
    why = conflict(ctx.scene, robot, q0)
    if why is not None:  # obstacles and self-collision (a spindle inside the forearm)
        raise WspcError(Code.START_IN_COLLISION, f"the start configuration is in collision: {why}")
    idx = [wset.position_of(n) for n in numbers]
    p0 = tcp_positions(robot, q0[None])[0]
    inside = wset.contains(p0[None])[0][idx]
    if inside.any():
        return RecoveryPlan((), q0[None].copy(), numbers[int(np.argmax(inside))], tcp_pose(robot, q0))
    kin = ctx.options.kinematics
    kin_near = KinematicsOptions(**{**kin.__dict__, "restarts": max(kin.restarts, 24)})
    tried = 0
    for n, pose in _targets(ctx, wset, numbers, q0, options):
        q_t = solve_ik(robot, pose, q0, kin_near)
        if q_t is None:
            continue
        q_t = _nearest_turn(q_t, q0, robot.lower_deg, robot.upper_deg, ~robot.prismatic)
        q_t = np.round(q_t, options.decimals)
        pt = tcp_positions(robot, q_t[None])[0]
        if not wset.contains(pt[None])[0][wset.position_of(n)]:
            continue  # rounding pushed it out (only possible with a tiny inset)
        if conflict(ctx.scene, robot, q_t) is not None:
            continue
        tried += 1
        order = _search(ctx, q0, q_t, copts, options.min_move_deg)
        if order is None:
            continue
        path = [q0.copy()]
        moves = []
        for a in order:
            q = path[-1].copy()
            q[a] = q_t[a]
            path.append(q)
            moves.append((a + 1, float(q_t[a])))
        return RecoveryPlan(tuple(moves), np.stack(path), n, tcp_pose(robot, path[-1]))
    raise WspcError(Code.UNREACHABLE, "no collision-free single-axis recovery into a workspace was found "
                         f"({tried} reachable collision-free targets tried)")


def _nearest_turn(q: np.ndarray, ref: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                  revolute: np.ndarray) -> np.ndarray:
    """Same pose, each revolute joint shifted by whole turns to be closest to ``ref`` within
    limits (a prismatic joint has no turns)."""
    out = q.copy()
    for i in np.flatnonzero(revolute):
        k = np.round((ref[i] - q[i]) / 360.0)
        for cand in (q[i] + 360.0 * k, q[i] + 360.0 * (k - 1), q[i] + 360.0 * (k + 1)):
            if lo[i] <= cand <= hi[i] and abs(cand - ref[i]) < abs(out[i] - ref[i]):
                out[i] = cand
    return out


def recovery_program(robot_name: str, moves, decimals: int = 3) -> str:
    """MC-Basic task text for the moves: ``Program``, ``Attach A<n>`` for each axis moved, per
    move ``Move A<n> <target>`` (absolute, degrees or mm for a prismatic axis) followed by ``While A<n>.IsMoving > 0`` /
    ``End While`` (the wiki's idiom to wait for the profiler: the next axis must not start
    before this one stops, the sweeps were checked one at a time), then ``Detach A<n>`` and
    ``End Program``. ``moves``: ((axis 1..n, target deg / mm), ...)."""
    lines = [f"' Recovery of {robot_name} into a workspace (rule 14: separate axis movements)",
             "Program"]
    axes = sorted({int(a) for a, _ in moves}) if moves else []
    lines += [f"  Attach A{a}" for a in axes]
    for a, target in moves:
        lines.append(f"  Move A{int(a)} {_fmt(target, decimals)}")
        lines += [f"  While A{int(a)}.IsMoving > 0", "  End While"]
    lines += [f"  Detach A{a}" for a in axes]
    lines.append("End Program")
    return "\n".join(lines) + "\n"


def _fmt(x: float, decimals: int) -> str:
    s = f"{x:.{decimals}f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s
