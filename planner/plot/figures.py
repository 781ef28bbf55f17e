"""Pictures of a cell: workspaces, entry/exit points, paths, obstacles, robot and route (matplotlib).

Library code only builds figures; it never calls ``plt.show`` and never picks a backend, so it
runs under Agg (tests, CI, ``docs/make_pictures.py``) as well as in a notebook. Functions named
``draw_*`` add artists to a given 3D ``Axes`` and return what they added; ``plot_*`` build and
return a new ``Figure``. All coordinates are world mm, angles degrees, as in the domain model.

Every artist that stands for a domain object carries a ``gid`` (``"workspace:3"``,
``"link:1->2"``, ``"obstacle:table"``, ``"move:0:inside"``, ...) so that tests and callers can
find it again without relying on drawing order; the 3D polygon collections also keep their world
vertices, (k, 3) mm, as ``wspc_vertices`` (matplotlib keeps only projected ones).
"""
from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import FancyArrowPatch, Patch
from mpl_toolkits.mplot3d import proj3d
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from planner.model import geometry as geo
from planner.io.atomic import atomic_write_bytes

__all__ = [
    "COLOURS",
    "OBSTACLE_COLOURS",
    "plot_route",
    "Arrow3D",
    "new_axes3d",
    "draw_workspaces",
    "draw_points",
    "draw_obstacles",
    "obstacle_name",
    "draw_tool",
    "draw_robot",
    "robot_joint_points",
    "draw_route",
    "set_equal_aspect",
    "plot_cell",
    "plot_cell_views",
    "plot_workspace_graph",
    "plot_leg_profiles",
    "RouteProfiles",
    "route_profiles",
    "save_figure",
    "figure_bytes",
]

#: One place for the colour of each kind of thing (matplotlib colour specs).
COLOURS = {
    "workspace": "tab:cyan",
    "workspace_edge": "#1f5f6f",
    "entry": "tab:green",
    "exit": "tab:red",
    "link": "black",
    "obstacle": "0.55",
    "robot": "0.15",
    "inside": "tab:blue",
    "transfer": "tab:orange",
    "crossing": "tab:purple",
    "start": "gold",
    "goal": "magenta",
    "detour": "tab:olive",
}

#: One colour per obstacle, in cell order (Okabe-Ito hues, colour-blind safe; then repeats), so
#: each obstacle can be named in the legend and told apart in the picture.
OBSTACLE_COLOURS = ("#8c564b", "#e69f00", "#56b4e9", "#009e73", "#cc79a7", "#0072b2", "#d55e00",
                    "#7f7f7f")

#: White box behind labels so they stay readable over lines and boxes.
_LABEL_BOX = dict(boxstyle="round,pad=0.15", facecolor="white", edgecolor="none", alpha=0.75)

# Faces of a box as indices into geometry.box_corners' order (corner index = 4i + 2j + k for
# the local corner (i W, j L, k H)).
_BOX_FACES = ((0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5))


#: Drawing layers, bottom to top (the 3D axes draw in this order, see ``new_axes3d``).
_Z = {"obstacle": 1, "workspace": 2, "robot_mesh": 2.5, "transfer": 3.5, "tolerance": 3, "link": 4, "point": 5,
      "robot": 6, "marker": 6.5, "route": 7, "label": 9}


# -- small helpers -------------------------------------------------------------------------------
class Arrow3D(FancyArrowPatch):
    """A 2D arrow patch whose two ends are 3D points (world mm), re-projected at every draw."""

    def __init__(self, start, end, **kwargs):
        super().__init__((0.0, 0.0), (0.0, 0.0), **kwargs)
        self._xyz = (np.asarray(start, dtype=float)[:3], np.asarray(end, dtype=float)[:3])

    @property
    def ends(self) -> tuple[np.ndarray, np.ndarray]:
        return self._xyz

    def do_3d_projection(self, renderer=None):
        (x0, y0, z0), (x1, y1, z1) = self._xyz
        xs, ys, zs = proj3d.proj_transform((x0, x1), (y0, y1), (z0, z1), self.axes.M)
        self.set_positions((xs[0], ys[0]), (xs[1], ys[1]))
        return float(np.min(zs))


def new_axes3d(figsize=(9.0, 7.5), elev: float = 24.0, azim: float = -58.0):
    """A new Figure with one 3D Axes, labelled in mm. Returns ``(fig, ax)``."""
    fig = Figure(figsize=figsize, layout="constrained")
    ax = fig.add_subplot(projection="3d")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_zlabel("z [mm]")
    ax.view_init(elev=elev, azim=azim)
    # matplotlib sorts 3D collections by one depth each, which lets a big table hide the boxes
    # standing on it; a fixed layering (see _Z) is easier to read.
    ax.computed_zorder = False
    return fig, ax


def _bounds_of(ax) -> list[np.ndarray]:
    """The list of (k, 3) point arrays registered on ``ax`` for ``set_equal_aspect``."""
    if not hasattr(ax, "_wspc_points"):
        ax._wspc_points = []
    return ax._wspc_points


def _register(ax, points) -> None:
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    p = p[np.all(np.isfinite(p), axis=1)]
    if len(p):
        _bounds_of(ax).append(p)


def set_equal_aspect(ax, margin: float = 0.06, points=None, zoom: float = 1.15) -> None:
    """One mm is as long on every axis: limits from the drawn data (plus ``margin`` of the
    largest range on each side) and ``set_box_aspect`` from those ranges.

    points : (k, 3) float, mm, optional; defaults to everything the ``draw_*`` functions drew.
    """
    pts = _bounds_of(ax) if points is None else [np.asarray(points, dtype=float).reshape(-1, 3)]
    if not pts:
        return
    p = np.concatenate(pts)
    lo, hi = p.min(axis=0), p.max(axis=0)
    span = hi - lo
    pad = margin * max(float(span.max()), 1.0)
    # A flat direction (all data in one plane) still gets a visible extent.
    span = np.maximum(span, 0.05 * max(float(span.max()), 1.0))
    mid = (lo + hi) / 2.0
    lo, hi = mid - span / 2.0 - pad, mid + span / 2.0 + pad
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(tuple(hi - lo), zoom=zoom)


def _box_faces(corners: np.ndarray) -> list[np.ndarray]:
    return [corners[list(f)] for f in _BOX_FACES]


def _surface_polys(X, Y, Z, keep=None) -> list[np.ndarray]:
    """Quads of a parametric surface grid (a, b) as polygons; ``keep`` (a-1, b-1) bool filters."""
    quads = []
    a, b = X.shape
    for i in range(a - 1):
        for j in range(b - 1):
            if keep is not None and not keep[i, j]:
                continue
            quads.append(np.array([[X[i, j], Y[i, j], Z[i, j]],
                                   [X[i + 1, j], Y[i + 1, j], Z[i + 1, j]],
                                   [X[i + 1, j + 1], Y[i + 1, j + 1], Z[i + 1, j + 1]],
                                   [X[i, j + 1], Y[i, j + 1], Z[i, j + 1]]]))
    return quads


def _sphere_grid(centre, r, n_u: int = 16, n_v: int = 9):
    u = np.linspace(0.0, 2.0 * np.pi, n_u + 1)
    v = np.linspace(0.0, np.pi, n_v + 1)
    X = centre[0] + r * np.outer(np.cos(u), np.sin(v))
    Y = centre[1] + r * np.outer(np.sin(u), np.sin(v))
    Z = centre[2] + r * np.outer(np.ones_like(u), np.cos(v))
    return X, Y, Z


# -- workspaces and their points -------------------------------------------------------------------
def draw_workspaces(ax, wset, labels: bool = True, alpha: float = 0.15, numbers=None):
    """Each workspace as a translucent oriented box, its number and name under its bottom face.

    wset : WorkspaceSet. numbers : iterable of workspace numbers to draw (default all).
    Returns the list of ``Poly3DCollection`` (one per box, gid ``"workspace:<n>"``).
    """
    wanted = set(wset.numbers if numbers is None else numbers)
    out = []
    for i, n in enumerate(wset.numbers):
        if n not in wanted:
            continue
        corners = geo.box_corners(wset.origins[i], wset.rotations[i], wset.dims[i])
        coll = Poly3DCollection(_box_faces(corners), facecolor=COLOURS["workspace"], alpha=alpha,
                                edgecolor=COLOURS["workspace_edge"], linewidth=0.9,
                                zorder=_Z["workspace"])
        # alpha on the constructor also fades the edges; keep edges crisp.
        coll.set_edgecolor(COLOURS["workspace_edge"])
        coll.set_gid(f"workspace:{n}")
        coll.wspc_vertices = corners
        ax.add_collection3d(coll)
        _register(ax, corners)
        out.append(coll)
        if labels:
            # Under the bottom face (by a fifth of the box height, at least 15 mm): the arm
            # reaches into a workspace from above, and the route's start/goal markers sit at
            # the centre, so below the box the number stays clear of both.
            bottom = wset.origins[i] + wset.rotations[i] @ (wset.dims[i] * (0.5, 0.5, 0.0))
            lift = -wset.rotations[i] @ np.array([0.0, 0.0, max(15.0, wset.dims[i][2] / 5.0)])
            ax.text(*(bottom + lift), f"{n}", fontsize=12, fontweight="bold",
                    color=COLOURS["workspace_edge"], ha="center", va="top", gid=f"label:{n}",
                    zorder=_Z["label"], bbox=_LABEL_BOX)
            _register(ax, (bottom + lift)[None])
            name = wset[n].name
            if name:
                ax.text(*(bottom + 2.6 * lift), name, fontsize=8, color=COLOURS["workspace_edge"],
                        ha="center", va="top", gid=f"name:{n}", zorder=_Z["label"], bbox=_LABEL_BOX)
    return out


def _half_sphere(ax, wset, owner: int, centre: np.ndarray, colour):
    """The tolerance ball of a point cut by its own box (rule 11), as a translucent surface."""
    i = wset.position_of(owner)
    r = float(wset.tolerances[i])
    X, Y, Z = _sphere_grid(centre, r)
    # Keep a quad when its centre is inside the box (slightly grown so on-surface quads stay).
    mids = np.stack([(X[:-1, :-1] + X[1:, 1:]) / 2, (Y[:-1, :-1] + Y[1:, 1:]) / 2,
                     (Z[:-1, :-1] + Z[1:, 1:]) / 2], axis=-1)
    inside = geo.points_in_boxes(mids.reshape(-1, 3), wset.origins[i][None], wset.rotations[i][None],
                                 wset.dims[i][None], 1e-9 * r)[:, 0].reshape(mids.shape[:2])
    polys = _surface_polys(X, Y, Z, inside)
    coll = Poly3DCollection(polys, facecolor=colour, edgecolor=colour, alpha=0.5, linewidth=0.4,
                            zorder=_Z["tolerance"])
    coll.wspc_vertices = np.concatenate(polys) if polys else np.zeros((0, 3))
    ax.add_collection3d(coll)
    return coll


def draw_points(ax, wset, tolerance: bool = True, link_labels: bool = False):
    """Entry points (green) and exit points (red), their tolerance half-spheres, and one arrow
    per exit->entry path (``wset.links``).

    Returns a dict: ``"entry"`` / ``"exit"`` the scatter collections, ``"tolerance"`` the
    half-sphere collections, ``"links"`` the ``Arrow3D`` patches (gid ``"link:<i>-><j>"``).
    """
    entries, exits = [], []
    tol = []
    for w in wset:
        for kind, pts, store in (("entry", w.entry_points, entries), ("exit", w.exit_points, exits)):
            for p in pts:
                c = wset.to_world(w.number, p.local)
                store.append(c)
                if tolerance:
                    h = _half_sphere(ax, wset, w.number, c, COLOURS[kind])
                    h.set_gid(f"tolerance:{w.number}:{kind}:{p.ws_num}")
                    tol.append(h)
    out: dict[str, list] = {"entry": [], "exit": [], "tolerance": tol, "links": []}
    for kind, pts in (("entry", entries), ("exit", exits)):
        if pts:
            a = np.array(pts)
            # small markers: the tolerance half-sphere around each must stay visible
            sc = ax.scatter(a[:, 0], a[:, 1], a[:, 2], color=COLOURS[kind], s=14,
                            edgecolors="black", linewidths=0.5, depthshade=False, zorder=_Z["point"],
                            gid=f"points:{kind}")
            _register(ax, a)
            out[kind].append(sc)
    for link in wset.links:
        arrow = Arrow3D(link.exit_world, link.entry_world, arrowstyle="-|>", mutation_scale=14,
                        color=COLOURS["link"], linewidth=1.4, shrinkA=0, shrinkB=0,
                        zorder=_Z["link"])
        arrow.set_gid(f"link:{link.src}->{link.dst}")
        ax.add_artist(arrow)
        out["links"].append(arrow)
        if link_labels:
            # A third of the way from the exit: opposite paths i->j and j->i (often nearly on
            # one line) get their labels at different places, not on top of each other.
            m = link.exit_world + (link.entry_world - link.exit_world) / 3.0
            ax.text(m[0], m[1], m[2], f"{link.src}\u2192{link.dst}", fontsize=9, ha="center",
                    va="center", gid=f"linklabel:{link.src}->{link.dst}", zorder=_Z["label"],
                    bbox=_LABEL_BOX)
    return out


# -- obstacles -------------------------------------------------------------------------------------
def _shape_polys(shape, convention: str) -> tuple[list[np.ndarray], np.ndarray]:
    """Polygons (world mm) approximating one ``planner.model.cell.Shape``, and their vertices."""
    pose = shape.pose
    o = np.array([pose.x, pose.y, pose.z], dtype=float)
    R = geo.rotation_from_euler((pose.yaw, pose.pitch, pose.roll), convention)
    size = np.asarray(shape.size, dtype=float)
    if shape.kind == "box":
        half = size[:3] / 2.0
        corners = geo.box_corners(o - R @ half, R, size[:3])
        return _box_faces(corners), corners
    if shape.kind == "sphere":
        X, Y, Z = _sphere_grid(o, float(size[0]))
        polys = _surface_polys(X, Y, Z)
        return polys, np.concatenate(polys)
    if shape.kind in ("cylinder", "capsule"):
        r, length = float(size[0]), float(size[1])
        n = 20
        t = np.linspace(0.0, 2.0 * np.pi, n + 1)
        ring = np.stack([r * np.cos(t), r * np.sin(t)], axis=1)
        polys = []
        lo, hi = -length / 2.0, length / 2.0
        for k in range(n):  # side quads
            polys.append(np.array([[*ring[k], lo], [*ring[k + 1], lo], [*ring[k + 1], hi],
                                   [*ring[k], hi]]))
        if shape.kind == "cylinder":
            polys.append(np.column_stack([ring, np.full(n + 1, lo)]))
            polys.append(np.column_stack([ring, np.full(n + 1, hi)]))
        else:  # hemispherical caps
            for zc, v in ((hi, np.linspace(0.0, np.pi / 2, 5)), (lo, np.linspace(np.pi / 2, np.pi, 5))):
                X = r * np.outer(np.cos(t), np.sin(v))
                Y = r * np.outer(np.sin(t), np.sin(v))
                Z = zc + r * np.outer(np.ones_like(t), np.cos(v))
                polys.extend(_surface_polys(X, Y, Z))
        world = [p @ R.T + o for p in polys]
        return world, np.concatenate(world)
    raise ValueError(f"unknown shape kind {shape.kind!r}")


def obstacle_name(shape, k: int) -> str:
    """The name an obstacle is shown with: its own, else ``obstacle <k+1>``."""
    return shape.name or f"obstacle {k + 1}"


def draw_obstacles(ax, cell, alpha: float = 0.3, labels: bool = True):
    """The cell's obstacles (world frame), one colour each (``OBSTACLE_COLOURS``), named above
    their top. Returns one ``Poly3DCollection`` per obstacle, gid ``"obstacle:<name or index>"``."""
    out = []
    for k, shape in enumerate(cell.obstacles):
        polys, verts = _shape_polys(shape, cell.convention)
        colour = OBSTACLE_COLOURS[k % len(OBSTACLE_COLOURS)]
        coll = Poly3DCollection(polys, facecolor=colour, alpha=alpha, edgecolor=colour,
                                linewidth=0.4, zorder=_Z["obstacle"])
        coll.set_edgecolor(colour)
        coll.set_gid(f"obstacle:{shape.name or k}")
        coll.wspc_vertices = verts
        coll.wspc_name = obstacle_name(shape, k)
        ax.add_collection3d(coll)
        _register(ax, verts)
        out.append(coll)
        if labels:
            # on its top, at the corner farthest from the workspaces: a table under them would
            # otherwise put its name on top of their numbers
            wc = np.array([cell.workspaces.centre(n) for n in cell.workspaces.numbers]).reshape(-1, 3)
            ztop = float(verts[:, 2].max())
            tops = verts[verts[:, 2] > ztop - 1e-6]
            far = tops[np.argmax(np.linalg.norm(tops[:, None, :2] - wc[None, :, :2], axis=-1).min(axis=1))] \
                if len(wc) else tops[0]
            ax.text(far[0], far[1], ztop, obstacle_name(shape, k), fontsize=9, color=colour,
                    fontweight="bold", ha="center", va="bottom", gid=f"obstaclelabel:{k}",
                    zorder=_Z["label"], bbox=_LABEL_BOX)
    return out


# -- robot -------------------------------------------------------------------------------------------
def robot_joint_points(robot, q_deg) -> np.ndarray | None:
    """World positions (k, 3) mm of the robot base, its joint frames, the tool flange and the
    TCP, in chain order (``planner.robot.kinematics.joint_positions``); None without a robot."""
    if robot is None:
        return None
    from planner.robot import kinematics as kin  # lazy: pinocchio is heavy

    return np.asarray(kin.joint_positions(robot, np.asarray(q_deg, dtype=float)), float).reshape(-1, 3)


def _placed_meshes(robot, q_deg):
    """The robot layer's placed link meshes at ``q_deg`` (``planner.robot.meshes``), or None
    while the robot layer does not offer them."""
    try:
        from planner.robot import meshes  # type: ignore[attr-defined]
    except ImportError:
        return None
    fn = getattr(meshes, "placed_link_meshes", None)
    return None if fn is None else list(fn(robot, np.asarray(q_deg, dtype=float)))


def draw_tool(ax, robot, q_deg, tool, convention: str):
    """The tool's shapes (given in the TCP frame) placed at the TCP of ``q_deg``; the TCP pose
    comes from the robot layer (``kinematics.tcp_transform``). Returns the collections."""
    from planner.model.cell import Pose, Shape
    from planner.robot import kinematics as kin

    R_tcp, p_tcp = kin.tcp_transform(robot, np.asarray(q_deg, dtype=float))
    out = []
    for shape in tool:
        pose = shape.pose
        R = R_tcp @ geo.rotation_from_euler((pose.yaw, pose.pitch, pose.roll), convention)
        o = p_tcp + R_tcp @ np.array([pose.x, pose.y, pose.z], dtype=float)
        ypr = geo.euler_from_rotation(R, convention)
        placed = Shape(shape.kind, shape.size, Pose(*o, *ypr), shape.name)
        polys, verts = _shape_polys(placed, convention)
        coll = Poly3DCollection(polys, facecolor="#e6a118", edgecolor="#8a5d00", alpha=0.9,
                                linewidth=0.3, zorder=_Z["robot"] + 0.1)
        coll.set_gid(f"tool:{shape.name}")
        coll.wspc_vertices = verts
        ax.add_collection3d(coll)
        _register(ax, verts)
        out.append(coll)
    return out


def draw_robot(ax, robot, q_deg, label: str = "robot", tool=(), convention: str | None = None):
    """The robot at ``q_deg`` as the robot layer gives it: its link meshes
    (``planner.robot.meshes.placed_link_meshes``) when that exists, else a thick line through its
    joint frames (``kinematics.joint_positions``); the TCP marked, the tool's shapes at the TCP.

    robot : the object returned by ``planner.robot.kinematics.load_robot``; q_deg : (6,) degrees;
    tool : the cell's tool shapes (TCP frame). Returns the list of added artists, empty when the
    robot cannot be drawn.
    """
    try:
        pts = robot_joint_points(robot, q_deg)
        meshes = _placed_meshes(robot, q_deg)
    except Exception:  # a picture must not fail because the arm cannot be drawn
        return []
    if pts is None or len(pts) < 2:
        return []
    out = []
    if meshes:
        for m in meshes:
            v = np.asarray(m.vertices, dtype=float)
            f = np.asarray(m.faces, dtype=int)
            tri = v[f]
            # shaded by face normal (light from above and in front): the shape reads without edges
            n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
            n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
            light = np.array([-0.4, -0.5, 0.77])
            shade = 0.45 + 0.55 * np.abs(n @ (light / np.linalg.norm(light)))
            # translucent and under the paths, points and route: the arm often stands right
            # over the workspaces it serves and must not hide what the picture is about
            colours = np.c_[np.outer(shade, (0.66, 0.70, 0.74)), np.full(len(tri), 0.55)]
            coll = Poly3DCollection(tri, facecolors=colours, edgecolors="none",
                                    zorder=_Z["robot_mesh"])
            coll.set_gid(f"robot:link:{m.name}")
            coll.wspc_vertices = v
            ax.add_collection3d(coll)
            _register(ax, v)
            out.append(coll)
    else:
        (line,) = ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], "-o", color=COLOURS["robot"],
                          linewidth=5.0, markersize=5, markerfacecolor="white", gid="robot",
                          label=label, zorder=_Z["robot"], solid_capstyle="round")
        out.append(line)
    (tcp,) = ax.plot([pts[-1, 0]], [pts[-1, 1]], [pts[-1, 2]], marker="X", color=COLOURS["robot"],
                     markersize=8, linestyle="none", gid="robot:tcp", zorder=_Z["robot"])
    out.append(tcp)
    _register(ax, pts)
    if tool:
        try:
            out += draw_tool(ax, robot, q_deg, tool, convention or robot.convention)
        except Exception:
            pass
    return out


# -- route -------------------------------------------------------------------------------------------
def draw_route(ax, route, markers: bool = True, detoured=()):
    """Each move of a route as a segment coloured by its kind: inside blue, crossing purple,
    detour (``detoured``: indices of moves from an OMPL detour) olive and thicker, transfer a wide
    translucent orange band UNDER the black exit->entry arrow it runs along (so both show). Start
    (gold star) and goal (magenta diamond) markers sit below the route lines: a short detour
    next to them stays visible.

    route : anything with ``.moves``, each with ``.kind``, ``.start`` (6,) and ``.end`` (6,)
    in mm / degrees (``planner.routing.route.Route``). Returns the list of added line artists.
    """
    out = []
    moves = list(route.moves)
    detoured = set(detoured or ())
    for k, mv in enumerate(moves):
        a = np.asarray(mv.start, dtype=float)[:3]
        b = np.asarray(mv.end, dtype=float)[:3]
        kind = str(mv.kind)
        if kind == "transfer":
            style = dict(color=COLOURS["transfer"], linewidth=7.0, alpha=0.55, zorder=_Z["transfer"],
                         solid_capstyle="butt")
        elif k in detoured:
            style = dict(color=COLOURS["detour"], linewidth=3.4, zorder=_Z["route"] + 0.1)
        else:
            style = dict(color=COLOURS.get(kind, "k"), linewidth=2.6, zorder=_Z["route"])
        (ln,) = ax.plot([a[0], b[0]], [a[1], b[1]], [a[2], b[2]],
                        gid=f"move:{k}:{'detour' if k in detoured else kind}", **style)
        out.append(ln)
        _register(ax, np.stack([a, b]))
    if markers and moves:
        s = np.asarray(moves[0].start, dtype=float)[:3]
        g = np.asarray(moves[-1].end, dtype=float)[:3]
        (ms,) = ax.plot([s[0]], [s[1]], [s[2]], marker="*", markersize=14, color=COLOURS["start"],
                        markeredgecolor="black", alpha=0.85, linestyle="none", gid="route:start",
                        zorder=_Z["marker"])
        (mg,) = ax.plot([g[0]], [g[1]], [g[2]], marker="D", markersize=8, color=COLOURS["goal"],
                        markeredgecolor="black", alpha=0.85, linestyle="none", gid="route:goal",
                        zorder=_Z["marker"])
        out += [ms, mg]
    return out


# -- composition -------------------------------------------------------------------------------------
def _legend_handles(has_points, has_links, has_obstacles, has_robot, route_kinds, has_route):
    h = [Patch(facecolor=COLOURS["workspace"], edgecolor=COLOURS["workspace_edge"], alpha=0.4,
               label="workspace (number)")]
    if has_points:
        h += [Line2D([], [], marker="o", color=COLOURS["entry"], markeredgecolor="k",
                     linestyle="none", label="entry point (tolerance)"),
              Line2D([], [], marker="o", color=COLOURS["exit"], markeredgecolor="k",
                     linestyle="none", label="exit point (tolerance)")]
    if has_links:
        h.append(Line2D([], [], color=COLOURS["link"], marker=">", label="exit \u2192 entry path"))
    for k, name in enumerate(has_obstacles or ()):
        h.append(Patch(facecolor=OBSTACLE_COLOURS[k % len(OBSTACLE_COLOURS)], alpha=0.6,
                       label=f"obstacle: {name}"))
    if has_robot:
        h.append(Patch(facecolor=(0.66, 0.70, 0.74), edgecolor="0.4",
                       label=has_robot if isinstance(has_robot, str) else "robot"))
    for kind in ("inside", "transfer", "crossing", "detour"):
        if kind in route_kinds:
            h.append(Line2D([], [], color=COLOURS[kind], linewidth=7 if kind == "transfer" else 2.6,
                            alpha=0.55 if kind == "transfer" else 1.0,
                            label={"transfer": "transfer move (along its path)",
                                   "detour": "detour (OMPL)"}.get(kind, f"{kind} move")))
    if has_route:
        h += [Line2D([], [], marker="*", markersize=12, color=COLOURS["start"], markeredgecolor="k",
                     linestyle="none", label="start"),
              Line2D([], [], marker="D", color=COLOURS["goal"], markeredgecolor="k",
                     linestyle="none", label="goal")]
    return h


def _load_robot_for(cell):
    """The kinematic robot of a cell, or None (bare XML cell, or no kinematics module yet)."""
    if cell.robot is None:
        return None
    try:
        from planner.robot.kinematics import load_robot
    except ImportError:
        return None
    try:
        return load_robot(cell.robot, cell.convention)
    except Exception:
        return None


def _pose_label(robot, q, route, given: bool) -> str:
    """What the drawn pose is, for the legend and titles: the route's start when the TCP at
    ``q`` (robot layer FK) is the route's start, else the cell's start joints or given joints."""
    if route is not None and list(route.moves):
        try:
            from planner.robot import kinematics as kin

            tcp = np.asarray(kin.tcp_pose(robot, q), dtype=float)[:3]
            if np.linalg.norm(tcp - np.asarray(route.moves[0].start, float)[:3]) < 0.5:
                return "robot at the route's start"
        except Exception:
            pass
    return "robot at the given joints" if given else "robot at the cell's start joints"


def _route_points(route) -> np.ndarray:
    moves = list(route.moves)
    return np.array([np.asarray(m.start, float)[:3] for m in moves]
                    + [np.asarray(moves[-1].end, float)[:3]]) if moves else np.zeros((0, 3))


def _zoom_points(cell, route) -> np.ndarray:
    """What a zoomed view must hold: the route's corners and the workspaces it visits."""
    wset = cell.workspaces
    pts = [_route_points(route)]
    for n in getattr(route, "workspaces", ()) or ():
        if n in wset:
            i = wset.position_of(n)
            pts.append(geo.box_corners(wset.origins[i], wset.rotations[i], wset.dims[i]))
    return np.concatenate(pts)


def plot_cell(cell, route=None, q=None, *, robot=None, show_robot: bool = True,
              show_tolerance: bool = True, show_obstacles: bool = True, title: str | None = None,
              elev: float = 24.0, azim: float = -58.0, figsize=(9.0, 7.5), ax=None,
              legend: bool = True, link_labels: bool = False, zoom: bool | None = None,
              detoured=None, verified=None) -> Figure:
    """The whole cell in one 3D picture: workspaces with numbers, entry/exit points with their
    tolerance half-spheres, exit->entry arrows, obstacles (named), the robot and an optional route.

    cell : ``planner.model.cell.Cell`` (or a bare ``WorkspaceSet``). route : optional Route.
    q : (6,) degrees for the robot; default the cell's ``robot.start_joints``; the legend says
    which pose is drawn (the route's start, the start joints, given joints). robot : an already
    loaded kinematic robot (saves loading it again). ax : draw into this 3D Axes instead of a new
    figure. zoom : with a route, the main view is zoomed on the route and the workspaces it
    visits, with an overview of the whole cell inset (default: True for a route in a new figure).
    verified : a ``VerifiedRoute`` (route and detours taken from it); detoured : indices of
    detour moves. Returns the Figure (never shown).
    """
    from planner.model.workspace import WorkspaceSet

    if isinstance(cell, WorkspaceSet):
        from planner.model.cell import Cell

        cell = Cell(workspaces=cell)
    if verified is not None:
        route = verified.route if route is None else route
        detoured = verified.detoured if detoured is None else detoured
        q = verified.q_start if q is None else q
    wset = cell.workspaces
    new_figure = ax is None
    if zoom is None:
        zoom = new_figure and route is not None and bool(list(route.moves))
    if new_figure:
        fig, ax = new_axes3d(figsize=figsize, elev=elev, azim=azim)
    else:
        fig = ax.get_figure(root=True)
        ax.computed_zorder = False
        ax.view_init(elev=elev, azim=azim)
        for name, label in (("x", "x [mm]"), ("y", "y [mm]"), ("z", "z [mm]")):
            getattr(ax, f"set_{name}label")(label)
    draw_workspaces(ax, wset)
    pts = draw_points(ax, wset, tolerance=show_tolerance, link_labels=link_labels)
    obst = draw_obstacles(ax, cell) if show_obstacles else []
    drew_robot = ""
    if show_robot and cell.robot is not None:
        given = q is not None
        if q is None:
            q = cell.robot.start_joints
        if q is not None:
            robot = robot if robot is not None else _load_robot_for(cell)
            if robot is not None:
                label = _pose_label(robot, q, route, given)
                if draw_robot(ax, robot, q, label=label, tool=cell.tool, convention=cell.convention):
                    drew_robot = label
    kinds = set()
    if route is not None:
        draw_route(ax, route, detoured=detoured or ())
        kinds = {str(m.kind) for m in route.moves}
        if detoured:
            kinds.add("detour")
    if zoom:
        # the route fills the view; the arm and far obstacles may leave it (clipped)
        zp = _zoom_points(cell, route)
        set_equal_aspect(ax, margin=0.06, points=zp)
        # Lines and labels beyond the zoomed box are cut (matplotlib's axlim_clip; its public
        # setter is only a constructor argument). Faces stay: a cut table would vanish whole.
        for art in list(ax.lines) + list(ax.texts):
            art._axlim_clip = True
        inset = fig.add_axes((0.70, 0.02, 0.29, 0.29), projection="3d")
        inset.computed_zorder = False
        inset.view_init(elev=elev, azim=azim)
        draw_workspaces(inset, wset, labels=False, alpha=0.3)
        draw_obstacles(inset, cell, labels=False)
        draw_route(inset, route, markers=False, detoured=detoured or ())
        if drew_robot:
            draw_robot(inset, robot, q)
        # the zoomed region, as a box in the overview
        lo = np.array([ax.get_xlim()[0], ax.get_ylim()[0], ax.get_zlim()[0]])
        hi = np.array([ax.get_xlim()[1], ax.get_ylim()[1], ax.get_zlim()[1]])
        corners = geo.box_corners(lo, np.eye(3), hi - lo)
        for e in range(8):
            for bit in (1, 2, 4):
                if not e & bit:
                    c = corners[[e, e | bit]]
                    inset.plot(c[:, 0], c[:, 1], c[:, 2], color="tab:red", linewidth=0.8,
                               gid="inset:zoom")
        set_equal_aspect(inset, margin=0.02)
        inset.set_axis_off()
        inset.set_title("overview (red: zoomed view)", fontsize=8)
        inset.set_gid("inset")
    else:
        set_equal_aspect(ax)
    if legend:
        ax.legend(handles=_legend_handles(bool(pts["entry"] or pts["exit"]), bool(pts["links"]),
                                          [c.wspc_name for c in obst], drew_robot, kinds,
                                          route is not None),
                  loc="upper left", fontsize=8, framealpha=0.85)
    if title is None:
        src = cell.name or cell.source or wset.source
        title = f"{Path(src).name}" if src and not cell.name else (src or "cell")
        if route is not None and getattr(route, "workspaces", None):
            title += "  —  route " + " \u2192 ".join(str(n) for n in route.workspaces)
            title += f" ({route.length_mm:.0f} mm)"
        if drew_robot:
            title += f", {drew_robot}"
    ax.set_title(title)
    return fig


def plot_route(cell, route=None, q=None, *, verified=None, robot=None, title=None,
               figsize=(10.0, 8.0)) -> Figure:
    """What ``wspc route --plot`` draws: the route zoomed with an overview of the cell inset,
    the robot at the route's start (``verified.q_start``) when the robot checks ran."""
    return plot_cell(cell, route, q, robot=robot, verified=verified, title=title, figsize=figsize,
                     zoom=True, link_labels=True)


def plot_cell_views(cell, route=None, q=None, *, robot=None, title: str | None = None,
                    figsize=(15.0, 7.0), verified=None) -> Figure:
    """Two views side by side: the whole cell (left, as ``plot_cell``) and a close-up of the
    workspaces, points, labelled paths and route without obstacles or robot (right), where
    the small features (points, tolerance half-spheres, route corners) are readable."""
    from dataclasses import replace

    from planner.model.workspace import WorkspaceSet

    if verified is not None:
        route = verified.route if route is None else route
        q = verified.q_start if q is None else q
    detoured = verified.detoured if verified is not None else ()
    fig = Figure(figsize=figsize, layout="constrained")
    left = fig.add_subplot(1, 2, 1, projection="3d")
    right = fig.add_subplot(1, 2, 2, projection="3d")
    plot_cell(cell, route=route, q=q, robot=robot, ax=left, title=title, zoom=False,
              detoured=detoured)
    bare = cell if isinstance(cell, WorkspaceSet) else replace(cell, obstacles=())
    plot_cell(bare, route=route, ax=right, show_robot=False, legend=False, link_labels=True,
              elev=32, azim=-40, title="close-up: workspaces, points and paths", zoom=False,
              detoured=detoured)
    return fig


def plot_workspace_graph(G, pos=None, wset=None, figsize=(7.0, 5.5), title: str | None = None) -> Figure:
    """The workspace graph: nodes are workspaces, transfer edges (exit->entry paths) solid
    arrows, crossing edges (intersecting workspaces, both directions) one dashed line.

    G : networkx DiGraph whose edges carry ``kind`` = "transfer" | "crossing" (and
    ``transfer=True`` on a crossing pair that also has a path), as ``graphs.build.workspace_graph``
    makes it. pos : optional {node: (x, y)}; else, with ``wset`` or node attributes ``centre``,
    the workspaces' centres seen from above (x, y in mm), else a seeded spring layout. Each
    transfer edge is labelled with its ``length`` (mm, the exit -> entry distance). title :
    default "workspace graph: <the set's file name>". Returns the Figure.
    """
    import networkx as nx

    fig = Figure(figsize=figsize, layout="constrained")
    ax = fig.add_subplot()
    if pos is None:
        centres = nx.get_node_attributes(G, "centre")
        if wset is not None and all(n in wset for n in G.nodes):
            pos = {n: tuple(wset.centre(n)[:2]) for n in G.nodes}
        elif G.number_of_nodes() and len(centres) == G.number_of_nodes():
            pos = {n: tuple(np.asarray(c, dtype=float)[:2]) for n, c in centres.items()}
        else:
            pos = nx.spring_layout(G, seed=0)
    # graphs.build.workspace_graph keeps kind="crossing" on a pair that also has a path, with
    # transfer=True: draw both the arrow and the dashed line then.
    transfer = [(u, v) for u, v, d in G.edges(data=True)
                if d.get("kind") == "transfer" or d.get("transfer")]
    crossing = sorted({tuple(sorted((u, v), key=str)) for u, v, k in G.edges(data="kind")
                       if k == "crossing"}, key=str)
    nx.draw_networkx_nodes(G, pos, ax=ax, node_color=COLOURS["workspace"], edgecolors="k",
                           node_size=650)
    nx.draw_networkx_labels(G, pos, ax=ax, font_weight="bold")
    if transfer:
        # Opposite transfers i->j and j->i would overlap: bend them apart.
        nx.draw_networkx_edges(G, pos, edgelist=transfer, ax=ax, edge_color=COLOURS["transfer"],
                               width=2.0, arrows=True, arrowstyle="-|>", arrowsize=18,
                               node_size=650, connectionstyle="arc3,rad=0.15")
    if crossing:
        nx.draw_networkx_edges(nx.Graph(crossing), pos, edgelist=crossing, ax=ax,
                               edge_color=COLOURS["crossing"], width=2.0, style="dashed",
                               node_size=650)
    lengths = {(u, v): f"{d['length']:.0f} mm" for u, v, d in G.edges(data=True)
               if (u, v) in set(transfer) and d.get("length") is not None}
    if lengths:
        # on the same arcs as the arrows (rad 0.15), nearer the source: i->j and j->i apart
        nx.draw_networkx_edge_labels(G, pos, edge_labels=lengths, ax=ax, font_size=8,
                                     label_pos=0.35, connectionstyle="arc3,rad=0.15",
                                     font_color=COLOURS["workspace_edge"],
                                     bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none",
                                               alpha=0.85))
    names = {n: nm for n, nm in G.nodes(data="name") if nm}
    if wset is not None:
        names.update({n: wset[n].name for n in G.nodes if n in wset and wset[n].name})
    for n, nm in names.items():  # a workspace's name under its number
        x, y = pos[n]
        ax.annotate(nm, (x, y), xytext=(0, -20), textcoords="offset points", ha="center",
                    va="top", fontsize=8, color=COLOURS["workspace_edge"])
    fig.legend(handles=[Line2D([], [], color=COLOURS["transfer"], linewidth=2, marker=">",
                               label="transfer (exit \u2192 entry)"),
                        Line2D([], [], color=COLOURS["crossing"], linewidth=2, linestyle="--",
                               label="crossing (intersecting)")],
               loc="outside lower center", ncols=2, fontsize=8)
    if title is None:
        src = getattr(wset, "source", None) if wset is not None else G.graph.get("name")
        title = "workspace graph" + (f": {Path(str(src)).name}" if src else "")
    ax.set_title(title)
    ax.set_axis_off()
    ax.margins(0.15)
    return fig


@dataclass(frozen=True, eq=False)
class RouteProfiles:
    """What ``plot_leg_profiles`` draws, sampled along a route by ``route_profiles``.

    s_mm (k,) TCP arc length, mm; clearance_mm (k,) robot + tool to the nearest obstacle, mm
    (+inf without obstacles); joints_deg (k, n) degrees; move_ends_mm (m,) arc length at the end
    of each verified move; kinds (m,) their kinds; ok False when a move was refused, then
    ``reason`` says which and why and the arrays stop there.
    """

    s_mm: np.ndarray
    clearance_mm: np.ndarray
    joints_deg: np.ndarray
    move_ends_mm: np.ndarray
    kinds: tuple[str, ...]
    ok: bool = True
    reason: str = ""


def route_profiles(ctx, route, q_start=None) -> RouteProfiles:
    """Follow every move of ``route`` with ``planner.robot.context.verify_leg`` (each warm-started from
    the previous one's last joints) and sample clearance and joints along it.

    ctx : ``planner.robot.context.RobotContext`` (``make_context(cell)``); route : Route;
    q_start : (n,) degrees at the route's start, default solved by IK near the robot's start
    joints (``verify.start_joints``).
    """
    from planner.robot import collision  # lazy: FCL and Pinocchio are heavy
    from planner.robot import kinematics
    from planner.robot import context as verify

    moves = list(route.moves)
    n = ctx.robot.nq
    if not moves:
        z = np.zeros(0)
        return RouteProfiles(z, z, np.zeros((0, n)), z, ())
    q = (verify.start_joints(ctx, moves[0].start) if q_start is None
         else np.asarray(q_start, dtype=float))
    Q, ends, kinds = [q[None]], [], []
    ok, reason = True, ""
    for k, mv in enumerate(moves):
        rep = verify.verify_leg(ctx, mv.start, mv.end, q)
        if len(rep.q_path):
            Q.append(rep.q_path[1:])  # its first sample is the previous leg's last
        if not rep.ok:
            ok, reason = False, f"move {k} ({mv.kind}) refused at {rep.stage}: {rep.reason}"
            break
        q = rep.q_end
        ends.append(len(np.concatenate(Q)) - 1)
        kinds.append(str(mv.kind))
    Q = np.concatenate(Q)
    p = kinematics.tcp_positions(ctx.robot, Q)
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))]
    c = np.array([collision.clearance(ctx.scene, ctx.robot, qq) for qq in Q])
    return RouteProfiles(s, c, Q, s[np.asarray(ends, dtype=int)], tuple(kinds), ok, reason)


def plot_leg_profiles(s_mm, clearance_mm=None, joints_deg=None, *, move_ends_mm=None,
                      kinds: Sequence[str] | None = None, min_clearance_mm: float | None = None,
                      figsize=(8.0, 5.5)) -> Figure:
    """Clearance and joint angles along a route, against arc length.

    Either plain arrays, as below, or one ``RouteProfiles`` (from ``route_profiles``) as the
    first argument.

    s_mm : (k,) float, mm, arc length of the TCP along the route (non-decreasing).
    clearance_mm : (k,) float, mm, distance robot+tool to the nearest obstacle, or None.
    joints_deg : (k, 6) float, degrees, or None. move_ends_mm : (n_moves,) arc length at the
    end of each move (vertical guides), with optional ``kinds`` (n_moves,) to shade them.
    min_clearance_mm : draws the required clearance as a horizontal line.
    Returns the Figure (one or two panels sharing s).
    """
    if isinstance(s_mm, RouteProfiles):
        prof = s_mm
        s_mm, clearance_mm, joints_deg = prof.s_mm, prof.clearance_mm, prof.joints_deg
        move_ends_mm, kinds = prof.move_ends_mm, prof.kinds
    s = np.asarray(s_mm, dtype=float).reshape(-1)
    panels = []
    if clearance_mm is not None:
        c = np.asarray(clearance_mm, dtype=float).reshape(-1)
        if c.shape != s.shape:
            raise ValueError(f"clearance_mm: expected shape {s.shape} like s_mm, got {c.shape}")
        panels.append(("clearance", c))
    if joints_deg is not None:
        j = np.asarray(joints_deg, dtype=float)
        if j.ndim != 2 or j.shape[0] != s.shape[0]:
            raise ValueError(f"joints_deg: expected shape ({s.shape[0]}, n_joints), got {j.shape}")
        panels.append(("joints", j))
    if not panels:
        raise ValueError("plot_leg_profiles: give clearance_mm, joints_deg or both")
    fig = Figure(figsize=figsize, layout="constrained")
    axes = fig.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
    ends = None if move_ends_mm is None else np.asarray(move_ends_mm, dtype=float).reshape(-1)
    for ax, (name, y) in zip(axes, panels):
        if ends is not None:
            starts = np.concatenate([[s[0] if len(s) else 0.0], ends[:-1]])
            for k, (a, b) in enumerate(zip(starts, ends)):
                if kinds is not None:
                    ax.axvspan(a, b, color=COLOURS.get(str(kinds[k]), "0.9"), alpha=0.08, lw=0)
                ax.axvline(b, color="0.6", linewidth=0.8, linestyle=":")
        if name == "clearance":
            ax.plot(s, y, color="tab:blue", label="clearance", gid="profile:clearance")
            if min_clearance_mm is not None:
                ax.axhline(min_clearance_mm, color="tab:red", linestyle="--", linewidth=1,
                           label=f"required {min_clearance_mm:g} mm")
            ax.set_ylabel("clearance [mm]")
            ax.legend(loc="best", fontsize=8)
        else:
            for k in range(y.shape[1]):
                ax.plot(s, y[:, k], label=f"A{k + 1}", gid=f"profile:joint{k + 1}")
            ax.set_ylabel("joint angle [deg]")
            ax.legend(loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=8)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("arc length along the route [mm]")
    return fig


# -- files -------------------------------------------------------------------------------------------
def figure_bytes(fig: Figure, fmt: str = "png", dpi: int = 150, **savefig_kwargs) -> bytes:
    """The rendered figure, e.g. PNG bytes."""
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, dpi=dpi, **savefig_kwargs)
    return buf.getvalue()


def save_figure(fig: Figure, path, dpi: int = 150, **savefig_kwargs) -> Path:
    """Write ``fig`` to ``path`` (format from the suffix, e.g. .png, .svg, .pdf) atomically
    (``atomic.atomic_write_bytes``: a failure leaves any existing ``path`` untouched). Raises
    ``WspcError`` (100) when the folder cannot be written. Returns the path.
    """
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower() or "png"
    atomic_write_bytes(path, figure_bytes(fig, fmt, dpi, **savefig_kwargs))
    return path
