"""Triangle meshes of the robot's collision geometry, the tool and the obstacles (trimesh), in mm.

Three users: the collision scene (FCL BVH models built from these vertices), the pictures
(``placed_link_meshes``: every link's collision mesh placed by forward kinematics) and the tests'
independent distance oracle.

Mesh files (STL, DAE, OBJ, anything trimesh reads) are loaded once per process and cached by
resolved path, size and modification time (a file edited between two queries is re-read); URDF
meshes are in metres times the URDF ``scale``; a cell's own mesh file is in mm times its
``scale``. Primitives become meshes only for drawing: ``primitive_mesh`` of a sphere or cylinder is
inscribed in the true shape, so collision checks use the exact FCL primitive instead.
"""
from __future__ import annotations

import functools
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from planner.model.errors import Code, WspcError
from planner.robot import kinematics as kin
from planner.robot.kinematics import LinkGeometry, RobotModel

__all__ = [
    "LinkMesh",
    "geometry_mesh",
    "link_meshes",
    "load_mesh",
    "placed_link_meshes",
    "primitive_mesh",
]


@dataclass(frozen=True, eq=False)
class LinkMesh:
    """One collision element as a triangle mesh: ``name`` (the URDF link, with a ``#k`` suffix
    when the link has several elements), ``vertices`` (n, 3) float mm, ``faces`` (m, 3) int
    (indices into ``vertices``), ``joint`` the Pinocchio joint that carries it (0 = fixed base).
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    joint: int = 0


@functools.lru_cache(maxsize=256)
def _load_cached(path: str, size: int, mtime_ns: int, unit_scale: tuple[float, float, float]):
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # trimesh raises many kinds on a broken file
        raise WspcError(Code.URDF_LOAD, f"mesh {path!r} cannot be read: {exc}", file=path) from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise WspcError(Code.URDF_LOAD, f"mesh {path!r} holds no triangles", file=path)
    V = np.asarray(mesh.vertices, float) * np.asarray(unit_scale, float)
    F = np.asarray(mesh.faces, np.int64)
    if not np.all(np.isfinite(V)):
        raise WspcError(Code.URDF_LOAD, f"mesh {path!r} holds NaN or infinite vertices", file=path)
    V.setflags(write=False)
    F.setflags(write=False)
    return V, F


def load_mesh(path, scale=(1.0, 1.0, 1.0), unit_mm: float = 1000.0) -> tuple[np.ndarray, np.ndarray]:
    """``(vertices (n, 3) mm, faces (m, 3) int)`` of a mesh file, read-only arrays, cached per
    process by path, size and mtime. ``unit_mm``: mm per file unit (1000 for URDF meshes in
    metres, 1 for a cell's mesh in mm); ``scale`` (3,) multiplies on top. Raises ``WspcError``
    601 when the file is missing or unreadable."""
    p = Path(path)
    try:
        st = os.stat(p)
    except OSError:
        raise WspcError(Code.URDF_LOAD, f"mesh file {str(p)!r} does not exist", file=str(p)) from None
    s = np.broadcast_to(np.asarray(scale, float), (3,)) * unit_mm
    return _load_cached(str(p.resolve()), st.st_size, st.st_mtime_ns, tuple(float(x) for x in s))


def primitive_mesh(kind: str, size) -> tuple[np.ndarray, np.ndarray]:
    """A triangle mesh of a primitive centred at the origin (axis along z), mm: box (sx, sy, sz)
    full edges, sphere (r,), cylinder / capsule (r, length). For drawing; spheres and cylinders
    are tessellated (vertices on the surface)."""
    size = tuple(float(x) for x in size)
    if kind == "box":
        m = trimesh.creation.box(extents=size)
    elif kind == "sphere":
        m = trimesh.creation.icosphere(subdivisions=2, radius=size[0])
    elif kind == "cylinder":
        m = trimesh.creation.cylinder(radius=size[0], height=size[1], sections=32)
    elif kind == "capsule":
        m = trimesh.creation.capsule(height=size[1], radius=size[0], count=[16, 16])
    else:
        raise WspcError(Code.BAD_OBSTACLE, f"unknown shape {kind!r}")
    return np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)


def geometry_mesh(g: LinkGeometry) -> tuple[np.ndarray, np.ndarray]:
    """Mesh of one URDF collision element in its joint's frame: (n, 3) mm, (m, 3) int."""
    V, F = load_mesh(g.mesh_path, g.scale) if g.kind == "mesh" else primitive_mesh(g.kind, g.size)
    return V @ g.R.T + g.t, F


def link_meshes(robot: RobotModel) -> list[LinkMesh]:
    """Every collision element of the robot as a mesh in its joint's frame (mm)."""
    count: dict[str, int] = {}
    for g in robot.geometry:
        count[g.link] = count.get(g.link, 0) + 1
    seen: dict[str, int] = {}
    out = []
    for g in robot.geometry:
        V, F = geometry_mesh(g)
        k = seen[g.link] = seen.get(g.link, -1) + 1
        name = g.link if count[g.link] == 1 else f"{g.link}#{k}"
        out.append(LinkMesh(name, V, F, g.joint))
    return out


def placed_link_meshes(robot: RobotModel, q_deg) -> list[LinkMesh]:
    """The robot's collision meshes placed in the world at ``q_deg`` ((n,) degrees, the robot's
    joint order): one ``LinkMesh`` per URDF ``<collision>`` element, ``vertices`` (n, 3) float mm
    in the world (workpiece) frame (the cell's base pose applied), ``faces`` (m, 3) int."""
    R, t = kin.joint_transforms(robot, q_deg)
    return [LinkMesh(m.name, m.vertices @ R[m.joint].T + t[m.joint], m.faces, m.joint)
            for m in link_meshes(robot)]
