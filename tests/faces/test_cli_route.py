"""wspc route / wspc graph, in process: JSON schema, exit codes, files, no tracebacks."""
import json
from pathlib import Path

import pytest

from planner.cli import main

ROOT = Path(__file__).resolve().parents[2]
SPEC = str(ROOT / "configs" / "spec_example.xml")
INTER = str(ROOT / "configs" / "intersecting.xml")


def _run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return code, out, err


def _check_schema(obj):
    assert obj["status"] == "ok"
    assert set(obj) >= {"status", "robot", "workspaces", "length_mm", "moves", "program"}
    assert isinstance(obj["robot"], str) and isinstance(obj["length_mm"], float)
    assert all(isinstance(w, int) for w in obj["workspaces"])
    moves = obj["moves"]
    for m in moves:
        assert set(m) == {"kind", "workspaces", "from", "to"}
        assert m["kind"] in ("inside", "transfer", "crossing")
        assert len(m["from"]) == 6 and len(m["to"]) == 6
    for a, b in zip(moves, moves[1:]):
        assert a["to"] == b["from"]
    assert obj["program"].startswith("'") and "End Program" in obj["program"]


def test_route_json_ok(capsys, tmp_path):
    prg = tmp_path / "r.prg"
    code, out, _ = _run(capsys, "route", SPEC, "--from-ws", "1", "--to-ws", "3", "--json",
                        "-o", str(prg))
    assert code == 0
    obj = json.loads(out)  # exactly one JSON object
    _check_schema(obj)
    assert obj["workspaces"] == [1, 2, 3]
    assert obj["moves"][0]["from"][:3] == [500.0, 0.0, 0.0]
    assert prg.read_text() == obj["program"]
    assert list(tmp_path.iterdir()) == [prg]  # no temp file left


def test_route_start_goal_locations(capsys):
    code, out, _ = _run(capsys, "route", INTER, "--start", "#{500, 0, 75, 0, 180, 0}",
                        "--goal", "#{600, 150, 60, 0, 180, 0}", "--json", "--k", "1",
                        "--orientation", "keep")
    assert code == 0
    obj = json.loads(out)
    _check_schema(obj)
    assert obj["moves"][-1]["to"][:3] == [600.0, 150.0, 60.0]
    assert obj["moves"][0]["from"] == [500.0, 0.0, 75.0, 0.0, 180.0, 0.0]


def test_route_human(capsys):
    code, out, _ = _run(capsys, "route", SPEC, "--from-ws", "2", "--to-ws", "1",
                        "--velocity", "200")
    assert code == 0
    assert "workspaces 2 -> 3 -> 1" in out and "VelocityTrans=200" in out and "Program" in out


def test_route_no_route(capsys):
    code, out, err = _run(capsys, "route", SPEC, "--from-ws", "1", "--to-ws", "3",
                          "--active", "1,3", "--json")
    assert code == 3
    obj = json.loads(out)
    assert obj["status"] == "no_route" and obj["reason"]
    code, out, err = _run(capsys, "route", SPEC, "--from-ws", "1", "--to-ws", "3", "--active", "1,3")
    assert code == 3 and "no legal route" in err


@pytest.mark.parametrize("argv,codes", [
    (["--start", "#{0, 0, 0, 0, 0, 0}", "--to-ws", "1"], 501),
    (["--from-ws", "1", "--goal", "#{0, 0, 0, 0, 0, 0}"], 502),
    (["--from-ws", "9", "--to-ws", "1"], 503),
    (["--from-ws", "1", "--to-ws", "2", "--k", "0"], 504),
    (["--start", "#{1, 2}", "--to-ws", "1"], 405),
    (["--start", "#{1, 2, 3, nan, 0, 0}", "--to-ws", "1"], None),
])
def test_route_bad_input(capsys, argv, codes):
    code, out, err = _run(capsys, "route", SPEC, *argv, "--json")
    assert code == 2
    obj = json.loads(out)
    assert obj["status"] == "error"
    if codes is not None:
        assert obj["error"]["code"] == codes
    code, out, err = _run(capsys, "route", SPEC, *argv)
    assert code == 2 and err.startswith("error E") and out == ""


def test_route_missing_file(capsys, tmp_path):
    code, out, err = _run(capsys, "route", str(tmp_path / "nope.xml"), "--from-ws", "1", "--to-ws", "2")
    assert code == 2 and "E100" in err


def test_graph_dot_and_json(capsys, tmp_path):
    code, out, _ = _run(capsys, "graph", SPEC)
    assert code == 0 and out.startswith("digraph") and '"3" -> "2"' in out
    code, out, _ = _run(capsys, "graph", INTER, "--format", "json")
    obj = json.loads(out)
    kinds = {e["kind"] for e in obj["edges"]}
    assert kinds == {"transfer", "crossing"}
    f = tmp_path / "g.json"
    code, out, _ = _run(capsys, "graph", SPEC, "--format", "json", "--level", "points", "-o", str(f))
    assert code == 0 and out == ""
    pts = json.loads(f.read_text())
    assert any(n["kind"] == "exit" for n in pts["nodes"])


# -- with the robot (a cell file with a UR5): the robot checks run ------------------------------
UR5 = str(ROOT / "configs" / "ur5_cell.toml")


def test_route_with_robot_reports_the_checks(capsys, tmp_path):
    png = tmp_path / "route.png"
    code, out, _ = _run(capsys, "route", UR5, "--from-ws", "1", "--to-ws", "3", "--json",
                        "--joint-path", "--plot", str(png))
    assert code == 0
    obj = json.loads(out)
    assert obj["workspaces"] == [1, 2, 3] and len(obj["start_joints"]) == 6
    for m in obj["moves"]:
        assert m["clearance_mm"] >= 4.5 and m["max_joint_step_deg"] < 10
        assert m["min_manipulability"] > 0 and len(m["joints"][0]) == 6
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_route_from_joints(capsys):
    code, out, _ = _run(capsys, "route", UR5, "--joints", "0,-90,90,-90,-90,0", "--to-ws", "1",
                        "--json")
    obj = json.loads(out)
    assert code in (0, 2), out
    if code == 0:
        assert obj["start_joints"] == [0.0, -90.0, 90.0, -90.0, -90.0, 0.0]
    else:  # the joints put the TCP outside every workspace: E501, never a traceback
        assert obj["error"]["code"] == 501


@pytest.mark.parametrize("argv, code", [
    (["--from-ws", "1", "--joints", "0,-90,90"], 408),
    (["--joints", "0,30,0,-90,-90,0"], 603),  # shoulder down into the table
    (["--from-ws", "1", "--joints", "0,-90,90,-90,-90,0"], 504),  # joints not at the start
    (["--from-ws", "1", "--margin", "-1"], 504),
    (["--from-ws", "1", "--joints", "0,nan,0,0,0,0"], 408),
])
def test_route_with_robot_bad_input(capsys, argv, code):
    rc, out, err = _run(capsys, "route", UR5, "--to-ws", "3", *argv)
    assert rc == 2 and err.startswith(f"error E{code}"), err


def test_route_tcp_only_skips_the_robot(capsys):
    code, out, _ = _run(capsys, "route", UR5, "--from-ws", "1", "--to-ws", "3", "--json",
                        "--tcp-only")
    assert code == 0
    _check_schema(json.loads(out))  # the plain schema: no robot figures
    rc, _, err = _run(capsys, "route", SPEC, "--from-ws", "1", "--to-ws", "3", "--joints",
                      "0,0,0,0,0,0")
    assert rc == 2 and "E412" in err


def test_graph_png(capsys, tmp_path):
    f = tmp_path / "g.png"
    code, out, _ = _run(capsys, "graph", UR5, "--format", "png", "-o", str(f))
    assert code == 0 and f.read_bytes()[:4] == b"\x89PNG"
    code, _, err = _run(capsys, "graph", UR5, "--format", "png", "--level", "points", "-o", str(f))
    assert code == 2 and "E504" in err


@pytest.mark.parametrize("robot_lines, code", [
    ('urdf = "missing.urdf"', 601),                # a URDF that does not load
    ('tool_frame = "no_such_frame"', 602),          # a tool frame that does not exist
])
def test_route_bad_robot_model(capsys, tmp_path, robot_lines, code):
    (tmp_path / "ws.xml").write_text((ROOT / "configs" / "spec_example.xml").read_text())
    cell = tmp_path / "cell.toml"
    cell.write_text(f'[cell]\nworkspaces = "ws.xml"\n[robot]\n{robot_lines}\n')
    rc, out, err = _run(capsys, "route", str(cell), "--from-ws", "1", "--to-ws", "3")
    assert rc == 2 and err.startswith(f"error E{code}"), err


def test_route_obstacle_with_a_bad_pose(capsys, tmp_path):
    (tmp_path / "ws.xml").write_text((ROOT / "configs" / "spec_example.xml").read_text())
    cell = tmp_path / "cell.toml"
    cell.write_text('[cell]\nworkspaces = "ws.xml"\n[[obstacles]]\nshape = "box"\n'
                    'size = [10, 10, 10]\npose = [0, 0, nan, 0, 0, 0]\n')
    rc, out, err = _run(capsys, "route", str(cell), "--from-ws", "1", "--to-ws", "3")
    assert rc == 2 and err.startswith("error E306"), err
