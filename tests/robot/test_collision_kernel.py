"""The compiled projection bound (``collision_kernel``) against its numpy reference
(``collision._separation`` with the compiled loops off): the same values for every kind of part
(mesh links, a mesh obstacle, boxes, spheres, cylinders, capsules), never above FCL's exact
distance, and the same verdicts and figures of whole leg checks either way."""
from pathlib import Path

import numpy as np
import pytest
import trimesh

from planner.model.cell import Cell, Pose, RobotSpec, Shape
from planner.model.workspace import WorkspaceSet
from planner.robot import collision as col
from planner.robot import collision_kernel, ik_kernel
from planner.robot.collision import check_leg, make_scene
from planner.robot.context import make_context
from planner.robot.kinematics import load_robot
from planner.rules.validation import load_cell

from bound_checks import assert_projection_bound_below_exact  # tests/robot

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
#: the two paths do the same operations in the same order; on a machine whose BLAS does a dot
#: product otherwise than the kernel's fused chain they may differ by rounding (~1e-13 mm)
ROUNDING_MM = 1e-9


@pytest.fixture(scope="module")
def every_kind(tmp_path_factory):
    """The UR5 with a tool of every primitive kind and obstacles of every kind, a mesh one too."""
    stl = tmp_path_factory.mktemp("mesh") / "wedge.stl"
    trimesh.creation.cone(radius=60.0, height=120.0, sections=12).export(stl)
    tool = (Shape("cylinder", (15.0, 60.0), Pose(z=30), "spindle"), Shape("sphere", (8.0,), Pose(z=70), "tip"),
            Shape("capsule", (6.0, 40.0), Pose(x=20, z=40, pitch=90), "probe"),
            Shape("box", (30.0, 20.0, 10.0), Pose(y=25, z=10, yaw=30), "bracket"))
    obstacles = (Shape("box", (650.0, 1200.0, 40.0), Pose(475, 0, -140), "table"),
                 Shape("sphere", (40.0,), Pose(400, 250, 300), "ball"),
                 Shape("cylinder", (30.0, 300.0), Pose(-300, 300, 150, 0, 20, 0), "pillar"),
                 Shape("capsule", (25.0, 200.0), Pose(300, -350, 250, 10, 0, 80), "pipe"),
                 Shape("mesh", (), Pose(350, 0, 450, 45, 30, 0), "wedge", str(stl)))
    cell = Cell(WorkspaceSet(()), robot=RobotSpec(tcp=Pose(z=100)), tool=tool, obstacles=obstacles)
    robot = load_robot(cell.robot)
    return make_scene(cell, robot), robot


def _numpy_separation(scene, path, I, K, monkeypatch):
    with monkeypatch.context() as m:
        m.setattr(ik_kernel, "_KERNEL", None)  # how tests switch the compiled loops off
        return col._separation(scene, path.R, path.t, path.c, I, K)


def test_the_kernel_loads():
    """numba is a dependency: the compiled bound must be there (no silent fallback in tests)."""
    assert collision_kernel.warm() and collision_kernel.loaded()


def test_kernel_equals_the_numpy_bound_for_every_kind_of_part(every_kind, monkeypatch):
    scene, robot = every_kind
    kinds = {p.primitive[0] if p.primitive else "mesh" for p in scene.parts}
    assert kinds == {"mesh", "box", "sphere", "cylinder", "capsule"}
    assert ik_kernel.warm() and collision_kernel.warm()
    st = col._static(scene)
    rng = np.random.default_rng(11)
    for m in (1, 3, 40):  # small and large calls (BLAS takes other paths for short products)
        Q = np.radians(rng.uniform(-170, 170, (m, robot.nq)))
        path = col._Path(scene, robot, Q, np.linspace(0, 1, m) if m > 1 else np.zeros(1))
        I, K = np.nonzero(np.ones(path.D.shape, bool))
        ref = _numpy_separation(scene, path, I, K, monkeypatch)
        got = col._separation(scene, path.R, path.t, path.c, I, K)  # the compiled one (ik loaded)
        direct = collision_kernel.separation(path.c, path.R, path.t, I, K, scene.pa, scene.pb, st["kind"],
                                             st["size"], st["hull_V"], st["hull_nv"])
        np.testing.assert_array_equal(got, direct)
        assert np.abs(got - ref).max() <= ROUNDING_MM, np.abs(got - ref).max()
        assert np.isfinite(ref).all() and (ref > -np.inf).all()


@pytest.mark.parametrize("name", ["every kind", "ur5_cell.toml", "panda_cell.toml"])
def test_the_kernel_bound_never_exceeds_the_exact_distance(name, every_kind):
    if name == "every kind":
        scene, robot = every_kind
    else:
        ctx = make_context(load_cell(CONFIGS / name))
        scene, robot = ctx.scene, ctx.robot
    assert ik_kernel.warm() and collision_kernel.warm()
    Q = np.radians(np.random.default_rng(3).uniform(-170, 170, (8, robot.nq)))
    assert_projection_bound_below_exact(scene, robot, Q)  # the compiled bound (ik loaded)


def test_leg_checks_agree_with_and_without_the_kernel(every_kind, monkeypatch):
    """Whole continuous checks (safety and report passes) give the same verdicts, figures,
    places and pairs whether the projection bound is compiled or not."""
    scene, robot = every_kind
    assert ik_kernel.warm() and collision_kernel.warm()
    rng = np.random.default_rng(21)
    q_home = np.array([0, -90, 90, -90, -90, 0.0])
    refused = compared = 0
    for _ in range(8):
        q0 = q_home + rng.uniform(-50, 50, 6)
        path = np.linspace(q0, q0 + rng.uniform(-40, 40, 6), int(rng.integers(2, 12)))
        fast = check_leg(scene, robot, path)
        with monkeypatch.context() as m:
            m.setattr(col.collision_kernel, "get", lambda: None)  # the numpy reference bound
            ref = check_leg(scene, robot, path)
        compared += 1
        refused += not ref.ok
        assert (fast.ok, fast.which, fast.self_which, fast.reason) == (ref.ok, ref.which, ref.self_which, ref.reason)
        for f in ("min_clearance_mm", "self_clearance_mm", "guaranteed_mm", "where", "self_where"):
            a, b = getattr(fast, f), getattr(ref, f)
            assert (a is None and b is None) or a == pytest.approx(b, abs=ROUNDING_MM), f
    assert compared == 8 and 0 < refused < compared  # both kinds of verdict compared


def _paths(scene, robot, Q, monkeypatch):
    """The same path built and bisected with the compiled loops and with the numpy ones."""
    out = []
    for compiled in (True, False):
        with monkeypatch.context() as m:
            if not compiled:
                m.setattr(col.collision_kernel, "get", lambda: None)
            path = col._Path(scene, robot, Q, np.linspace(0, 1, len(Q)))
            path.split(np.array([0, 2, len(Q) - 2]))
            out.append(path)
    return out


def test_placements_and_motion_bounds_agree_with_the_numpy_ones(every_kind, tmp_path, monkeypatch):
    """The compiled axis distances, ball bounds and piece motion bounds (``_Path._place``,
    ``_Path.delta``) equal numpy's, on the UR5 with every kind of part and on a UR5 on a
    prismatic rail (the rail's fixed bound), after bisections too."""
    from test_prismatic import ARM, UR5_SRDF, rail_urdf  # tests/robot

    from planner.robot import kinematics as kin

    assert ik_kernel.warm() and collision_kernel.warm()
    rail = kin.load_robot(RobotSpec(urdf=str(rail_urdf(tmp_path / "rail.urdf")), srdf=UR5_SRDF, tcp=Pose(z=100),
                                    start_joints=(500.0, *ARM)))
    rail_scene = make_scene(Cell(WorkspaceSet(()), robot=rail.spec, obstacles=(
        Shape("box", (650.0, 1200.0, 40.0), Pose(475, 0, -140), "table"),)), rail)
    rng = np.random.default_rng(5)
    for scene, robot in (every_kind, (rail_scene, rail)):
        Q = kin.to_model(robot, rng.uniform(-120, 120, (9, robot.nq)) + np.r_[[600.0] * (robot.nq - 6), [0.0] * 6])
        fast, ref = _paths(scene, robot, Q, monkeypatch)
        assert len(fast.w) == len(ref.w) == 12
        for name in ("rho", "D", "pdelta", "c"):
            a, b = getattr(fast, name), getattr(ref, name)
            assert a.shape == b.shape and np.abs(a - b).max() <= ROUNDING_MM, name
        assert (ref.pdelta > 0).all() and (ref.rho > 0).all()
