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
    """The answer's status for a ``CheckResult`` (its verdict: legal, refused, undecided)."""
    return _VERDICT_STATUS[result.verdict]


class _LazyKinematics:
    """The cell's robot model, loaded on the first axis move or joint start that needs it: a
    program of Cartesian moves is checked without paying for the robot (about a second)."""

    def __init__(self, entry):
        self._entry = entry

    @property
    def n_axes(self) -> int:
        """The robot's axis count (A1..An) without loading it when the cell states its start
        joints (the cell reader checks their number against the model on first load)."""
        spec = self._entry.cell.robot
        if spec is not None and spec.start_joints:
            return len(spec.start_joints)
        return self._entry.kinematics().robot.nq

    def __getattr__(self, name):  # tcp_pose, tcp_positions, solve_ik, robot
        return getattr(self._entry.kinematics(), name)


def check(req: CheckRequest, loader) -> Answer:
    from planner.io.mcbasic import parse_program, read_program
    from planner.rules.checker import check_program

    entry = loader(req.cell)
    cell = entry.valid()
    if req.start is not None and req.joints is not None:
        raise WspcError(Code.CONFLICTING_OPTIONS, "give the start as a pose or as joints, not both")
    start = world_pose(cell, req.start, "start") if req.start is not None else None
    q = None
    # A robot cell always has its model at hand (axis moves need it even from a --start pose).
    kin = _LazyKinematics(entry) if cell.robot is not None else None
    if req.joints is not None:
        q = validators.joints(req.joints)
    if req.program_text is not None:
        program = parse_program(req.program_text, source="<stdin>" if req.program == "-" else req.program)
    else:
        program = read_program(req.program)
    result = check_program(cell, program, start_pose=start, start_joints=q, kinematics=kin)
    body = result.to_json()
    status = check_status(result)
    return Answer("check", status, body, detail=result)
