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

__all__ = ["Pose", "Shape", "RobotSpec", "Cell", "DEFAULT_ROBOT_NAME"]

DEFAULT_ROBOT_NAME = "ROBOT"
ShapeKind = Literal["box", "sphere", "cylinder", "capsule", "mesh"]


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
    """A collision shape: a primitive centred on its pose, or a mesh file placed at its pose.

    ``size``: box (sx, sy, sz) full edge lengths; sphere (radius,); cylinder and capsule
    (radius, length) with the axis along the pose's local z; a mesh has none (``()``). All mm.
    ``file``: a mesh (STL, OBJ, DAE, ...) for ``kind = "mesh"``, its vertices in mm times
    ``scale`` (3,) (e.g. 1000 for a file in metres), in the pose's frame.
    """

    kind: ShapeKind
    size: tuple[float, ...]
    pose: Pose = Pose()
    name: str = ""
    file: str = ""
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)


@dataclass(frozen=True)
class RobotSpec:
    """The robot model. ``urdf`` None means the UR5 of example-robot-data.

    ``base``: pose of the robot base in the workpiece (world) frame. ``tcp``: the TCP in the
    ``tool_frame`` of the URDF. ``link_capsules``: per URDF link name, a capsule (radius mm,
    two end points mm in that link's frame) approximating it; None uses the built-in defaults
    for the UR5 (kept for old cell files; collision checks use the URDF's own ``<collision>``
    geometry). ``start_joints``: degrees, a seed/start configuration.
    """

    name: str = DEFAULT_ROBOT_NAME
    urdf: str | None = None
    tool_frame: str = "tool0"
    base: Pose = Pose()
    tcp: Pose = Pose()
    link_capsules: tuple[tuple[str, float, tuple[float, float, float], tuple[float, float, float]], ...] | None = None
    start_joints: tuple[float, ...] | None = None
    #: the robot's SRDF (its disabled self-collision pairs); None: the one example-robot-data
    #: ships for the default UR5, else no pairs disabled beyond adjacent links
    srdf: str | None = None
    #: joints held fixed (grippers, extra axes): ``((joint name, value deg or mm), ...)``
    locked_joints: tuple[tuple[str, float], ...] = ()
    #: programmed Cartesian TCP speed of a move when the route gives none, mm/s
    velocity_mm_s: float = 100.0


@dataclass(frozen=True)
class Cell:
    workspaces: WorkspaceSet
    robot_name: str = DEFAULT_ROBOT_NAME
    robot: RobotSpec | None = None  # None: bare workspace set, no robot model
    tool: tuple[Shape, ...] = ()  # in the TCP frame
    obstacles: tuple[Shape, ...] = ()  # in the world frame
    source: str | None = field(default=None, compare=False)
    name: str = ""  # the cell's display name (default: the file name without extension)

    @property
    def convention(self) -> str:
        return self.workspaces.convention
