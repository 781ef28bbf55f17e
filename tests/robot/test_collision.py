"""FCL scene: known distances, and a continuous check that is not sample-only."""
import numpy as np
import pytest

from planner.model.cell import Cell, Pose, RobotSpec, Shape
from planner.robot.collision import CollisionOptions, check_leg, clearance, clearance_details, make_scene
from planner.robot.kinematics import load_robot, tcp_pose
from planner.model.workspace import WorkspaceSet

Q0 = np.array([0, -90, 90, -90, -90, 0.0])


def _cell(obstacles, tool=()):
    spec = RobotSpec(tcp=Pose(z=100))
    return Cell(WorkspaceSet(()), robot=spec, tool=tool, obstacles=obstacles)


def _scene(cell):
    robot = load_robot(cell.robot)
    return make_scene(cell, robot), robot


def test_known_distances_tool_sphere_only():
    tool = (Shape("sphere", (10.0,), Pose(), "tip"),)
    cell = _cell((), tool)
    robot = load_robot(cell.robot)
    p = tcp_pose(robot, Q0)[:3]
    for obst, expected in [
        (Shape("sphere", (20.0,), Pose(p[0] + 100, p[1], p[2]), "s"), 70.0),
        (Shape("box", (40.0, 40.0, 40.0), Pose(p[0], p[1] + 80, p[2]), "b"), 50.0),
        (Shape("cylinder", (15.0, 200.0), Pose(p[0], p[1], p[2] - 150), "c"), 40.0),
        (Shape("capsule", (5.0, 50.0), Pose(p[0] + 40, p[1], p[2]), "k"), 25.0),
    ]:
        scene = make_scene(_cell((obst,), tool), robot)
        d, name, body = clearance_details(scene, robot, Q0)
        assert d == pytest.approx(expected, abs=1e-3)  # GJK tolerance
        assert (name, body) == (obst.name, "tool:tip")
    # contact is 0 (never a hang: python-fcl's EPA can loop on deep penetrations)
    scene = make_scene(_cell((Shape("sphere", (20.0,), Pose(*p), "in"),), tool), robot)
    assert clearance(scene, robot, Q0) == 0.0


def test_no_obstacles_is_infinitely_clear():
    scene, robot = _scene(_cell(()))
    assert clearance(scene, robot, Q0) == np.inf
    assert check_leg(scene, robot, [Q0, Q0 + 10]).ok


def test_continuous_check_catches_a_hit_between_free_samples():
    # A1 sweeps 90 deg; a post stands at 45 deg, in the TCP's circle: both ends are clear.
    spec_cell = _cell(())
    robot = load_robot(spec_cell.robot)
    qa, qb = Q0.copy(), Q0.copy()
    qa[0], qb[0] = -45.0, 45.0
    p = tcp_pose(robot, Q0)[:3]  # at A1 = 0, i.e. half way
    post = Shape("cylinder", (30.0, 2000.0), Pose(p[0], p[1], 0.0), "post")
    scene = make_scene(_cell((post,)), robot)
    assert clearance(scene, robot, qa) > 50 and clearance(scene, robot, qb) > 50
    assert clearance(scene, robot, Q0) == 0.0
    lc = check_leg(scene, robot, np.stack([qa, qb]), 5.0)
    assert not lc.ok
    assert lc.which[0] == "post"
    assert 0.2 < lc.where < 0.8


def test_accepted_leg_has_the_guaranteed_clearance():
    # Dense-sampled oracle: when the check accepts, no sample is closer than margin - tolerance.
    table = Shape("box", (2000.0, 2000.0, 20.0), Pose(0, 0, -10.5), "table")
    ball = Shape("sphere", (60.0,), Pose(350, 250, 250), "ball")
    scene, robot = _scene(_cell((table, ball), (Shape("cylinder", (20.0, 100.0), Pose(z=-50), "t"),)))
    opts = CollisionOptions(margin_mm=5.0, tolerance_mm=0.5)
    rng = np.random.default_rng(11)
    accepted = refused = 0
    for _ in range(6):  # (real meshes and self-collision: fewer, shorter random legs than before)
        qb = Q0 + rng.uniform(-30, 30, 6)
        lc = check_leg(scene, robot, np.stack([Q0, qb]), options=opts)
        dense = min(clearance(scene, robot, q) for q in np.linspace(Q0, qb, 200))
        if lc.ok:
            accepted += 1
            assert dense >= opts.margin_mm - opts.tolerance_mm - 1e-6
            assert lc.guaranteed_mm <= dense + 1e-6
        else:
            refused += 1
            assert lc.reason and lc.which is not None
    assert accepted > 0
