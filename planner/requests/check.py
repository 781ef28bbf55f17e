"""``check``: replay an MC-Basic program through the controller emulation."""
from __future__ import annotations

from dataclasses import dataclass

from planner.model import validators
from planner.model.errors import Code, WspcError
from planner.requests.answer import Answer
from planner.requests.poses import world_pose

__all__ = ["CheckRequest", "check", "check_status"]


@dataclass(frozen=True)
class CheckRequest:
    """cell, program: paths; start: the TCP pose at the start (text or 6 numbers) or
    joints: the start joints (deg; needs the cell's robot model). Neither: the first motion's
    absolute location is assumed (and the assumption reported)."""

    cell: str
    program: str
    start: object = None
    joints: object = None
    program_text: str | None = None  # the program itself (stdin); ``program`` then names it


#: the checker's verdict -> the answer's status
_VERDICT_STATUS = {"legal": "ok", "refused": "refused", "undecided": "undecided"}


def check_status(result) -> str:
    """The answer's status for a ``CheckResult``.

    LEAD: developer h15 gives ``CheckResult`` a ``verdict`` in {"legal", "refused",
    "undecided"}; until that lands the verdict is derived from ``result.legal`` here, in this
    one place (never "undecided" then)."""
    verdict = getattr(result, "verdict", None)
    if verdict is None:
        verdict = "legal" if result.legal else "refused"
    return _VERDICT_STATUS[verdict]


def check(req: CheckRequest, loader) -> Answer:
    from planner.io.mcbasic import parse_program, read_program
    from planner.rules.checker import check_program

    entry = loader(req.cell)
    cell = entry.valid()
    if req.start is not None and req.joints is not None:
        raise WspcError(Code.CONFLICTING_OPTIONS, "give the start as a pose or as joints, not both")
    start = world_pose(cell, req.start, "start") if req.start is not None else None
    q = kin = None
    if req.joints is not None:
        q = validators.joints(req.joints)
        kin = entry.kinematics() if cell.robot is not None else None
    if req.program_text is not None:
        program = parse_program(req.program_text, source="<stdin>" if req.program == "-" else req.program)
    else:
        program = read_program(req.program)
    result = check_program(cell, program, start_pose=start, start_joints=q, kinematics=kin)
    body = result.to_json()
    status = check_status(result)
    for key in ("verdict", "reasons"):
        value = getattr(result, key, None)
        if value is not None:
            body[key] = list(value) if key == "reasons" else value
    return Answer("check", status, body, detail=result)
