"""Starts and goals as a robot programmer names them, made world poses (6,) mm/deg.

- ``"#{x,y,z,yaw,pitch,roll}"``: a world (workpiece) pose, as a program writes it.
- ``"ws3:#{x,y,z,yaw,pitch,roll}"``: a pose in workspace 3's own frame — the position in the
  frame of its origin O (the box is [0,W]x[0,L]x[0,H] there, like its entry and exit points),
  the orientation relative to O's orientation (world R = R_O · R_local). When O is not rotated
  (yaw = pitch = roll = 0) the angles are kept as written; otherwise they are the cell's Euler
  convention's angles of the composed rotation.
- a workspace number (``--from-ws``/``--to-ws``): its centre; a start gets the tool-down
  orientation ``DEFAULT_ORIENTATION``, a goal the start's orientation.
- a teach point's name (``[points]`` in the cell file): its pose (world, or in its workspace's
  frame as above).
"""
from __future__ import annotations

import difflib

import numpy as np

from planner.model import geometry as geo
from planner.model import validators
from planner.model.cell import Cell
from planner.model.errors import Code, WspcError

__all__ = ["centre", "in_workspace_frame", "teach_point", "world_pose"]


def centre(cell: Cell, n: int, what: str) -> np.ndarray:
    """(3,) mm: the centre of workspace ``n``; E503 when the set has no such workspace."""
    wset = cell.workspaces
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n not in wset:
        raise WspcError(Code.UNKNOWN_WORKSPACE, f"{what} {n}: no such workspace (the set has {list(wset.numbers)})")
    return np.asarray(wset.centre(int(n)), dtype=float)


def in_workspace_frame(cell: Cell, n: int, local, what: str) -> np.ndarray:
    """A pose (6,) given in workspace ``n``'s frame -> the world pose (6,)."""
    wset = cell.workspaces
    if n not in wset:
        raise WspcError(Code.UNKNOWN_WORKSPACE, f"{what}: ws{n}: no such workspace (the set has {list(wset.numbers)})")
    local = np.asarray(local, dtype=float)
    xyz = np.asarray(wset.to_world(n, local[:3]), dtype=float)
    o_angles = np.asarray(wset[n].origin[3:], dtype=float)
    if not np.any(o_angles):
        return np.r_[xyz, local[3:]]
    conv = wset.convention
    R = geo.rotation_from_euler(o_angles, conv) @ geo.rotation_from_euler(local[3:], conv)
    return np.r_[xyz, geo.euler_from_rotation(R, conv)]


def world_pose(cell: Cell, text, what: str) -> np.ndarray:
    """A pose as text (world, or ``wsN:`` framed) or six numbers -> world pose (6,)."""
    n, pose = validators.ws_frame_pose(text, what)
    return pose if n is None else in_workspace_frame(cell, n, pose, what)


def teach_point(cell: Cell, name: str, what: str) -> np.ndarray:
    """The world pose (6,) of the cell's teach point ``name``; E505 (with a suggestion) when
    the cell has none of that name."""
    points = {p.name: p for p in cell.points}
    p = points.get(name)
    if p is None:
        near = difflib.get_close_matches(name, list(points), n=1)
        hint = f"; did you mean {near[0]!r}?" if near else ""
        have = ", ".join(sorted(points)) or "none"
        raise WspcError(Code.UNKNOWN_POINT, f"{what} {name!r}: the cell has no such teach point "
                        f"(points: {have}){hint}", file=cell.source)
    pose = np.asarray(p.pose, dtype=float)
    return pose if p.ws is None else in_workspace_frame(cell, p.ws, pose, f"{what} {name!r}")
