"""The honest self clearance (issue 14 item 3): the per-move ``self_clearance_mm`` is never above
the true smallest distance of the robot's meshes to each other over the whole move and at most
1 mm below it, with the pair and where. Checked against the independent trimesh oracle
(mesh_oracle.py: the URDF's meshes placed by Pinocchio, distances by trimesh's collision manager)
densely sampled: a sampled minimum is never below the true one, so "reported >= sampled - 1 mm"
with "reported <= sampled" pins the figure within 1 mm of the truth (the sampling error at a
smooth minimum is far below the 0.25 mm the report gap leaves)."""
from pathlib import Path

import numpy as np
import pytest
import trimesh
from mesh_oracle import MeshOracle  # tests/robot

from planner.model.cell import Cell, RobotSpec
from planner.model.workspace import WorkspaceSet
from planner.robot import collision as col
from planner.robot import kinematics as kin
from planner.robot.collision import CollisionOptions, check_leg, make_scene
from planner.robot.context import make_context
from planner.robot.verified_route import plan_verified_route
from planner.rules.validation import load_cell

CONFIGS = Path(__file__).resolve().parents[2] / "configs"

#: the promise of the README: the self figure is within this of the true minimum
WITHIN_MM = 1.0


@pytest.fixture(scope="module")
def ur5():
    return kin.load_robot(RobotSpec())


@pytest.fixture(scope="module")
def oracle():
    return MeshOracle()


@pytest.fixture(scope="module")
def scene(ur5):
    return make_scene(Cell(WorkspaceSet(()), robot=RobotSpec()), ur5)


def _pairs(scene):
    return [scene.pair_names(k) for k in np.flatnonzero(scene.is_self)]


def _sampled_minimum(oracle, pairs, qa, qb, n):
    """(distance, pair, s): the oracle's smallest self distance over n samples of the move."""
    best, which, where = np.inf, None, None
    for s, q in zip(np.linspace(0, 1, n), np.linspace(qa, qb, n)):
        d, pair = oracle.min_self_distance(q, pairs, upto=best)
        if pair is not None:
            best, which, where = d, pair, s
    return best, which, where


def _assert_honest(lc, oracle, pairs, qa, qb, n=41):
    true, pair, _ = _sampled_minimum(oracle, pairs, qa, qb, n)
    assert lc.self_clearance_mm <= true + 1e-3, (lc.self_clearance_mm, true, pair)
    assert lc.self_clearance_mm >= true - WITHIN_MM, (lc.self_clearance_mm, true, pair)
    # the pair and the place: the named pair is that far (within the promise) where it is said to be
    q = qa + lc.self_where * (qb - qa)
    there = oracle.self_distances(q, [tuple(lc.self_which)])[tuple(lc.self_which)]
    assert lc.self_clearance_mm - 1e-3 <= there <= lc.self_clearance_mm + WITHIN_MM, (there, lc.self_which)
    return true, pair


def test_pair_motion_bound_holds_for_the_true_mesh_distances(ur5, oracle, scene):
    """``_Path.delta`` of a self pair bounds how much the true distance of the two links' meshes
    (the oracle's, dense samples) changes over the piece, on random pieces of up to 25 deg per
    joint; joints that carry both links add nothing: A1 alone leaves every pair off the base
    unchanged."""
    pairs = _pairs(scene)
    rng = np.random.default_rng(5)
    worst = 0.0
    for _ in range(4):
        qa = rng.uniform(-170, 170, 6)
        qb = qa + rng.uniform(-25, 25, 6)
        path = col._Path(scene, ur5, np.radians(np.stack([qa, qb])), np.array([0.0, 1.0]))
        delta = dict(zip(pairs, path.delta(np.array([0]), np.array([1]))[0][scene.is_self]))
        d = [oracle.self_distances(q, pairs) for q in np.linspace(qa, qb, 11)]
        for pair in pairs:
            change = max(max(abs(x[pair] - d[0][pair]), abs(x[pair] - d[-1][pair])) for x in d)
            assert change <= delta[pair] + 1e-3, (pair, change, delta[pair])
            worst = max(worst, change / max(delta[pair], 1e-9))
    assert worst > 0.4  # not vacuous: within 2.5x of the real change somewhere
    q = np.array([0.0, -90, 90, -90, -90, 0])
    path = col._Path(scene, ur5, np.radians(np.stack([q, q + [40, 0, 0, 0, 0, 0]])), np.array([0.0, 1.0]))
    delta = path.delta(np.array([0]), np.array([1]))[0]
    for k in np.flatnonzero(scene.is_self):
        off_base = scene.parts[scene.pb[k]].joint > 0
        assert (delta[k] == 0.0) == off_base, scene.pair_names(k)


def test_self_clearance_is_a_bound_within_1mm_of_the_true_mesh_distance(ur5, oracle, scene):
    """Random UR5 moves (seeded; every other one with the elbow folded, |A3| 120-162 deg): the
    figure is at most the oracle's densely sampled minimum and at least it minus 1 mm, and the
    named pair is that close at the place named."""
    pairs = _pairs(scene)
    rng = np.random.default_rng(14)
    done, named = 0, set()
    for i in range(40):
        qa = rng.uniform(-170, 170, 6)
        if i % 2:
            qa[2] = rng.choice([-1.0, 1.0]) * rng.uniform(120, 162)
        qb = qa + rng.uniform(-6, 6, 6)
        lc = check_leg(scene, ur5, np.linspace(qa, qb, 4))
        if not lc.ok:  # the random pose folds the arm into itself
            continue
        _assert_honest(lc, oracle, pairs, qa, qb)
        named.add(tuple(lc.self_which))
        done += 1
        if done >= 8:
            break
    assert done >= 6 and len(named) >= 2


@pytest.mark.parametrize("qa, qb, pair, where", [
    # A3 = 162.5 deg folds wrist 3 back onto the upper arm; A5 sweeping through -90 deg brings it
    # closest half way (about 10 mm)
    ((0.0, -90, 162.5, -90, -130, 0), (0.0, -90, 162.5, -90, -50, 0), ("upper_arm_link", "wrist_3_link"), 0.5),
    # A3 = 157.5 deg with the upper arm tilted forward: the forearm passes the base (about 6 mm)
    ((0.0, -40, 157.5, -90, 90, 0), (0.0, 20, 157.5, -90, 90, 0), ("base_link", "forearm_link"), 0.42),
])
def test_near_self_collision_names_the_pair_within_1mm(ur5, oracle, scene, qa, qb, pair, where):
    """Moves that come within a few mm of self-collision: the figure is the near pair's, within
    1 mm of the oracle's minimum, where the oracle finds it."""
    qa, qb = np.array(qa), np.array(qb)
    lc = check_leg(scene, ur5, np.linspace(qa, qb, 21))
    assert lc.ok
    true, oracle_pair = _assert_honest(lc, oracle, _pairs(scene), qa, qb, n=81)
    assert 3.0 < true < 25.0  # a near miss, not a contact and not a free pose
    assert tuple(lc.self_which) == oracle_pair == pair
    assert abs(lc.self_where - where) < 0.1


def test_carried_bounds_never_exceed_the_exact_distance(ur5, scene):
    """``_Path.propagate`` carries a point's bound to its neighbours (less the motion bounds of
    the pieces between): after exact distances at a few points, every carried bound stays at or
    below the exact distance at its point, and it does settle some points (not vacuous)."""
    rng = np.random.default_rng(8)
    raised = 0
    for _ in range(3):
        qa = rng.uniform(-150, 150, 6)
        Q = np.radians(np.linspace(qa, qa + rng.uniform(-20, 20, 6), 30))
        path = col._Path(scene, ur5, Q, np.linspace(0, 1, len(Q)))
        some = np.zeros(path.D.shape, bool)
        some[::7] = True
        path.evaluate(some, np.full(len(scene.pa), np.inf))
        before = path.D.copy()
        path.propagate()
        truth = col._Path(scene, ur5, Q, np.linspace(0, 1, len(Q)))
        truth.evaluate(np.ones(truth.D.shape, bool), np.full(len(scene.pa), np.inf))
        assert (path.D <= truth.D + 1e-6).all(), np.max(path.D - truth.D)
        raised += int((path.D > before + 1.0).sum())
    assert raised > 0


def test_example_route_self_figure_is_the_spindle_against_wrist_2_within_1mm():
    """configs/ur5_cell.toml, the route from workspace 1 to 2: on every move the self figure
    (tool against arm included) is within 1 mm below the oracle's minimum over the move's joint
    samples, with the spindle built by trimesh (a 256-sided cylinder: at most 0.002 mm inside the
    true one) and placed at Pinocchio's tool0 frame."""
    cell = load_cell(CONFIGS / "ur5_cell.toml")
    ctx = make_context(cell)
    (spindle,) = cell.tool
    assert spindle.kind == "cylinder" and spindle.pose.as_tuple()[3:] == (0, 0, 0)
    r, length = spindle.size
    T = np.eye(4)  # tool0 -> the cylinder's centre: the TCP offset plus the shape's pose in it
    T[:3, 3] = np.array(cell.robot.tcp.as_tuple()[:3]) + np.array(spindle.pose.as_tuple()[:3])
    assert cell.robot.tcp.as_tuple()[3:] == (0, 0, 0) and cell.robot.tool_frame == "tool0"
    cyl = trimesh.creation.cylinder(radius=r, height=length, sections=256)
    oracle = MeshOracle(tools=[("tool:spindle", "tool0", T, cyl)])
    pairs = _pairs(ctx.scene)
    assert ("wrist_2_link", "tool:spindle") in pairs
    down = (0.0, 180.0, 0.0)
    vr = plan_verified_route(cell, np.r_[cell.workspaces.centre(1), down], np.r_[cell.workspaces.centre(2), down], ctx=ctx)
    for leg in vr.legs:
        Q = leg.q_path
        true, best = np.inf, None
        for q in list(Q[::4]) + [Q[-1]]:
            d, pair = oracle.min_self_distance(q, pairs, upto=true)
            if pair is not None:
                true, best = d, pair
        assert leg.self_clearance_mm <= true + 1e-2, (leg.self_clearance_mm, true, best)
        assert leg.self_clearance_mm >= true - WITHIN_MM, (leg.self_clearance_mm, true, best)
        assert tuple(leg.self_which) == best == ("wrist_2_link", "tool:spindle")


def test_pair_motion_bound_on_the_panda():
    """The Panda (7 joints, the fingers locked on the hand): ``_Path.delta`` of every self pair
    bounds the change of FCL's exact distance over random pieces within the joint limits
    (dense samples)."""
    ctx = make_context(load_cell(CONFIGS / "panda_cell.toml"))
    scene, robot = ctx.scene, ctx.robot
    assert (scene.other[scene.is_self] >= 0).all()  # a serial chain: one part is up the chain
    rng = np.random.default_rng(9)
    worst = 0.0
    lo, hi = np.degrees(robot.model.lowerPositionLimit), np.degrees(robot.model.upperPositionLimit)
    for _ in range(3):
        qa = rng.uniform(lo, hi)
        qb = np.clip(qa + rng.uniform(-20, 20, robot.nq), lo, hi)
        Q = np.radians(np.linspace(qa, qb, 9))
        piece = col._Path(scene, robot, Q[[0, -1]], np.array([0.0, 1.0]))
        delta = piece.delta(np.array([0]), np.array([1]))[0]
        dense = col._Path(scene, robot, Q, np.linspace(0, 1, len(Q)))
        dense.evaluate(np.tile(scene.is_self, (len(Q), 1)), np.full(len(scene.pa), np.inf))
        D = dense.D[:, scene.is_self]
        change = np.maximum(np.abs(D - D[0]), np.abs(D - D[-1])).max(axis=0)
        assert (change <= delta[scene.is_self] + 1e-3).all()
        worst = max(worst, float((change / np.maximum(delta[scene.is_self], 1e-9)).max()))
    assert worst > 0.2


def test_a_self_report_cap_stops_the_tightening_with_a_bound_of_at_least_cap_minus_gap(ur5, scene):
    """``self_report_cap_mm``: above the cap the figure is only a proven bound of at least the
    cap minus the report gap (and still never above the uncapped, honest figure's truth)."""
    qa, qb = np.array([0.0, -40, 157.5, -90, 90, 0]), np.array([0.0, 20, 157.5, -90, 90, 0])
    path = np.linspace(qa, qb, 21)
    honest = check_leg(scene, ur5, path)
    opts = CollisionOptions(self_report_cap_mm=4.0)
    capped = check_leg(scene, ur5, path, options=opts)
    assert honest.ok and capped.ok and honest.self_clearance_mm > 5.0
    assert opts.self_report_cap_mm - opts.report_gap_mm <= capped.self_clearance_mm
    assert capped.self_clearance_mm <= honest.self_clearance_mm + opts.report_gap_mm
    # and it stopped early: a looser figure from fewer configurations
    assert capped.self_clearance_mm < honest.self_clearance_mm - 1.0 and capped.checks < honest.checks
