"""cell_file: the TOML cell format, its errors and lines."""
import shutil
from pathlib import Path

import pytest

from planner.model.cell import Cell, Pose, Shape

from planner.rules.validation import load_cell
from planner.rules.validation import read_cell
from planner.model.errors import WspcError
from xml_helpers import line_of, linked_pair, set_xml, ws_xml

CONFIGS = Path(__file__).resolve().parents[2] / "configs"

GOOD = """\
[cell]
name = "test cell"
euler = "xyz"
workspaces = "pair.xml"

[robot]
name = "R1"
tool_frame = "tool0"
base = [0, 0, 10, 0, 0, 0]
tcp = [0, 0, 60, 0, 0, 0]
start_joints = [0, -90, 90, -90, -90, 0]

[[robot.capsules]]
link = "forearm_link"
radius = 45
a = [0, 0, 0]
b = [0, 0, 400]

[[tool]]
shape = "cylinder"
size = [15, 60]
pose = [0, 0, -30, 0, 0, 0]

[[obstacles]]
name = "table"
shape = "box"
size = [600, 1000, 40]
pose = [500, 0, -140, 0, 0, 0]

[[obstacles]]
name = "ball"
shape = "sphere"
size = [30]
"""


@pytest.fixture
def cell_dir(tmp_path):
    (tmp_path / "pair.xml").write_text(linked_pair())
    return tmp_path


def write(cell_dir, text, name="cell.toml"):
    p = cell_dir / name
    p.write_text(text)
    return p


def err(cell_dir, text):
    with pytest.raises(WspcError) as ei:
        load_cell(write(cell_dir, text))
    return ei.value


@pytest.mark.parametrize("name", ["ur5_cell.toml", "ur5_cell_blocked.toml",
                                  "intersecting_cell.toml"])
def test_configs_load(name):
    cell = load_cell(CONFIGS / name)
    assert isinstance(cell, Cell) and cell.robot is not None and cell.robot.urdf is None
    assert cell.robot_name == "ROBOT" and cell.convention == "zyx" and cell.tool
    assert all(o.kind in ("box", "sphere", "cylinder", "capsule") for o in cell.obstacles)


def test_config_obstacles_stay_clear_of_workspaces():
    cell = load_cell(CONFIGS / "ur5_cell.toml")
    ws = cell.workspaces
    for o in cell.obstacles:
        assert ws.containing([o.pose.x, o.pose.y, o.pose.z]) == ()
    blocked = load_cell(CONFIGS / "ur5_cell_blocked.toml")
    block = blocked.obstacles[-1]
    assert blocked.workspaces.containing([block.pose.x, block.pose.y, block.pose.z]) == (2,)


def test_good_cell(cell_dir):
    cell = load_cell(write(cell_dir, GOOD))
    assert cell.convention == "xyz" and cell.robot_name == "R1" and len(cell.workspaces) == 2
    r = cell.robot
    assert r.base == Pose(0, 0, 10) and r.tcp == Pose(0, 0, 60) and r.urdf is None
    assert r.start_joints == (0, -90, 90, -90, -90, 0)
    assert r.link_capsules == (("forearm_link", 45.0, (0, 0, 0), (0, 0, 400)),)
    assert cell.tool == (Shape("cylinder", (15, 60), Pose(0, 0, -30)),)
    assert cell.obstacles[1] == Shape("sphere", (30,), Pose(), "ball")
    assert cell.source == str(cell_dir / "cell.toml")


def test_minimal_cell_defaults_to_a_ur5(cell_dir):
    cell = load_cell(write(cell_dir, '[cell]\nworkspaces = "pair.xml"\n'))
    assert cell.robot is not None and cell.robot.urdf is None and cell.robot.tool_frame == "tool0"
    assert cell.convention == "zyx" and cell.tool == () and cell.obstacles == ()


def test_paths_are_relative_to_the_cell_file(cell_dir, monkeypatch, tmp_path_factory):
    sub = cell_dir / "sub"
    sub.mkdir()
    shutil.copy(cell_dir / "pair.xml", sub / "pair.xml")
    (sub / "arm.urdf").write_text("<robot/>")
    p = write(sub, '[cell]\nworkspaces = "pair.xml"\n[robot]\nurdf = "arm.urdf"\n')
    monkeypatch.chdir(tmp_path_factory.mktemp("elsewhere"))
    cell = load_cell(p)
    assert cell.robot.urdf == str((sub / "arm.urdf").resolve())


def test_bare_xml_is_a_cell(cell_dir):
    cell = load_cell(cell_dir / "pair.xml")
    assert cell.robot is None and cell.robot_name == "ROBOT" and cell.tool == ()
    assert len(cell.workspaces) == 2


def test_toml_syntax_error_has_its_line(cell_dir):
    e = err(cell_dir, '[cell]\nworkspaces = "pair.xml"\nname = \n')
    assert e.code == 301 and e.line == 3


@pytest.mark.parametrize("text, key, line", [
    ('[cell]\nworkspaces = "pair.xml"\ncolour = 1\n', "colour", 3),
    ('[cell]\nworkspaces = "pair.xml"\n[robots]\n', "robots", 3),
    ('[cell]\nworkspaces = "pair.xml"\n[robot]\nname = "R"\nspeed = 3\n', "speed", 5),
    ('[cell]\nworkspaces = "pair.xml"\n[[obstacles]]\nshape = "box"\nsize = [1, 1, 1]\n'
     '[[obstacles]]\nshape = "box"\nsize = [1, 1, 1]\ncolor = "red"\n', "color", 9),
    ('[cell]\nworkspaces = "pair.xml"\n[[robot.capsules]]\nlink = "a"\nradius = 1\n'
     'a = [0, 0, 0]\nb = [0, 0, 1]\nc = 2\n', "c", 8),
])
def test_unknown_keys_are_errors(cell_dir, text, key, line):
    e = err(cell_dir, text)
    assert e.code == 302 and repr(key) in e.message and e.line == line


def test_bad_euler(cell_dir):
    e = err(cell_dir, '[cell]\neuler = "zxz"\nworkspaces = "pair.xml"\n')
    assert e.code == 305 and e.line == 2 and "'zxz'" in e.message


def test_missing_keys(cell_dir):
    assert err(cell_dir, '[robot]\nname = "R"\n').code == 304
    e = err(cell_dir, '[cell]\nname = "x"\n')
    assert e.code == 304 and "'workspaces'" in e.message and e.line == 1
    e = err(cell_dir, '[cell]\nworkspaces = "pair.xml"\n[[obstacles]]\nshape = "box"\n')
    assert e.code == 304 and "'size'" in e.message and e.line == 3


@pytest.mark.parametrize("obstacle, code, key", [
    ('shape = "cone"\nsize = [1]', 306, "shape"),
    ('shape = "box"\nsize = [1, 2]', 306, "size"),
    ('shape = "box"\nsize = [1, -2, 3]', 306, "size"),
    ('shape = "sphere"\nsize = [nan]', 306, "size"),
    ('shape = "sphere"\nsize = [inf]', 306, "size"),
    ('shape = "sphere"\nsize = [1]\npose = [0, 0, 0]', 306, "pose"),
    ('shape = "sphere"\nsize = [1]\npose = [0, 0, 0, 0, 0, nan]', 306, "pose"),
    ('shape = "sphere"\nsize = ["1"]', 306, "size"),
    ('shape = 3\nsize = [1]', 303, "shape"),
])
def test_bad_obstacles(cell_dir, obstacle, code, key):
    text = '[cell]\nworkspaces = "pair.xml"\n\n[[obstacles]]\n' + obstacle + "\n"
    e = err(cell_dir, text)
    assert e.code == code and "[[obstacles]] #1" in e.message
    assert e.line == line_of(text, f"{key} =")


@pytest.mark.parametrize("robot, key", [
    ('base = [0, 0, 0]', "base"), ('tcp = [0, 0, 0, 0, 0, "a"]', "tcp"),
    ('start_joints = [0, 0, 0]', "start_joints"), ('name = "two words"', "name"),
    ('tool_frame = 5', "tool_frame"), ('base = [0, 0, 0, 0, 0, inf]', "base"),
])
def test_bad_robot_values(cell_dir, robot, key):
    text = f'[cell]\nworkspaces = "pair.xml"\n[robot]\n{robot}\n'
    e = err(cell_dir, text)
    assert e.code == 303 and e.line == 4


def test_tool_shapes_are_checked_like_obstacles(cell_dir):
    e = err(cell_dir, '[cell]\nworkspaces = "pair.xml"\n[[tool]]\nshape = "capsule"\nsize = [0, 5]\n')
    assert e.code == 306 and "[[tool]] #1" in e.message and e.line == 5


def test_workspace_errors_name_the_xml_file(cell_dir):
    (cell_dir / "bad.xml").write_text(set_xml(ws_xml(1, tol=0)))
    e = err(cell_dir, '[cell]\nworkspaces = "bad.xml"\n')
    assert e.code == 213 and e.file == str(cell_dir / "bad.xml") and e.line == 5
    e = err(cell_dir, '[cell]\nworkspaces = "missing.xml"\n')
    assert e.code == 100 and "missing.xml" in e.message


def test_read_cell_returns_all_workspace_errors(cell_dir):
    (cell_dir / "bad.xml").write_text(set_xml(ws_xml(1, tol=0), ws_xml(1)))
    cell, errors = read_cell(write(cell_dir, '[cell]\nworkspaces = "bad.xml"\n'))
    assert [e.code for e in errors] == [213, 203]


def test_not_utf8_cell(cell_dir):
    p = cell_dir / "c.toml"
    p.write_bytes(b'[cell]\nname = "\xff"\n')
    with pytest.raises(WspcError) as ei:
        load_cell(p)
    assert ei.value.code == 102
