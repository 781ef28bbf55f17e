"""wspc check: exit codes 0 / 1 / 2, the printed line, JSON, no traceback."""
import json

import pytest

from planner.cli import main
from wspc_fixtures import PATHS, SPEC_XML


@pytest.fixture
def files(tmp_path):
    (tmp_path / "cell.xml").write_text(SPEC_XML)
    ex, en = PATHS[(1, 2)]
    good = ("Program\n Attach ROBOT\n Moves ROBOT #{500, 0, 0, 0, 0, 0}\n"
            f" Moves ROBOT #{{{ex[0]}, {ex[1]}, {ex[2]}, 0, 0, 0}}\n"
            f" Moves ROBOT #{{{en[0]}, {en[1]}, {en[2]}, 0, 0, 0}}\n Detach ROBOT\nEnd Program\n")
    (tmp_path / "good.prg").write_text(good)
    (tmp_path / "bad.prg").write_text(good.replace("Moves ROBOT #{450, 150", "Moves ROBOT #{650, 150"))
    (tmp_path / "broken.prg").write_text("Program\n Moves ROBOT #{1,2,3,4,5}\nEnd Program\n")
    return tmp_path


def run(capsys, *argv):
    code = main(["check", *map(str, argv)])
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return code, out, err


def test_legal_program_exit_0(files, capsys):
    code, out, _ = run(capsys, files / "cell.xml", files / "good.prg")
    assert code == 0
    assert "assumption:" in out and "legal: 3 motion(s)" in out


def test_illegal_program_exit_1(files, capsys):
    code, out, _ = run(capsys, files / "cell.xml", files / "bad.prg", "--start", "#{500,0,0,0,0,0}")
    assert code == 1
    assert "line 5: Moves ROBOT #{650, 150, 0, 0, 0, 0}:" in out and "rule 13" in out


def test_json(files, capsys):
    code, out, _ = run(capsys, files / "cell.xml", files / "bad.prg", "--json")
    assert code == 1
    data = json.loads(out)
    assert data["legal"] is False and data["first_refused"]["line"] == 5


@pytest.mark.parametrize("extra, code_text", [
    ((), "E405"),
])
def test_bad_program_exit_2(files, capsys, extra, code_text):
    code, _, err = run(capsys, files / "cell.xml", files / "broken.prg", *extra)
    assert code == 2 and code_text in err and "broken.prg:2" in err


def test_bad_start_and_files_exit_2(files, capsys):
    code, _, err = run(capsys, files / "cell.xml", files / "good.prg", "--start", "#{1,2,3,4,5}")
    assert code == 2 and "E405" in err
    code, _, err = run(capsys, files / "cell.xml", files / "good.prg", "--start", "#{nan,2,3,4,5,6}")
    assert code == 2 and "E406" in err
    code, _, err = run(capsys, files / "cell.xml", files / "missing.prg")
    assert code == 2 and "E100" in err
    code, _, err = run(capsys, files / "cell.xml", files / "good.prg", "--joints", "0,0,0,0,0,0")
    assert code == 2 and "E412" in err  # a bare XML cell has no robot model
    code, _, err = run(capsys, files / "cell.xml", files / "good.prg", "--joints", "0,x")
    assert code == 2 and "E408" in err
