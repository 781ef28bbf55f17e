"""A self-contained 3D page of a cell and a route, for the browser (plotly, inlined).

``page_html(cell, route, verified)`` returns ONE HTML document that needs no network: plotly.js
is inlined (``include_plotlyjs=True``, ~4.7 MB). It shows the workspaces (numbered, named), the
entry/exit points with their tolerance half-spheres (rule 11), the exit->entry paths, the
obstacles (named, one colour each), the route's moves coloured by kind, and the robot: animated
along the verified joint path with a scrubber (slider) and play/pause buttons, or at its start
joints when there is no verified route. Hovering a move shows its kind, workspaces, length and
what the robot checks measured on it (clearance, joint step, speed when the report has one).

Like ``figures``, this module computes nothing the robot layer computes: the robot's pose comes
from ``planner.robot`` (placed link meshes when the robot layer offers them, else its joint
frames); all coordinates are world mm, angles degrees.

The page is deterministic: the same input gives the same bytes (fixed div id, no timestamps).
"""
from __future__ import annotations

import html as _html
import json
import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from planner.model import geometry as geo
from planner.plot.figures import (COLOURS, OBSTACLE_COLOURS, _BOX_FACES, _shape_polys, _sphere_grid,
                                  obstacle_name)

__all__ = ["page_html", "page_figure", "robot_animation", "RobotAnimation", "MAX_FRAMES",
           "ROBOT_TRACE_PREFIX"]

#: Largest number of animation frames (robot poses) on the page; the joint path is sampled
#: evenly (each move's last sample always kept) so a long route stays a few MB.
MAX_FRAMES = 120

#: Every trace that moves with the scrubber has a name starting with this.
ROBOT_TRACE_PREFIX = "robot"

#: Kind colours as CSS (plotly does not know matplotlib's "tab:" names).
_CSS = {"tab:cyan": "#17becf", "tab:green": "#2ca02c", "tab:red": "#d62728", "tab:blue": "#1f77b4",
        "tab:orange": "#ff7f0e", "tab:purple": "#9467bd", "gold": "#ffd700", "magenta": "#ff00ff",
        "black": "#000000", "0.15": "#262626", "0.55": "#8c8c8c"}

def _css(name: str) -> str:
    return _CSS.get(COLOURS.get(name, name), COLOURS.get(name, name))


# -- geometry as plotly traces ---------------------------------------------------------------------
def _triangles(polys) -> tuple[np.ndarray, np.ndarray]:
    """Fan-triangulate convex planar polygons: vertices (n, 3) and faces (m, 3) int."""
    verts, faces = [], []
    base = 0
    for p in polys:
        p = np.asarray(p, dtype=float)
        k = len(p)
        verts.append(p)
        faces += [(base, base + t, base + t + 1) for t in range(1, k - 1)]
        base += k
    if not verts:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=int)
    return np.concatenate(verts), np.asarray(faces, dtype=int).reshape(-1, 3)


def _mesh(go, verts, faces, *, name, colour, opacity, hover, legendgroup=None, showlegend=True,
          flat=False):
    v = np.round(np.asarray(verts, dtype=float), 2)
    f = np.asarray(faces, dtype=int)
    return go.Mesh3d(x=v[:, 0], y=v[:, 1], z=v[:, 2], i=f[:, 0], j=f[:, 1], k=f[:, 2],
                     color=colour, opacity=opacity, name=name, hovertext=hover, hoverinfo="text",
                     legendgroup=legendgroup or name, showlegend=showlegend, flatshading=flat)


def _box_mesh(corners) -> tuple[np.ndarray, np.ndarray]:
    return _triangles([corners[list(f)] for f in _BOX_FACES])


def _box_edges(corners) -> np.ndarray:
    """The 12 edges of a box as one polyline with NaN breaks, (36, 3)."""
    out = []
    for a in range(8):
        for bit in (1, 2, 4):
            if not a & bit:
                out += [corners[a], corners[a | bit], [np.nan] * 3]
    return np.asarray(out, dtype=float)


def _half_sphere_mesh(wset, owner: int, centre, n_u: int = 20, n_v: int = 12):
    """Rule 11's tolerance region: the ball of radius R around a point cut by its own box."""
    i = wset.position_of(owner)
    r = float(wset.tolerances[i])
    X, Y, Z = _sphere_grid(centre, r, n_u, n_v)
    mids = np.stack([(X[:-1, :-1] + X[1:, 1:]) / 2, (Y[:-1, :-1] + Y[1:, 1:]) / 2,
                     (Z[:-1, :-1] + Z[1:, 1:]) / 2], axis=-1)
    inside = geo.points_in_boxes(mids.reshape(-1, 3), wset.origins[i][None], wset.rotations[i][None],
                                 wset.dims[i][None], 1e-9 * r)[:, 0].reshape(mids.shape[:2])
    polys = []
    for a in range(X.shape[0] - 1):
        for b in range(X.shape[1] - 1):
            if inside[a, b]:
                polys.append([(X[a, b], Y[a, b], Z[a, b]), (X[a + 1, b], Y[a + 1, b], Z[a + 1, b]),
                              (X[a + 1, b + 1], Y[a + 1, b + 1], Z[a + 1, b + 1]),
                              (X[a, b + 1], Y[a, b + 1], Z[a, b + 1])])
    v, f = _triangles(polys)
    # Quads that straddle the box's face are pressed onto it (clamped in the box frame), so the
    # drawn region is exactly ball-inside-box up to the grid's resolution, never outside the box.
    o, R, d = wset.origins[i], wset.rotations[i], wset.dims[i]
    local = np.clip(geo.world_to_local(v, o, R), 0.0, d)
    return geo.local_to_world(local, o, R), f


def _arrowhead(tip, direction, length: float = 30.0, radius: float = 9.0, n: int = 12):
    """A cone (vertices (n + 2, 3), faces (2n, 3)) whose tip is at ``tip`` pointing along
    ``direction``; mm. Plotly's own Cone trace sizes itself from the data's spacing."""
    d = np.asarray(direction, dtype=float)
    d = d / max(float(np.linalg.norm(d)), 1e-9)
    a = np.cross(d, [0.0, 0.0, 1.0] if abs(d[2]) < 0.9 else [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(d, a)
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    base = np.asarray(tip, float) - length * d
    ring = base + radius * (np.cos(t)[:, None] * a + np.sin(t)[:, None] * b)
    verts = np.vstack([ring, np.asarray(tip, float), base])
    faces = [(k, (k + 1) % n, n) for k in range(n)] + [(k, (k + 1) % n, n + 1) for k in range(n)]
    return verts, np.asarray(faces, dtype=int)


def _workspace_traces(go, wset) -> list:
    traces = []
    edges, label_xyz, label_text = [], [], []
    for i, n in enumerate(wset.numbers):
        w = wset[n]
        corners = geo.box_corners(wset.origins[i], wset.rotations[i], wset.dims[i])
        v, f = _box_mesh(corners)
        d = wset.dims[i]
        hover = (f"workspace {n}{' ' + _html.escape(w.name) if w.name else ''}<br>"
                 f"W×L×H {d[0]:g}×{d[1]:g}×{d[2]:g} mm, R {wset.tolerances[i]:g} mm")
        traces.append(_mesh(go, v, f, name=f"workspace {n}", colour=_css("workspace"),
                            opacity=0.12, hover=hover, legendgroup="workspaces",
                            showlegend=(i == 0)))
        traces[-1].update(name="workspaces")
        edges.append(_box_edges(corners))
        top = wset.origins[i] + wset.rotations[i] @ (wset.dims[i] * (0.5, 0.5, 1.0))
        label_xyz.append(top)
        label_text.append(f"<b>{n}</b>" + (f" {_html.escape(w.name)}" if w.name else ""))
    if edges:
        e = np.concatenate(edges)
        traces.append(go.Scatter3d(x=e[:, 0], y=e[:, 1], z=e[:, 2], mode="lines",
                                   line=dict(color="#1f5f6f", width=2),
                                   name="workspace edges", legendgroup="workspaces",
                                   showlegend=False, hoverinfo="skip"))
        t = np.asarray(label_xyz)
        traces.append(go.Scatter3d(x=t[:, 0], y=t[:, 1], z=t[:, 2], mode="text", text=label_text,
                                   textposition="top center", textfont=dict(color="#1f5f6f", size=14),
                                   name="workspace numbers", legendgroup="workspaces",
                                   showlegend=False, hoverinfo="skip"))
    return traces


def _point_traces(go, wset) -> list:
    traces = []
    for kind in ("entry", "exit"):
        xyz, text, tol_v, tol_f = [], [], [], []
        base = 0
        for w in wset:
            pts = w.entry_points if kind == "entry" else w.exit_points
            for p in pts:
                c = wset.to_world(w.number, p.local)
                xyz.append(c)
                other = f"from {p.ws_num}" if kind == "entry" else f"to {p.ws_num}"
                text.append(f"workspace {w.number} {kind} {other}<br>"
                            f"({c[0]:.1f}, {c[1]:.1f}, {c[2]:.1f}) mm, R {w.tolerance:g} mm")
                v, f = _half_sphere_mesh(wset, w.number, c)
                tol_v.append(v)
                tol_f.append(f + base)
                base += len(v)
        if not xyz:
            continue
        a = np.asarray(xyz)
        col = _css(kind)
        traces.append(go.Scatter3d(x=a[:, 0], y=a[:, 1], z=a[:, 2], mode="markers",
                                   marker=dict(size=5, color=col, line=dict(color="black", width=1)),
                                   name=f"{kind} points", hovertext=text, hoverinfo="text"))
        if base:
            traces.append(_mesh(go, np.concatenate(tol_v), np.concatenate(tol_f),
                                name=f"{kind} tolerance (half-sphere)", colour=col, opacity=0.35,
                                hover=f"{kind} tolerance: ball of radius R inside its workspace"))
    xyz, text, cones = [], [], []
    for link in wset.links:
        a, b = np.asarray(link.exit_world, float), np.asarray(link.entry_world, float)
        xyz += [a, b, [np.nan] * 3]
        t = f"path {link.src} \u2192 {link.dst}: exit \u2192 entry, {np.linalg.norm(b - a):.1f} mm"
        text += [t, t, ""]
        cones.append((b, b - a))
    if xyz:
        a = np.asarray(xyz, dtype=float)
        traces.append(go.Scatter3d(x=a[:, 0], y=a[:, 1], z=a[:, 2], mode="lines",
                                   line=dict(color="black", width=3), name="exit \u2192 entry paths",
                                   legendgroup="paths", hovertext=text, hoverinfo="text"))
        verts, faces = [], []
        for k, (tip, d) in enumerate(cones):
            v, f = _arrowhead(tip, d)
            verts.append(v)
            faces.append(f + len(v) * k)
        traces.append(_mesh(go, np.concatenate(verts), np.concatenate(faces), name="path arrows",
                            colour="black", opacity=1.0, hover="arrow head: the entry end",
                            legendgroup="paths", showlegend=False))
    return traces


def _obstacle_traces(go, cell) -> list:
    traces = []
    for k, shape in enumerate(cell.obstacles):
        polys, _ = _shape_polys(shape, cell.convention)
        v, f = _triangles(polys)
        name = obstacle_name(shape, k)
        size = ", ".join(f"{s:g}" for s in shape.size)
        traces.append(_mesh(go, v, f, name=f"obstacle: {name}",
                            colour=OBSTACLE_COLOURS[k % len(OBSTACLE_COLOURS)], opacity=0.45,
                            hover=f"obstacle {_html.escape(name)}<br>{shape.kind} ({size}) mm",
                            flat=True))
    return traces


# -- route and the robot's reports -----------------------------------------------------------------
def _leg_numbers(leg) -> dict[str, float]:
    """The public numeric fields of one verification report (whatever the robot layer adds)."""
    out = {}
    names = [f.name for f in fields(leg)] if hasattr(leg, "__dataclass_fields__") else []
    for name in names:
        if name.startswith("_"):
            continue
        val = getattr(leg, name)
        if isinstance(val, (bool, np.bool_)) or not isinstance(val, (int, float, np.floating, np.integer)):
            continue
        out[name] = float(val)
    return out


def _fmt(x: float, unit: str = "") -> str:
    if x is None or not math.isfinite(x):
        return "none" if unit == " mm" else "—"
    return f"{x:.1f}{unit}" if abs(x) >= 0.1 or x == 0 else f"{x:.3g}{unit}"


def move_hover(k: int, move, leg=None, detour: bool = False) -> str:
    """The hover text of move ``k``: kind, workspaces, length, clearance, joint step, speed."""
    ws = " \u2192 ".join(map(str, move.workspaces))
    lines = [f"<b>move {k + 1}: {move.kind}</b>{' (detour)' if detour else ''}",
             f"workspaces {ws}", f"length {_fmt(float(move.length), ' mm')}"]
    if leg is None:
        lines.append("robot checks: not run (TCP route only)")
        return "<br>".join(lines)
    nums = _leg_numbers(leg)
    lines.append(f"clearance {_fmt(nums.get('min_clearance_mm', math.inf), ' mm')}")
    if "max_joint_step_deg" in nums:
        lines.append(f"largest joint step {_fmt(nums['max_joint_step_deg'], '°')}")
    speed = [(n, v) for n, v in nums.items() if "speed" in n or "velocity" in n]
    if speed:
        lines += [f"{n.replace('_', ' ')} {_fmt(v)}" for n, v in speed]
    else:
        lines.append("speed: not in the robot's report")
    if "duration_s" in nums:
        lines.append(f"duration {_fmt(nums['duration_s'], ' s')}")
    return "<br>".join(lines)


def _route_traces(go, route, verified) -> list:
    moves = list(route.moves)
    legs = list(verified.legs) if verified is not None else [None] * len(moves)
    detoured = set(getattr(verified, "detoured", ()) or ())
    traces, shown = [], set()
    for k, (mv, leg) in enumerate(zip(moves, legs)):
        a = np.asarray(mv.start, dtype=float)[:3]
        b = np.asarray(mv.end, dtype=float)[:3]
        kind = str(mv.kind)
        # Hover works on a line's vertices only: sample the move so it answers all along it.
        n = max(2, min(25, int(np.linalg.norm(b - a) / 20.0) + 2))
        p = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
        text = move_hover(k, mv, leg, k in detoured)
        # A transfer lies exactly on its exit->entry arrow: draw it wider and dashed so both show.
        style = dict(color=_css(kind), width=9 if kind == "transfer" else 6,
                     dash="dash" if kind == "transfer" else ("dot" if k in detoured else "solid"))
        traces.append(go.Scatter3d(x=p[:, 0], y=p[:, 1], z=p[:, 2], mode="lines", line=style,
                                   name=f"{kind} move" + (" (detour)" if k in detoured else ""),
                                   legendgroup=f"route:{kind}",
                                   showlegend=(kind, k in detoured) not in shown,
                                   hovertext=[text] * n, hoverinfo="text"))
        shown.add((kind, k in detoured))
    if moves:
        s = np.asarray(moves[0].start, dtype=float)[:3]
        g = np.asarray(moves[-1].end, dtype=float)[:3]
        traces.append(go.Scatter3d(x=[s[0]], y=[s[1]], z=[s[2]], mode="markers",
                                   marker=dict(symbol="diamond-open", size=9, color="#b8860b",
                                               line=dict(width=3)),
                                   name="start", hovertext=f"start ({s[0]:.1f}, {s[1]:.1f}, {s[2]:.1f})",
                                   hoverinfo="text"))
        traces.append(go.Scatter3d(x=[g[0]], y=[g[1]], z=[g[2]], mode="markers",
                                   marker=dict(symbol="diamond", size=7, color=_css("goal"),
                                               line=dict(color="black", width=1)),
                                   name="goal", hovertext=f"goal ({g[0]:.1f}, {g[1]:.1f}, {g[2]:.1f})",
                                   hoverinfo="text"))
    return traces


def _frame_indices(verified, max_frames: int = MAX_FRAMES) -> tuple[np.ndarray, list[int]]:
    """Sample indices into ``verified.joint_path`` and, for each, the move it belongs to."""
    sizes = [len(leg.q_path) - 1 for leg in verified.legs]  # joint_path drops each first sample
    ends = np.cumsum(sizes)  # index of each move's last sample in joint_path
    total = int(ends[-1]) + 1 if len(ends) else 1
    idx = set(np.linspace(0, total - 1, min(max_frames, total)).round().astype(int).tolist())
    idx |= {0, *map(int, ends)}
    idx = np.array(sorted(idx), dtype=int)
    move_of = [int(np.searchsorted(ends, i)) if len(ends) else 0 for i in idx]
    return idx, [min(m, len(sizes) - 1) for m in move_of]


@dataclass(frozen=True, eq=False)
class RobotAnimation:
    """The robot along a route, as the page animates it: rigid parts and their placements.

    parts : (name, key, local vertices (n, 3) mm, faces (m, 3) int) — each part is rigid in the
        frame ``key`` (a joint index of the robot layer's ``joint_transforms``, or -1 for the
        TCP frame, which carries the tool). poses : (F, K, 12) float, per frame and frame key the
        world placement as R (row-major 9) then t (3, mm); ``keys`` (K,) lists the frame keys in
        that order. tcp : (F, 3) mm, the TCP at each frame. move_of : (F,) the move (0-based)
        each frame belongs to.
    """

    parts: tuple
    keys: tuple[int, ...]
    poses: np.ndarray
    tcp: np.ndarray
    move_of: tuple[int, ...]


def _shared(vertices, faces) -> tuple[np.ndarray, np.ndarray]:
    """Merge repeated vertices (meshes read without processing keep 3 per triangle): the page
    carries each vertex once. Rounded to 0.01 mm first."""
    v = np.round(np.asarray(vertices, dtype=float), 2)
    uniq, inverse = np.unique(v, axis=0, return_inverse=True)
    return uniq, inverse.reshape(-1)[np.asarray(faces, dtype=int)]


def _tool_parts(cell) -> list:
    """The tool's shapes as meshes in the TCP frame (their poses are given in it)."""
    out = []
    for k, shape in enumerate(cell.tool):
        polys, _ = _shape_polys(shape, cell.convention)
        v, f = _triangles(polys)
        out.append((f"tool: {shape.name or k + 1}", -1, *_shared(v, f)))
    return out


class _RobotDrawer:
    """The robot's geometry, asked of the robot layer (no FK here): its collision meshes
    (``planner.robot.meshes.link_meshes``, in their joint frames) placed by the robot layer's
    ``kinematics.joint_transforms``, the tool placed at ``kinematics.tcp_transform``. When the
    robot layer has no meshes, a skeleton through ``kinematics.joint_positions``."""

    def __init__(self, cell):
        from planner.robot import kinematics as kin

        self.kin = kin
        self.cell = cell
        self.robot = kin.load_robot(cell.robot, cell.convention)
        self.parts = None
        try:  # the real meshes arrive with the robot layer's mesh module
            from planner.robot import meshes

            self.parts = [(m.name, int(m.joint), *_shared(m.vertices, m.faces))
                          for m in meshes.link_meshes(self.robot)] + _tool_parts(cell)
        except (ImportError, AttributeError):
            self.parts = None

    def placements(self, q) -> tuple[tuple[int, ...], np.ndarray, np.ndarray]:
        """(keys, (K, 12) placements, TCP (3,)) at joints ``q`` (deg)."""
        R, t = self.kin.joint_transforms(self.robot, q)
        Rt, pt = self.kin.tcp_transform(self.robot, q)
        keys = tuple(sorted({k for _, k, _, _ in self.parts}))
        rows = [np.r_[(Rt if k < 0 else R[k]).reshape(-1), pt if k < 0 else t[k]] for k in keys]
        return keys, np.asarray(rows), np.asarray(pt, dtype=float)

    def animation(self, Q, move_of) -> RobotAnimation:
        placed = [self.placements(q) for q in Q]
        keys = placed[0][0]
        return RobotAnimation(tuple(self.parts), keys, np.stack([p[1] for p in placed]),
                              np.stack([p[2] for p in placed]), tuple(move_of))

    def traces(self, go, q) -> list:
        """The robot at one configuration (the page's first frame; also without JavaScript)."""
        q = np.asarray(q, dtype=float)
        out = []
        if self.parts is not None:
            keys, rows, _ = self.placements(q)
            where = {k: i for i, k in enumerate(keys)}
            for name, key, v, f in self.parts:
                T = rows[where[key]]
                w = v @ T[:9].reshape(3, 3).T + T[9:]
                tool = name.startswith("tool")
                out.append(_mesh(go, w, f, name=f"{ROBOT_TRACE_PREFIX}: {name}",
                                 colour="#e6a118" if tool else "#a9b4bf", opacity=1.0,
                                 hover=f"{'tool' if tool else 'robot link'} {_html.escape(name)}",
                                 legendgroup="robot", showlegend=False))
            out[0].update(showlegend=True, name=f"{ROBOT_TRACE_PREFIX} (collision meshes)")
        else:
            p = np.asarray(self.kin.joint_positions(self.robot, q), dtype=float).reshape(-1, 3)
            p = np.round(p, 2)
            out.append(go.Scatter3d(x=p[:, 0], y=p[:, 1], z=p[:, 2], mode="lines+markers",
                                    line=dict(color="#404040", width=14),
                                    marker=dict(size=5, color="white", line=dict(color="#404040", width=2)),
                                    name=f"{ROBOT_TRACE_PREFIX} (joint frames)", legendgroup="robot",
                                    hoverinfo="skip"))
        tcp = np.asarray(self.kin.tcp_pose(self.robot, q), dtype=float)[:3]
        out.append(go.Scatter3d(x=[tcp[0]], y=[tcp[1]], z=[tcp[2]], mode="markers",
                                marker=dict(symbol="x", size=5, color="#111111"),
                                name=f"{ROBOT_TRACE_PREFIX} TCP", legendgroup="robot",
                                showlegend=False,
                                hovertext=f"TCP ({tcp[0]:.1f}, {tcp[1]:.1f}, {tcp[2]:.1f})",
                                hoverinfo="text"))
        return out


def _tcp_only_traces(go, route):
    s = np.asarray(route.moves[0].start, dtype=float)[:3]
    return [go.Scatter3d(x=[s[0]], y=[s[1]], z=[s[2]], mode="markers",
                         marker=dict(size=6, color="#111111"), name=f"{ROBOT_TRACE_PREFIX} TCP",
                         hoverinfo="skip")]


def robot_animation(cell, verified, max_frames: int = MAX_FRAMES) -> RobotAnimation | None:
    """What the page's scrubber poses: the robot along ``verified.joint_path`` (at most
    ``max_frames`` poses, each move's last one kept). None without a robot model, a verified
    route, or link meshes in the robot layer."""
    if cell.robot is None or verified is None or not len(verified.legs):
        return None
    drawer = _RobotDrawer(cell)
    if drawer.parts is None:
        return None
    idx, move_of = _frame_indices(verified, max_frames)
    return drawer.animation(np.asarray(verified.joint_path)[idx], move_of)


# The scrubber for mesh robots: plotly's frames would repeat every vertex in every frame (tens
# of MB); instead the page holds each part once and poses it here from 12 numbers per frame.
_POSE_JS = r"""
(function () {
  const gd = document.getElementById('{plot_id}');
  const A = JSON.parse(document.getElementById('wspc-robot-data').textContent);
  const where = {}; A.keys.forEach((k, i) => { where[k] = i; });
  function pose(f) {
    f = Math.max(0, Math.min(A.poses.length - 1, f | 0));
    const P = A.poses[f], xs = [], ys = [], zs = [];
    A.parts.forEach(part => {
      const T = P[where[part.key]], v = part.v, n = v.length / 3;
      const x = new Array(n), y = new Array(n), z = new Array(n);
      for (let i = 0; i < n; i++) {
        const a = v[3 * i], b = v[3 * i + 1], c = v[3 * i + 2];
        x[i] = T[0] * a + T[1] * b + T[2] * c + T[9];
        y[i] = T[3] * a + T[4] * b + T[5] * c + T[10];
        z[i] = T[6] * a + T[7] * b + T[8] * c + T[11];
      }
      xs.push(x); ys.push(y); zs.push(z);
    });
    xs.push([A.tcp[f][0]]); ys.push([A.tcp[f][1]]); zs.push([A.tcp[f][2]]);
    window.wspcFrame = f;
    return Plotly.restyle(gd, {x: xs, y: ys, z: zs}, A.traces.concat([A.tcp_trace]));
  }
  window.wspcPose = pose;
  window.wspcFrames = A.poses.length;
  window.wspcFrame = 0;
  let timer = null;
  function stop() { if (timer) { clearInterval(timer); timer = null; } }
  gd.on('plotly_sliderchange', e => { if (e.interaction) stop(); pose(parseInt(e.step.value, 10)); });
  gd.on('plotly_buttonclicked', e => {
    stop();
    if (e.button.name !== 'play') return;
    if (window.wspcFrame >= A.poses.length - 1) window.wspcFrame = -1;
    timer = setInterval(() => {
      const f = window.wspcFrame + 1;
      if (f >= A.poses.length) { stop(); return; }
      pose(f);
      Plotly.relayout(gd, {'sliders[0].active': f});
    }, 80);
  });
})();
"""


def _animation_json(anim: RobotAnimation, trace_ids, tcp_trace: int) -> str:
    data = {"keys": list(anim.keys), "traces": list(trace_ids), "tcp_trace": tcp_trace,
            "parts": [{"key": key, "v": np.round(v, 2).reshape(-1).tolist()}
                      for _, key, v, _ in anim.parts],
            "poses": np.round(anim.poses, 6).tolist(), "tcp": np.round(anim.tcp, 3).tolist()}
    # </script> cannot occur in numbers, but keep the JSON safe inside a script element anyway
    return json.dumps(data, separators=(",", ":")).replace("</", "<\\/")


def _steps(labels, method: str, frame_names=None):
    steps = []
    for f, label in enumerate(labels):
        if method == "animate":
            args = [[frame_names[f]], dict(mode="immediate", frame=dict(duration=0, redraw=True),
                                           transition=dict(duration=0))]
        else:
            args = []
        steps.append(dict(method=method, label=label, value=str(f), args=args))
    return steps


# -- the page --------------------------------------------------------------------------------------
def page_figure(cell, route=None, verified=None, *, title: str | None = None,
                max_frames: int = MAX_FRAMES):
    """The plotly ``Figure`` behind ``page_html`` (for notebooks: ``fig.show()``; without the
    page's script the mesh robot stays at the route's start there).

    cell : ``planner.model.cell.Cell`` or a bare ``WorkspaceSet``. route : ``Route`` or None
    (default ``verified.route``). verified : ``VerifiedRoute`` (``plan_verified_route``) or None.
    With ``verified`` the robot is posed along ``verified.joint_path`` (at most ``max_frames``
    poses); with a robot but no verified route it stands at its start joints; with a route but
    no robot (bare XML, TCP-only) the TCP is animated along the route's corners. The figure's
    ``layout.meta`` holds what the page's script needs (``wspc_animation``: a RobotAnimation
    or None; ``wspc_robot_traces``: their trace indices).
    """
    import plotly.graph_objects as go

    from planner.model.cell import Cell
    from planner.model.workspace import WorkspaceSet

    if isinstance(cell, WorkspaceSet):
        cell = Cell(workspaces=cell)
    if route is None and verified is not None:
        route = verified.route
    if verified is not None and route is not verified.route and len(route.moves) != len(verified.legs):
        raise ValueError("page_figure: route and verified disagree (give the verified route's own route)")
    wset = cell.workspaces
    static = _workspace_traces(go, wset) + _point_traces(go, wset) + _obstacle_traces(go, cell)
    if route is not None:
        static += _route_traces(go, route, verified)

    drawer = _RobotDrawer(cell) if cell.robot is not None else None
    anim, frames_q, move_of = None, None, []
    if verified is not None and drawer is not None and len(verified.legs):
        idx, move_of = _frame_indices(verified, max_frames)
        frames_q = np.asarray(verified.joint_path)[idx]
        if drawer.parts is not None:
            anim = drawer.animation(frames_q, move_of)
    robot_traces: list = []
    if frames_q is not None:
        robot_traces = drawer.traces(go, frames_q[0])
    elif drawer is not None:
        q0 = verified.q_start if verified is not None else cell.robot.start_joints
        if q0 is not None:
            robot_traces = drawer.traces(go, q0)
    elif route is not None and route.moves:
        robot_traces = _tcp_only_traces(go, route)

    fig = go.Figure(data=static + robot_traces)
    robot_ids = list(range(len(static), len(static) + len(robot_traces)))
    steps = []
    if anim is not None:  # mesh robot: posed by the page's script (_POSE_JS)
        steps = _steps([f"{m + 1}:{route.moves[m].kind}" for m in move_of], "skip")
    elif frames_q is not None:  # skeleton robot: plotly frames
        fig.frames = [go.Frame(data=drawer.traces(go, q), traces=robot_ids, name=str(f))
                      for f, q in enumerate(frames_q)]
        steps = _steps([f"{m + 1}:{route.moves[m].kind}" for m in move_of], "animate",
                       [str(f) for f in range(len(frames_q))])
    elif route is not None and route.moves and drawer is None:  # TCP only
        corners = [np.asarray(route.moves[0].start, float)[:3]] + \
                  [np.asarray(m.end, float)[:3] for m in route.moves]
        fig.frames = [go.Frame(data=[go.Scatter3d(x=[c[0]], y=[c[1]], z=[c[2]])],
                               traces=robot_ids, name=str(f)) for f, c in enumerate(corners)]
        labels = ["start"] + [f"{f}:{m.kind}" for f, m in enumerate(route.moves, 1)]
        steps = _steps(labels, "animate", [str(f) for f in range(len(corners))])

    if title is None:
        name = cell.name or (cell.source or wset.source or "cell")
        title = str(name)
        if route is not None and route.workspaces:
            title += " — route " + " \u2192 ".join(map(str, route.workspaces)) + \
                     f" ({route.length_mm:.0f} mm)"
    layout: dict[str, Any] = dict(
        title=dict(text=_html.escape(title), x=0.02),
        scene=dict(aspectmode="data", xaxis_title="x [mm]", yaxis_title="y [mm]",
                   zaxis_title="z [mm]", camera=dict(eye=dict(x=-1.4, y=-1.6, z=0.9))),
        legend=dict(itemsizing="constant", bgcolor="rgba(255,255,255,0.8)"),
        margin=dict(l=0, r=0, t=40, b=0), hovermode="closest", uirevision="wspc",
    )
    if steps:
        if anim is not None:
            play = [None]
            buttons = [dict(label="\u25b6 play", name="play", method="skip", args=play),
                       dict(label="\u275a\u275a pause", name="pause", method="skip", args=play)]
        else:
            buttons = [dict(label="\u25b6 play", name="play", method="animate",
                            args=[None, dict(frame=dict(duration=60, redraw=True),
                                             transition=dict(duration=0), fromcurrent=True,
                                             mode="immediate")]),
                       dict(label="\u275a\u275a pause", name="pause", method="animate",
                            args=[[None], dict(frame=dict(duration=0, redraw=False),
                                               mode="immediate", transition=dict(duration=0))])]
        layout["updatemenus"] = [dict(type="buttons", direction="left", x=0.02, y=0.02,
                                      xanchor="left", yanchor="bottom", pad=dict(r=10, t=10),
                                      showactive=False, buttons=buttons)]
        # One tick per pose is too many labels to read: the ticks carry none (transparent font),
        # the current value above the slider names the move.
        layout["sliders"] = [dict(active=0, steps=steps, x=0.18, len=0.8, y=0.02,
                                  yanchor="bottom", font=dict(color="rgba(0,0,0,0)", size=1),
                                  currentvalue=dict(prefix="move ", visible=True,
                                                    font=dict(color="#222", size=14)),
                                  transition=dict(duration=0), pad=dict(t=10))]
    fig.update_layout(**layout)
    fig._wspc_animation = anim  # not serialised: page_html embeds it as data for _POSE_JS
    fig._wspc_robot_ids = robot_ids
    return fig


def _moves_table(route, verified) -> str:
    """A plain HTML table of the moves (kind, workspaces, length, clearance), under the plot."""
    if route is None or not route.moves:
        return ""
    rows = []
    legs = list(verified.legs) if verified is not None else [None] * len(route.moves)
    for k, (mv, leg) in enumerate(zip(route.moves, legs)):
        nums = _leg_numbers(leg) if leg is not None else {}
        speed = next((v for n, v in nums.items() if "speed" in n or "velocity" in n), None)
        rows.append("<tr>" + "".join(f"<td>{_html.escape(str(c))}</td>" for c in (
            k + 1, mv.kind, " \u2192 ".join(map(str, mv.workspaces)), f"{mv.length:.1f}",
            _fmt(nums["min_clearance_mm"]) if "min_clearance_mm" in nums else "—",
            _fmt(nums["max_joint_step_deg"]) if "max_joint_step_deg" in nums else "—",
            _fmt(speed) if speed is not None else "—")) + "</tr>")
    head = "".join(f"<th>{h}</th>" for h in ("move", "kind", "workspaces", "length [mm]",
                                              "clearance [mm]", "largest joint step [deg]",
                                              "speed"))
    return ("<table id='wspc-moves'><thead><tr>" + head + "</tr></thead><tbody>" + "".join(rows)
            + "</tbody></table>")


_STYLE = ("<style>body{font-family:sans-serif;margin:0} #wspc-plot{height:88vh}"
          " #wspc-moves{border-collapse:collapse;margin:8px 16px;font-size:13px}"
          " #wspc-moves td,#wspc-moves th{border:1px solid #ccc;padding:2px 8px;text-align:right}"
          "</style>")


def page_html(cell, route=None, verified=None, *, title: str | None = None) -> str:
    """ONE self-contained HTML page (plotly.js inlined, no network) of the cell and the route.

    cell : ``Cell`` or bare ``WorkspaceSet``; route : ``planner.routing.route.Route`` or None;
    verified : what ``planner.robot.verified_route.plan_verified_route`` returns, or None;
    title : the page's title (default: the cell's name and the route). Returns the HTML text
    (str, ~5 MB; write it with ``planner.io.atomic``). See ``page_figure`` for what is drawn.
    """
    fig = page_figure(cell, route, verified, title=title)
    if route is None and verified is not None:
        route = verified.route
    anim = fig._wspc_animation
    script, data = None, ""
    if anim is not None:
        ids = fig._wspc_robot_ids
        script = _POSE_JS
        data = ("<script type='application/json' id='wspc-robot-data'>"
                + _animation_json(anim, ids[:-1], ids[-1]) + "</script>\n")
    body = fig.to_html(include_plotlyjs=True, full_html=False, div_id="wspc-plot",
                       default_width="100%", default_height="86vh",
                       config=dict(displaylogo=False, responsive=True),
                       auto_play=False, post_script=script)
    name = fig.layout.title.text or "wspc"  # already escaped by page_figure
    return ("<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
            f"<title>{name}</title>{_STYLE}</head><body>\n{data}{body}\n"
            f"{_moves_table(route, verified)}\n</body></html>\n")
