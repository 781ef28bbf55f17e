"""Issue 13: a batch row is exactly the command's --json answer plus id, line, elapsed_s,
worker — for every kind, on the local and the Ray engine — and both are byte-identical."""
import json
from pathlib import Path

import pytest

from planner.batch.engine import TIMING_FIELDS, run_batch
from planner.cli import main

ROOT = Path(__file__).resolve().parents[2]
SPEC = str(ROOT / "configs" / "spec_example.xml")
UR5 = str(ROOT / "configs" / "ur5_cell.toml")
ROW_EXTRA = {"id", "line", "elapsed_s", "worker"}


def _programs(tmp_path):
    legal = tmp_path / "legal.prg"
    legal.write_text("Program\n Attach ROBOT\n Moves ROBOT #{500, 0, 0, 0, 0, 0}\n"
                     " Moves ROBOT #{520, 10, 5, 0, 0, 0}\n Detach ROBOT\nEnd Program\n")
    bad = tmp_path / "bad.prg"
    bad.write_text("Program\n Attach ROBOT\n Moves ROBOT #{500, 0, 0, 0, 0, 0}\n"
                   " Moves ROBOT #{650, 150, 0, 0, 0, 0}\n Detach ROBOT\nEnd Program\n")
    broken = tmp_path / "broken.prg"
    broken.write_text("Program\n Moves ROBOT #{1,2,3}\nEnd Program\n")
    return legal, bad, broken


def cases(tmp_path):
    """(job, argv of the same command) pairs: ok, refused, no_route and error for each kind."""
    legal, bad, broken = _programs(tmp_path)
    return [
        ({"kind": "validate", "cell": SPEC}, ["validate", SPEC]),
        ({"kind": "validate", "cell": UR5}, ["validate", UR5]),
        ({"kind": "validate", "cell": str(tmp_path / "missing.xml")},
         ["validate", str(tmp_path / "missing.xml")]),
        ({"kind": "check", "cell": SPEC, "program": str(legal)}, ["check", SPEC, str(legal)]),
        ({"kind": "check", "cell": SPEC, "program": str(bad), "start": "#{500,0,0,0,0,0}"},
         ["check", SPEC, str(bad), "--start", "#{500,0,0,0,0,0}"]),
        ({"kind": "check", "cell": SPEC, "program": str(broken)}, ["check", SPEC, str(broken)]),
        ({"kind": "route", "cell": SPEC, "from_ws": 1, "to_ws": 3}, ["route", SPEC, "--from-ws", "1", "--to-ws", "3"]),
        ({"kind": "route", "cell": SPEC, "from_ws": 1, "to_ws": 3, "active": [1, 3]},
         ["route", SPEC, "--from-ws", "1", "--to-ws", "3", "--active", "1,3"]),
        ({"kind": "route", "cell": SPEC, "from_ws": 9, "to_ws": 1}, ["route", SPEC, "--from-ws", "9", "--to-ws", "1"]),
        ({"kind": "route", "cell": UR5, "from_ws": 1, "to_ws": 3, "joint_path": True},
         ["route", UR5, "--from-ws", "1", "--to-ws", "3", "--joint-path"]),
        ({"kind": "recover", "cell": UR5, "joints": "30,-60,-100,0,45,0"},
         ["recover", UR5, "--joints", "30,-60,-100,0,45,0"]),
        ({"kind": "recover", "cell": UR5, "joints": "1,2,3"}, ["recover", UR5, "--joints", "1,2,3"]),
    ]


def cli_json(capsys, argv) -> str:
    main([*argv, "--json"])
    out, _ = capsys.readouterr()
    lines = out.splitlines()
    assert len(lines) == 1, out  # exactly one JSON line
    return lines[0]


def _rows(path: Path) -> dict:
    rows = {}
    for line in path.read_text().splitlines():
        r = json.loads(line)
        assert ROW_EXTRA <= set(r) and set(TIMING_FIELDS) <= ROW_EXTRA
        rows[r["id"]] = {k: v for k, v in r.items() if k not in ROW_EXTRA}
    return rows


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("rows")
    pairs = cases(tmp)
    jobs = tmp / "jobs.jsonl"
    jobs.write_text("".join(json.dumps({"id": f"c{i}", **job}) + "\n" for i, (job, _) in enumerate(pairs)))
    return tmp, pairs, jobs


def _compare(capsys, pairs, rows):
    statuses = set()
    for i, (job, argv) in enumerate(pairs):
        cli = cli_json(capsys, argv)
        row = rows[f"c{i}"]
        assert json.dumps(row, ensure_ascii=False) == cli, (job, argv)  # byte for byte
        statuses.add((row["kind"], row["status"]))
    assert {("validate", "ok"), ("validate", "error"), ("check", "ok"), ("check", "refused"),
            ("check", "error"), ("route", "ok"), ("route", "no_route"), ("route", "error"),
            ("recover", "ok"), ("recover", "error")} <= statuses


def test_batch_rows_are_the_cli_answers_local(setup, capsys):
    tmp, pairs, jobs = setup
    out = tmp / "local.jsonl"
    s = run_batch(jobs, out, engine="local", workers=2)
    assert s.complete and s.done == len(pairs)
    _compare(capsys, pairs, _rows(out))


@pytest.mark.ray
@pytest.mark.xdist_group("ray")  # one Ray start at a time (see tests/faces/test_batch.py)
def test_batch_rows_are_the_cli_answers_ray(setup, capsys):
    pytest.importorskip("ray")  # a third-party engine, not our code
    tmp, pairs, jobs = setup
    out = tmp / "ray.jsonl"
    s = run_batch(jobs, out, engine="ray", workers=2)
    assert s.complete and s.engine == "ray"
    _compare(capsys, pairs, _rows(out))
