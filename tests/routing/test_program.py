"""planner.routing.program: the MC-Basic text of a route, exactly; the checker accepts it."""
from pathlib import Path

import numpy as np
import pytest

from planner.routing.program import emit_program, format_location
from planner.routing.route import Move, Route
from planner.routing.router import RouteOptions, plan_route

ROOT = Path(__file__).resolve().parents[2]


def _route():
    a = (500.0, 0.0, 0.0, 0.0, 180.0, 0.0)
    b = (450.01, 49.99, -0.0001, 0.0, 180.0, 0.0)
    c = (421.596, 275.447, 0.0, 0.0, 180.0, 0.0)
    return Route((Move("inside", (1,), a, b), Move("transfer", (1, 2), b, c)), (1, 2),
                 300.5, "ROBOT", a, c)


def test_format_exactly():
    text = emit_program(_route(), cell_name="configs/spec_example.xml")
    assert text == """' wspc-planner route program
' cell: configs/spec_example.xml
' robot: ROBOT
' workspaces: 1 -> 2
' length: 300.500 mm in 2 moves
' start: #{500.000, 0.000, 0.000, 0.000, 180.000, 0.000}
Program
Attach ROBOT
' 1: inside workspace 1
Moves ROBOT #{450.010, 49.990, 0.000, 0.000, 180.000, 0.000}
' 2: transfer 1 -> 2 (exit -> entry path)
Moves ROBOT #{421.596, 275.447, 0.000, 0.000, 180.000, 0.000}
Detach ROBOT
End Program
"""


def test_velocity_and_robot_name():
    text = emit_program(_route(), robot_name="SCARA", velocity_cruise=250)
    moves = [l for l in text.splitlines() if l.startswith("Moves")]
    assert moves == ["Moves SCARA #{450.010, 49.990, 0.000, 0.000, 180.000, 0.000} VelocityTrans=250",
                     "Moves SCARA #{421.596, 275.447, 0.000, 0.000, 180.000, 0.000} VelocityTrans=250"]
    per_leg = emit_program(_route(), velocity_cruise=[100, None])
    assert "VelocityTrans=100" in per_leg and per_leg.count("VelocityTrans") == 1
    with pytest.raises(ValueError):
        emit_program(_route(), velocity_cruise=[1])
    with pytest.raises(ValueError):
        emit_program(_route(), velocity_cruise=-5)
    with pytest.raises(ValueError):
        emit_program(_route(), robot_name="TWO WORDS")
    with pytest.raises(ValueError):
        format_location((1, 2, 3))
    with pytest.raises(ValueError):
        format_location((1, 2, 3, 4, 5, float("nan")))


def _check(cell_or_set, text, start):
    # Our own checker: imported plainly (an import error must fail the test, never skip it).
    from planner.rules import checker

    return checker.check_program(cell_or_set, text, start_pose=start)


@pytest.mark.parametrize("a,b", [(1, 3), (3, 2), (2, 1), (1, 1)])
def test_checker_accepts_spec_programs(a, b):
    from planner.rules.validation import parse_xml

    ws = parse_xml(ROOT / "configs" / "spec_example.xml")
    s = np.r_[ws.centre(a), 0, 180, 0]
    g = np.r_[ws.centre(b) + (5 if a == b else 0), 10, 170, 0]
    route = plan_route(ws, s, g)
    res = _check(ws, emit_program(route, cell_name="spec_example.xml", velocity_cruise=100), s)
    assert res.legal, res.summary()


def test_checker_accepts_random_programs():
    from planner.model.random_sets import random_point_inside, random_workspace_set
    from planner.routing.router import NoRoute

    checked = 0
    for seed in range(12):
        rng = np.random.default_rng(seed)
        ws = random_workspace_set(rng, 8, link_prob=0.6, intersect_prob=0.5)
        a, b = (int(x) for x in rng.integers(1, 9, 2))
        s = np.r_[random_point_inside(rng, ws, a), 0, 180, 0]
        g = np.r_[random_point_inside(rng, ws, b), 0, 180, 0]
        try:
            route = plan_route(ws, s, g, RouteOptions(k=2))
        except NoRoute:
            continue
        res = _check(ws, emit_program(route), s)
        assert res.legal, (seed, res.summary())
        checked += 1
    assert checked >= 4


def test_checker_accepts_intersecting_cell():
    from planner.rules.validation import load_cell

    cell = load_cell(ROOT / "configs" / "intersecting.xml")
    ws = cell.workspaces
    s = np.r_[ws.centre(3), 0, 180, 0]
    g = np.r_[ws.centre(2), 0, 180, 0]
    route = plan_route(cell, s, g)
    res = _check(cell, emit_program(route, robot_name=cell.robot_name), s)
    assert res.legal, res.summary()
