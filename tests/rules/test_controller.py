"""controller: one test per run-time rule of the spec, and the spec's three figures."""
import itertools

import numpy as np
import pytest

from planner.rules.controller import Controller, Motion, arc_from_points, arc_inside
from wspc_fixtures import (CENTRES, PATHS, SPEC_XML, FakeArm, crossing_set, intersecting_set,
                           pose, spec_set)


@pytest.fixture
def ctrl():
    c = Controller()
    c.add_robot("ROBOT", spec_set(), active="all", pose=pose(*CENTRES[1]))
    return c


def moves(ctrl, p0, p1, robot="ROBOT"):
    ctrl.set_pose(robot, pose(*p0))
    return ctrl.check_motion(robot, Motion.moves(pose(*p1)))


# -- the spec's figures -------------------------------------------------------------------------
def test_figure_1_the_four_paths_are_legal(ctrl):
    for (src, dst), (ex, en) in PATHS.items():
        v = moves(ctrl, ex, en)
        assert v.legal and v.kind == "transfer", (src, dst, v.reason)
        assert (v.link.src, v.link.dst) == (src, dst)


def test_figure_1_no_other_move_between_workspaces(ctrl):
    points = {n: [CENTRES[n]] for n in CENTRES}
    for (src, dst), (ex, en) in PATHS.items():
        points[src].append(ex)
        points[dst].append(en)
    allowed = {(ex, en) for ex, en in PATHS.values()}
    for a, b in itertools.permutations(CENTRES, 2):
        for p0, p1 in itertools.product(points[a], points[b]):
            if (p0, p1) in allowed:
                continue
            v = moves(ctrl, p0, p1)
            assert not v.legal, (a, b, p0, p1, v.reason)
            assert "rule 13" in v.reason
    # The reverse of a path is no path.
    assert not moves(ctrl, (450, 150, 0), (450, 50, 0)).legal


def test_figure_2_a_transfer_may_cross_another_workspace():
    c = Controller()
    c.add_robot("R", crossing_set(), pose=pose(100, 50, 50))
    v = c.check_motion("R", Motion.moves(pose(400, 50, 50)))
    assert v.legal and v.kind == "transfer"
    # Not from the exit point: the same line is refused.
    c.set_pose("R", pose(90, 50, 50 - 20))
    assert not c.check_motion("R", Motion.moves(pose(400, 50, 30))).legal


def test_figure_3_free_movement_between_intersecting_workspaces():
    c = Controller()
    c.add_robot("R", intersecting_set(), pose=pose(20, 20, 50))
    w = c.robot("R").workspaces
    deep_b = w.to_world(2, (110, 30, 50))
    assert w.containing(deep_b) == (2,)
    v = c.check_motion("R", Motion.moves(np.r_[deep_b, 0, 0, 0]))
    assert v.legal and v.kind == "inside"
    # A move that cuts the corner outside the union is refused.
    c.set_pose("R", pose(5, 95, 50))
    corner = w.to_world(2, (115, 5, 50))
    assert not c.check_motion("R", Motion.moves(np.r_[corner, 0, 0, 0])).legal


# -- rules ---------------------------------------------------------------------------------------
def test_rule_3_only_active_considered(ctrl):
    ex, en = PATHS[(1, 2)]
    assert ctrl.deactivate("ROBOT", 2) == 0
    v = moves(ctrl, ex, en)
    assert not v.legal  # the path needs both of its workspaces active
    assert not moves(ctrl, CENTRES[2], (510, 210, 0)).legal  # inside an inactive workspace
    assert moves(ctrl, CENTRES[1], (520, 10, 0)).legal
    ctrl.set_pose("ROBOT", pose(*CENTRES[2]))
    assert ctrl.get_index("ROBOT") == 0
    assert ctrl.deactivate_all("ROBOT") == 0
    v = moves(ctrl, CENTRES[1], (2000, 0, 0))
    assert v.legal and v.kind == "unchecked"


def test_rule_4_no_edit_while_enabled():
    c = Controller()
    c.add_robot("ROBOT")
    assert c.enable("ROBOT") == 0
    assert c.parse_xml("ROBOT", "cell.xml", text=SPEC_XML) == 410
    assert c.get_num("ROBOT") == 0
    assert c.load_set("ROBOT", spec_set()) == 410
    c.disable("ROBOT")
    assert c.WSPC_PARSE_XML("ROBOT", "cell.xml", text=SPEC_XML) == 0
    assert c.WSPC_GET_NUM("ROBOT") == 3
    assert c.robot("ROBOT").active_numbers == ()  # parsing does not activate (rule 5)
    # A broken set returns its error code and leaves the loaded set alone; never raises.
    code = c.parse_xml("ROBOT", "bad.xml", text="<workspace_set><oops/></workspace_set>")
    assert code != 0 and 100 <= code < 300
    assert c.get_num("ROBOT") == 3
    assert c.parse_xml("ROBOT", "/nonexistent/file.xml") == 100
    assert c.parse_xml("NOBODY", "x.xml", text=SPEC_XML) == 403


def test_rule_5_activate_only_when_disabled(ctrl):
    ctrl.deactivate_all("ROBOT")
    ctrl.enable("ROBOT")
    assert ctrl.activate_all("ROBOT") == 1
    assert ctrl.WSPC_ACTIVATE("ROBOT", 1) == 1
    assert ctrl.robot("ROBOT").active_numbers == ()
    ctrl.disable("ROBOT")
    assert ctrl.WSPC_ACTIVATE("ROBOT", 1) == 0
    assert ctrl.WSPC_ACTIVATE_ALL("ROBOT") == 0
    assert ctrl.activate("ROBOT", 9) == 1  # no such workspace
    # Decision: deactivation is restricted too (conservative), unless asked otherwise.
    ctrl.enable("ROBOT")
    assert ctrl.deactivate("ROBOT", 1) == 1 and ctrl.deactivate_all("ROBOT") == 1
    loose = Controller(deactivate_while_enabled=True)
    loose.add_robot("R", spec_set(), enabled=True)
    assert loose.deactivate("R", 1) == 0 and loose.activate("R", 1) == 1


def test_rule_6_conveyor_tracking(ctrl):
    ctrl.set_conveyor_tracking("ROBOT", True)
    assert ctrl.get_index("ROBOT") == 0
    v = moves(ctrl, CENTRES[1], (2000, 0, 0))
    assert v.legal and v.kind == "unchecked" and "rule 6" in v.reason
    assert ctrl.check_motion("ROBOT", Motion.move(joints=np.zeros(6))).legal
    ctrl.set_conveyor_tracking("ROBOT", False)
    assert not moves(ctrl, CENTRES[1], (2000, 0, 0)).legal


def test_rule_7_move_refused_when_active(ctrl):
    for m in (Motion.move(target=pose(510, 0, 0)), Motion.move(joints=np.zeros(6))):
        v = ctrl.check_motion("ROBOT", m)
        assert not v.legal and "rule 7" in v.reason
    ctrl.deactivate_all("ROBOT")
    v = ctrl.execute("ROBOT", Motion.move(target=pose(5000, 0, 0)))
    assert v.legal
    assert np.allclose(ctrl.robot("ROBOT").pose[:3], (5000, 0, 0))


def test_rule_11_tolerance_half_sphere(ctrl):
    ex, en = np.array(PATHS[(1, 2)][0], float), np.array(PATHS[(1, 2)][1], float)
    # ws1's exit is on its face y = 50; inside is y < 50, outside y > 50.
    assert moves(ctrl, ex + (3, -3, 0), en).legal            # 4.2 mm, inside ws1
    assert not moves(ctrl, ex + (0, -6, 0), en).legal        # 6 mm > R = 5
    assert not moves(ctrl, ex + (1, 2, 0), en).legal         # within R but outside ws1
    assert moves(ctrl, ex, en + (2, 2, 2)).legal             # entry side inside ws2
    v = moves(ctrl, ex, en + (0, -2, 0))                     # within R but outside ws2
    assert not v.legal and "entry point" in v.reason


def test_rule_13_1_only_straight_moves_between_workspaces(ctrl):
    ex, en = PATHS[(1, 2)]
    ctrl.set_pose("ROBOT", pose(*ex))
    via = (np.array(ex) + np.array(en)) / 2 + (-20, 0, 0)
    v = ctrl.check_motion("ROBOT", Motion.circle(pose(*via), pose(*en)))
    assert not v.legal and "rule 13.1" in v.reason
    assert not ctrl.check_motion("ROBOT", Motion.move(target=pose(*en))).legal
    v = ctrl.check_motion("ROBOT", Motion.jog(1, 10))
    assert not v.legal and "JOG" in v.reason
    kd = ctrl.check_motion("ROBOT", Motion.moves(pose(*en), kd=True))
    assert kd.legal and kd.kind == "transfer" and "MOVESKD" in kd.reason


def test_rule_13_2_from_an_exit_to_its_linked_entry(ctrl):
    ex12 = PATHS[(1, 2)][0]
    en31 = PATHS[(3, 1)][1]
    assert not moves(ctrl, ex12, PATHS[(2, 3)][1]).legal  # exit to 2, entry of 3
    v = moves(ctrl, ex12, (450, 180, 0))                  # exit point, not to the entry
    assert not v.legal and "ends" in v.reason
    assert not moves(ctrl, en31, PATHS[(3, 1)][0]).legal  # entry -> exit: backwards


def test_rule_13_3_no_other_movement_outside(ctrl):
    v = moves(ctrl, CENTRES[1], (600, 0, 0))
    assert not v.legal and "leaves the active workspaces at (550" in v.reason
    v = moves(ctrl, (600, 0, 0), CENTRES[1])
    assert not v.legal and "outside every active workspace" in v.reason
    v = ctrl.execute("ROBOT", Motion.moves(pose(1000, 0, 0)))
    assert not v.legal and np.allclose(ctrl.robot("ROBOT").pose[:3], (600, 0, 0))  # did not move


def test_rule_14_single_axis_recovery():
    c = Controller()
    far = FakeArm((0, 0, 0), 300)  # the TCP circles the origin, far outside every workspace
    c.add_robot("R", spec_set(), kinematics=far, joints=np.zeros(6))
    v = c.execute("R", Motion.single_axis(1, 40))
    assert v.legal and v.kind == "recovery" and "rule 14" in v.reason
    assert np.allclose(c.robot("R").joints[0], 40)
    # Without a model, from a known outside position: also recovery.
    bare = Controller()
    bare.add_robot("R", spec_set(), pose=pose(0, 0, 0))
    assert bare.check_motion("R", Motion.single_axis(1, 10)).kind == "recovery"
    # From inside without a model: refused, saying why.
    bare.set_pose("R", pose(*CENTRES[1]))
    v = bare.check_motion("R", Motion.single_axis(1, 10))
    assert not v.legal and "needs a robot model" in v.reason
    # From inside with a model: the swept arc decides.
    small = Controller()
    small.add_robot("R", spec_set(), kinematics=FakeArm(CENTRES[1], 30), joints=np.zeros(6))
    v = small.execute("R", Motion.single_axis(1, 350))
    assert v.legal and v.kind == "inside", v.reason
    big = Controller()
    big.add_robot("R", spec_set(), kinematics=FakeArm(CENTRES[1], 60), joints=[-40, 0, 0, 0, 0, 0])
    assert big.robot("R").workspaces.containing(big.robot("R").pose) == (1,)
    assert big.check_motion("R", Motion.single_axis(2, 20)).legal  # stays inside
    v = big.check_motion("R", Motion.single_axis(1, 40))  # radius 60 > 50: leaves at x = 550
    assert not v.legal and "arc" in v.reason


def test_rule_15_robots_own_sets():
    c = Controller()
    c.add_robot("R1", spec_set(), pose=pose(*CENTRES[1]))
    c.add_robot("R2", intersecting_set(), pose=pose(*CENTRES[1]))
    assert c.get_num("R1") == 3 and c.get_num("R2") == 2
    assert c.check_motion("R1", Motion.moves(pose(520, 20, 0))).legal
    assert not c.check_motion("R2", Motion.moves(pose(520, 20, 0))).legal
    c.enable("R1")
    assert c.deactivate_all("R2") == 0 and c.deactivate_all("R1") == 1
    assert c.robot("R1").active_numbers == (1, 2, 3) and c.robot("R2").active_numbers == ()
    assert c.get_num(c.robot("R2").element_id) == 2  # by element id too
    assert c.get_num("nobody") == -1


def test_rule_16_get_index():
    c = Controller()
    c.add_robot("R", intersecting_set(), pose=pose(80, 90, 50))
    w = c.robot("R").workspaces
    assert w.containing((80, 90, 50)) == (1, 2)
    assert c.WSPC_GET_INDEX("R") == 0b11
    c.deactivate("R", 1)
    assert c.get_index("R") == 0b10
    c.set_pose("R", pose(10, 10, 10))
    assert c.get_index("R") == 0
    c.activate_all("R")
    assert c.get_index("R") == 0b01
    assert c.get_index("nobody") == -1
    c2 = Controller()
    c2.add_robot("R", spec_set())
    assert c2.get_index("R") == 0  # TCP unknown


def test_find_entry_and_exit(ctrl):
    ctrl.set_pose("ROBOT", pose(500, 0, 0, 10, 20, 30))
    ok, loc = ctrl.WSPC_FIND_EXIT("ROBOT", 1, 2)
    assert ok == 0 and np.allclose(loc, (450, 50, 0, 10, 20, 30))
    ok, loc = ctrl.find_entry("ROBOT", 2, 1)
    assert ok == 0 and np.allclose(loc[:3], (450, 150, 0))
    assert ctrl.find_entry("ROBOT", 1, 2)[0] == 1  # ws1 has no entry from 2
    assert ctrl.find_exit("ROBOT", 7, 1)[0] == 1
    # The pair found is a legal transfer.
    ctrl.set_pose("ROBOT", ctrl.find_exit("ROBOT", 3, 2)[1])
    assert ctrl.execute("ROBOT", Motion.moves(ctrl.find_entry("ROBOT", 2, 3)[1])).kind == "transfer"


def test_circle_inside_a_workspace(ctrl):
    ctrl.set_pose("ROBOT", pose(530, 0, 0))
    v = ctrl.execute("ROBOT", Motion.circle(pose(500, 30, 0), pose(470, 0, 0)))
    assert v.legal, v.reason
    assert np.allclose(ctrl.robot("ROBOT").pose[:3], (470, 0, 0))
    # The same half circle the other way round bulges out of ws1 at y = -50.
    ctrl.set_pose("ROBOT", pose(470, -30, 0))
    v = ctrl.check_motion("ROBOT", Motion.circle(pose(500, -60, 0), pose(530, -30, 0)))
    assert not v.legal and "leaves" in v.reason
    # Centre + angle, in the XY plane.
    ctrl.set_pose("ROBOT", pose(520, 0, 0))
    assert ctrl.check_motion("ROBOT", Motion.circle_center((500, 0, 0), 270, 0)).legal
    assert ctrl.check_motion("ROBOT", Motion.circle_center((500, 0, 0), 90, 1)).legal  # XZ plane
    # Collinear points make no circle.
    assert not ctrl.check_motion("ROBOT", Motion.circle(pose(510, 0, 0), pose(530, 0, 0))).legal


def test_arc_check_is_conservative_near_a_face():
    w = spec_set()
    # A circle of radius 50 about ws1's centre touches all four side faces: cannot be proven.
    arc = arc_from_points((550, 0, 0), (500, 50, 0), (450, 0, 0))
    ok, why = arc_inside(w, arc, [1])
    assert not ok and "cannot prove" in why
    ok, _ = arc_inside(w, arc_from_points((549, 0, 0), (500, 49, 0), (451, 0, 0)), [1])
    assert ok
    # Dense samples of the legal arc are all inside (the oracle's view).
    P = arc_from_points((549, 0, 0), (500, 49, 0), (451, 0, 0)).points(2000)
    assert w.contains(P)[:, 0].all()
