"""Issue 18 item 1 and issue 16's CLI items: the command line as robot programmers expect it —
--version, negative values, '-' for stdin/stdout, --quiet, one line for -o, suggestions on
typos, one coded line for usage errors, help for every option, output targets checked before
anything is written, and stdout failures that end quietly (exit 141)."""
import argparse
import io
import os
import subprocess
import sys
from pathlib import Path

import pytest

from planner import __version__
from planner.cli import EXIT_STDOUT_LOST, build_parser, main

ROOT = Path(__file__).resolve().parents[2]
SPEC = str(ROOT / "configs" / "spec_example.xml")
UR5 = str(ROOT / "configs" / "ur5_cell.toml")
BLOCKED = str(ROOT / "configs" / "ur5_cell_blocked.toml")


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return code, out, err


def wspc(*argv, stdout=subprocess.PIPE, shell_tail=None, env_extra=None):
    """wspc in a fresh process (the real entry point, real file descriptors)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), **(env_extra or {})}
    env.pop("WSPC_DEBUG", None)
    cmd = [sys.executable, "-c", "from planner.cli import entry; entry()", *map(str, argv)]
    if shell_tail is not None:
        import shlex

        return subprocess.run(" ".join(map(shlex.quote, cmd)) + " " + shell_tail, shell=True,
                              env=env, capture_output=True, text=True, executable="/bin/bash")
    return subprocess.run(cmd, env=env, stdout=stdout, stderr=subprocess.PIPE, text=True)


def test_version(capsys):
    code, out, _ = run(capsys, "--version")
    assert code == 0 and out.strip() == f"wspc {__version__}"


def test_usage_errors_are_one_coded_line_with_a_suggestion(capsys):
    code, out, err = run(capsys, "rout", SPEC)
    assert code == 2 and out == "" and len(err.splitlines()) == 1
    assert err.startswith("error E801: ") and "did you mean 'route'?" in err
    code, _, err = run(capsys, "route", SPEC, "--to-ws", "1", "--jsn")
    assert code == 2 and err.startswith("error E801: ") and "did you mean --json?" in err
    code, _, err = run(capsys, "route", SPEC)  # the goal is required
    assert code == 2 and err.startswith("error E801: ") and len(err.splitlines()) == 1
    code, _, err = run(capsys, "route", SPEC, "--to-ws", "x")
    assert code == 2 and err.startswith("error E801: ") and "--to-ws" in err
    code, _, err = run(capsys)
    assert code == 2 and err.startswith("error E801: ")


def test_negative_numbers_as_option_values(capsys):
    code, out, err = run(capsys, "recover", UR5, "--joints", "-30,-60,-100,0,45,0", "--json")
    assert "E801" not in err and code in (0, 2)
    code, _, err = run(capsys, "route", SPEC, "--start", "-1,2,3,0,0,0", "--to-ws", "1")
    assert code == 2 and err.startswith("error E501")  # parsed, then outside every workspace
    code, _, err = run(capsys, "check", SPEC, SPEC, "--joints", "-12.6,-90,90,0,90,0")
    assert code == 2 and "E801" not in err


def test_every_option_has_help_and_graph_help_mentions_png(capsys):
    parser = build_parser()
    for name, sub in parser._wspc_subparsers.items():
        for action in sub._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            assert action.help, f"wspc {name} {action.option_strings or action.dest}: no help"
    code, out, _ = run(capsys, "graph", "--help")
    assert code == 0 and "PNG" in out and "--format" in out and "--level" in out


def test_o_prints_one_line_and_stdout_stays_clean(capsys, tmp_path):
    prg = tmp_path / "r.prg"
    code, out, err = run(capsys, "route", SPEC, "--from-ws", "1", "--to-ws", "3", "-o", prg)
    assert code == 0 and out == "" and err.splitlines() == [f"wrote the program to {prg} "
                                                            f"({prg.stat().st_size} bytes)"]
    code, out, err = run(capsys, "route", SPEC, "--from-ws", "1", "--to-ws", "3", "-o", prg, "-q")
    assert code == 0 and out == "" and err == ""
    code, out, err = run(capsys, "route", SPEC, "--from-ws", "1", "--to-ws", "3", "-o", "-")
    assert code == 0 and out == prg.read_text() and err == ""
    rec = tmp_path / "rec.prg"
    code, out, err = run(capsys, "recover", UR5, "--joints", "30,-60,-100,0,45,0", "-o", rec)
    assert code == 0 and out == "" and err.startswith(f"wrote the program to {rec}")


@pytest.mark.parametrize("option, target, code", [  # the codes of planner.io.atomic (h16)
    ("--plot", "picture.txt", 116),    # not a PNG name
    ("--html", "page.png", 116),        # not an HTML name
    ("-o", "{dir}", 100),               # a directory
    ("-o", "{cell}", 115),              # the command's own input
    ("-o", "/dev/null", 112),           # a character device
    ("--plot", "-", 803),               # a picture is a file, never stdout
])
def test_output_targets_are_checked_before_anything_is_written(capsys, tmp_path, option, target, code):
    cell = tmp_path / "cell.xml"
    cell.write_text(Path(SPEC).read_text())
    before = cell.read_text()
    prg = tmp_path / "r.prg"
    target = target.format(dir=tmp_path, cell=cell)
    argv = ["route", cell, "--from-ws", "1", "--to-ws", "3", option, target]
    if option != "-o":
        argv += ["-o", prg]
    rc, out, err = run(capsys, *argv)
    assert rc == 2 and err.startswith(f"error E{code}: ") and out == ""
    assert cell.read_text() == before and not prg.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cell.xml"]


def test_program_from_stdin(capsys, monkeypatch):
    text = "Program\n Attach ROBOT\n Moves ROBOT #{500, 0, 0, 0, 0, 0}\n Detach ROBOT\nEnd Program\n"
    monkeypatch.setattr(sys, "stdin", io.StringIO(text))
    code, out, _ = run(capsys, "check", SPEC, "-", "--json")
    assert code == 0 and '"status": "ok"' in out and '"source": "<stdin>"' in out


def test_joint_path_without_json_is_refused(capsys):
    code, _, err = run(capsys, "route", UR5, "--from-ws", "1", "--to-ws", "3", "--joint-path")
    assert code == 2 and err.startswith("error E802: ")


def test_view_writes_the_page_or_says_it_cannot(capsys, tmp_path):
    page = tmp_path / "view.html"
    code, out, err = run(capsys, "view", SPEC, "-o", page)
    try:
        import planner.plot.html  # noqa: F401 - developer h18's module
    except ModuleNotFoundError:
        assert code == 2 and err.startswith("error E804: ") and not page.exists()
    else:
        assert code == 0 and page.read_text().lstrip().lower().startswith("<!doctype html")


# --- fresh processes: real stdout failures, real native prints ---------------------------------

def test_stdout_closed_pipe_full_end_quietly():
    # "| true" has closed the pipe long before wspc (about a second of imports) writes
    for tail in ("| true", ">/dev/full", ">&-", "| head -c 10 >/dev/null"):
        r = wspc("route", SPEC, "--from-ws", "1", "--to-ws", "3", shell_tail=tail + "; echo rc=${PIPESTATUS[0]}")
        # head may have read everything before it closes: then nothing failed (exit 0)
        allowed = {f"rc={EXIT_STDOUT_LOST}"} | ({"rc=0"} if "head" in tail else set())
        assert r.stdout.strip() in allowed, (tail, r.stdout, r.stderr)
        assert r.stderr == "", (tail, r.stderr)


def test_third_party_prints_stay_off_stderr():
    """The blocked cell's detours run OMPL, which prints its own warnings; the user's stderr
    holds only our lines."""
    r = wspc("route", BLOCKED, "--start", "#{416.46,281.568,0,0,180,0}", "--goal",
             "#{349.61,361.236,0,0,180,0}", "--json")
    assert r.returncode in (0, 3), r.stderr
    assert "RRTConnect" not in r.stderr and "Warning" not in r.stderr and r.stderr == ""
    r = wspc("route", SPEC, "--from-ws", "1", "--to-ws", "3", "--start", "#{1,2,3,4,5,6,7}")
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and r.stderr.startswith("error E")


def test_ctrl_c_during_the_start_up_imports_is_an_interruption_not_a_traceback(capsys, monkeypatch):
    # main() imports the request layer first (~1 s in a fresh process): a Ctrl-C landing there
    # must end like any other Ctrl-C (exit 130, one line), never with a traceback.
    class Interrupting:
        def __getattr__(self, name):
            raise KeyboardInterrupt

    monkeypatch.setitem(sys.modules, "planner.requests", Interrupting())
    assert main(["validate", "configs/ur5_cell.toml"]) == 130
    err = capsys.readouterr().err
    assert err.strip() == "interrupted" and "Traceback" not in err
