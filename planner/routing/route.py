"""Route data: the legs of a planned route, frozen. Units mm and degrees.

A route is a polyline of straight moves (MOVES). Each ``Move`` says why it is legal:

* ``"inside"`` — the whole move lies in one workspace, ``workspaces == (w,)``;
* ``"crossing"`` — the move takes the TCP from workspace ``a`` into workspace ``b`` through
  their intersection, ``workspaces == (a, b)``: it ends in ``a ∩ b`` (the route continues in
  ``b``), or, when the corner in the intersection was collinear, it runs straight through it;
* ``"transfer"`` — an exit -> entry path, ``workspaces == (i, j)`` (rule 13.2).

``start``/``end`` are poses (x, y, z, yaw, pitch, roll). The first move starts at the route's
start, each next one where the previous ended, the last ends at the goal (its position; with
``orientation="keep"`` the goal's orientation is not used).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

__all__ = ["Move", "Route", "NoRoute", "MoveKind", "make_move", "make_route"]

MoveKind = Literal["inside", "transfer", "crossing"]
Pose6 = tuple[float, float, float, float, float, float]


class NoRoute(Exception):
    """No legal route exists (or every one found was vetoed). Not a ``WspcError``: the input is
    fine, the answer is "no". The CLI reports it as ``status: no_route`` with exit code 3."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


@dataclass(frozen=True)
class Move:
    """One straight move. ``start``/``end``: (x, y, z mm, yaw, pitch, roll deg)."""

    kind: MoveKind
    workspaces: tuple[int, ...]
    start: Pose6
    end: Pose6

    @property
    def length(self) -> float:
        """Straight length of the TCP path, mm."""
        return math.dist(self.start[:3], self.end[:3])

    def to_json(self) -> dict:
        return {"kind": self.kind, "workspaces": list(self.workspaces),
                "from": [round(float(x), 3) for x in self.start],
                "to": [round(float(x), 3) for x in self.end]}


@dataclass(frozen=True)
class Route:
    """A planned, verified route.

    moves : the straight moves, in order (empty when start == goal).
    workspaces : the workspace sequence the TCP visits, e.g. (1, 2, 3).
    length_mm : total TCP path length, mm (of the emitted, rounded coordinates).
    robot_name : the robot group the program moves.
    start, goal : the requested poses (goal rounded to 0.001 mm / deg as the program writes it).
    refined : True when the crossing points were optimised by the conic solver; False when the
        route uses the graph's representative points (no free corner, or the solver failed:
        ``notes`` says which).
    graph_length_mm : length of the graph route before refinement (>= length_mm up to rounding).
    notes : human-readable remarks (solver fallback, vetoed legs and re-routes ...).
    """

    moves: tuple[Move, ...]
    workspaces: tuple[int, ...]
    length_mm: float
    robot_name: str
    start: Pose6
    goal: Pose6
    refined: bool = False
    graph_length_mm: float = 0.0
    notes: tuple[str, ...] = ()
    path_nodes: tuple[str, ...] = field(default=(), compare=False)

    def to_json(self) -> dict:
        return {"robot": self.robot_name, "workspaces": list(self.workspaces),
                "length_mm": round(self.length_mm, 3),
                "moves": [m.to_json() for m in self.moves]}


_new = object.__new__


def make_move(kind: MoveKind, workspaces: tuple[int, ...], start: Pose6, end: Pose6) -> Move:
    """``Move(kind, workspaces, start, end)`` without the frozen dataclass's ``__init__`` (one
    ``object.__setattr__`` per field: most of a move's cost, and the router makes one per
    emitted move): the same instance — equal, hashable, frozen against later assignment."""
    m = _new(Move)
    m.__dict__.update(kind=kind, workspaces=workspaces, start=start, end=end)
    return m


def make_route(moves, workspaces, length_mm, robot_name, start, goal, refined, graph_length_mm,
               notes, path_nodes) -> Route:
    """``Route(...)`` with every field given, without the frozen dataclass's ``__init__``
    (``make_move``: why): the same instance."""
    r = _new(Route)
    r.__dict__.update(moves=moves, workspaces=workspaces, length_mm=length_mm,
                      robot_name=robot_name, start=start, goal=goal, refined=refined,
                      graph_length_mm=graph_length_mm, notes=notes, path_nodes=path_nodes)
    return r
