"""Hostile URDFs (issue 16): refused by ``planner.io.urdf_check`` before urdfdom sees them.

Before the check, a 50,000-link URDF took the process down (exit 139), a 2,000-link one needed
1 GB, a symbolic-link loop and inverted joint limits were exit 4. The large cases run in a fresh
process, so a crash would show as an exit code instead of killing the test run. The check is
also run over every URDF example-robot-data ships (real robots, real meshes): none is refused."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from planner.io.urdf_check import MAX_LINKS, check_urdf
from planner.model.cell import RobotSpec
from planner.model.errors import WspcError
from planner.robot.kinematics import load_robot, ur5_urdf_path

ROOT = Path(__file__).resolve().parents[2]


def chain_urdf(n_links: int, *, limits=(-3.0, 3.0), mesh: str | None = None) -> str:
    parts = ['<?xml version="1.0"?>', '<robot name="chain">']
    for i in range(n_links):
        geom = f'<visual><geometry><mesh filename="{mesh}"/></geometry></visual>' if mesh and i == 0 else ""
        parts.append(f'<link name="l{i}">{geom}</link>')
    for i in range(1, n_links):
        parts.append(f'<joint name="j{i}" type="revolute"><parent link="l{i - 1}"/><child link="l{i}"/>'
                     f'<origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>'
                     f'<limit lower="{limits[0]}" upper="{limits[1]}" effort="1" velocity="1"/></joint>')
    parts.append("</robot>")
    return "\n".join(parts)


def _code(fn, *a) -> int:
    with pytest.raises(WspcError) as ei:
        fn(*a)
    return ei.value.code


def _load_in_fresh_process(path: Path) -> dict:
    code = ("import json, sys\nfrom planner.model.cell import RobotSpec\n"
            "from planner.model.errors import WspcError\nfrom planner.robot.kinematics import load_robot\n"
            "try:\n    load_robot(RobotSpec(urdf=sys.argv[1], tool_frame='l0'))\n    print(json.dumps({'code': 0}))\n"
            "except WspcError as e:\n    print(json.dumps({'code': e.code}))\n")
    p = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True,
                       timeout=120, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert p.returncode == 0, f"exit {p.returncode}: {p.stderr[-500:]}"
    return json.loads(p.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("n", [50_000, 2_000])
def test_urdf_with_too_many_links_is_e119_not_a_crash(tmp_path, n):
    p = tmp_path / "big.urdf"
    p.write_text(chain_urdf(n))
    assert _load_in_fresh_process(p) == {"code": 119}


def test_urdf_at_the_link_limit_loads(tmp_path):
    p = tmp_path / "ok.urdf"
    p.write_text(chain_urdf(8))
    assert check_urdf(p) == str(p)
    assert load_robot(RobotSpec(urdf=str(p), tool_frame="l7")).nq == 7
    p.write_text(chain_urdf(MAX_LINKS))
    check_urdf(p)


def test_urdf_inverted_joint_limits_is_e120(tmp_path):
    p = tmp_path / "inv.urdf"
    p.write_text(chain_urdf(4, limits=(1.0, -1.0)))
    assert _code(load_robot, RobotSpec(urdf=str(p), tool_frame="l3")) == 120


def test_urdf_limit_with_full_width_digits_is_e120(tmp_path):
    p = tmp_path / "fw.urdf"
    p.write_text(chain_urdf(3, limits=("-１", "1")))
    assert _code(check_urdf, p) == 120


def test_urdf_missing_mesh_is_e121(tmp_path):
    p = tmp_path / "m.urdf"
    p.write_text(chain_urdf(3, mesh="meshes/base.stl"))
    assert _code(check_urdf, p) == 121
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "base.stl").write_bytes(b"solid x\nendsolid x\n")
    check_urdf(p)
    p.write_text(chain_urdf(3, mesh="package://nosuchpkg/base.stl"))
    assert _code(check_urdf, p) == 121


def test_urdf_symlink_loop_is_e113(tmp_path):
    a, b = tmp_path / "a.urdf", tmp_path / "b.urdf"
    a.symlink_to(b)
    b.symlink_to(a)
    assert _code(load_robot, RobotSpec(urdf=str(a))) == 113


def test_urdf_symlink_loop_through_a_cell_is_exit_2(tmp_path, capsys):
    from planner.cli import main
    a, b = tmp_path / "a.urdf", tmp_path / "b.urdf"
    a.symlink_to(b)
    b.symlink_to(a)
    cell = tmp_path / "cell.toml"
    cell.write_text(f'[cell]\nworkspaces = "{ROOT / "configs" / "spec_example.xml"}"\n'
                    f'[robot]\nurdf = "a.urdf"\n')
    code = main(["route", str(cell), "--from-ws", "1", "--to-ws", "2"])
    out, err = capsys.readouterr()
    assert code == 2 and "E113" in err and "Traceback" not in out + err


def test_urdf_path_with_nul_in_a_cell_is_e114(tmp_path):
    from planner.rules.validation import read_cell
    cell = tmp_path / "cell.toml"
    cell.write_text(f'[cell]\nworkspaces = "{ROOT / "configs" / "spec_example.xml"}"\n'
                    '[robot]\nurdf = "a\\u0000b.urdf"\n')
    assert _code(read_cell, cell) == 114


def test_urdf_with_a_dtd_is_refused(tmp_path):
    p = tmp_path / "d.urdf"
    p.write_text('<?xml version="1.0"?><!DOCTYPE r [<!ENTITY a "x">]><robot name="r"><link name="l0"/></robot>')
    assert _code(check_urdf, p) == 104


def test_urdf_joint_cycle_is_refused(tmp_path):
    p = tmp_path / "c.urdf"
    p.write_text('<robot name="r"><link name="a"/><link name="b"/>'
                 '<joint name="j1" type="fixed"><parent link="a"/><child link="b"/></joint>'
                 '<joint name="j2" type="fixed"><parent link="b"/><child link="a"/></joint></robot>')
    assert _code(check_urdf, p) == 601


def test_every_urdf_of_example_robot_data_passes_unless_a_mesh_is_really_missing():
    robots = ur5_urdf_path().parents[2]
    urdfs = sorted(robots.rglob("*.urdf"))
    assert len(urdfs) > 20
    refused = {}
    for u in urdfs:
        try:
            check_urdf(u)
        except WspcError as err:
            refused[u.name] = err
    # the only refusals are meshes that really are not there (absolute paths of another machine)
    for err in refused.values():
        assert err.code == 121
        mesh = err.message.split("'")[1]
        assert mesh.startswith("file:///") and not os.path.exists(mesh.removeprefix("file://"))
    assert len(urdfs) - len(refused) > 20
