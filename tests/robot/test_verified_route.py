"""Verified routes on the UR5: the robot follows every move, clear of the cell; a blocked move
gets a detour inside its workspace, a blocked transfer a re-route; bad starts are coded errors."""
import dataclasses
from pathlib import Path

import numpy as np
import pytest

from planner.rules import legality
from planner.model.cell import Pose, Shape
from planner.rules.validation import load_cell
from planner.rules.checker import check_program
from planner.model.errors import WspcError
from planner.robot.kinematics import tcp_pose
from planner.routing.program import emit_program
from planner.routing.route import NoRoute
from planner.robot.verified_route import plan_verified_route
from planner.robot.context import make_context
from planner.model.workspace import Workspace, WorkspaceSet

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
DOWN = (0.0, 180.0, 0.0)


@pytest.fixture(scope="module")
def cell():
    return load_cell(CONFIGS / "ur5_cell.toml")


@pytest.fixture(scope="module")
def ctx(cell):
    return make_context(cell)


def centre(cell, n):
    return np.r_[cell.workspaces.centre(n), DOWN]


def _assert_followable(ctx, vr):
    """Every leg verified, joints continuous from leg to leg, TCP on the route."""
    margin = ctx.options.collision.margin_mm
    q = vr.q_start
    for move, leg in zip(vr.route.moves, vr.legs):
        assert leg.ok
        assert np.allclose(leg.q_path[0], q, atol=1e-6)  # warm start from where the last ended
        assert leg.guaranteed_clearance_mm >= margin - ctx.options.collision.tolerance_mm
        np.testing.assert_allclose(tcp_pose(ctx.robot, leg.q_path[-1])[:3], move.end[:3], atol=0.05)
        q = leg.q_path[-1]
    steps = np.abs(np.diff(vr.joint_path, axis=0)).max()
    assert steps <= ctx.options.kinematics.max_joint_step_deg


def test_example_cell_route_1_to_3_is_followed_and_its_program_accepted(cell, ctx):
    vr = plan_verified_route(cell, centre(cell, 1), centre(cell, 3), ctx=ctx)
    assert vr.route.workspaces == (1, 2, 3)
    _assert_followable(ctx, vr)
    program = emit_program(vr.route, robot_name=cell.robot_name, cell_name="ur5_cell.toml")
    result = check_program(cell, program, start_pose=centre(cell, 1))
    assert result.legal, result.first_refused
    js = vr.to_json(joint_path=True)
    assert {"clearance_mm", "max_joint_step_deg", "min_manipulability", "joints"} <= set(js["moves"][0])


def test_blocked_transfer_is_vetoed_and_rerouted(cell, ctx):
    # A ball on the straight 3 -> 2 transfer line: the route goes 3 -> 1 -> 2 instead.
    link = cell.workspaces.link(3, 2)
    mid = (link.exit_world + link.entry_world) / 2
    blocked = dataclasses.replace(cell, obstacles=cell.obstacles + (
        Shape("sphere", (10.0,), Pose(*mid), "ball on 3->2"),))
    direct = plan_verified_route(cell, centre(cell, 3), centre(cell, 2), ctx=ctx)
    assert direct.route.workspaces == (3, 2)
    bctx = make_context(blocked)
    vr = plan_verified_route(blocked, centre(cell, 3), centre(cell, 2), ctx=bctx)
    assert vr.route.workspaces == (3, 1, 2)
    assert any("vetoed transfer [3, 2]" in n for n in vr.notes)
    _assert_followable(bctx, vr)


def test_blocked_inside_move_gets_a_detour_inside_the_workspace():
    cell = load_cell(CONFIGS / "ur5_cell_blocked.toml")
    ctx = make_context(cell)
    w = cell.workspaces
    a = np.r_[w.to_world(2, (50, 8, 50)), DOWN]
    b = np.r_[w.to_world(2, (50, 112, 50)), DOWN]
    # The straight move goes through the block ...
    from planner.robot.context import start_joints, verify_leg
    assert not verify_leg(ctx, a, b, start_joints(ctx, a)).ok
    # ... the verified route goes round it, inside workspace 2.
    vr = plan_verified_route(cell, a, b, ctx=ctx)
    assert vr.detoured and len(vr.route.moves) >= 2
    assert all(m.workspaces == (2,) for m in vr.route.moves)
    p0 = np.array([m.start for m in vr.route.moves])
    p1 = np.array([m.end for m in vr.route.moves])
    assert legality.segments_inside(w, p0, p1, [2]).all()
    _assert_followable(ctx, vr)


def test_unreachable_start_is_refused_with_604():
    far = WorkspaceSet((Workspace(1, (1500, 0, 0, 0, 0, 0), (100, 100, 100), 5.0),))
    cell = dataclasses.replace(load_cell(CONFIGS / "ur5_cell.toml"), workspaces=far, obstacles=())
    with pytest.raises(WspcError) as e:
        plan_verified_route(cell, (1550, 50, 50, *DOWN), (1560, 60, 60, *DOWN))
    assert e.value.code == 604 and "cannot reach the start" in e.value.message


def test_start_joints_in_collision_is_refused_with_603(cell, ctx):
    # Shoulder lift down into the table.
    with pytest.raises(WspcError) as e:
        plan_verified_route(cell, centre(cell, 1), centre(cell, 3), ctx=ctx,
                            q_start=np.array([0.0, 30.0, 0.0, -90.0, -90.0, 0.0]))
    assert e.value.code == 603


def test_goal_in_an_obstacle_is_a_coded_error_not_no_route():
    cell = load_cell(CONFIGS / "ur5_cell_blocked.toml")
    with pytest.raises(WspcError) as e:
        plan_verified_route(cell, centre(cell, 1), centre(cell, 2))  # the block fills 2's centre
    assert e.value.code == 603 and "goal" in e.value.message


def test_no_route_when_the_only_transfer_is_blocked(cell):
    link = cell.workspaces.link(2, 3)
    mid = (link.exit_world + link.entry_world) / 2
    blocked = dataclasses.replace(cell, obstacles=cell.obstacles + (
        Shape("sphere", (10.0,), Pose(*mid), "ball on 2->3"),))
    with pytest.raises(NoRoute) as e:
        plan_verified_route(blocked, centre(cell, 1), centre(cell, 3))
    assert "transfer [2, 3]" in e.value.reason


def test_workspace_rules_are_checked_before_the_robot(cell, ctx):
    # (0, 0, 0) is outside every workspace and also out of the UR5's reach: the workspace
    # error (501) is the one a programmer needs, not the IK one.
    with pytest.raises(WspcError) as e:
        plan_verified_route(cell, (0, 0, 0, *DOWN), centre(cell, 1), ctx=ctx)
    assert e.value.code == 501
