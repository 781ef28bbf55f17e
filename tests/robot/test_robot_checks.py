"""Robot checks you can trust (issue 14), each against something independent of the product's
FCL code: the URDF's own meshes placed by Pinocchio and measured with trimesh (mesh_oracle.py),
fresh processes for reproducibility."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from planner.model.cell import Cell, Pose, RobotSpec, Shape
from planner.model.errors import WspcError
from planner.model.workspace import WorkspaceSet
from planner.io.cell_toml import read_cell_file
from planner.robot.collision import CollisionOptions, check_leg, clearance, conflict, make_scene
from planner.robot.context import make_context
from planner.robot.kinematics import load_robot, robot_file
from planner.robot.recovery import plan_recovery
from planner.robot.verified_route import plan_verified_route
from planner.routing.route import NoRoute
from planner.rules.validation import load_cell

from mesh_oracle import MeshOracle  # tests/robot (pytest prepends a test file's folder)

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = ROOT / "configs"
DOWN = (0.0, 180.0, 0.0)


@pytest.fixture(scope="module")
def ur5():
    return load_robot(RobotSpec())


@pytest.fixture(scope="module")
def oracle():
    return MeshOracle()


def test_reported_clearance_is_a_bound_within_1mm_of_the_true_mesh_distance(ur5, oracle):
    """Random configurations and random sphere obstacles near a random link: the per-move figure
    is never above the true (trimesh) minimum over the move, and at most 1 mm below it."""
    rng = np.random.default_rng(14)
    opts = CollisionOptions(margin_mm=0.0, self_margin_mm=0.0)
    done = 0
    for _ in range(40):
        qa = rng.uniform(-170, 170, 6)
        qb = qa + rng.uniform(-4, 4, 6)
        placed = oracle.placed(qa)
        _, m = placed[rng.integers(len(placed))]
        v = m.vertices[rng.integers(len(m.vertices))]
        n = v - m.centroid
        r = float(rng.uniform(10, 40))
        centre = v + n / np.linalg.norm(n) * (r + rng.uniform(2, 40))
        cell = Cell(WorkspaceSet(()), robot=RobotSpec(), obstacles=(Shape("sphere", (r,), Pose(*centre), "ball"),))
        scene = make_scene(cell, ur5, opts)
        path = np.linspace(qa, qb, 5)
        lc = check_leg(scene, ur5, path, options=opts)
        if not lc.ok:  # a self-collision of the random pose (margin 0: contact only)
            continue
        dense = np.linspace(qa, qb, 41)
        true = min(oracle.sphere_distance(q, centre, r) for q in dense)
        assert lc.min_clearance_mm <= true + 1e-3, (lc.min_clearance_mm, true)
        assert lc.min_clearance_mm >= true - 1.0, (lc.min_clearance_mm, true)
        assert lc.which[0] == "ball" and 0.0 <= lc.where <= 1.0
        done += 1
        if done >= 12:
            break
    assert done >= 8


def test_a_move_under_the_margin_is_refused_and_one_above_is_not(ur5, oracle):
    q = np.array([20.0, -80, 90, -100, -90, 10])
    fa = [m for j, m in oracle.placed(q) if j == 3][0]  # the forearm's mesh
    top = fa.vertices[np.argmax(fa.vertices[:, 2])]
    for gap, ok in ((3.0, False), (7.0, True)):  # margin 5
        centre = top + np.array([0, 0, 15.0 + gap])
        true = oracle.sphere_distance(q, centre, 15.0)
        cell = Cell(WorkspaceSet(()), robot=RobotSpec(), obstacles=(Shape("sphere", (15.0,), Pose(*centre), "clamp"),))
        scene = make_scene(cell, ur5)
        lc = check_leg(scene, ur5, np.stack([q, q + 0.2]))
        assert (true >= 5.0) == ok
        assert lc.ok == ok, (gap, true, lc.reason)


def test_self_collision_is_refused_like_the_real_meshes_say(ur5, oracle):
    """A folded elbow (A3 = 165 deg) puts wrist 1 into the upper arm: the oracle sees contact of
    the real meshes; the product refuses the pose and a move through it."""
    scene = make_scene(Cell(WorkspaceSet(()), robot=RobotSpec()), ur5)
    q_bad = np.array([0.0, -90.0, 165.0, -90.0, -90.0, 0.0])
    q_ok = np.array([0.0, -90.0, 90.0, -90.0, -90.0, 0.0])
    assert oracle.self_contact(q_bad, skip_pairs={(0, 2)}) and not oracle.self_contact(q_ok, skip_pairs={(0, 2)})
    why = conflict(scene, ur5, q_bad)
    assert why is not None and "self-collision" in why
    assert conflict(scene, ur5, q_ok) is None
    lc = check_leg(scene, ur5, np.linspace(q_ok, q_bad, 40))
    assert not lc.ok and "self" in lc.reason


def test_recover_refuses_a_start_with_the_spindle_in_the_forearm():
    cell = load_cell(CONFIGS / "ur5_cell.toml")
    ctx = make_context(cell)
    q = np.array([0.0, -90.0, 150.0, 60.0, 90.0, 0.0])  # wrist folded back onto the forearm
    assert conflict(ctx.scene, ctx.robot, q) is not None
    with pytest.raises(WspcError) as e:
        plan_recovery(ctx, cell.workspaces, q)
    assert e.value.code == 603


def test_camera_above_the_transfer_is_refused(oracle):
    """configs/ur5_camera_above_transfer.toml: the real forearm reaches into the camera half way
    along the only transfer 2 -> 3 (the oracle confirms the contact); the route is refused."""
    cell = load_cell(CONFIGS / "ur5_camera_above_transfer.toml")
    cam = next(o for o in cell.obstacles if o.name == "camera")
    free = load_cell(CONFIGS / "ur5_cell.toml")
    start = np.r_[cell.workspaces.centre(2), DOWN]
    goal = np.r_[cell.workspaces.centre(3), DOWN]
    vr = plan_verified_route(free, start, goal)  # without the camera: the transfer is fine
    i = [k for k, m in enumerate(vr.route.moves) if m.kind == "transfer"][0]
    leg = vr.legs[i]
    true = min(oracle.sphere_distance(q, cam.pose.as_tuple()[:3], cam.size[0]) for q in leg.q_path)
    assert true == 0.0  # contact with the real forearm
    with pytest.raises(NoRoute) as e:
        plan_verified_route(cell, start, goal)
    assert "camera" in str(e.value)


@pytest.mark.parametrize("name, link", [("ur10_cell.toml", "forearm_link"), ("panda_cell.toml", "panda_link4")])
def test_ur10_and_panda_route_with_their_own_meshes(name, link):
    cell = load_cell(CONFIGS / name)
    ctx = make_context(cell)
    urdf = robot_file(cell.robot.urdf)
    assert all(g.mesh_path.startswith(str(urdf.parents[1])) for g in ctx.robot.geometry if g.kind == "mesh")
    assert link in {p.link for p in ctx.scene.parts}
    vr = plan_verified_route(cell, np.r_[cell.workspaces.centre(1), DOWN],
                             np.r_[cell.workspaces.centre(2), DOWN], ctx=ctx)
    locked = {k: (v / 1000.0) for k, v in cell.robot.locked_joints}
    oracle = MeshOracle(urdf, locked=locked)
    table = next(o for o in cell.obstacles if o.name == "table")
    c = np.array(table.pose.as_tuple()[:3])
    for leg in vr.legs:
        assert leg.ok
        for q in leg.q_path[::5]:
            assert not oracle.collides_with_boxes(q, [(table.size, c)])
    # the figure is a bound: never above the oracle's exact distance to the table at any sample
    # (the table is a box: checked here against trimesh's own mesh distance)
    box = trimesh.creation.box(extents=table.size)
    box.apply_translation(c)
    cm = trimesh.collision.CollisionManager()
    cm.add_object("table", box)
    for leg in vr.legs:
        if leg.which and leg.which[0] == "table":
            q = leg.q_path[int(round(leg.where * (len(leg.q_path) - 1)))]
            d = min(cm.min_distance_single(m) for _, m in oracle.placed(q))
            assert leg.min_clearance_mm <= d + 1e-3


def test_mesh_obstacle_from_the_cell_file(tmp_path, ur5):
    """shape = "mesh": an STL box obstacle gives the same distances as the box primitive."""
    trimesh.creation.box(extents=(80, 60, 40)).export(tmp_path / "block.stl")
    xml = (CONFIGS / "spec_example.xml").read_text()
    (tmp_path / "ws.xml").write_text(xml)
    (tmp_path / "cell.toml").write_text(
        '[cell]\nworkspaces = "ws.xml"\n[robot]\n'
        '[[obstacles]]\nname = "m"\nshape = "mesh"\nfile = "block.stl"\npose = [450, 100, 100, 30, 0, 0]\n')
    cell, _, _ = read_cell_file(tmp_path / "cell.toml")
    prim = Cell(cell.workspaces, robot=RobotSpec(), obstacles=(Shape("box", (80, 60, 40), Pose(450, 100, 100, 30), "m"),))
    sm, sp = make_scene(cell, ur5), make_scene(prim, ur5)
    rng = np.random.default_rng(5)
    for _ in range(5):
        q = rng.uniform(-120, 120, 6)
        assert clearance(sm, ur5, q) == pytest.approx(clearance(sp, ur5, q), abs=1e-3)


def test_srdf_disabled_pairs_and_adjacent_links_are_not_self_checked(ur5):
    assert ("base_link", "upper_arm_link") in ur5.disabled_pairs  # from ur5.srdf
    scene = make_scene(Cell(WorkspaceSet(()), robot=RobotSpec(), tool=(Shape("sphere", (10.0,), Pose(), "tip"),)), ur5)
    pairs = {tuple(sorted(scene.pair_names(k))) for k in np.flatnonzero(scene.is_self)}
    assert ("base_link", "upper_arm_link") not in pairs and ("forearm_link", "upper_arm_link") not in pairs
    assert ("shoulder_link", "wrist_1_link") in pairs  # not adjacent, not disabled
    assert ("tool:tip", "upper_arm_link") in pairs and ("tool:tip", "wrist_3_link") not in pairs


_QUERY = ["route", str(CONFIGS / "ur5_cell_blocked.toml"), "--start", "#{416.46,281.568,0,0,180,0}",
          "--goal", "#{349.61,361.236,0,0,180,0}", "--json"]


def _moves(text: str):
    data = json.loads(text)
    return json.dumps(data, sort_keys=True)


def test_detour_query_is_reproducible_in_fresh_processes_and_in_one():
    """Issue 13: the same query gives the same program in 3 fresh processes and 3 times in one."""
    from planner.cli import main

    env_code = ("import sys; from planner.cli import main; sys.exit(main(sys.argv[1:]))")
    outs = []
    for _ in range(3):
        p = subprocess.run([sys.executable, "-c", env_code, *_QUERY], capture_output=True, text=True,
                           cwd=ROOT, env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"}, timeout=600)
        assert p.returncode == 0, p.stderr[-2000:]
        assert p.stderr == ""  # no native OMPL/urdfdom prints reach the user
        outs.append(_moves(p.stdout))
    assert outs[0] == outs[1] == outs[2]
    import contextlib
    import io

    inproc = []
    for _ in range(3):
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            assert main(list(_QUERY)) == 0
        inproc.append(_moves(buf.getvalue()))
    assert inproc[0] == inproc[1] == inproc[2] == outs[0]


def test_start_joints_must_match_the_whole_start_pose_E504():
    """--joints with --start: a 9 deg difference in orientation (same position) is E504."""
    from planner.robot.kinematics import solve_ik, tcp_pose

    cell = load_cell(CONFIGS / "ur5_cell.toml")
    ctx = make_context(cell)
    start = np.r_[cell.workspaces.centre(1), DOWN]
    goal = np.r_[cell.workspaces.centre(2), DOWN]
    turned = start.copy()
    turned[3] += 9.0  # yaw 9 deg off: the same TCP position
    q = solve_ik(ctx.robot, turned, ctx.robot.start_joints)
    assert np.linalg.norm(tcp_pose(ctx.robot, q)[:3] - start[:3]) < 0.01
    with pytest.raises(WspcError) as e:
        plan_verified_route(cell, start, goal, ctx=ctx, q_start=q)
    assert e.value.code == 504 and "deg" in str(e.value)
    q_ok = solve_ik(ctx.robot, start, ctx.robot.start_joints)
    assert plan_verified_route(cell, start, goal, ctx=ctx, q_start=q_ok).legs


def test_speed_limits_refuse_or_slow_down_a_move_beyond_a_joint_velocity_limit():
    """The highest feasible TCP speed makes the fastest joint run exactly at its URDF limit
    (recomputed here from the joint path); a programmed speed above it is refused, or with
    slow_down accepted at that speed; the duration is length / speed."""
    from dataclasses import replace

    from planner.robot.context import VerifyOptions, verify_leg
    from planner.robot.kinematics import solve_ik

    cell = load_cell(CONFIGS / "ur5_cell.toml")
    ctx = make_context(cell)
    a = np.r_[cell.workspaces.centre(1), DOWN]
    b = a + np.array([0, 40.0, 30.0, 60.0, 0, 0])  # 50 mm and a 60 deg turn: fast wrist
    q = solve_ik(ctx.robot, a, ctx.robot.start_joints)
    rep = verify_leg(ctx, a, b, q)
    assert rep.ok and np.isfinite(rep.max_tcp_speed_mm_s)
    length = float(np.linalg.norm(b[:3] - a[:3]))
    dt = (length / (len(rep.q_path) - 1)) / rep.max_tcp_speed_mm_s
    rates = np.abs(np.diff(rep.q_path, axis=0)) / dt
    limits = np.degrees(ctx.robot.model.velocityLimit)
    assert (rates <= limits * (1 + 1e-9)).all() and (rates >= limits * (1 - 1e-6)).any()
    assert rep.duration_s == pytest.approx(length / rep.speed_mm_s)
    fast = 2 * rep.max_tcp_speed_mm_s
    refused = verify_leg(ctx, a, b, q, replace(ctx.options, velocity_mm_s=fast))
    assert not refused.ok and refused.stage == "speed"
    slowed = verify_leg(ctx, a, b, q, replace(ctx.options, velocity_mm_s=fast, slow_down=True))
    assert slowed.ok and slowed.speed_mm_s == pytest.approx(rep.max_tcp_speed_mm_s)
    assert isinstance(VerifyOptions().slow_down, bool)
