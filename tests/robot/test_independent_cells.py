"""Cells a robot programmer would write by hand (issue 14, "cells written independently of
yours"): a fixture beside the only transfer, clamps near the shoulder, the elbow and the wrist.
Each cell is TOML text written here, read through the cell file reader like a user's file, and
every verdict and figure is compared with the independent mesh oracle (tests/robot/mesh_oracle.py:
the URDF's meshes placed by Pinocchio, distances by trimesh closest points) along the joint path
the product itself verified, sampled 4x finer than its IK samples."""
from pathlib import Path

import numpy as np
import pytest
import trimesh

from planner.model.cell import Cell, Pose, RobotSpec, Shape
from planner.model.workspace import WorkspaceSet
from planner.robot.collision import check_leg, make_scene
from planner.robot.kinematics import load_robot
from planner.robot.verified_route import plan_verified_route
from planner.routing.route import NoRoute
from planner.rules.validation import load_cell

from mesh_oracle import MeshOracle  # tests/robot (pytest prepends a test file's folder)

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
DOWN = (0.0, 180.0, 0.0)
MARGIN = 5.0  # the default obstacle margin, mm
R = 25.0  # the fixture's radius, mm

# The UR5 of configs/ur5_cell.toml without its tool (the oracle knows the URDF's meshes only).
CELL = """\
[cell]
name = "hand-written: {what}"
euler = "zyx"
workspaces = "{xml}"

[robot]
name = "ROBOT"
urdf = ""
tool_frame = "tool0"
base = [0, 0, 0, 0, 0, 0]
tcp = [0, 0, 60, 0, 0, 0]
start_joints = [0, -90, 90, -90, -90, 0]

[[obstacles]]
name = "table"
shape = "box"
size = [650, 1200, 40]
pose = [475, 0, -140, 0, 0, 0]
{extra}"""

FIXTURE = """
[[obstacles]]
name = "{name}"
shape = "sphere"
size = [{r}]
pose = [{x:.3f}, {y:.3f}, {z:.3f}, 0, 0, 0]
"""


@pytest.fixture(scope="module")
def oracle():
    return MeshOracle()


def _write(tmp_path: Path, what: str, fixtures=()) -> Path:
    extra = "".join(FIXTURE.format(name=n, r=R, x=c[0], y=c[1], z=c[2]) for n, c in fixtures)
    p = tmp_path / f"{what.replace(' ', '_')}.toml"
    p.write_text(CELL.format(what=what, xml=(CONFIGS / "spec_example.xml").as_posix(), extra=extra))
    return p


def _dense(q_path: np.ndarray, k: int = 4) -> np.ndarray:
    """The joint path linear between its samples, k points per step."""
    t = np.linspace(0.0, 1.0, k, endpoint=False)
    steps = [a + (b - a) * s for a, b in zip(q_path[:-1], q_path[1:]) for s in t]
    return np.vstack([*steps, q_path[-1]])


def _sphere_min(oracle, Q, centre) -> float:
    """The oracle's smallest distance from the fixture (radius R at ``centre``) to any moving
    link over the configurations Q, by trimesh closest points (``MeshOracle.sphere_distance``'s
    measure); a link whose bounding ball is farther than the best so far is skipped."""
    balls = [(m.bounding_sphere.primitive.center, m.bounding_sphere.primitive.radius)
             for _, m in oracle.meshes]
    best = np.inf
    for q in Q:
        for (joint, m, T), (c0, r0) in zip(oracle._transforms(q), balls):
            if joint == 0:
                continue
            c = (np.asarray(centre, float) - T[:3, 3]) @ T[:3, :3]  # the centre in the mesh's frame
            if np.linalg.norm(c - c0) - r0 - R >= best:
                continue
            _, d, _ = trimesh.proximity.closest_point(m, c[None])
            inside = m.is_watertight and m.contains(c[None])[0]
            best = min(best, 0.0 if inside else max(float(d[0]) - R, 0.0))
    return best


def _true_min(oracle, q_paths, centre) -> float:
    """The oracle's smallest distance to the fixture over the moves ``q_paths`` [(k, 6) deg]."""
    return _sphere_min(oracle, [q for p in q_paths for q in _dense(p)], centre)


def _place_beside(oracle, q_paths, joint: int, target: float, q_mid) -> np.ndarray:
    """A sphere centre above link ``joint`` at ``q_mid`` (the transfer turns the arm about the
    base's vertical axis, so "above" is beside the motion), raised until the oracle's true
    minimum over the moves ``q_paths`` is ``target`` mm (bisection to 0.1 mm on every second of
    the product's samples: the tests then measure the true minimum on the 4x finer path, and
    their targets keep 2 mm or more from the margin)."""
    m = [mesh for j, mesh in oracle.placed(q_mid) if j == joint][0]
    top = m.vertices[np.argmax(m.vertices[:, 2])]
    n = np.array([0.0, 0.0, 1.0])

    Q = [q for p in q_paths for q in p[::2]]

    def gap(t):
        return _sphere_min(oracle, Q, top + n * t)

    lo, hi = 0.0, R + target
    while gap(hi) < target:
        lo, hi = hi, 2 * hi
    while hi - lo > 0.1:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if gap(mid) < target else (lo, mid)
    return top + n * hi


@pytest.fixture(scope="module")
def transfer(tmp_path_factory):
    """The only transfer 2 -> 3 of the spec's set, as the product verifies it on the free cell."""
    cell = load_cell(_write(tmp_path_factory.mktemp("free"), "free"))
    start, goal = np.r_[cell.workspaces.centre(2), DOWN], np.r_[cell.workspaces.centre(3), DOWN]
    vr = plan_verified_route(cell, start, goal)
    i = [k for k, m in enumerate(vr.route.moves) if m.kind == "transfer"]
    assert len(i) == 1
    return start, goal, vr, vr.legs[i[0]].q_path


@pytest.mark.parametrize("target, ok", [(9.0, True), (2.0, False)])
def test_fixture_beside_the_only_transfer(tmp_path, oracle, transfer, target, ok):
    """A clamp beside the forearm half way along the only transfer 2 -> 3. 9 mm from the real
    arm over the whole route: accepted, the same moves, every move's figure within 1 mm of the
    oracle's (never above). 2 mm from the arm along the transfer: under the margin, and there is
    no other way from 2 to 3, so there is no route, and the refusal names the fixture."""
    start, goal, free, q_path = transfer
    q_mid = q_path[len(q_path) // 2]
    paths = [leg.q_path for leg in free.legs] if ok else [q_path]
    centre = _place_beside(oracle, paths, joint=3, target=target, q_mid=q_mid)
    cell = load_cell(_write(tmp_path, "fixture", [("fixture", centre)]))
    if not ok:
        with pytest.raises(NoRoute) as e:
            plan_verified_route(cell, start, goal)
        assert "fixture" in str(e.value)
        return
    vr = plan_verified_route(cell, start, goal)
    assert [m.kind for m in vr.route.moves] == [m.kind for m in free.route.moves]
    for leg in vr.legs:
        true = _true_min(oracle, [leg.q_path], centre)
        assert true >= MARGIN
        assert true - 1.0 <= leg.min_clearance_mm <= true + 1e-3, (leg.min_clearance_mm, true)
    assert min(leg.min_clearance_mm for leg in vr.legs) < target + 1.0


@pytest.mark.parametrize("joint, part", [(2, "shoulder"), (3, "elbow"), (5, "wrist")])
def test_clamps_near_shoulder_elbow_and_wrist(oracle, transfer, joint, part):
    """A clamp 3 mm (refused) and 8 mm (accepted, figure within 1 mm) from the upper arm, the
    forearm and wrist 2 over the whole transfer."""
    robot = load_robot(RobotSpec())
    _, _, _, q_path = transfer
    for target, ok in ((3.0, False), (8.0, True)):
        centre = _place_beside(oracle, [q_path], joint, target, q_path[len(q_path) // 2])
        true = _true_min(oracle, [q_path], centre)
        cell = Cell(WorkspaceSet(()), robot=RobotSpec(),
                    obstacles=(Shape("sphere", (R,), Pose(*centre), f"{part}-clamp"),))
        lc = check_leg(make_scene(cell, robot), robot, q_path)
        assert lc.ok == (true >= MARGIN) == ok, (part, target, true, lc.reason)
        if ok:
            assert true - 1.0 <= lc.min_clearance_mm <= true + 1e-3, (part, lc.min_clearance_mm, true)
            assert lc.which[0] == f"{part}-clamp"
