"""Issue 18: every --json answer (ok, refused, no_route, error) validates against its shipped
JSON Schema (draft 2020-12, jsonschema), and batch job and result lines against theirs."""
import json
from pathlib import Path

import pytest
from jsonschema import ValidationError

from planner.batch.engine import run_batch
from planner.cli import main
from planner.requests import Answer, check_status, dumps, json_safe
from planner.requests.schemas import NAMES, check, schema

ROOT = Path(__file__).resolve().parents[2]
SPEC = str(ROOT / "configs" / "spec_example.xml")
UR5 = str(ROOT / "configs" / "ur5_cell.toml")


def answer_of(capsys, *argv):
    code = main([*map(str, argv), "--json"])
    out, _ = capsys.readouterr()
    obj = json.loads(out)
    assert obj["kind"] == argv[0]
    return code, obj


def test_schemas_are_shipped_and_draft_2020_12():
    for name in NAMES:
        s = schema(name)
        assert s["$schema"] == "https://json-schema.org/draft/2020-12/schema"
        assert s["$id"] == f"urn:wspc-planner:schema:{name}"


@pytest.fixture
def programs(tmp_path):
    ok = tmp_path / "ok.prg"
    ok.write_text("Program\n Attach ROBOT\n Moves ROBOT #{500, 0, 0, 0, 0, 0}\n Detach ROBOT\nEnd Program\n")
    bad = tmp_path / "bad.prg"
    bad.write_text("Program\n Attach ROBOT\n Moves ROBOT #{500, 0, 0, 0, 0, 0}\n"
                   " Moves ROBOT #{650, 150, 0, 0, 0, 0}\n Detach ROBOT\nEnd Program\n")
    return ok, bad


def test_every_command_answer_fits_its_schema(capsys, programs, tmp_path):
    ok, bad = programs
    runs = [
        (("validate", UR5), 0, "ok"),
        (("validate", tmp_path / "nope.xml"), 2, "error"),
        (("check", SPEC, ok), 0, "ok"),
        (("check", SPEC, bad, "--start", "#{500,0,0,0,0,0}"), 1, "refused"),
        (("check", SPEC, tmp_path / "nope.prg"), 2, "error"),
        (("route", SPEC, "--from-ws", "1", "--to-ws", "3"), 0, "ok"),
        (("route", UR5, "--from-ws", "1", "--to-ws", "3", "--joint-path"), 0, "ok"),
        (("route", SPEC, "--from-ws", "1", "--to-ws", "3", "--active", "1,3"), 3, "no_route"),
        (("route", SPEC, "--from-ws", "1", "--goal", "#{1,2}"), 2, "error"),
        (("recover", UR5, "--joints", "30,-60,-100,0,45,0"), 0, "ok"),
        (("recover", UR5, "--joints", "0,0,0,0,0,nan"), 2, "error"),
    ]
    for argv, code, status in runs:
        rc, obj = answer_of(capsys, *argv)
        assert (rc, obj["status"]) == (code, status), argv
        check(obj, argv[0])


def test_a_wrong_answer_is_caught_by_the_schema(capsys):
    _, obj = answer_of(capsys, "route", SPEC, "--from-ws", "1", "--to-ws", "3")
    obj["workspaces"] = [{"number": 1}]  # the pre-issue-18 shape of validate's list
    with pytest.raises(ValidationError):
        check(obj, "route")
    with pytest.raises(ValidationError):
        check({"kind": "route", "status": "error", "error": {"code": 1}}, "route")


def test_batch_job_and_result_lines_fit(tmp_path):
    ok = tmp_path / "ok.prg"
    ok.write_text("Program\n Attach ROBOT\n Moves ROBOT #{500, 0, 0, 0, 0, 0}\n Detach ROBOT\nEnd Program\n")
    jobs = [{"id": 1, "kind": "validate", "cell": SPEC},
            {"id": "c", "kind": "check", "cell": SPEC, "program": str(ok)},
            {"id": "r", "kind": "route", "cell": SPEC, "from_ws": 1, "to_ws": 2, "k": 1},
            {"id": "n", "kind": "route", "cell": SPEC, "from_ws": 1, "to_ws": 3, "active": [1, 3]},
            {"id": "x", "kind": "route", "cell": SPEC, "to_ws": 1, "tcp-only": True}]
    for j in jobs[:4]:
        check(j, "batch-job")
    with pytest.raises(ValidationError):
        check(jobs[4], "batch-job")  # an unknown key
    p = tmp_path / "jobs.jsonl"
    p.write_text("\n".join(map(json.dumps, jobs)) + "\n{not json\n")
    out = tmp_path / "out.jsonl"
    run_batch(p, out, workers=0)
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    assert {r["status"] for r in rows} == {"ok", "no_route", "error"} and len(rows) == 6
    for r in rows:
        check(r, "batch-result")


def test_no_nan_or_infinity_in_json():
    a = Answer("route", "ok", {"clearance_mm": float("inf"), "x": float("nan"), "z": -0.0})
    assert a.to_json() == {"kind": "route", "status": "ok", "clearance_mm": None, "x": None, "z": 0.0}
    assert "Infinity" not in a.dumps() and "NaN" not in a.dumps()
    with pytest.raises(ValueError):
        dumps({"x": float("inf")})
    assert json_safe((1, 2.5)) == [1, 2.5]


class _Result:
    def __init__(self, legal, verdict):
        self.legal = legal
        self.verdict = verdict


def test_check_verdicts_map_to_status_and_exit_codes():
    assert check_status(_Result(True, "legal")) == "ok"
    assert check_status(_Result(False, "refused")) == "refused"
    assert check_status(_Result(False, "undecided")) == "undecided"
    codes = {s: Answer("check", s).exit_code for s in ("ok", "refused", "undecided", "error")}
    assert codes == {"ok": 0, "refused": 1, "undecided": 5, "error": 2}
    assert Answer("route", "no_route").exit_code == 3
