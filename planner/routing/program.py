"""MC-Basic programs from routes: one straight ``Moves`` per leg.

Format (one statement per line, comments start with ``'``)::

    ' wspc-planner route program
    ' cell: configs/spec_example.xml
    ' robot: ROBOT
    ' workspaces: 1 -> 2 -> 3
    ' length: 956.097 mm in 5 moves
    Program
    Attach ROBOT
    ' 1: inside workspace 1
    Moves ROBOT #{450.000, 49.990, 0.000, 0.000, 180.000, 0.000}
    ...
    Detach ROBOT
    End Program

* ``Moves <robot> #{x, y, z, yaw, pitch, roll}`` is the straight-line (Cartesian) motion the
  workspace feature allows between workspaces (spec rule 13.1), with an absolute target
  location in mm and degrees, written with 3 decimals. A nodal ``VelocityTrans=<v>`` may
  follow the location, as nodal motion parameters do (``MOVES #{500,500,0,0} ofollow = 1`` on
  the wiki page below): for a robot's Cartesian moves the speed is the translation velocity
  ``VelocityTrans`` (``VTran``, MC-Basic:robot.VELOCITYTRANS); ``VelocityCruise`` is the
  joint-space speed and does not set a MOVES' speed.
* A task's code sits between ``Program`` and ``End Program``; a task must ``Attach`` a robot
  (element) before moving it and ``Detach`` it when done.
* The robot is assumed to stand at the route's start: the program holds no move to it.

References (SoftMC-Wiki): "MC-Basic Programs" (project/task structure, Program ... End
Program), http://softmc.servotronix.com/wiki/MC-Basic_Programs ; "MC-Basic:robot.Persistent"
(a task attaches an element to move it, detaches it explicitly or at program end),
http://softmc.servotronix.com/wiki/MC-Basic:robot.Persistent ;
"MC-Basic:robot.ORIENTATIONFOLLOWING" (MOVES with a location and a nodal parameter),
http://softmc.servotronix.com/wiki/MC-Basic:robot.ORIENTATIONFOLLOWING ; "WorkSpace areas"
(rule 13: MOVES/MOVESKD only), the spec.
"""
from __future__ import annotations

import math
from typing import Sequence

from planner.routing.route import Move, Route

__all__ = ["emit_program", "format_location", "write_program"]


def _num(x: float) -> str:
    s = f"{float(x):.3f}"
    return "0.000" if s == "-0.000" else s


def format_location(pose: Sequence[float]) -> str:
    """``#{x, y, z, yaw, pitch, roll}`` with 3 decimals (mm, deg)."""
    if len(pose) != 6:
        raise ValueError(f"a location has 6 numbers, got {len(pose)}")
    if not all(math.isfinite(float(x)) for x in pose):
        raise ValueError(f"a location must be finite, got {tuple(pose)}")
    return "#{" + ", ".join(_num(x) for x in pose) + "}"


def _describe(m: Move) -> str:
    if m.kind == "inside":
        return f"inside workspace {m.workspaces[0]}"
    if m.kind == "transfer":
        return f"transfer {m.workspaces[0]} -> {m.workspaces[1]} (exit -> entry path)"
    return f"crossing {m.workspaces[0]} -> {m.workspaces[1]} through their intersection"


def emit_program(route: Route, *, robot_name: str | None = None, cell_name: str | None = None,
                 velocity_cruise: float | Sequence[float] | None = None) -> str:
    """The route as an MC-Basic program (text ending with a newline).

    Parameters
    ----------
    route : Route
    robot_name : the robot group name (default ``route.robot_name``)
    cell_name : the cell file named in the header comment (optional)
    velocity_cruise : None, one value for every move, or one value per move (mm/s, the TCP's
        translation speed); written as ``VelocityTrans=<v>`` after the location (the name of
        the parameter is kept for older callers).
    """
    robot = robot_name or route.robot_name
    if not robot or any(c.isspace() for c in robot):
        raise ValueError(f"bad robot name {robot!r}")
    n = len(route.moves)
    if velocity_cruise is None:
        speeds = [None] * n
    elif isinstance(velocity_cruise, (int, float)):
        speeds = [float(velocity_cruise)] * n
    else:
        speeds = [None if v is None else float(v) for v in velocity_cruise]
        if len(speeds) != n:
            raise ValueError(f"velocity_cruise has {len(speeds)} values for {n} moves")
    for v in speeds:
        if v is not None and not (math.isfinite(v) and v > 0):
            raise ValueError(f"VelocityTrans must be a positive number, got {v}")
    seq = " -> ".join(str(w) for w in route.workspaces)
    lines = ["' wspc-planner route program"]
    if cell_name:
        lines.append(f"' cell: {cell_name}")
    lines += [f"' robot: {robot}",
              f"' workspaces: {seq}",
              f"' length: {route.length_mm:.3f} mm in {n} moves",
              f"' start: {format_location(route.start)}"]
    for note in route.notes:
        lines.append(f"' note: {note}")
    lines += ["Program", f"Attach {robot}"]
    for i, (m, v) in enumerate(zip(route.moves, speeds), 1):
        lines.append(f"' {i}: {_describe(m)}")
        tail = "" if v is None else f" VelocityTrans={v:g}"
        lines.append(f"Moves {robot} {format_location(m.end)}{tail}")
    lines += [f"Detach {robot}", "End Program"]
    return "\n".join(lines) + "\n"


def write_program(path, text: str) -> None:
    """Write a program file atomically (never a half-written file)."""
    from planner.io.atomic import atomic_write_text

    atomic_write_text(path, text)
