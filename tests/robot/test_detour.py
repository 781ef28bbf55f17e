"""OMPL detour inside one workspace around an obstacle on the straight line."""
import numpy as np
import pytest

from planner.model.cell import Cell, Pose, RobotSpec, Shape
from planner.robot.detour import DetourOptions, plan_detour
from planner.robot.context import make_context, start_joints, verify_leg
from planner.model.workspace import Workspace, WorkspaceSet


@pytest.fixture(scope="module")
def ctx():
    ws = WorkspaceSet((Workspace(1, (250, -300, 100, 0, 0, 0), (400, 600, 400), 5.0),))
    cell = Cell(ws, robot=RobotSpec(tcp=Pose(z=100)),
                tool=(Shape("cylinder", (20, 100), Pose(z=-50), "spindle"),),
                obstacles=(Shape("box", (2000, 2000, 20), Pose(z=-10.5), "table"),
                           Shape("sphere", (60,), Pose(450, 0, 250), "ball")))
    return make_context(cell)


def test_detour_found_inside_box_and_verified(ctx):
    ws = ctx.cell.workspaces
    a = np.array([450, -200, 250, 0, 180, 0.0])
    b = np.array([450, 200, 250, 0, 180, 0.0])
    q0 = start_joints(ctx, a, [0, -90, 90, -90, -90, 0])
    direct = verify_leg(ctx, a, b, q0)
    assert not direct.ok and direct.stage == "collision" and direct.which[0] == "ball"
    box = (ws.origins[0], ws.rotations[0], ws.dims[0])
    res = plan_detour(ctx, box, a, b, q0, DetourOptions())
    assert res.ok, res.reason
    W = res.waypoints
    assert np.allclose(W[0], a) and np.allclose(W[-1], b) and len(W) >= 3
    assert ws.contains(W[:, :3]).all()  # convex box: the polyline stays inside
    assert len(res.legs) == len(W) - 1
    q = q0
    for i, leg in enumerate(res.legs):  # re-verify independently of the planner's own check
        again = verify_leg(ctx, W[i], W[i + 1], q)
        assert leg.ok and again.ok
        assert again.min_clearance_mm >= ctx.options.collision.margin_mm
        from planner.robot.kinematics import tcp_positions
        assert ws.contains(tcp_positions(ctx.robot, again.q_path)).all()
        q = again.q_end


def test_detour_start_outside_box_refused(ctx):
    ws = ctx.cell.workspaces
    box = (ws.origins[0], ws.rotations[0], ws.dims[0])
    a = np.array([100, 0, 250, 0, 180, 0.0])
    res = plan_detour(ctx, box, a, np.array([450, 200, 250, 0, 180, 0.0]), np.zeros(6))
    assert not res.ok and "not inside" in res.reason
