"""checker: programs replayed through the controller; the first refusal, calls, speed."""
from pathlib import Path

import numpy as np
import pytest

from planner.model.cell import Cell
from planner.rules.checker import CheckOptions, check_program
from planner.model.errors import WspcError
from wspc_fixtures import PATHS, SPEC_XML, FakeArm, spec_set


def loc(p, o=(0, 0, 0)):
    return "#{" + ", ".join(f"{v:g}" for v in (*p, *o)) + "}"


def prog(*lines, robot="ROBOT"):
    return "\n".join(["Program", f"  Attach {robot}", *("  " + l for l in lines),
                      f"  Detach {robot}", "End Program", ""])


@pytest.fixture
def cell():
    return Cell(spec_set())


def tour():
    """1 -> 2 -> 3 -> 1 by the spec's paths, with moves inside each workspace."""
    return prog(f"Moves ROBOT {loc((500, 0, 0))}", f"Moves ROBOT {loc(PATHS[(1, 2)][0])}",
                f"MovesKD ROBOT {loc(PATHS[(1, 2)][1])} VelocityCruise = 200",
                f"Moves ROBOT {loc((500, 200, 0))}", f"Moves ROBOT {loc(PATHS[(2, 3)][0])}",
                f"Moves ROBOT {loc(PATHS[(2, 3)][1])}", f"Moves ROBOT {loc(PATHS[(3, 1)][0])}",
                f"Moves ROBOT {loc(PATHS[(3, 1)][1])}", "Moves ROBOT #{10, 10, 0, 0, 0, 0} Abs=0")


def test_a_legal_tour(cell):
    r = check_program(cell, tour())
    assert r.legal and r.first_refused is None
    assert r.motions_checked == r.motions_total == 9
    assert "assumed" in r.assumptions[0]
    assert np.allclose(r.final_pose[:3], (460, -40, 0))


def test_first_refused_line_and_reason(cell):
    text = prog("Moves ROBOT #{500, 0, 0, 0, 0, 0}", "Moves ROBOT #{520, 0, 0, 0, 0, 0}",
                "Moves ROBOT #{700, 0, 0, 0, 0, 0}", "Moves ROBOT #{500, 0, 0, 0, 0, 0}")
    r = check_program(cell, text)
    assert not r.legal
    line, command, reason = r.first_refused
    assert line == 5 and command == "Moves ROBOT #{700, 0, 0, 0, 0, 0}"
    assert "leaves the active workspaces at (550" in reason
    assert r.motions_checked == 3
    assert r.summary().startswith("line 5: Moves ROBOT #{700")


def test_start_pose_and_unknown_start(cell):
    r = check_program(cell, prog("Moves ROBOT #{10, 0, 0, 0, 0, 0} Abs=0"), start_pose=[500, 0, 0, 0, 0, 0])
    assert r.legal and np.allclose(r.final_pose[:3], (510, 0, 0))
    r = check_program(cell, prog("Moves ROBOT #{10, 0, 0, 0, 0, 0} Abs=0"))
    # Issue 15: a start that cannot be known is undecided, not refused.
    assert not r.legal and r.verdict == "undecided" and "unknown" in r.undecided[0].reason
    r = check_program(cell, prog("Moves ROBOT #{520, 0, 0, 0, 0, 0}"), start_pose="#{2000,0,0,0,0,0}")
    assert not r.legal and "outside every active workspace" in r.first_refused.reason


def test_wspc_calls_replayed(cell):
    text = prog("x = WSPC_DEACTIVATE_ALL(ROBOT.ElementID)", "Move ROBOT #{2000, 0, 0, 0, 0, 0}",
                "Moves ROBOT #{500, 0, 0, 0, 0, 0}",
                "Dim r as long = WSPC_ACTIVATE_ALL(ROBOT.ElementID)",
                "?WSPC_GET_INDEX(ROBOT.ElementID)", "WSPC_FIND_EXIT(ROBOT.ElementID, 1, 2, ex)",
                "WSPC_FIND_ENTRY(ROBOT.ElementID, 2, 1, en)", "Moves ROBOT ex", "Moves ROBOT en",
                "n = WSPC_GET_NUM(ROBOT.ElementID)", "Move ROBOT #{500, 200, 0, 0, 0, 0}")
    r = check_program(cell, text, start_pose=[500, 0, 0, 0, 0, 0])
    assert [(c.function, c.value) for c in r.calls] == [
        ("WSPC_DEACTIVATE_ALL", 0), ("WSPC_ACTIVATE_ALL", 0), ("WSPC_GET_INDEX", 1),
        ("WSPC_FIND_EXIT", 0), ("WSPC_FIND_ENTRY", 0), ("WSPC_GET_NUM", 3)]
    assert not r.legal and r.first_refused.line == 13 and "rule 7" in r.first_refused.reason


def test_rule_5_in_a_program(cell):
    text = prog("WSPC_DEACTIVATE_ALL(ROBOT.ElementID)", "ROBOT.En = 1",
                "x = WSPC_ACTIVATE_ALL(ROBOT.ElementID)", "Move ROBOT #{2000, 0, 0, 0, 0, 0}")
    r = check_program(cell, text, start_pose=[500, 0, 0, 0, 0, 0])
    assert r.legal  # the activation failed (robot enabled), so nothing is checked
    assert r.calls[-1].value == 1 and "rules 4 and 5" in r.warnings[0]


def test_parse_xml_from_a_program(tmp_path, cell):
    (tmp_path / "cell.xml").write_text(SPEC_XML)
    (tmp_path / "p.prg").write_text(prog('r = WSPC_PARSE_XML(ROBOT.ElementID, "cell.xml")',
                                         "Move ROBOT #{2000, 0, 0, 0, 0, 0}",
                                         "WSPC_ACTIVATE_ALL(ROBOT.ElementID)",
                                         "Move ROBOT #{0, 0, 0, 0, 0, 0}"))
    r = check_program(cell, tmp_path / "p.prg")
    assert r.calls[0].value == 0  # parsed: nothing active until activated
    assert not r.legal and r.first_refused.line == 6


def test_robot_names(cell):
    r = check_program(cell, prog("Moves SCARA #{500, 0, 0, 0, 0, 0}", robot="SCARA"))
    assert r.legal and r.program_robot == "SCARA"
    with pytest.raises(WspcError) as e:
        check_program(cell, prog("Moves PUMA #{500, 0, 0, 0, 0, 0}", robot="SCARA"))
    assert e.value.code == 403 and e.value.line == 3
    with pytest.raises(WspcError) as e:  # moved but not attached
        check_program(cell, "Program\nMoves ROBOT #{500, 0, 0, 0, 0, 0}\nEnd Program\n")
    assert e.value.code == 409
    # A terminal script (no Program block) needs no Attach.
    assert check_program(cell, "Moves ROBOT #{500, 0, 0, 0, 0, 0}\n").legal


def test_single_axis_in_a_program(cell):
    text = prog("Move A1 10", "Move A2 -5", "Moves ROBOT #{5, 0, 0, 0, 0, 0} Abs=0")
    far = check_program(cell, text, start_joints=np.zeros(6), kinematics=FakeArm((0, 0, 0), 300))
    assert not far.legal and far.first_refused.line == 5  # recovery moves fine, Moves from outside
    inside = check_program(cell, prog("Move A1 90", "Move A1 -30 Abs=0"),
                           start_joints=np.zeros(6), kinematics=FakeArm((500, 0, 0), 30))
    assert inside.legal
    bare = check_program(cell, prog("Move A1 10"), start_pose=[500, 0, 0, 0, 0, 0])
    # Issue 15: without a robot model this cannot be checked: undecided, not refused.
    assert not bare.legal and bare.verdict == "undecided" and "robot model" in bare.undecided[0].reason
    with pytest.raises(WspcError) as e:
        check_program(cell, prog("Move A1 10"), start_joints=[0, 0, 0, 0, 0, 0])
    assert e.value.code == 412


def test_circle_in_a_program(cell):
    ok = prog("Moves ROBOT #{530, 0, 0, 0, 0, 0}",
              "Circle ROBOT CirclePoint = #{500, 30, 0, 0, 0, 0} TargetPoint = #{470, 0, 0, 0, 0, 0}",
              "Circle ROBOT Angle = 180 CircleCenter = #{500, 0, 0, 0, 0, 0}")
    assert check_program(cell, ok).legal
    bad = prog("Moves ROBOT #{530, 0, 0, 0, 0, 0}", "Circle ROBOT Angle = 90 CircleCenter = {400, 0}")
    r = check_program(cell, bad)
    assert not r.legal and r.first_refused.line == 4 and "CIRCLE" in r.first_refused.reason


def test_ten_thousand_moves(cell):
    # Speed is measured by the benchmark (check_program_us_per_line), not asserted here.
    rng = np.random.default_rng(1)
    P = rng.uniform((455, -45, -45), (545, 45, 45), (10_000, 3))
    text = prog(*(f"Moves ROBOT #{{{x:.3f}, {y:.3f}, {z:.3f}, 0, 0, 180}}" for x, y, z in P))
    r = check_program(cell, text)
    assert r.legal and r.motions_checked == 10_000
    # One illegal move near the end is found, with the right line.
    lines = text.splitlines()
    lines[9000] = "  Moves ROBOT #{900, 0, 0, 0, 0, 0}"
    r = check_program(cell, "\n".join(lines))
    assert not r.legal and r.first_refused.line == 9001


def test_real_ur5_cell_joints():
    from pathlib import Path

    from planner.rules.validation import load_cell
    root = Path(__file__).resolve().parents[2]
    cell = load_cell(root / "configs" / "ur5_cell.toml")
    from planner import check_program as check_with_robot

    r = check_with_robot(cell, prog("Move A1 5"), start_joints=cell.robot.start_joints)
    assert r.first_refused is None or "rule 14" not in r.first_refused.reason
    assert r.assumptions and "start joints" in r.assumptions[0]


# -- issue 15: three verdicts, control flow, real programs ------------------------------------------
PROGRAMS = Path(__file__).resolve().parent / "programs"
INSIDE = [500, 0, 0, 0, 180, 0]


def test_three_verdicts_are_distinct(cell):
    legal = check_program(cell, prog("Moves ROBOT #{510, 0, 0, 0, 0, 0}"), start_pose=INSIDE)
    refused = check_program(cell, prog("Moves ROBOT #{900, 0, 0, 0, 0, 0}"), start_pose=INSIDE)
    undecided = check_program(cell, prog("Moves ROBOT p"), start_pose=INSIDE)
    assert (legal.verdict, refused.verdict, undecided.verdict) == ("legal", "refused", "undecided")
    assert legal.legal and not refused.legal and not undecided.legal
    assert refused.first_refused.line == 3 and refused.first_refused.column == 3
    assert undecided.first_refused is None and undecided.undecided[0].line == 3
    assert "not declared" in undecided.undecided[0].reason
    j = undecided.to_json()
    assert j["verdict"] == "undecided" and j["undecided"][0]["line"] == 3 and j["first_refused"] is None
    assert refused.to_json()["first_refused"]["column"] == 3


def test_modal_axis_abs_is_kept_per_element(cell):
    # Regression (issue 15): a modal A1.Abs = 0 was ignored. From q1 = 90 (TCP (500, 5, 0),
    # inside workspace 1) a relative -90 turns A1 to 0 inside the box; an absolute -90 sweeps
    # through y = -85, outside it.
    arm = FakeArm((500, -40, 0), 45)
    q0 = [90, 0, 0, 0, 0, 0]
    rel = check_program(cell, prog("A1.Abs = 0", "Move A1 -90"), start_joints=q0, kinematics=arm)
    assert rel.verdict == "legal", rel.summary()
    absolute = check_program(cell, prog("Move A1 -90"), start_joints=q0, kinematics=arm)
    assert absolute.verdict == "refused" and absolute.first_refused.line == 3
    nodal = check_program(cell, prog("A1.Abs = 0", "Move A1 -90 Abs = 1"), start_joints=q0, kinematics=arm)
    assert nodal.verdict == "refused"  # a nodal Abs overrides the modal one for that motion
    other = check_program(cell, prog("A2.Abs = 0", "Move A1 -90"), start_joints=q0, kinematics=arm)
    assert other.verdict == "refused"  # A2's mode is not A1's
    robot = check_program(cell, prog("ROBOT.Abs = 0", "Moves ROBOT #{10, 0, 0, 0, 0, 0}"), start_pose=INSIDE)
    assert robot.verdict == "legal" and np.allclose(robot.final_pose[:3], (510, 0, 0))


def test_loops_subs_and_values_are_computed(cell):
    text = ("Dim Shared dx as Double = 10\nProgram\n  Dim i as Long\n  Attach ROBOT\n"
            "  For i = 1 To 10\n    Call StepX(i)\n  Next i\n  Detach ROBOT\nEnd Program\n"
            "Sub StepX(ByVal k as Long)\n  Moves ROBOT #{460 + k * dx, 0, 0, 0, 0, 0}\nEnd Sub\n")
    r = check_program(cell, text, start_pose=[460, 0, 0, 0, 0, 0])
    # 460 + 10k leaves workspace 1 (x <= 550) at k = 10: x = 560, on the tenth call.
    assert r.verdict == "refused" and r.first_refused.line == 11 and r.motions_checked == 10
    assert "(550" in r.first_refused.reason and r.first_refused.conditions == ()
    ok = check_program(cell, text.replace("To 10", "To 9"), start_pose=[460, 0, 0, 0, 0, 0])
    assert ok.verdict == "legal" and np.allclose(ok.final_pose[:3], (550, 0, 0))


def test_unknown_condition_explores_both_branches_and_names_the_path(cell):
    text = prog("If System.DIn[2] = 1 Then", "  Moves ROBOT #{520, 0, 0, 0, 0, 0}", "Else",
                "  Moves ROBOT #{900, 0, 0, 0, 0, 0}", "End If")
    r = check_program(cell, text, start_pose=INSIDE)
    assert r.verdict == "refused" and r.first_refused.line == 6
    (line, cond, taken), = r.first_refused.conditions
    assert line == 3 and "System.DIn" in cond and taken is False
    assert "line 3" in r.summary() and "-> false" in r.summary()
    both = check_program(cell, text.replace("900", "530"), start_pose=INSIDE)
    assert both.verdict == "legal" and both.paths == 2


def test_motion_wait_loop_ends_by_merging_states(cell):
    text = prog("Moves ROBOT #{520, 0, 0, 0, 0, 0}", "While ROBOT.IsMoving", "  Sleep 1", "End While",
                "Do", "  Sleep 1", "Loop Until ROBOT.IsMoving = 0", "Moves ROBOT #{530, 0, 0, 0, 0, 0}")
    r = check_program(cell, text, start_pose=INSIDE)
    assert r.verdict == "legal" and r.paths <= 4 and r.motions_checked == 2


def test_statement_budget_makes_it_undecided(cell):
    text = prog("Dim i as Long", "While 1", "  i = i + 1", "End While")
    r = check_program(cell, text, start_pose=INSIDE, options=CheckOptions(max_statements=5_000))
    assert r.verdict == "undecided" and "statement budget" in r.undecided[0].reason
    assert r.undecided[0].line in (5, 6)
    # A loop whose state repeats is not an undecided loop: it is seen to go round.
    same = check_program(cell, prog("While 1", "  Moves ROBOT #{510, 0, 0, 0, 0, 0}",
                                    "  Moves ROBOT #{520, 0, 0, 0, 0, 0}", "End While"), start_pose=INSIDE)
    assert same.verdict == "legal"


def test_event_and_error_handlers_with_motions_are_undecided(cell):
    text = ("OnEvent E1 = System.DIn[1] = 1\n  Moves ROBOT #{900, 0, 0, 0, 0, 0}\nEnd OnEvent\n"
            + prog("EventOn E1", "Moves ROBOT #{510, 0, 0, 0, 0, 0}"))
    r = check_program(cell, text, start_pose=INSIDE)
    assert r.verdict == "undecided" and r.undecided[0].line == 2 and "OnEvent" in r.undecided[0].reason


def test_with_block_default_element_and_points_of_three_and_four(cell):
    text = prog("With ROBOT", "  Moves #{510, 0, 0}", "  Moves #{520, 10, 0, 90}", "End With",
                "Circle Angle = 90 CircleCenter = #{500, 0, 0}")
    r = check_program(cell, text, start_pose=INSIDE)
    assert r.verdict == "legal", r.summary()
    assert r.final_pose[3] == 90  # XYZR: the fourth value is the rotation


def test_compound_location_of_the_spec(cell):
    # The spec's L = O:#{0, WSCPL, 0, 0, 0, 0}: workspace 1's origin and length.
    text = prog("Dim O as Location of XYZYPR = #{450, -50, -50, 90, 0, 0}", "Dim WSCPL as Double = 40",
                "Moves ROBOT O:#{0, WSCPL, 50, 0, 0, 0}")
    r = check_program(cell, text, start_pose=INSIDE)
    # yaw 90 turns the local y axis onto -x: 450 - 40 = 410, outside workspace 1.
    assert r.verdict == "refused" and "(410" in r.first_refused.reason or np.allclose(r.final_pose[:3], (410, -50, 0))


def test_regression_circle_center_of_one_value_is_bad_input(cell):
    with pytest.raises(WspcError) as e:
        check_program(cell, prog("Circle ROBOT Angle = 90 CircleCenter = {5}"), start_pose=INSIDE)
    assert e.value.code == 405 and e.value.line == 3


def test_regression_huge_axis_move_is_bounded(cell):
    import time

    t = time.process_time()
    r = check_program(cell, prog("Move A1 1e12"), start_joints=np.zeros(6), kinematics=FakeArm((500, 0, 0), 30))
    assert r.verdict == "legal" and time.process_time() - t < 10.0  # no 175 GiB sampling


def test_regression_axis_the_robot_does_not_have(cell):
    with pytest.raises(WspcError) as e:
        check_program(cell, prog("Move A9 10"), start_pose=INSIDE)
    assert e.value.code == 403 and e.value.line == 3 and "A9" in e.value.message


def test_regression_joint_vector_error_has_file_and_line(cell, tmp_path):
    f = tmp_path / "j.prg"
    f.write_text(prog("Move ROBOT {1, 2, 3}"))
    with pytest.raises(WspcError) as e:
        check_program(cell, f, start_joints=np.zeros(6), kinematics=FakeArm((500, 0, 0), 30))
    assert e.value.code == 408 and e.value.line == 3 and e.value.file == str(f)


def test_regression_wspc_fidelity_to_the_spec_table(cell):
    text = prog("a = WSPC_DEACTIVATE(ROBOT.ElementID, 17)", "b = WSPC_ACTIVATE(ROBOT.ElementID, 0)",
                "c = WSPC_ACTIVATE_ALL(99)", "d = WSPC_GET_NUM(ROBOT.ElementID)",
                "Dim p As Generic Location", "e = WSPC_FIND_ENTRY(ROBOT.ElementID, 2, 1, p)",
                "f = WSPC_FIND_EXIT(ROBOT.ElementID, 1, 2.5, p)", "Moves ROBOT p")
    r = check_program(cell, text, start_pose=INSIDE)
    assert [(c.function, c.value) for c in r.calls] == [
        ("WSPC_DEACTIVATE", 1), ("WSPC_ACTIVATE", 1), ("WSPC_ACTIVATE_ALL", 1), ("WSPC_GET_NUM", 3),
        ("WSPC_FIND_ENTRY", 0), ("WSPC_FIND_EXIT", 1)]
    assert r.verdict == "refused"  # from inside ws 1 straight to ws 2's entry (450, 150): outside


def test_regression_parse_xml_is_cached_per_content(cell, tmp_path, monkeypatch):
    from planner.rules import validation

    calls = []
    real = validation.parse_xml
    monkeypatch.setattr(validation, "parse_xml", lambda *a, **k: calls.append(1) or real(*a, **k))
    (tmp_path / "cell.xml").write_text(SPEC_XML.replace('radius="5"', 'radius="4"', 1))
    (tmp_path / "p.prg").write_text(prog("Dim i as Long", "For i = 1 To 200",
                                         '  r = WSPC_PARSE_XML(ROBOT.ElementID, "cell.xml")', "Next i"))
    r = check_program(cell, tmp_path / "p.prg", start_pose=INSIDE)
    assert r.verdict == "legal" and len(r.calls) == 200 and all(c.value == 0 for c in r.calls)
    assert len(calls) <= 1


@pytest.mark.parametrize("name, kw, verdict", [
    ("touch_probe.prg", {"start_pose": INSIDE}, "legal"),
    ("touch_probe.prg", {}, "undecided"),
    ("scara_circle.prg", {"start_pose": INSIDE}, "legal"),
    ("with_robot.prg", {"start_pose": INSIDE}, "legal"),
    ("jog_pendant.prg", {"start_joints": np.zeros(6), "kinematics": FakeArm((500, 0, 0), 30)}, "legal"),
    ("jog_pendant.prg", {"start_pose": INSIDE}, "undecided"),  # axis moves need a robot model
])
def test_real_style_programs_get_a_verdict(cell, name, kw, verdict):
    r = check_program(cell, PROGRAMS / name, **kw)
    assert r.verdict == verdict, r.summary()


def test_real_style_programs_can_be_refused(cell):
    # The jog task near workspace 1's wall: a +2.5 deg step of A1 ... times 3, at radius 300 the
    # TCP leaves the box through y = 50.
    r = check_program(cell, PROGRAMS / "jog_pendant.prg", start_joints=[9, 0, 0, 0, 0, 0],
                      kinematics=FakeArm((250, 0, 0), 300))
    assert r.verdict == "refused" and r.first_refused.line == 26, r.summary()  # Move A1 amount, in the Sub
    text = (PROGRAMS / "scara_circle.prg").read_text().replace("cy as Double = 0", "cy as Double = 30")
    r = check_program(cell, text, start_pose=INSIDE)
    assert r.verdict == "refused" and "CIRCLE" in r.first_refused.reason
