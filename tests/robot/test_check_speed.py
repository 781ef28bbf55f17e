"""The fast continuous check (branch and bound, batched FK, per-configuration motion bound)
against what it replaced and against things independent of it: the old check kept as a
reference (reference_check.py), Pinocchio's own FK, and vertex displacements of the real meshes.
"""
from pathlib import Path

import numpy as np
import pytest

from planner.model.cell import Cell, Pose, RobotSpec, Shape
from planner.model.workspace import WorkspaceSet
from planner.robot import collision as col
from planner.robot import kinematics as kin
from planner.robot import meshes
from planner.robot.collision import CollisionOptions, check_leg, make_scene
from planner.rules.validation import load_cell

from bound_checks import assert_projection_bound_below_exact, worst_displacement_ratio  # tests/robot
from reference_check import reference_check_leg  # tests/robot

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


@pytest.fixture(scope="module")
def ur5():
    return kin.load_robot(RobotSpec())


@pytest.mark.parametrize("name", ["ur5_cell.toml", "ur10_cell.toml", "panda_cell.toml"])
def test_batched_fk_equals_pinocchio(name):
    robot = kin.load_robot(load_cell(CONFIGS / name).robot)
    Q = np.random.default_rng(3).uniform(-180, 180, (20, robot.nq))
    R, t = kin.joint_transforms_many(robot, Q)
    for i, q in enumerate(Q):
        Rp, tp = kin.joint_transforms(robot, q)
        assert np.abs(R[i] - Rp).max() < 1e-9 and np.abs(t[i] - tp).max() < 1e-6


def test_motion_bound_encloses_every_mesh_vertex_displacement(ur5):
    """The per-piece bound ``_Path.delta`` (per part; here link against a fixed point) is at least
    the largest displacement of any vertex of the link's real mesh between any two
    configurations on the piece (dense samples), on random pieces of up to 30 deg per joint."""
    cell = Cell(WorkspaceSet(()), robot=RobotSpec(), obstacles=(Shape("sphere", (1.0,), Pose(5000, 0, 0), "far"),))
    scene = make_scene(cell, ur5)
    rng = np.random.default_rng(7)
    pieces = []
    for _ in range(8):
        qa = rng.uniform(-170, 170, 6)
        pieces.append((qa, qa + rng.uniform(-30, 30, 6)))
    worst = worst_displacement_ratio(scene, ur5, pieces)
    assert worst > 0.3  # the bound is not vacuous: within ~3x of the real motion somewhere


def _random_cells(ur5, rng, n):
    """Cells with a sphere obstacle near a random joint of the arm at a start pose that is clear
    of itself and of the floor (the start of a planned leg always is)."""
    free = make_scene(Cell(WorkspaceSet(()), robot=RobotSpec(), obstacles=(
        Shape("box", (900, 900, 20), Pose(0, 0, -30), "floor"),)), ur5)
    done = 0
    while done < n:
        q = rng.uniform(-150, 150, 6)
        if col.conflict(free, ur5, q) is not None:
            continue
        done += 1
        p = kin.joint_transforms(ur5, q)[1][rng.integers(2, 7)]
        r = float(rng.uniform(10, 50))
        u = rng.normal(size=3)
        centre = p + u / np.linalg.norm(u) * (r + rng.uniform(50, 130))  # near the arm's shell
        yield q, Cell(WorkspaceSet(()), robot=RobotSpec(), obstacles=(
            Shape("sphere", (r,), Pose(*centre), "ball"), Shape("box", (900, 900, 20), Pose(0, 0, -30), "floor")))


def test_same_verdicts_and_figures_as_the_reference_check(ur5):
    """Random legs and obstacles: the new check and the old one refuse and accept alike
    (outside the tolerance band, where either answer is allowed), and their obstacle figures
    differ by at most the report gap (each is within it of the true minimum, from below);
    the new check never reports more than an exact distance it or the reference found."""
    rng = np.random.default_rng(21)
    opts = CollisionOptions()
    compared = refused = 0
    for q, cell in _random_cells(ur5, rng, 14):
        scene = make_scene(cell, ur5, opts)
        path = np.linspace(q, q + rng.uniform(-12, 12, 6), 6)
        new = check_leg(scene, ur5, path, options=opts)
        ref = reference_check_leg(scene, ur5, path, options=opts)
        if new.ok != ref.ok:  # allowed only when the figure sits in the tolerance band
            d = min(new.min_clearance_mm, ref.min_clearance_mm)
            assert opts.margin_mm - opts.tolerance_mm - opts.report_gap_mm <= d < opts.margin_mm + opts.report_gap_mm
            continue
        compared += 1
        if not new.ok:
            refused += 1
            continue
        assert abs(new.min_clearance_mm - ref.min_clearance_mm) <= opts.report_gap_mm + 1e-6
        assert new.self_clearance_mm >= opts.self_margin_mm - opts.tolerance_mm - 1e-9
    assert compared >= 10 and refused >= 1 and compared - refused >= 3


@pytest.mark.parametrize("name", ["ur5_cell.toml", "ur5_camera_above_transfer.toml", "panda_cell.toml"])
def test_projection_bound_never_exceeds_the_exact_distance(name):
    """The vectorised projection bound that spares FCL calls (``_separation``) is a lower bound
    of FCL's exact distance for every pair (obstacles, self, tool) at random configurations, and
    close to it for some (it is tight for convex parts seen along the right axis)."""
    cell = load_cell(CONFIGS / name)
    from planner.robot.context import make_context

    ctx = make_context(cell)
    scene, robot = ctx.scene, ctx.robot
    Q = np.radians(np.random.default_rng(4).uniform(-170, 170, (6, robot.nq)))
    assert_projection_bound_below_exact(scene, robot, Q)


def test_fixed_base_links_against_obstacles_E605(ur5):
    """The base link never moves: an obstacle within the margin of it is refused once, when the
    scene is built (E605, naming both); a stand under the base plane touching it is not; the
    true distance (trimesh, the base mesh) decides which side a nearby box is on."""
    import trimesh

    from planner.model.errors import WspcError

    base = next(m for m in meshes.link_meshes(ur5) if m.joint == 0)
    cm = trimesh.collision.CollisionManager()
    cm.add_object("base", trimesh.Trimesh(base.vertices, base.faces))
    v = base.vertices[np.argmax(base.vertices[:, 0])]  # the base's outermost point along x
    for gap, refused in ((2.0, True), (9.0, False)):  # margin 5
        centre = (v[0] + gap + 20.0, v[1], max(v[2], 21.0))  # the box's face gap mm beyond it
        box = Shape("box", (40.0, 40.0, 40.0), Pose(*centre), "clamp")
        true = cm.min_distance_single(trimesh.creation.box(extents=(40, 40, 40)).apply_translation(centre))
        assert (true < 5.0) == refused, true
        cell = Cell(WorkspaceSet(()), robot=RobotSpec(), obstacles=(box,))
        if refused:
            with pytest.raises(WspcError) as e:
                make_scene(cell, ur5)
            assert e.value.code == 605 and "clamp" in str(e.value) and "base_link" in str(e.value)
        else:
            make_scene(cell, ur5)
    stand = Shape("box", (300.0, 300.0, 100.0), Pose(0.0, 0.0, -50.0), "stand")  # top at z = 0
    make_scene(Cell(WorkspaceSet(()), robot=RobotSpec(), obstacles=(stand,)), ur5)


def test_a_single_configuration_gets_its_exact_clearance():
    """A path of one configuration is the zero-length piece from it to itself: its figure is
    FCL's exact clearance there (within the report gap, from below), not a ball bound."""
    from planner.robot.context import make_context

    ctx = make_context(load_cell(CONFIGS / "ur5_cell.toml"))
    for q in (ctx.robot.start_joints, ctx.robot.start_joints + np.array([30.0, 10, -20, 5, 40, 0])):
        lc = check_leg(ctx.scene, ctx.robot, [q])
        d = col.clearance(ctx.scene, ctx.robot, q)
        assert lc.ok and d - ctx.options.collision.report_gap_mm - 1e-9 <= lc.min_clearance_mm <= d + 1e-6
