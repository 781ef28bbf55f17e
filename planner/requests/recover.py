"""``recover``: single-axis moves (rule 14) from any joint position into a workspace."""
from __future__ import annotations

from dataclasses import dataclass

from planner.model import validators
from planner.model.conventions import round_program
from planner.model.errors import Code
from planner.requests.answer import Answer

__all__ = ["RecoverRequest", "recover"]


@dataclass(frozen=True)
class RecoverRequest:
    """cell: path; joints: the current joints (deg, text or numbers); active: the workspace
    numbers to consider (default all)."""

    cell: str
    joints: object
    active: object = None


def recover(req: RecoverRequest, loader) -> Answer:
    from planner.robot.recovery import plan_recovery, recovery_program

    entry = loader(req.cell)
    cell = entry.valid()
    ctx = entry.context()
    q = validators.joints(req.joints, ctx.robot.nq)
    active = validators.workspace_numbers(req.active, "active", Code.UNKNOWN_WORKSPACE)
    plan = plan_recovery(ctx, cell.workspaces, q, active)
    name = cell.robot.name if cell.robot is not None else cell.robot_name
    program = recovery_program(name, plan.moves)
    body = {"robot": name, "workspace": plan.workspace, "workspaces": [plan.workspace],
            "moves": [_move(ctx.robot, a, t) for a, t in plan.moves],
            "tcp_end": round_program(plan.tcp_end).tolist(), "program": program}
    return Answer("recover", "ok", body, detail={"plan": plan, "program": program})


def _move(robot, axis: int, target: float) -> dict:
    """One single-axis move; the key names the axis's unit (the names carry their units):
    ``target_deg`` for a revolute axis, ``target_mm`` for a prismatic one (a track)."""
    unit = "mm" if bool(robot.prismatic[axis - 1]) else "deg"
    return {"axis": axis, f"target_{unit}": target}
