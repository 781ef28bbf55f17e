"""Issue 18 item 6: goals and starts in a workspace's own frame ("ws3:#{...}") and named teach
points ([points] in the cell file), checked against rotations written out by hand."""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from planner.cli import main
from planner.model import geometry as geo
from planner.model import validators
from planner.model.errors import WspcError
from planner.requests import RouteRequest, answer
from planner.requests.poses import world_pose
from planner.rules.validation import load_cell

ROOT = Path(__file__).resolve().parents[2]
SPEC = ROOT / "configs" / "spec_example.xml"


def rz(deg):
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def ry(deg):
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


@pytest.fixture(scope="module")
def cell():
    return load_cell(SPEC)


def test_ws_frame_unrotated_keeps_the_angles(cell):
    # workspace 1: origin (450, -50, -50), not rotated
    p = world_pose(cell, "ws1:#{50, 50, 50, 0, 180, 0}", "goal")
    assert p.tolist() == [500.0, 0.0, 0.0, 0.0, 180.0, 0.0]


def test_ws_frame_rotated_by_hand(cell):
    # workspace 2: origin (383.3, 243.3, -50), yaw 40 (zyx: R = Rz(yaw) Ry(pitch) Rx(roll))
    p = world_pose(cell, "ws2:#{50, 60, 50, 0, 180, 0}", "goal")
    want_xyz = np.array([383.3, 243.3, -50]) + rz(40) @ np.array([50, 60, 50])
    assert np.allclose(p[:3], want_xyz, atol=1e-9)
    R = geo.rotation_from_euler(p[3:], "zyx")
    assert np.allclose(R, rz(40) @ ry(180), atol=1e-9)


def test_ws_frame_errors(cell):
    with pytest.raises(WspcError) as e:
        world_pose(cell, "ws9:#{0,0,0,0,0,0}", "goal")
    assert e.value.code == 503
    with pytest.raises(WspcError) as e:
        world_pose(cell, "ws1:#{0,0,0}", "goal")
    assert e.value.code == 405


def test_route_goal_in_ws_frame_equals_the_world_goal(capsys):
    argv = ["route", str(SPEC), "--from-ws", "1", "--json"]
    main(argv + ["--goal", "ws1:#{60, 40, 50, 0, 180, 0}"])
    framed = json.loads(capsys.readouterr().out)
    main(argv + ["--goal", "#{510, -10, 0, 0, 180, 0}"])
    world = json.loads(capsys.readouterr().out)
    assert framed["status"] == "ok" and framed == world


@pytest.fixture
def points_cell(tmp_path):
    (tmp_path / "ws.xml").write_text(SPEC.read_text())
    p = tmp_path / "cell.toml"
    p.write_text('[cell]\nworkspaces = "ws.xml"\n[robot]\n\n[points]\n'
                 'home = [500, 0, 0, 0, 180, 0]\n'
                 'pick = {ws = 2, pose = [50, 60, 50, 0, 180, 0]}\n')
    return p


def test_teach_points_route_tcp_only(points_cell):
    by_name = answer(RouteRequest(str(points_cell), from_point="home", to_point="pick", tcp_only=True))
    goal = world_pose(load_cell(points_cell), "ws2:#{50, 60, 50, 0, 180, 0}", "goal")
    by_pose = answer(RouteRequest(str(points_cell), start="#{500, 0, 0, 0, 180, 0}", goal=goal.tolist(),
                                  tcp_only=True))
    assert by_name.status == "ok" and by_name.to_json() == by_pose.to_json()
    assert by_name.body["workspaces"] == [1, 2]


def test_unknown_point_is_e505_with_a_suggestion(points_cell, capsys):
    code = main(["route", str(points_cell), "--from-point", "hom", "--to-ws", "2", "--tcp-only"])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error E505: ") and "did you mean 'home'?" in err


def test_points_in_validate_and_bad_points(points_cell, capsys, tmp_path):
    assert main(["validate", str(points_cell), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["points"] == [{"name": "home", "ws": None, "pose": [500, 0, 0, 0, 180, 0]},
                              {"name": "pick", "ws": 2, "pose": [50, 60, 50, 0, 180, 0]}]
    text = points_cell.read_text()
    for bad in ("pick = {ws = 9, pose = [0, 0, 0, 0, 0, 0]}", "pick = [1, 2, 3]",
                "pick = {ws = 2, pos = [0, 0, 0, 0, 0, 0]}"):
        points_cell.write_text(text.replace("pick = {ws = 2, pose = [50, 60, 50, 0, 180, 0]}", bad))
        code = main(["validate", str(points_cell)])
        err = capsys.readouterr().err
        assert code == 2 and err.startswith(("error E303", "error E302")), (bad, err)


# --- one validator per input kind ----------------------------------------------------------

def test_pose_validator_never_pads_and_wants_ascii():
    assert validators.pose6("#{1, 2, 3, 4, 5, 6}").tolist() == [1, 2, 3, 4, 5, 6]
    assert validators.pose6([1, 2, 3, 4, 5, 6]).tolist() == [1, 2, 3, 4, 5, 6]
    for bad, code in (("#{1,2,3}", 405), ([1, 2, 3], 405), ("#{１００,0,0,0,0,0}", 405),
                      ("#{nan,0,0,0,0,0}", 406), ([True, 0, 0, 0, 0, 0], 405), ("#{1e999,0,0,0,0,0}", 406)):
        with pytest.raises(WspcError) as e:
            validators.pose6(bad)
        assert e.value.code == code, bad


def test_joint_and_workspace_validators():
    assert validators.joints("-12.6,-90,90,0,90,0", 6).tolist() == [-12.6, -90, 90, 0, 90, 0]
    assert validators.joints("{0,1}").tolist() == [0, 1]
    for bad in ("0,x", "1,2,3", [0, 0, 0, 0, 0, float("nan")], "٣,0,0,0,0,0"):
        with pytest.raises(WspcError) as e:
            validators.joints(bad, 6)
        assert e.value.code == 408
    assert validators.workspace_numbers("1, 2,3", "active", 504) == (1, 2, 3)
    assert validators.workspace_numbers([1, 3], "active", 504) == (1, 3)
    assert validators.workspace_numbers(None, "active", 504) is None
    for bad in ("1,x", "1,,2", [1, True], "１"):
        with pytest.raises(WspcError) as e:
            validators.workspace_numbers(bad, "active", 503)
        assert e.value.code == 503
    assert validators.ws_frame_pose("ws3:#{1,2,3,4,5,6}")[0] == 3
    assert validators.ws_frame_pose("#{1,2,3,4,5,6}")[0] is None
