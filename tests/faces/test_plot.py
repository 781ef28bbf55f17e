"""planner.plot.figures: the figures hold the artists they should, and files are written atomically."""
import os
from pathlib import Path
from types import SimpleNamespace

import matplotlib

matplotlib.use("Agg")

import networkx as nx
import numpy as np
import pytest
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from planner.plot import figures as plot
from planner.model.cell import Cell, Pose, Shape
from planner.model.errors import WspcError
from planner.model.workspace import LinkPoint, Workspace, WorkspaceSet

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def wset():
    """Three boxes, the spec's four paths 1->2, 2->3, 3->1, 3->2; box 3 turned by 30 deg yaw."""
    w1 = Workspace(1, (0, 0, 0, 0, 0, 0), (100, 100, 100), 5,
                   entry_points=(LinkPoint("entry", 3, (0, 0, 50)),),
                   exit_points=(LinkPoint("exit", 2, (0, 100, 50)),), name="one")
    w2 = Workspace(2, (0, 300, 0, 0, 0, 0), (100, 120, 100), 8,
                   entry_points=(LinkPoint("entry", 3, (0, 30, 30)), LinkPoint("entry", 1, (50, 0, 50))),
                   exit_points=(LinkPoint("exit", 3, (0, 30, 70)),))
    w3 = Workspace(3, (300, 200, 0, 30, 0, 0), (100, 120, 150), 5,
                   entry_points=(LinkPoint("entry", 2, (0, 90, 95)),),
                   exit_points=(LinkPoint("exit", 1, (50, 120, 50)), LinkPoint("exit", 2, (0, 90, 55))))
    return WorkspaceSet((w1, w2, w3))


@pytest.fixture
def cell(wset):
    obstacles = (Shape("box", (80, 60, 40), Pose(200, 100, 20, 15, 0, 0), "crate"),
                 Shape("sphere", (30,), Pose(150, 300, 50)),
                 Shape("cylinder", (20, 120), Pose(250, 0, 60, 0, 90, 0), "pipe"),
                 Shape("capsule", (15, 100), Pose(-100, 150, 50), "post"))
    return Cell(wset, obstacles=obstacles)


def _route(wset):
    l12 = wset.link(1, 2)
    p0 = np.array([50.0, 50, 50, 0, 0, 0])
    e = np.r_[l12.exit_world, 0, 0, 0]
    n = np.r_[l12.entry_world, 0, 0, 0]
    g = np.r_[wset.centre(2), 0, 0, 0]
    mv = lambda kind, ws, a, b: SimpleNamespace(kind=kind, workspaces=ws, start=a, end=b)
    moves = [mv("inside", (1,), p0, e), mv("transfer", (1, 2), e, n), mv("inside", (2,), n, g)]
    return SimpleNamespace(moves=moves, workspaces=(1, 2), length_mm=0.0)


def _by_gid(ax, prefix):
    arts = list(ax.collections) + list(ax.lines) + list(ax.patches) + list(ax.texts) + list(ax.artists)
    return [a for a in arts if (a.get_gid() or "").startswith(prefix)]


def _render(fig):
    fig.canvas.draw()  # Agg: 3D artists project themselves at draw time


def test_workspaces_one_box_each_with_label(wset):
    fig, ax = plot.new_axes3d()
    out = plot.draw_workspaces(ax, wset)
    assert len(out) == len(wset) == len(_by_gid(ax, "workspace:"))
    assert all(isinstance(c, Poly3DCollection) and c.wspc_vertices.shape == (8, 3) for c in out)
    labels = {t.get_text() for t in _by_gid(ax, "label:")}
    assert labels == {"1", "2", "3"}
    _render(fig)


def test_box_vertices_are_the_workspace_corners(wset):
    fig, ax = plot.new_axes3d()
    pts = plot.draw_workspaces(ax, wset, numbers=[3], labels=False)[0].wspc_vertices
    i = wset.position_of(3)
    from planner.model.geometry import box_corners
    np.testing.assert_allclose(np.sort(pts, axis=0),
                               np.sort(box_corners(wset.origins[i], wset.rotations[i], wset.dims[i]), axis=0))


def test_points_one_arrow_per_link(wset):
    fig, ax = plot.new_axes3d()
    out = plot.draw_points(ax, wset)
    assert len(out["links"]) == len(wset.links) == 4
    assert {a.get_gid() for a in out["links"]} == {f"link:{k.src}->{k.dst}" for k in wset.links}
    for arrow, link in zip(out["links"], wset.links):
        np.testing.assert_allclose(arrow.ends[0], link.exit_world)
        np.testing.assert_allclose(arrow.ends[1], link.entry_world)
    n_entry = sum(len(w.entry_points) for w in wset)
    n_exit = sum(len(w.exit_points) for w in wset)
    assert out["entry"][0].get_offsets().shape[0] == n_entry
    assert out["exit"][0].get_offsets().shape[0] == n_exit
    assert len(out["tolerance"]) == n_entry + n_exit
    _render(fig)


def test_tolerance_half_sphere_stays_in_its_box(wset):
    fig, ax = plot.new_axes3d()
    out = plot.draw_points(ax, wset)
    for coll in out["tolerance"]:
        _, owner, kind, ws_num = coll.get_gid().split(":")
        owner, ws_num = int(owner), int(ws_num)
        w = wset[owner]
        p = next(q for q in w.points if q.kind == kind and q.ws_num == ws_num)
        c = wset.to_world(owner, p.local)
        v = coll.wspc_vertices
        assert len(v)
        # On the ball of the point's tolerance, and (up to one mesh cell) inside its own box.
        np.testing.assert_allclose(np.linalg.norm(v - c, axis=1), w.tolerance, rtol=1e-9)
        assert wset.contains(v, eps=0.5 * w.tolerance)[:, wset.position_of(owner)].all()
        # Only the inner half: the mean vertex lies strictly inside.
        assert wset.contains(v.mean(axis=0)[None], eps=0.0)[0, wset.position_of(owner)]


def test_obstacles_one_collection_each(cell):
    fig, ax = plot.new_axes3d()
    out = plot.draw_obstacles(ax, cell)
    assert len(out) == len(cell.obstacles)
    assert {c.get_gid() for c in out} == {"obstacle:crate", "obstacle:1", "obstacle:pipe",
                                          "obstacle:post"}
    # The box obstacle's 8 vertices are centred on its pose.
    np.testing.assert_allclose(out[0].wspc_vertices.mean(axis=0), [200, 100, 20], atol=1e-9)
    np.testing.assert_allclose(np.ptp(out[2].wspc_vertices[:, 0]), 120, rtol=1e-9)  # pitch 90: axis along x
    _render(fig)


def test_route_moves_coloured_by_kind(wset):
    fig, ax = plot.new_axes3d()
    lines = plot.draw_route(ax, _route(wset))
    moves = _by_gid(ax, "move:")
    assert [m.get_gid().split(":")[2] for m in moves] == ["inside", "transfer", "inside"]
    assert matplotlib.colors.same_color(moves[1].get_color(), plot.COLOURS["transfer"])
    assert len(_by_gid(ax, "route:start")) == len(_by_gid(ax, "route:goal")) == 1
    assert len(lines) == 5


def test_plot_cell_composes_everything(cell):
    route = _route(cell.workspaces)
    fig = plot.plot_cell(cell, route=route)
    assert isinstance(fig, Figure)
    ax = fig.axes[0]
    assert len(_by_gid(ax, "workspace:")) == 3
    assert len(_by_gid(ax, "link:")) == 4
    assert len(_by_gid(ax, "obstacle:")) == 4
    assert len(_by_gid(ax, "move:")) == 3
    assert ax.get_legend() is not None
    # Equal aspect: the box aspect is proportional to the axis ranges.
    ranges = np.array([np.ptp(ax.get_xlim()), np.ptp(ax.get_ylim()), np.ptp(ax.get_zlim())])
    aspect = np.asarray(ax.get_box_aspect())
    np.testing.assert_allclose(aspect / aspect.max(), ranges / ranges.max(), rtol=1e-6)
    _render(fig)


def test_plot_cell_accepts_a_bare_workspace_set(wset):
    fig = plot.plot_cell(wset)
    assert len(_by_gid(fig.axes[0], "workspace:")) == 3
    _render(fig)


def test_workspace_graph_edges_by_kind(wset):
    G = nx.DiGraph()
    G.add_nodes_from(wset.numbers)
    for k in wset.links:
        G.add_edge(k.src, k.dst, kind="transfer")
    G.add_edge(3, 4, kind="crossing")  # a 4th workspace intersecting 3, both directions
    G.add_edge(4, 3, kind="crossing")
    fig = plot.plot_workspace_graph(G)  # node 4 is not in wset: spring layout
    ax = fig.axes[0]
    arrows = [p for p in ax.patches if type(p).__name__ == "FancyArrowPatch"]
    assert len(arrows) == 4  # one per transfer
    styles = [c for c in ax.collections if c.get_linestyle() and c.get_linestyle()[0][1] is not None]
    assert styles, "the crossing edge is drawn dashed"
    _render(fig)


def test_leg_profiles_panels_and_shapes():
    s = np.linspace(0, 500, 51)
    fig = plot.plot_leg_profiles(s, 50 + 10 * np.sin(s / 50), np.tile(np.arange(6.0), (51, 1)),
                                 move_ends_mm=[200, 300, 500], kinds=["inside", "transfer", "inside"],
                                 min_clearance_mm=10)
    assert len(fig.axes) == 2
    assert len(_by_gid(fig.axes[1], "profile:joint")) == 6
    assert len(plot.plot_leg_profiles(s, clearance_mm=s).axes) == 1
    with pytest.raises(ValueError, match="joints_deg"):
        plot.plot_leg_profiles(s, joints_deg=np.zeros((3, 6)))
    with pytest.raises(ValueError):
        plot.plot_leg_profiles(s)


def test_save_figure_png_atomic(tmp_path, cell):
    fig = plot.plot_cell(cell)
    out = plot.save_figure(fig, tmp_path / "cell.png", dpi=60)
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 1000
    assert [p.name for p in tmp_path.iterdir()] == ["cell.png"]  # no temporary file left
    assert os.stat(out).st_mode & 0o044  # readable by others, not mkstemp's 0600


def test_save_figure_failure_keeps_old_file_and_no_temp(tmp_path, wset):
    target = tmp_path / "cell.png"
    target.write_bytes(b"old")
    fig = plot.plot_cell(wset)
    with pytest.raises(ValueError):
        plot.save_figure(fig, tmp_path / "cell.notaformat")
    plot_bad = tmp_path / "cell.png"

    class Boom(Exception):
        pass

    def explode(*a, **k):
        raise Boom

    fig.savefig = explode
    with pytest.raises(Boom):
        plot.save_figure(fig, plot_bad)
    assert target.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cell.png"]


def test_save_figure_unwritable_folder_is_a_wspc_error(tmp_path, wset):
    with pytest.raises(WspcError) as err:
        plot.save_figure(plot.plot_cell(wset), tmp_path / "missing" / "cell.png")
    assert err.value.code == 100


def test_draw_robot_of_something_that_is_not_a_robot_draws_nothing(wset):
    fig, ax = plot.new_axes3d()
    assert plot.draw_robot(ax, object(), [0] * 6) == []


def test_workspace_graph_from_graphs_build_shows_path_on_crossing_pair(wset):
    build = pytest.importorskip("graphs.build")
    # 1 and 2 intersect *and* have the path 1->2: the builder keeps kind="crossing" with
    # transfer=True; the picture shows both the arrow and the dashed line.
    G = build.workspace_graph(list(wset.numbers), links=[(k.src, k.dst) for k in wset.links],
                              adjacency=[(1, 2)])
    fig = plot.plot_workspace_graph(G, wset=wset)
    ax = fig.axes[0]
    assert len([p for p in ax.patches if type(p).__name__ == "FancyArrowPatch"]) == len(wset.links)
    dashed = [c for c in ax.collections if type(c).__name__ == "LineCollection"]
    assert len(dashed) == 1 and len(dashed[0].get_segments()) == 1
    _render(fig)


def test_plot_cell_views_two_panels(cell):
    fig = plot.plot_cell_views(cell, route=_route(cell.workspaces))
    left, right = fig.axes
    assert len(_by_gid(left, "obstacle:")) == 4 and not _by_gid(right, "obstacle:")
    assert len(_by_gid(right, "workspace:")) == 3 and len(_by_gid(right, "move:")) == 3
    assert len(_by_gid(right, "linklabel:")) == 4
    _render(fig)


def test_route_profiles_on_the_example_cell():
    """Integration with the real verifier: the README route 1 -> 3 of configs/ur5_cell.toml."""
    routing = pytest.importorskip("planner.routing.router")
    verify = pytest.importorskip("planner.robot.context")
    from planner.rules.validation import load_cell
    from planner.robot.kinematics import tcp_pose

    cell = load_cell(ROOT / "configs" / "ur5_cell.toml")
    ctx = verify.make_context(cell)
    ypr = tcp_pose(ctx.robot, cell.robot.start_joints)[3:]
    w = cell.workspaces
    route = routing.plan_route(cell, np.r_[w.centre(1), ypr], np.r_[w.centre(3), ypr])
    prof = plot.route_profiles(ctx, route)
    assert prof.ok, prof.reason
    k = len(prof.s_mm)
    assert prof.clearance_mm.shape == (k,) and prof.joints_deg.shape == (k, 6)
    assert np.all(np.diff(prof.s_mm) >= 0)
    assert prof.kinds == tuple(m.kind for m in route.moves)
    # The TCP arc length along the samples is the route's length (straight moves, fine steps).
    assert prof.s_mm[-1] == pytest.approx(route.length_mm, rel=1e-3)
    assert prof.move_ends_mm[-1] == prof.s_mm[-1]
    fig = plot.plot_leg_profiles(prof, min_clearance_mm=5)
    assert len(fig.axes) == 2
    # Drawing the arm at a solved configuration puts its last point (the TCP) at the start.
    fig = plot.plot_cell(cell, route=route, q=prof.joints_deg[0])
    tcp = _by_gid(fig.axes[0], "robot:tcp")[0].get_data_3d()
    np.testing.assert_allclose(np.ravel(tcp), route.moves[0].start[:3], atol=1e-2)


# -- pictures that explain (issue 18) ----------------------------------------------------------------
def test_obstacles_named_and_one_colour_each(cell):
    fig, ax = plot.new_axes3d()
    out = plot.draw_obstacles(ax, cell)
    colours = [tuple(np.round(c.get_facecolor()[0][:3], 3)) for c in out]
    assert len(set(colours)) == len(cell.obstacles)
    labels = sorted(t.get_text() for t in _by_gid(ax, "obstaclelabel:"))
    assert labels == sorted(plot.obstacle_name(s, k) for k, s in enumerate(cell.obstacles))
    assert "obstacle 2" in labels  # the unnamed sphere gets a name too
    # the legend names each obstacle
    fig = plot.plot_cell(cell, show_robot=False)
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert [f"obstacle: {plot.obstacle_name(s, k)}" for k, s in enumerate(cell.obstacles)] == \
        [t for t in legend if t.startswith("obstacle:")]


def test_transfer_move_drawn_under_its_arrow_so_both_show(wset):
    """Transfer moves lie exactly on their exit->entry arrow: the move is a wide translucent band
    below the arrow (both visible), not a line on top of it."""
    fig, ax = plot.new_axes3d()
    pts = plot.draw_points(ax, wset, tolerance=False)
    plot.draw_route(ax, _route(wset))
    (transfer,) = _by_gid(ax, "move:1:transfer")
    arrow = [a for a in pts["links"] if a.get_gid() == "link:1->2"][0]
    assert transfer.get_zorder() < arrow.get_zorder()
    assert transfer.get_linewidth() > 2 * arrow.get_linewidth()
    assert transfer.get_alpha() < 1
    _render(fig)


def test_detour_moves_distinct_and_above_the_markers(wset):
    fig, ax = plot.new_axes3d()
    plot.draw_route(ax, _route(wset), detoured=(2,))
    (det,) = _by_gid(ax, "move:2:detour")
    (start,) = _by_gid(ax, "route:start")
    assert det.get_color() == plot.COLOURS["detour"] != plot.COLOURS["inside"]
    assert det.get_zorder() > start.get_zorder()


def test_graph_png_has_edge_lengths_and_the_cell_name(wset):
    import dataclasses

    G = nx.DiGraph()
    for link in wset.links:
        G.add_edge(link.src, link.dst, kind="transfer", length=round(link.length, 3))
    named = dataclasses.replace(wset, source="/somewhere/my_cell.xml")
    fig = plot.plot_workspace_graph(G, wset=named)
    ax = fig.axes[0]
    texts = [t.get_text() for t in ax.texts]
    for link in wset.links:
        assert f"{link.length:.0f} mm" in texts
    assert "my_cell.xml" in ax.get_title()


@pytest.fixture(scope="module")
def example():
    """The README's example: configs/ur5_cell.toml and its verified route 1 -> 3."""
    from planner.model.conventions import DEFAULT_ORIENTATION
    from planner.robot.verified_route import plan_verified_route
    from planner.rules.validation import load_cell

    cell = load_cell(ROOT / "configs" / "ur5_cell.toml")
    w = cell.workspaces
    vr = plan_verified_route(cell, np.r_[w.centre(1), DEFAULT_ORIENTATION],
                             np.r_[w.centre(3), DEFAULT_ORIENTATION])
    return cell, vr


def _legend(ax):
    return [t.get_text() for t in ax.get_legend().get_texts()]


def test_the_pose_drawn_is_the_one_named(example):
    """The legend and title name the pose: at the route's start only when the robot layer puts the
    TCP there; the cell's start joints otherwise (that pose's TCP is elsewhere)."""
    from planner.robot.kinematics import load_robot, tcp_pose

    cell, vr = example
    robot = load_robot(cell.robot, cell.convention)
    at_start = np.linalg.norm(tcp_pose(robot, vr.q_start)[:3] - vr.route.moves[0].start[:3])
    elsewhere = np.linalg.norm(tcp_pose(robot, cell.robot.start_joints)[:3] - vr.route.moves[0].start[:3])
    assert at_start < 0.01 and elsewhere > 10  # the two poses differ: the label must too
    fig = plot.plot_cell(cell, verified=vr, robot=robot)
    assert "robot at the route's start" in _legend(fig.axes[0])
    assert "route's start" in fig.axes[0].get_title()
    fig = plot.plot_cell(cell, vr.route, robot=robot, zoom=False)  # no q: the cell's start joints
    assert "robot at the cell's start joints" in _legend(fig.axes[0])


def test_robot_drawn_with_its_tool_at_the_tcp(example):
    from planner.robot.kinematics import load_robot, tcp_pose

    cell, vr = example
    robot = load_robot(cell.robot, cell.convention)
    fig, ax = plot.new_axes3d()
    plot.draw_robot(ax, robot, vr.q_start, tool=cell.tool, convention=cell.convention)
    (tool,) = _by_gid(ax, "tool:spindle")
    tcp = tcp_pose(robot, vr.q_start)[:3]
    r, length = cell.tool[0].size
    d = np.linalg.norm(tool.wspc_vertices - tcp, axis=1)
    # a cylinder from the flange to the TCP: every vertex within its diagonal of the TCP
    assert d.max() <= np.hypot(r, length) + 1e-6 and d.min() < r + 1e-6


def test_route_plot_zoomed_on_the_route_with_an_overview(example):
    cell, vr = example
    fig = plot.plot_route(cell, verified=vr)
    main, inset = fig.axes[0], [a for a in fig.axes if a.get_gid() == "inset"][0]
    lo = np.array([main.get_xlim()[0], main.get_ylim()[0], main.get_zlim()[0]])
    hi = np.array([main.get_xlim()[1], main.get_ylim()[1], main.get_zlim()[1]])
    corners = np.array([m.start[:3] for m in vr.route.moves] + [vr.route.moves[-1].end[:3]])
    assert (corners >= lo).all() and (corners <= hi).all()
    # the route and the workspaces it visits fill the view; the whole-cell view is larger
    visited = np.concatenate([corners] + [c.wspc_vertices for c in _by_gid(main, "workspace:")])
    assert (hi - lo).max() < 1.3 * np.ptp(visited, axis=0).max()
    whole = plot.plot_cell(cell, verified=vr, zoom=False).axes[0]
    wlo = np.array([whole.get_xlim()[0], whole.get_ylim()[0], whole.get_zlim()[0]])
    whi = np.array([whole.get_xlim()[1], whole.get_ylim()[1], whole.get_zlim()[1]])
    assert np.prod(hi - lo) < 0.5 * np.prod(whi - wlo)
    ilo = np.array([inset.get_xlim()[0], inset.get_ylim()[0], inset.get_zlim()[0]])
    ihi = np.array([inset.get_xlim()[1], inset.get_ylim()[1], inset.get_zlim()[1]])
    assert ((ihi - ilo) > (hi - lo) - 1e-6).all()
    _render(fig)
