"""``validate``: a cell (or bare workspace-set XML) against every rule of the spec."""
from __future__ import annotations

from dataclasses import dataclass

from planner.model.cell import Cell
from planner.model.conventions import MAX_WORKSPACES, round_program
from planner.requests.answer import Answer, error_answer
from planner.requests.loading import LoadedCell, load

__all__ = ["ValidateRequest", "cell_summary", "validate"]


@dataclass(frozen=True)
class ValidateRequest:
    """cell: path of the cell file or XML; max_workspaces: rule 1's limit (raise it only for
    design studies)."""

    cell: str
    max_workspaces: int = MAX_WORKSPACES


def _r(v):
    return round_program(v).tolist()


def cell_summary(cell: Cell) -> dict:
    """The valid cell as JSON-ready data, mm and degrees."""
    ws = cell.workspaces
    robot = cell.robot
    return {
        "source": cell.source,
        "robot": cell.robot_name,
        "robot_model": None if robot is None else {
            "name": robot.name, "urdf": robot.urdf or "UR5 (example-robot-data)",
            "tool_frame": robot.tool_frame, "base": list(robot.base.as_tuple()),
            "tcp": list(robot.tcp.as_tuple())},
        "convention": ws.convention,
        "workspaces": [w.number for w in ws],
        "workspace_boxes": [{
            "number": w.number, "name": w.name, "size_mm": list(w.dimensions),
            "origin": list(w.origin[:3]), "rotation_deg": list(w.origin[3:]),
            "centre": _r(ws.centre(w.number)), "tolerance_mm": w.tolerance,
            "entry_points": [{"ws_num": p.ws_num, "local": list(p.local)} for p in w.entry_points],
            "exit_points": [{"ws_num": p.ws_num, "local": list(p.local)} for p in w.exit_points],
        } for w in ws],
        "links": [{"from": k.src, "to": k.dst, "length_mm": float(_r(k.length)),
                   "exit": _r(k.exit_world), "entry": _r(k.entry_world)} for k in ws.links],
        "intersecting": [list(p) for p in ws.intersecting_pairs],
        "tool": [{"name": s.name, "shape": s.kind, "size_mm": list(s.size)} for s in cell.tool],
        "obstacles": [{"name": s.name, "shape": s.kind, "size_mm": list(s.size),
                       "pose": list(s.pose.as_tuple())} for s in cell.obstacles],
        "points": [{"name": p.name, "ws": p.ws, "pose": list(p.pose)} for p in cell.points],
    }


def validate(req: ValidateRequest, loader=None) -> Answer:
    """ok with the cell's summary (``valid: true``), or error with every violation."""
    if loader is not None and req.max_workspaces == MAX_WORKSPACES:
        entry: LoadedCell = loader(req.cell)
    else:
        entry = load(req.cell, req.max_workspaces)
    if entry.errors:
        return error_answer("validate", entry.errors[0], entry.errors, valid=False)
    return Answer("validate", "ok", {"valid": True, **cell_summary(entry.cell)}, detail=entry.cell)
