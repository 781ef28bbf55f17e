"""A cell as a request needs it: read and validated once, with its robot model and robot
contexts (collision scene, per clearance margin) built lazily and kept.

The CLI loads a fresh ``LoadedCell`` per command; batch workers keep them in a cache
(``planner.batch.jobs``). ``Loader`` is what a request is given: ``path -> LoadedCell``.
"""
from __future__ import annotations

from collections.abc import Callable

from planner.model.cell import Cell
from planner.model.conventions import MAX_WORKSPACES
from planner.model.errors import WspcError

__all__ = ["LoadedCell", "Loader", "load", "robot_options"]


class LoadedCell:
    """``cell`` and its validation ``errors`` (empty when valid); ``built`` counts the robot
    models and contexts built from it (the batch cache's statistics)."""

    def __init__(self, path: str, cell: Cell, errors: list[WspcError]):
        self.path = path
        self.cell = cell
        self.errors = errors
        self.built = 0
        self._kin = None
        self._ctx: dict = {}

    def valid(self) -> Cell:
        """The cell, or its first validation error raised."""
        if self.errors:
            raise self.errors[0]
        return self.cell

    def kinematics(self):
        """The robot model (``planner.robot.kinematics``), built once."""
        if self._kin is None:
            from planner.robot.context import kinematics_for_cell

            self._kin = kinematics_for_cell(self.valid())
            self.built += 1
        return self._kin

    def context(self, margin_mm: float | None = None, velocity_mm_s: float | None = None):
        """The robot context (collision scene + kinematics) for a clearance margin (mm; None:
        the default), built once per margin; ``velocity_mm_s`` (None: the cell's robot default)
        is the programmed TCP speed the speed check uses (same robot and scene)."""
        if margin_mm not in self._ctx:
            from planner.robot.context import make_context

            self._ctx[margin_mm] = make_context(self.valid(), robot_options(margin_mm))
            self.built += 1
        ctx = self._ctx[margin_mm]
        if velocity_mm_s is None:
            return ctx
        from dataclasses import replace

        return replace(ctx, options=replace(ctx.options, velocity_mm_s=float(velocity_mm_s)))


def robot_options(margin_mm: float | None):
    """``VerifyOptions`` with a clearance margin (mm): the collision tolerance never exceeds
    half the margin, so a reported clearance stays within the margin's meaning."""
    from dataclasses import replace

    from planner.robot.context import VerifyOptions

    vopts = VerifyOptions()
    if margin_mm is None:
        return vopts
    c = vopts.collision
    return replace(vopts, collision=replace(c, margin_mm=margin_mm,
                                            tolerance_mm=min(c.tolerance_mm, margin_mm / 2)))


def load(path: str, max_workspaces: int = MAX_WORKSPACES) -> LoadedCell:
    """Read and validate a cell file (or bare XML). Raises ``WspcError`` when the file is not
    a cell at all; rule violations are kept in ``errors``."""
    from planner.rules.validation import read_cell

    cell, errors = read_cell(path, max_workspaces=max_workspaces)
    return LoadedCell(str(path), cell, list(errors))


Loader = Callable[[str], LoadedCell]
