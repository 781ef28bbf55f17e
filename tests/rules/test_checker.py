"""checker: programs replayed through the controller; the first refusal, calls, speed."""
import importlib.util

import numpy as np
import pytest

from planner.model.cell import Cell
from planner.rules.checker import check_program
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


@pytest.mark.skipif(importlib.util.find_spec("planner.robot.kinematics") is None, reason="no kinematics")
def test_real_ur5_cell_joints():
    from pathlib import Path

    from planner.rules.validation import load_cell
    root = Path(__file__).resolve().parents[2]
    cell = load_cell(root / "configs" / "ur5_cell.toml")
    from planner import check_program as check_with_robot

    r = check_with_robot(cell, prog("Move A1 5"), start_joints=cell.robot.start_joints)
    assert r.first_refused is None or "rule 14" not in r.first_refused.reason
    assert r.assumptions and "start joints" in r.assumptions[0]
