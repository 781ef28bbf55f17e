"""Rule 14 recovery, verified by an independent dense-sampled oracle (own FK and FCL objects)."""
import fcl
import numpy as np
import pinocchio as pin
import pytest

from planner.model.cell import Cell, Pose, RobotSpec, Shape
from planner.model.errors import WspcError
from planner.robot.recovery import plan_recovery, recovery_program
from planner.robot.context import make_context
from planner.model.workspace import Workspace, WorkspaceSet

from mesh_oracle import MeshOracle  # tests/robot (on sys.path: pytest prepends a test file's folder)

TCP_Z = 100.0


@pytest.fixture(scope="module")
def cell():
    ws = WorkspaceSet((Workspace(1, (250, -300, 100, 0, 0, 0), (400, 600, 400), 5.0),
                       Workspace(2, (-600, -200, 50, 0, 0, 0), (300, 400, 300), 5.0)))
    return Cell(ws, robot=RobotSpec(tcp=Pose(z=TCP_Z)),
                tool=(Shape("sphere", (25.0,), Pose(z=-30), "tip"),),
                obstacles=(Shape("box", (2000, 2000, 20), Pose(z=-10.5), "table"),
                           Shape("box", (100, 100, 600), Pose(0, 500, 300), "pillar")))


@pytest.fixture(scope="module")
def ctx(cell):
    return make_context(cell)


class Oracle:
    """Independent check: the URDF's own meshes placed by Pinocchio (tests/robot/mesh_oracle.py),
    trimesh's collision manager, and the tool's sphere tip by hand."""

    def __init__(self, ctx, cell):
        self.mesh = MeshOracle()
        self.model = ctx.robot.model
        self.data = self.model.createData()
        self.boxes = [(sh.size, np.array(sh.pose.as_tuple()[:3])) for sh in cell.obstacles]
        self.obst = [fcl.CollisionObject(fcl.Box(*size), fcl.Transform(np.eye(3), c)) for size, c in self.boxes]
        self.tool_fid = self.model.getFrameId("tool0")
        self.tip = fcl.CollisionObject(fcl.Sphere(25.0))

    def tcp_and_free(self, q_deg):
        pin.framesForwardKinematics(self.model, self.data, np.radians(q_deg))
        ok = not self.mesh.collides_with_boxes(q_deg, self.boxes)
        M = self.data.oMf[self.tool_fid]
        tcp = M.translation * 1e3 + M.rotation @ np.array([0, 0, TCP_Z])
        self.tip.setTranslation(M.translation * 1e3 + M.rotation @ np.array([0, 0, TCP_Z - 30]))
        ok &= all(fcl.collide(self.tip, o, fcl.CollisionRequest(), fcl.CollisionResult()) == 0 for o in self.obst)
        return tcp, ok


def test_recovery_from_random_positions(ctx, cell):
    oracle = Oracle(ctx, cell)
    rng = np.random.default_rng(2024)
    done = 0
    for _ in range(40):
        q0 = rng.uniform(-180, 180, 6)
        try:
            plan = plan_recovery(ctx, cell.workspaces, q0)
        except WspcError as e:
            assert e.code in (603, 604)
            continue
        done += 1
        q = q0.copy()
        for axis, target in plan.moves:  # each single-axis sweep, sampled every 1 deg
            n = max(2, int(np.ceil(abs(target - q[axis - 1]) / 1.0)) + 1)
            for v in np.linspace(q[axis - 1], target, n):
                qq = q.copy()
                qq[axis - 1] = v
                assert oracle.tcp_and_free(qq)[1], (axis, v)
            q[axis - 1] = target
        tcp, _ = oracle.tcp_and_free(q)
        assert cell.workspaces.contains(tcp[None])[0].any()
        assert cell.workspaces.containing(tcp) and plan.workspace in cell.workspaces.containing(tcp)
        if done >= 4:  # (real meshes: four verified recoveries, each sweep densely re-checked)
            break
    assert done >= 4


def test_start_in_collision_and_bad_joints(ctx, cell):
    with pytest.raises(WspcError) as e:
        plan_recovery(ctx, cell.workspaces, [0, 0, 0, 0, 0, 0])  # arm lies flat in the table
    assert e.value.code == 603
    with pytest.raises(WspcError) as e:
        plan_recovery(ctx, cell.workspaces, [0, 1, 2])
    assert e.value.code == 408
    with pytest.raises(WspcError) as e:
        plan_recovery(ctx, cell.workspaces, [0, -90, 90, 0, float("nan"), 0])
    assert e.value.code == 408


def test_program_text():
    text = recovery_program("ROBOT", ((2, -45.0), (1, 10.5)))
    lines = [ln.strip() for ln in text.splitlines()]
    assert lines[1] == "Program" and lines[-1] == "End Program"
    assert "Move A2 -45" in lines and "Move A1 10.5" in lines
    assert lines.index("Move A2 -45") < lines.index("Move A1 10.5")
    assert "Attach A1" in lines and "Detach A2" in lines


def test_cli_recover(tmp_path, capsys):
    from pathlib import Path

    from planner.cli import main

    cfg = Path(__file__).resolve().parents[2] / "configs" / "ur5_cell.toml"
    out = tmp_path / "rec.prg"
    assert main(["recover", str(cfg), "--joints", "30,-60,-100,0,45,0", "-o", str(out), "--json"]) == 0
    text = out.read_text()
    assert text.splitlines()[1] == "Program" and "Move A" in text
    assert main(["recover", str(cfg), "--joints", "1,2,3"]) == 2
    assert main(["recover", str(cfg), "--joints", "0,0,0,0,0,nan"]) == 2
    assert "E408" in capsys.readouterr().err


def test_recovery_program_is_accepted_by_the_checker(ctx, cell):
    """The emitted program (single-axis moves, each waited for) replays as legal under rule 14,
    and the checker's TCP after the last move is inside the workspace the plan aimed for."""
    q0 = np.array([0.0, -60.0, 60.0, -90.0, -90.0, 0.0])
    plan = plan_recovery(ctx, cell.workspaces, q0)
    text = recovery_program(cell.robot_name, plan.moves)
    from planner import check_program as check_with_robot

    result = check_with_robot(cell, text, start_joints=q0)
    assert result.legal, result.first_refused
    assert result.motions_checked == len(plan.moves)
    assert plan.workspace in cell.workspaces.containing(result.final_pose[:3])
