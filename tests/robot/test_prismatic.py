"""Prismatic joints in mm (issue 14 item 4): a UR5 on a linear track along x (0..2000 mm), made
from example-robot-data's UR5 URDF, checked against Pinocchio itself (metres), the URDF's own
numbers and the real meshes' vertex displacements."""
import numpy as np
import pinocchio as pin
import pytest

from planner.model.cell import Cell, Pose, RobotSpec, Shape
from planner.model.errors import WspcError
from planner.model.workspace import Workspace, WorkspaceSet
from planner.robot import kinematics as kin
from planner.robot.collision import make_scene
from planner.robot.context import make_context
from planner.robot.recovery import plan_recovery, recovery_program

from bound_checks import worst_displacement_ratio  # tests/robot

RAIL_MM = 2000.0
RAIL_V_MM_S = 500.0
BASE_YAW = 30.0
UR5_SRDF = "example-robot-data:ur_description/srdf/ur5.srdf"
ARM = np.array([0.0, -90.0, 90.0, -90.0, -90.0, 0.0])


def rail_urdf(path):
    """The UR5 URDF with its fixed ``world_joint`` (world -> base_link) made a prismatic joint
    ``rail_joint`` along x, 0..2 m, 0.5 m/s. Mesh names made absolute (the file lives elsewhere)."""
    pkg = kin.example_robot_data_dir() / "example-robot-data"
    text = kin.ur5_urdf_path().read_text().replace("package://example-robot-data/", f"{pkg}/")
    fixed = '<joint name="world_joint" type="fixed">'
    rail = (f'<joint name="rail_joint" type="prismatic">\n    <axis xyz="1 0 0"/>\n'
            f'    <limit lower="0" upper="{RAIL_MM / 1000:g}" effort="1000" velocity="{RAIL_V_MM_S / 1000:g}"/>')
    assert text.count(fixed) == 1
    path.write_text(text.replace(fixed, rail))
    return path


@pytest.fixture(scope="module")
def spec(tmp_path_factory):
    urdf = rail_urdf(tmp_path_factory.mktemp("rail") / "ur5_on_rail.urdf")
    return RobotSpec(urdf=str(urdf), srdf=UR5_SRDF, base=Pose(100, -50, 0, BASE_YAW, 0, 0),
                     tcp=Pose(z=100), start_joints=(500.0, *ARM))


@pytest.fixture(scope="module")
def robot(spec):
    return kin.load_robot(spec)


def test_limits_and_speed_come_back_in_mm(robot):
    assert robot.nq == 7 and robot.joint_names[0] == "rail_joint"
    assert robot.prismatic.tolist() == [True] + [False] * 6
    assert robot.lower_deg[0] == 0.0 and robot.upper_deg[0] == pytest.approx(RAIL_MM)
    assert robot.velocity_limit_deg_s[0] == pytest.approx(RAIL_V_MM_S)
    # the arm's joints are still degrees
    ur5 = kin.load_robot(RobotSpec())
    assert np.allclose(robot.lower_deg[1:], ur5.lower_deg) and np.allclose(robot.upper_deg[1:], ur5.upper_deg)
    assert np.allclose(robot.velocity_limit_deg_s[1:], ur5.velocity_limit_deg_s)
    q = np.r_[1234.5, ARM]
    assert np.array_equal(kin.from_model(robot, kin.to_model(robot, q)), q)
    assert kin.to_model(robot, q)[0] == pytest.approx(1.2345)


def test_rail_moves_every_link_by_its_travel(robot):
    """FK with the rail at d mm: every joint frame and the TCP are moved by exactly d mm along
    the rail's world axis (the base's x, yawed by BASE_YAW), and Pinocchio (metres) agrees."""
    rng = np.random.default_rng(1)
    axis = np.array([np.cos(np.radians(BASE_YAW)), np.sin(np.radians(BASE_YAW)), 0.0])
    data = robot.model.createData()
    for _ in range(5):
        arm = rng.uniform(-170, 170, 6)
        d0, d1 = rng.uniform(0, RAIL_MM, 2)
        Q = np.array([np.r_[d0, arm], np.r_[d1, arm]])
        R, t = kin.joint_transforms_many(robot, Q)
        assert np.abs(R[1] - R[0]).max() < 1e-12
        assert np.abs(t[1, 1:] - t[0, 1:] - (d1 - d0) * axis).max() < 1e-9  # every moving frame
        assert np.abs(kin.tcp_positions(robot, Q[1:]) - kin.tcp_positions(robot, Q[:1]) - (d1 - d0) * axis).max() < 1e-9
        for q, Rq, tq in zip(Q, R, t):
            Rs, ts = kin.joint_transforms(robot, q)
            assert np.abs(Rs - Rq).max() < 1e-12 and np.abs(ts - tq).max() < 1e-9
            pin.forwardKinematics(robot.model, data, np.r_[q[0] / 1000, np.radians(q[1:])])  # Pinocchio's units
            for j in range(1, robot.model.njoints):
                M = robot.base * data.oMi[j]
                assert np.abs(M.translation * 1000 - tq[j]).max() < 1e-9


def test_ik_along_a_leg_that_needs_the_rail(robot, monkeypatch):
    """A 1500 mm straight leg along the rail: beyond the UR5's reach (850 mm) without it. Every
    sample is on the line (FK), the rail does most of the travel, in mm."""
    from planner.robot import ik_kernel

    monkeypatch.setattr(ik_kernel, "_KERNEL", None)  # the interpreted loop first
    q0 = np.r_[200.0, ARM]
    a = kin.tcp_pose(robot, q0)
    axis = np.array([np.cos(np.radians(BASE_YAW)), np.sin(np.radians(BASE_YAW)), 0.0])
    b = a.copy()
    b[:3] += 1500.0 * axis
    jp = kin.ik_along_segment(robot, a, b, q0)
    assert jp.ok, jp.reason
    P = kin.tcp_positions(robot, jp.q)
    line = a[:3] + jp.s[:, None] * (b[:3] - a[:3])
    assert np.abs(P - line).max() < 1e-2
    assert jp.q[-1, 0] - jp.q[0, 0] > 1000.0  # the rail moved (mm), the arm could not do it alone
    assert 0 < jp.max_joint_step_mm <= kin.KinematicsOptions().max_joint_step_mm
    assert jp.max_joint_step_deg < kin.KinematicsOptions().max_joint_step_deg
    # the compiled loop (prismatic joint included) follows the same path
    monkeypatch.undo()
    assert ik_kernel.warm()
    jk = kin.ik_along_segment(robot, a, b, q0)
    assert jk.ok and np.abs(jk.q - jp.q).max() < 1e-6
    # a tighter rail step limit refuses the same leg, naming the rail in mm
    tight = kin.KinematicsOptions(max_joint_step_mm=0.5)
    jp2 = kin.ik_along_segment(robot, a, b, q0, tight)
    assert not jp2.ok and "prismatic joint jump" in jp2.reason and "mm" in jp2.reason
    # cold IK finds the far end too (seeds span the rail's range)
    q = kin.solve_ik(robot, b)
    assert q is not None and np.abs(kin.tcp_pose(robot, q)[:3] - b[:3]).max() < 1e-2


def test_recovery_joints_on_the_rail_are_mm(spec, robot):
    """``--joints`` with the rail at 1900 mm and a workspace 1500 mm down the rail (out of the
    arm's reach): recovery moves the rail, ``Move A1 <mm>``; Pinocchio (metres) puts the final
    TCP inside the workspace."""
    p = kin.tcp_pose(robot, np.r_[400.0, ARM])[:3]
    ws = WorkspaceSet((Workspace(1, (p[0] - 150, p[1] - 150, p[2] - 150, 0, 0, 0), (300, 300, 300), 5.0),))
    cell = Cell(ws, robot=spec, obstacles=(Shape("sphere", (1.0,), Pose(-5000, 0, 0), "far"),))
    ctx = make_context(cell)
    q0 = np.r_[1900.0, 0.0, -60.0, 30.0, -90.0, -90.0, 0.0]
    plan = plan_recovery(ctx, ws, q0)
    assert plan.workspace == 1
    rail_moves = [target for a, target in plan.moves if a == 1]
    assert len(rail_moves) == 1 and 0.0 <= rail_moves[0] <= 1400.0
    assert f"Move A1 {rail_moves[0]:g}" in recovery_program("ROBOT", plan.moves)
    end = plan.q_path[-1]
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, np.r_[end[0] / 1000, np.radians(end[1:])])
    tcp = (robot.base * data.oMf[robot.frame_id] * robot.tcp).translation * 1000
    assert np.abs(tcp - plan.tcp_end[:3]).max() < 1e-6
    assert ws.contains(tcp[None])[0][0]
    with pytest.raises(WspcError) as e:  # beyond the rail's travel: E408, in mm
        plan_recovery(ctx, ws, np.r_[RAIL_MM + 1, q0[1:]])
    assert e.value.code == 408


def test_verified_leg_along_the_rail(spec, robot):
    """``verify_leg`` (IK, speed from the rail's mm/s limit, continuous check) on the rail leg:
    accepted, its rail step in mm; at 600 mm/s the rail (500 mm/s) cannot follow."""
    from planner.robot.context import VerifyOptions, verify_leg

    cell = Cell(WorkspaceSet(()), robot=spec, obstacles=(Shape("sphere", (1.0,), Pose(-5000, 0, 0), "far"),))
    ctx = make_context(cell)
    q0 = np.r_[200.0, ARM]
    a = kin.tcp_pose(robot, q0)
    b = a.copy()
    b[:3] += 1000.0 * np.array([np.cos(np.radians(BASE_YAW)), np.sin(np.radians(BASE_YAW)), 0.0])
    rep = verify_leg(ctx, a, b, q0)
    assert rep.ok, rep.reason
    assert 0 < rep.max_joint_step_mm <= kin.KinematicsOptions().max_joint_step_mm
    # the rail's limit (mm/s) read against its steps (mm): TCP travel per sample / rail step
    ds = 1000.0 / (len(rep.q_path) - 1)
    rail_bound = RAIL_V_MM_S * ds / np.abs(np.diff(rep.q_path[:, 0])).max()
    assert rep.max_tcp_speed_mm_s <= rail_bound * (1 + 1e-9) and rail_bound < 600.0
    fast = verify_leg(ctx, a, b, q0, VerifyOptions(velocity_mm_s=600.0))
    assert not fast.ok and fast.stage == "speed"
    # the route JSON of that move names the rail's step in mm beside the arm's in degrees
    from planner.requests.schemas import check
    from planner.robot.verified_route import VerifiedRoute
    from planner.routing.route import Move, Route

    move = Move("inside", (1,), tuple(a), tuple(b))
    js = VerifiedRoute(Route((move,), (1,), move.length, "ROBOT", tuple(a), tuple(b)), (rep,), q0).move_json(0)
    assert js["max_joint_step_mm"] == round(rep.max_joint_step_mm, 3) > 0
    assert js["max_joint_step_deg"] == round(rep.max_joint_step_deg, 3)
    check({"kind": "route", "status": "ok", "robot": "ROBOT", "workspaces": [1], "length_mm": move.length,
           "moves": [js], "transfers": 0, "notes": [], "program": ""}, "route")


def _displacement_check(robot, pieces):
    """The per-piece motion bound ``_Path.delta`` encloses the largest displacement of any vertex
    of each link's real mesh between any two configurations on the piece (dense samples)."""
    cell = Cell(WorkspaceSet(()), robot=robot.spec, obstacles=(Shape("sphere", (1.0,), Pose(9000, 0, 0), "far"),))
    return worst_displacement_ratio(make_scene(cell, robot), robot, pieces)


def test_motion_bound_encloses_a_rail_step(robot):
    rng = np.random.default_rng(7)
    pieces = []
    for i in range(6):
        qa = np.r_[rng.uniform(0, RAIL_MM), rng.uniform(-170, 170, 6)]
        qb = qa + np.r_[rng.uniform(-300, 300), rng.uniform(-30, 30, 6) * (i % 2)]  # rail alone, or all
        qb[0] = np.clip(qb[0], 0, RAIL_MM)
        pieces.append((qa, qb))
    worst = _displacement_check(robot, pieces)
    assert worst > 0.5  # the bound is not vacuous: a rail-only step moves every link by its travel


def test_motion_bound_counts_the_rail_travel_for_joints_above_it(tmp_path):
    """A turntable (revolute, z) carrying the rail carrying the UR5: turning the table with the
    rail out swings the arm on a radius of up to 2 m, so the reach bound of the table's joint
    must include the rail's travel (``kinematics.reach_bounds``)."""
    pkg = kin.example_robot_data_dir() / "example-robot-data"
    text = kin.ur5_urdf_path().read_text().replace("package://example-robot-data/", f"{pkg}/")
    fixed = ('<joint name="world_joint" type="fixed">\n    <parent link="world"/>\n'
             '    <child link="base_link"/>')
    assert text.count(fixed) == 1
    text = text.replace(fixed, (
        '<joint name="turn_joint" type="revolute">\n    <parent link="world"/>\n    <child link="turntable"/>\n'
        '    <origin rpy="0 0 0" xyz="0 0 0"/>\n    <axis xyz="0 0 1"/>\n'
        '    <limit lower="-3.1" upper="3.1" effort="100" velocity="1"/>\n  </joint>\n'
        '  <link name="turntable"/>\n'
        '  <joint name="rail_joint" type="prismatic">\n    <parent link="turntable"/>\n    <child link="base_link"/>\n'
        f'    <axis xyz="1 0 0"/>\n    <limit lower="0" upper="{RAIL_MM / 1000:g}" effort="1000" velocity="0.5"/>'))
    urdf = tmp_path / "ur5_on_turntable_rail.urdf"
    urdf.write_text(text)
    robot = kin.load_robot(RobotSpec(urdf=str(urdf), srdf=UR5_SRDF))
    assert robot.prismatic.tolist() == [False, True] + [False] * 6
    rng = np.random.default_rng(5)
    pieces = []
    for _ in range(6):
        qa = np.r_[rng.uniform(-150, 150), rng.uniform(1500, RAIL_MM), rng.uniform(-170, 170, 6)]
        qb = qa + np.r_[rng.uniform(-20, 20), 0.0, np.zeros(6)]  # the table alone
        pieces.append((qa, qb))
    _displacement_check(robot, pieces)


def test_unlocked_panda_fingers_are_mm_and_bounded():
    """The Panda with its (prismatic, 0..40 mm) fingers unlocked: limits in mm, and the motion
    bound of the finger links holds while fingers and arm move (the fingers' travel counts in the
    reach of every joint above them)."""
    spec = RobotSpec(urdf="example-robot-data:panda_description/urdf/panda.urdf",
                     srdf="example-robot-data:panda_description/srdf/panda.srdf", tool_frame="panda_hand_tcp")
    robot = kin.load_robot(spec)
    assert robot.nq == 9 and robot.prismatic.tolist() == [False] * 7 + [True, True]
    assert np.allclose(robot.upper_deg[7:], 40.0) and np.allclose(robot.lower_deg[7:], 0.0)
    locked = kin.load_robot(RobotSpec(urdf=spec.urdf, srdf=spec.srdf, tool_frame=spec.tool_frame,
                                      locked_joints=(("panda_finger_joint1", 20.0), ("panda_finger_joint2", 20.0))))
    assert locked.nq == 7 and not locked.prismatic.any()
    q = np.r_[0, 30, 0, -120, 0, 150, 45, 20, 20]
    assert np.abs(kin.tcp_pose(robot, q) - kin.tcp_pose(locked, q[:7])).max() < 1e-9
    rng = np.random.default_rng(11)
    pieces = []
    for _ in range(6):
        qa = np.r_[rng.uniform(-150, 150, 7), rng.uniform(0, 40, 2)]
        qb = qa + np.r_[rng.uniform(-20, 20, 7), rng.uniform(-40, 40, 2)]
        qb[7:] = np.clip(qb[7:], 0, 40)
        pieces.append((qa, qb))
    _displacement_check(robot, pieces)


def test_recover_answer_names_the_rail_target_in_mm(spec, robot):
    """The recover answer's JSON carries the unit in the key: ``target_mm`` for the rail,
    ``target_deg`` for the arm's joints; both forms fit the shipped schema."""
    from planner.requests import RecoverRequest, answer
    from planner.requests.loading import LoadedCell
    from planner.requests.schemas import check

    p = kin.tcp_pose(robot, np.r_[400.0, ARM])[:3]
    ws = WorkspaceSet((Workspace(1, (p[0] - 150, p[1] - 150, p[2] - 150, 0, 0, 0), (300, 300, 300), 5.0),))
    cell = Cell(ws, robot=spec, obstacles=(Shape("sphere", (1.0,), Pose(-5000, 0, 0), "far"),))
    entry = LoadedCell("rail.toml", cell, [])
    q0 = "1900,0,-60,30,-90,-90,0"
    ans = answer(RecoverRequest("rail.toml", q0), lambda _p: entry)
    assert ans.status == "ok", ans.body
    moves = ans.body["moves"]
    assert any(m["axis"] == 1 for m in moves)  # the rail moves (the arm alone cannot reach)
    assert all(set(m) == ({"axis", "target_mm"} if m["axis"] == 1 else {"axis", "target_deg"})
               for m in moves)
    assert [(m["axis"], m.get("target_mm", m.get("target_deg"))) for m in moves] == \
        [tuple(x) for x in ans.detail["plan"].moves]
    check(ans.to_json(), "recover")
