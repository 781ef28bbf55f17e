"""Pinocchio adapter: FK/IK round trips, limits, refusals (singularity, unreachable), continuity."""
from pathlib import Path

import numpy as np
import pytest

from planner.model import geometry as geo
from planner.model.cell import Pose, RobotSpec
from planner.model.errors import WspcError
from planner.robot.kinematics import (
    KinematicsOptions,
    ik_along_segment,
    load_robot,
    manipulability,
    solve_ik,
    tcp_pose,
    tcp_positions,
    tcp_transform,
    ur5_urdf_path,
)


@pytest.fixture(scope="module")
def robot():
    return load_robot(RobotSpec(tcp=Pose(z=100), base=Pose(100, -50, 20, 30, 0, 0)))


def _pose_error(robot, q, pose):
    R, p = tcp_transform(robot, q)
    Rt = geo.rotation_from_euler(pose[3:], robot.convention)
    ang = np.degrees(np.arccos(np.clip((np.trace(R.T @ Rt) - 1) / 2, -1, 1)))
    return float(np.linalg.norm(p - pose[:3])), float(ang)


def test_fk_ik_round_trip_random_reachable_poses(robot):
    rng = np.random.default_rng(7)
    for _ in range(25):
        q = rng.uniform(-170, 170, 6)
        pose = tcp_pose(robot, q)
        sol = solve_ik(robot, pose)
        assert sol is not None
        dp, da = _pose_error(robot, sol, pose)
        assert dp < 1e-2 and da < 1e-2


def test_tcp_positions_matches_tcp_pose(robot):
    Q = np.random.default_rng(1).uniform(-90, 90, (5, 6))
    P = tcp_positions(robot, Q)
    assert np.allclose(P, [tcp_pose(robot, q)[:3] for q in Q])


def test_joint_limits_respected():
    path = ur5_urdf_path().with_name("ur5_joint_limited_robot.urdf")
    robot = load_robot(RobotSpec(urdf=str(path)))
    assert np.all(robot.upper_deg <= 180.0 + 1e-9)
    rng = np.random.default_rng(3)
    for _ in range(15):
        q = rng.uniform(robot.lower_deg, robot.upper_deg)
        sol = solve_ik(robot, tcp_pose(robot, q), rng.uniform(robot.lower_deg, robot.upper_deg))
        assert sol is not None
        assert np.all(sol >= robot.lower_deg - 1e-9) and np.all(sol <= robot.upper_deg + 1e-9)


def test_bad_urdf_and_frame():
    with pytest.raises(WspcError) as e:
        load_robot(RobotSpec(urdf="/nonexistent/robot.urdf"))
    assert e.value.code == 601
    with pytest.raises(WspcError) as e:
        load_robot(RobotSpec(tool_frame="no_such_frame"))
    assert e.value.code == 602


def test_leg_through_wrist_singularity_refused(robot):
    q = np.array([10, -80, 100, -110, 20, 30.0])
    q2 = q.copy()
    q2[4] = -20.0  # A5 crosses 0: axes 4 and 6 align half way
    assert manipulability(robot, [10, -80, 100, -110, 0, 30]) < 1e-9
    jp = ik_along_segment(robot, tcp_pose(robot, q), tcp_pose(robot, q2), q)
    assert not jp.ok
    assert "singularity" in jp.reason or "joint jump" in jp.reason
    assert 0.0 < jp.where < 1.0


def test_unreachable_leg_refused(robot):
    q = np.array([0, -90, 90, -90, -90, 0.0])
    a = tcp_pose(robot, q)
    b = a + np.array([1500.0, 0, 0, 0, 0, 0])
    jp = ik_along_segment(robot, a, b, q)
    assert not jp.ok and jp.code == 604 and "unreachable" in jp.reason
    assert 0.0 < jp.where < 1.0


def test_warm_start_path_is_continuous_and_on_the_line(robot):
    opts = KinematicsOptions()
    q = np.array([0, -90, 90, -90, -90, 0.0])
    a = tcp_pose(robot, q)
    b = a + np.array([150.0, 120.0, -100.0, 15.0, 0.0, 0.0])
    jp = ik_along_segment(robot, a, b, q, opts)
    assert jp.ok, jp.reason
    assert jp.max_joint_step_deg < 2.0
    assert np.all(np.abs(np.diff(jp.q, axis=0)) <= jp.max_joint_step_deg + 1e-9)
    assert len(jp.q) >= np.linalg.norm(b[:3] - a[:3]) / opts.eef_step_mm
    P = tcp_positions(robot, jp.q)
    line = a[:3] + jp.s[:, None] * (b[:3] - a[:3])
    assert np.abs(P - line).max() < 1e-2
    assert np.allclose(jp.q[0], q, atol=1e-3)
    dp, da = _pose_error(robot, jp.q_end, b)
    assert dp < 1e-2 and da < 1e-2


def test_locked_prismatic_fingers_of_the_panda_are_in_mm_both_of_them():
    """The Panda's finger 1 is a JointModelPY, finger 2 a JointModelPrismaticUnaligned: both
    locked at 20 mm must put the fingers 40 mm apart (finger 1 was once taken as 20 degrees,
    i.e. 349 mm out of the hand)."""
    from pathlib import Path

    from planner.robot import meshes
    from planner.rules.validation import load_cell

    cell = load_cell(Path(__file__).resolve().parents[2] / "configs" / "panda_cell.toml")
    robot = load_robot(cell.robot)
    placed = {m.name: m.vertices.mean(axis=0) for m in meshes.placed_link_meshes(robot, robot.start_joints)}
    left, right = placed["panda_leftfinger#0"], placed["panda_rightfinger#0"]
    tcp = tcp_pose(robot, robot.start_joints)[:3]  # panda_hand_tcp: between the fingertips
    # symmetric about the TCP: the pads' centres 77 mm apart (40 mm + the pads' own offsets)
    assert abs(np.linalg.norm(left - tcp) - np.linalg.norm(right - tcp)) < 1.0
    assert 60.0 < np.linalg.norm(left - right) < 90.0


# -- the fast leg IK against the frozen reference (tests/robot/reference_ik.py) ---------------
CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def _random_legs(robot, rng, count):
    """Legs from random start joints to random nearby poses: a mix of accepted legs and every
    kind of refusal (unreachable, joint jump, singularity)."""
    legs = []
    n = robot.nq
    for i in range(count):
        q0 = rng.uniform(np.maximum(robot.lower_deg, -170), np.minimum(robot.upper_deg, 170), n)
        a = tcp_pose(robot, q0)
        b = a + np.r_[rng.uniform(-400, 400, 3), rng.uniform(-60, 60, 3) * (i % 3 != 0)]
        if i % 5 == 0:  # through the wrist singularity of a UR (A5 = 0) more often
            q0[4] = rng.uniform(-3, 3)
            a = tcp_pose(robot, q0)
            b = a + np.r_[rng.uniform(-100, 100, 3), 0, 0, 0]
        legs.append((a, b, q0))
    return legs


def _same_path(got, ref, tol_deg=1e-6):
    assert (got.ok, got.reason, got.code, got.where) == (ref.ok, ref.reason, ref.code, ref.where)
    assert got.q.shape == ref.q.shape and np.array_equal(got.s, ref.s)
    if len(ref.q):
        assert np.abs(got.q - ref.q).max() < tol_deg
    assert abs(got.max_joint_step_deg - ref.max_joint_step_deg) < tol_deg
    assert got.min_manipulability == pytest.approx(ref.min_manipulability, rel=1e-9, abs=1e-15)


@pytest.mark.parametrize("compiled", [False, True])
@pytest.mark.parametrize("name", ["ur5_cell.toml", "ur10_cell.toml", "panda_cell.toml"])
def test_leg_ik_equals_the_frozen_reference(name, compiled, monkeypatch):
    """Interpreted and compiled loops against the IK of session 3 on random legs: the same
    verdicts and reasons; joint paths within 1e-6 deg (they agree to ~1e-11 deg: the iterates
    are the same up to rounding, far inside the 1e-3 mm / 1e-3 deg convergence tolerance)."""
    from reference_ik import reference_ik_along_segment  # tests/robot

    from planner.robot import ik_kernel
    from planner.rules.validation import load_cell

    if compiled:
        assert ik_kernel.warm()
    else:
        monkeypatch.setattr(ik_kernel, "_KERNEL", None)
    robot = load_robot(load_cell(CONFIGS / name).robot)
    rng = np.random.default_rng(21)
    kinds = set()
    for a, b, q0 in _random_legs(robot, rng, 40):
        ref = reference_ik_along_segment(robot, a, b, q0)
        got = ik_along_segment(robot, a, b, q0)
        _same_path(got, ref)
        kinds.add("ok" if ref.ok else ref.reason.split(" ")[0])
    assert {"ok", "unreachable", "joint"} <= kinds, kinds  # the refusals were exercised
    if name != "panda_cell.toml":
        assert "near" in kinds, kinds


def test_compiled_loop_hands_samples_back_and_resumes(robot, monkeypatch):
    """The compiled loop hands a sample back (``NEED_PY``: its warm Newton failed, the exact
    fallback is interpreted) and is resumed after it: the path is still the reference's. A real
    hand-back: a leg that leaves the reach (the interpreted fallback fails too: unreachable);
    a simulated one mid-leg on an accepted leg (the kernel stopped after 7 samples)."""
    from reference_ik import reference_ik_along_segment  # tests/robot

    from planner.robot import ik_kernel
    from planner.robot import kinematics as kin

    assert ik_kernel.warm()
    interpreted = []
    real_interp = kin._interpreted_samples
    monkeypatch.setattr(kin, "_interpreted_samples", lambda robot, i0, *a: interpreted.append(i0)
                        or real_interp(robot, i0, *a))
    q0 = np.array([10.0, -100.0, 100.0, -90.0, -90.0, 0.0])
    a = tcp_pose(robot, q0)
    far = a + np.r_[1500.0, 0, 0, 0, 0, 0]
    ref = reference_ik_along_segment(robot, a, far, q0)
    got = ik_along_segment(robot, a, far, q0)
    assert not ref.ok and ref.reason.startswith("unreachable") and ref.where > 0.1
    _same_path(got, ref)
    assert len(interpreted) == 1 and interpreted[0] >= 2

    real_run = ik_kernel.run
    calls = []

    def stop_after_7(i0, out, Rm, pm, *rest):
        calls.append(i0)
        if len(calls) == 1:  # the first 7 samples, then "hand back" sample 7
            status, i, min_w, w = real_run(i0, out, Rm[:7], pm[:7], *rest)
            return (ik_kernel.NEED_PY, i, min_w, w) if status == ik_kernel.DONE else (status, i, min_w, w)
        return real_run(i0, out, Rm, pm, *rest)

    monkeypatch.setattr(ik_kernel, "run", stop_after_7)
    interpreted.clear()
    b = a + np.r_[60.0, -40.0, 30.0, 10.0, 5.0, -5.0]
    ref = reference_ik_along_segment(robot, a, b, q0)
    got = ik_along_segment(robot, a, b, q0)
    assert ref.ok and len(ref.s) > 20
    _same_path(got, ref)
    assert calls == [0, 8] and interpreted == [7]


@pytest.mark.parametrize("name", ["ur5_cell.toml", "ur10_cell.toml", "panda_cell.toml"])
def test_compiled_batched_fk_equals_pinocchio(name, monkeypatch):
    """``joint_transforms_many`` through the compiled loop equals Pinocchio's placements (and
    the numpy loop it replaces once warmed)."""
    from planner.robot import ik_kernel
    from planner.robot.kinematics import joint_transforms, joint_transforms_many
    from planner.rules.validation import load_cell

    robot = load_robot(load_cell(CONFIGS / name).robot)
    Q = np.random.default_rng(3).uniform(-180, 180, (20, robot.nq))
    monkeypatch.setattr(ik_kernel, "_KERNEL", None)
    Rn, tn = joint_transforms_many(robot, Q)
    monkeypatch.undo()
    assert ik_kernel.warm()
    R, t = joint_transforms_many(robot, Q)
    assert np.abs(R - Rn).max() < 1e-12 and np.abs(t - tn).max() < 1e-9
    for i, q in enumerate(Q):
        Rp, tp = joint_transforms(robot, q)
        assert np.abs(R[i] - Rp).max() < 1e-9 and np.abs(t[i] - tp).max() < 1e-6
