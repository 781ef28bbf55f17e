"""Link meshes placed by forward kinematics, checked against Pinocchio's own geometry placement
(updateGeometryPlacements) of the URDF's meshes read independently, and against the flange."""
import numpy as np
import pinocchio as pin
import pytest
import trimesh

from planner.model.cell import Pose, RobotSpec
from planner.robot.kinematics import (
    example_robot_data_dir,
    load_robot,
    tcp_transform,
    ur5_urdf_path,
)
from planner.robot.meshes import load_mesh, placed_link_meshes


@pytest.fixture(scope="module")
def robot():
    return load_robot(RobotSpec(base=Pose(100, -50, 20, 30, 0, 0)))


def test_placed_link_meshes_match_pinocchio_geometry_placements(robot):
    path = str(ur5_urdf_path())
    model = pin.buildModelFromUrdf(path)
    geom = pin.buildGeomFromUrdf(model, path, pin.GeometryType.COLLISION,
                                 package_dirs=[str(example_robot_data_dir())])
    data, gdata = model.createData(), geom.createData()
    base = pin.SE3(pin.utils.rpyToMatrix(0, 0, np.radians(30)), np.array([0.1, -0.05, 0.02]))
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(-170, 170, 6)
        pin.updateGeometryPlacements(model, data, geom, gdata, np.radians(q))
        meshes = placed_link_meshes(robot, q)
        assert [m.name for m in meshes] == [g.name.rsplit("_", 1)[0] for g in geom.geometryObjects]
        for m, g, M in zip(meshes, geom.geometryObjects, gdata.oMg):
            W = base * M
            if g.meshPath.endswith(".stl"):
                V = np.asarray(trimesh.load(g.meshPath, force="mesh", process=False).vertices)
                expect = (V @ W.rotation.T + W.translation) * 1000
                assert m.vertices.shape == expect.shape
                assert np.abs(m.vertices - expect).max() < 1e-6
            else:  # the ee_link box: its centre
                assert np.allclose(m.vertices.mean(axis=0), W.translation * 1000, atol=1e-6)
            assert m.faces.shape[1] == 3 and m.faces.max() < len(m.vertices)


def test_flange_lies_on_the_wrist_3_mesh(robot):
    q = np.array([10.0, -80, 70, -60, -90, 20])
    wrist3 = next(m for m in placed_link_meshes(robot, q) if m.name == "wrist_3_link")
    R, p = tcp_transform(robot, q)  # tool0 = the flange centre, z out of the flange
    along = (wrist3.vertices - p) @ R[:, 2]
    radial = np.linalg.norm((wrist3.vertices - p) - along[:, None] * R[:, 2], axis=1)
    assert -1.0 < along.max() <= 0.0  # the mesh ends at the flange face (0.5 mm short)
    assert radial.max() < 45.0  # and the wrist-3 body (75 mm across, 43 mm at its cable boss) is around the axis


def test_mesh_cache_returns_the_same_arrays():
    g = next(g for g in load_robot().geometry if g.kind == "mesh")
    a = load_mesh(g.mesh_path, g.scale)
    b = load_mesh(g.mesh_path, g.scale)
    assert a[0] is b[0]
    assert not a[0].flags.writeable
