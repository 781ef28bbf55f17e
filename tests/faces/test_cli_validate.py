"""wspc validate, run in-process."""
import json
from pathlib import Path

import pytest

from planner.cli import main
from xml_helpers import line_of, set_xml, ws_xml

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def run(capsys, *argv):
    code = main(["validate", *map(str, argv)])
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return code, out, err


def test_valid_cell_summary(capsys):
    code, out, err = run(capsys, CONFIGS / "ur5_cell.toml")
    assert code == 0 and err == ""
    assert "robot: ROBOT, UR5 (example-robot-data)" in out
    assert "euler convention: zyx" in out
    assert "  1 'ToolCenter_pos': size 100x100x100 mm, centre (500, 0, 0)" in out
    for a, b in [(1, 2), (2, 3), (3, 1), (3, 2)]:
        assert f"  {a} -> {b}: " in out
    assert "intersecting pairs: none" in out and "obstacles: table, post" in out


def test_intersecting_pairs_are_listed(capsys):
    code, out, _ = run(capsys, CONFIGS / "intersecting.xml")
    assert code == 0 and "intersecting pairs: 1&2" in out and "bare workspace set" in out
    assert "rotation (yaw, pitch, roll) (45, 0, 10) deg" in out


def test_json_summary(capsys):
    code, out, _ = run(capsys, CONFIGS / "ur5_cell.toml", "--json")
    data = json.loads(out)
    assert code == 0 and data["valid"] is True and data["convention"] == "zyx"
    assert [(k["from"], k["to"]) for k in data["links"]] == [(1, 2), (2, 3), (3, 1), (3, 2)]
    # issue 18: "workspaces" is always a list of numbers; the boxes are "workspace_boxes"
    assert data["workspaces"] == [1, 2, 3] and data["status"] == "ok"
    assert data["workspace_boxes"][0]["size_mm"] == [100, 100, 100]
    assert data["intersecting"] == []


def test_every_violation_is_printed(capsys, tmp_path):
    text = set_xml(ws_xml(1, tol=0, exits=[(9, 50, 50, 50)]), ws_xml(1, dims=(1, 0, 1)))
    p = tmp_path / "bad.xml"
    p.write_text(text)
    code, out, err = run(capsys, p)
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 5 and all(ln.startswith("error E") for ln in lines)
    assert lines[2] == (f"error E213: rule 11: workspace 1: tolerance radius must be positive, "
                        f"got 0 ({p}:{line_of(text, '<tolerance')})")
    assert {ln.split(":")[0] for ln in lines} == {"error E213", "error E207", "error E206",
                                                  "error E203", "error E205"}
    assert all(f"({p}:" in ln for ln in lines)


def test_violations_as_json(capsys, tmp_path):
    p = tmp_path / "bad.xml"
    p.write_text(set_xml(ws_xml(1, tol=-1)))
    code, out, err = run(capsys, p, "--json")
    data = json.loads(out)
    assert code == 2 and data["valid"] is False
    assert data["errors"][0]["code"] == 213 and data["errors"][0]["line"] == 5
    assert err.startswith("error E213")


@pytest.mark.parametrize("content, code", [(None, 100), (b"\x00\x01binary", 102),
                                           (b"<workspace_set>", 103),
                                           (b'<!DOCTYPE a [<!ENTITY x "y">]><a/>', 104)])
def test_unreadable_input_is_one_error_line(capsys, tmp_path, content, code):
    p = tmp_path / "x.xml"
    if content is not None:
        p.write_bytes(content)
    rc, out, err = run(capsys, p)
    assert rc == 2 and err.startswith(f"error E{code}: ") and len(err.strip().splitlines()) == 1


def test_bad_cell_file(capsys, tmp_path):
    p = tmp_path / "c.toml"
    p.write_text('[cell]\nworkspaces = "x.xml"\nfoo = 1\n')
    rc, _, err = run(capsys, p)
    assert rc == 2 and err.startswith("error E302: ") and f"({p}:3)" in err


def test_max_workspaces_option(capsys, tmp_path):
    p = tmp_path / "many.xml"
    p.write_text(set_xml(*(ws_xml(n, origin=(200 * n, 0, 0, 0, 0, 0)) for n in range(1, 18))))
    rc, _, err = run(capsys, p)
    assert rc == 2 and err.startswith("error E201")
    rc, out, _ = run(capsys, p, "--max-workspaces", "32")
    assert rc == 0 and "workspaces: 17" in out
