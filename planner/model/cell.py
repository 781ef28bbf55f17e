"""The cell: a robot, its tool, the obstacles and the workspace set — the data model.

A cell file is TOML (see README "Cell file"); a bare workspace-set XML is also a cell (one robot
called ROBOT, no robot model, no tool, no obstacles: only the workspace rules apply).
All lengths mm, all angles degrees, poses (x, y, z, yaw, pitch, roll) in the cell's Euler
convention.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from planner.model.workspace import WorkspaceSet

__all__ = ["Pose", "Shape", "RobotSpec", "TeachPoint", "Cell", "DEFAULT_ROBOT_NAME"]

DEFAULT_ROBOT_NAME = "ROBOT"
ShapeKind = Literal["box", "sphere", "cylinder", "capsule"]


@dataclass(frozen=True)
class Pose:
    """x, y, z in mm; yaw, pitch, roll in degrees (cell convention)."""

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    yaw: float = 0.0
    pitch: float = 0.0
    roll: float = 0.0

    def as_tuple(self) -> tuple[float, float, float, float, float, float]:
        return (self.x, self.y, self.z, self.yaw, self.pitch, self.roll)


@dataclass(frozen=True)
class Shape:
    """A collision primitive centred on its pose.

    ``size``: box (sx, sy, sz) full edge lengths; sphere (radius,); cylinder and capsule
    (radius, length) with the axis along the pose's local z. All mm.
    """

    kind: ShapeKind
    size: tuple[float, ...]
    pose: Pose = Pose()
    name: str = ""


@dataclass(frozen=True)
class RobotSpec:
    """The robot model. ``urdf`` None means the UR5 of example-robot-data.

    ``base``: pose of the robot base in the workpiece (world) frame. ``tcp``: the TCP in the
    ``tool_frame`` of the URDF. ``link_capsules``: per URDF link name, a capsule (radius mm,
    two end points mm in that link's frame) approximating it; None uses the built-in defaults
    for the UR5. ``start_joints``: degrees, a seed/start configuration.
    """

    name: str = DEFAULT_ROBOT_NAME
    urdf: str | None = None
    tool_frame: str = "tool0"
    base: Pose = Pose()
    tcp: Pose = Pose()
    link_capsules: tuple[tuple[str, float, tuple[float, float, float], tuple[float, float, float]], ...] | None = None
    start_joints: tuple[float, ...] | None = None


@dataclass(frozen=True)
class TeachPoint:
    """A named pose of the cell file's ``[points]`` table: ``pose`` (6,) mm/deg, in the world
    (``ws`` None) or in workspace ``ws``'s own frame (position from its origin, orientation
    relative to it)."""

    name: str
    pose: tuple[float, ...]
    ws: int | None = None


@dataclass(frozen=True)
class Cell:
    workspaces: WorkspaceSet
    robot_name: str = DEFAULT_ROBOT_NAME
    robot: RobotSpec | None = None  # None: bare workspace set, no robot model
    tool: tuple[Shape, ...] = ()  # in the TCP frame
    obstacles: tuple[Shape, ...] = ()  # in the world frame
    source: str | None = field(default=None, compare=False)
    name: str = ""  # the cell's display name (default: the file name without extension)
    points: tuple[TeachPoint, ...] = ()  # named teach points, in the file's order

    @property
    def convention(self) -> str:
        return self.workspaces.convention
