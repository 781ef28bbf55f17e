"""The README is the user's manual: its error table is the code's, its commands exist, and every
``$ wspc ...`` block in it runs and prints what it says (the runner below)."""
import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from planner.cli import COMMANDS, build_parser
from planner.model.errors import error_table_markdown

README = (Path(__file__).resolve().parents[2] / "README.md").read_text(encoding="utf-8")


def test_error_table_is_the_codes_table():
    assert error_table_markdown() in README, "regenerate the table: python -m planner.model.errors"


def test_every_cli_command_is_documented_and_registered():
    parser = build_parser()
    registered = set(parser._subparsers._group_actions[0].choices)
    assert registered == set(COMMANDS)
    for name in COMMANDS:
        assert f"`wspc {name}" in README, name


def test_the_two_commands():
    assert "make demo" in README and "make test" in README


def test_python_examples_run(monkeypatch):
    """Every ```python block of the README runs as written, from the repo root."""
    monkeypatch.chdir(Path(__file__).resolve().parents[2])
    blocks = re.findall(r"```python\n(.*?)```", README, re.S)
    assert blocks
    scope: dict = {}
    for block in blocks:
        exec(compile(block, "README.md", "exec"), scope)  # noqa: S102 - our own manual


# -- every command block of the README runs, and prints what the README says ------------------------
ROOT = Path(__file__).resolve().parents[2]
_FENCE = re.compile(r"^```[a-z]*\n(.*?)^```", re.S | re.M)
_EXIT = re.compile(r"\s+#\s*exit\s+(\d+)\s*$")


def command_blocks(text: str) -> list[tuple[int, str, int | None, list[str]]]:
    """Every ``$ wspc ...`` line of a fenced block: (README line, command, expected exit code or
    None, expected output lines). A command's output is the lines up to the next ``$`` line or
    the block's end; ``# exit N`` after the command states its exit code; a line ``...`` in the
    output stands for any number of lines."""
    out = []
    for m in _FENCE.finditer(text):
        body = m.group(1).splitlines()
        first = text.count("\n", 0, m.start(1)) + 1
        k = 0
        while k < len(body):
            line = body[k]
            if not line.startswith("$ wspc"):
                k += 1
                continue
            cmd, code = line[2:], None
            e = _EXIT.search(cmd)
            if e:
                cmd, code = cmd[:e.start()], int(e.group(1))
            j = k + 1
            while j < len(body) and not body[j].startswith("$ "):
                j += 1
            out.append((first + k, cmd.strip(), code, body[k + 1:j]))
            k = j
    return out


def _normalise(text: str, workdir: Path) -> list[str]:
    """Only what must be: the run's folder and the repository's path become relative, timings
    (``1.23 s``, ``45 ms``) become ``<time>``, trailing blanks go."""
    text = text.replace(str(workdir) + os.sep, "").replace(str(ROOT) + os.sep, "")
    text = re.sub(r"\b\d+(\.\d+)?\s?(ms|s)\b", "<time>", text)
    return [ln.rstrip() for ln in text.splitlines()]


def lines_match(expected: list[str], actual: list[str]) -> bool:
    """``expected`` equals ``actual`` line by line, an ``...`` line matching any run of lines."""
    if not expected:
        return not actual
    if expected[0].strip() == "...":
        return any(lines_match(expected[1:], actual[i:]) for i in range(len(actual) + 1))
    return bool(actual) and expected[0] == actual[0] and lines_match(expected[1:], actual[1:])


def run_readme_command(cmd: str, workdir: Path) -> subprocess.CompletedProcess:
    """Run ``wspc ...`` as a user would from a clone (cwd ``workdir``, where ``configs`` is the
    repository's), this worktree's code, stderr merged into stdout in the order written."""
    argv = shlex.split(cmd)
    assert argv[0] == "wspc"
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1", COLUMNS="100")
    env.pop("WSPC_DEBUG", None)
    return subprocess.run([sys.executable, "-c", "from planner.cli import entry; entry()", *argv[1:]],
                          cwd=workdir, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                          text=True, timeout=600)


_BLOCKS = command_blocks(README)


def test_readme_has_command_blocks():
    assert len(_BLOCKS) >= 2


@pytest.mark.parametrize("lineno,cmd,code,expected", _BLOCKS,
                         ids=[f"README:{b[0]}" for b in _BLOCKS])
def test_readme_command_prints_what_the_readme_says(lineno, cmd, code, expected, tmp_path):
    for name in ("configs", "notebooks", "docs"):  # the shipped files, read-only in spirit
        (tmp_path / name).symlink_to(ROOT / name)
    run = run_readme_command(cmd, tmp_path)
    actual = _normalise(run.stdout, tmp_path)
    want = [ln.rstrip() for ln in expected]
    assert lines_match(want, actual), (
        f"README.md:{lineno}: `{cmd}` printed\n" + "\n".join(actual) + "\n--- README says ---\n"
        + "\n".join(want))
    if code is not None:
        assert run.returncode == code, f"README.md:{lineno}: `{cmd}` exited {run.returncode}, README says {code}"


def test_runner_compares_for_real():
    """The matcher is not a yes-machine."""
    assert lines_match(["a", "...", "z"], ["a", "b", "c", "z"])
    assert not lines_match(["a", "...", "z"], ["a", "b"])
    assert not lines_match(["a"], ["a", "b"])
    assert not lines_match(["a", "b"], ["a", "c"])
    blocks = command_blocks("x\n```\n$ wspc a   # exit 2\nout1\n$ wspc b\n```\n")
    assert [(c, e, o) for _, c, e, o in blocks] == [("wspc a", 2, ["out1"]), ("wspc b", None, [])]


def test_readme_uses_only_shipped_files():
    """Every path a README command names exists in the repository."""
    for lineno, cmd, _, _ in _BLOCKS:
        for arg in shlex.split(cmd)[1:]:
            if "/" in arg and not arg.startswith("-") and arg.split("/")[0] in ("configs", "docs", "notebooks"):
                assert (ROOT / arg).exists(), f"README.md:{lineno}: {arg} is not shipped"


def test_make_clean_removes_what_runs_leave(tmp_path):
    """``make clean`` in a scratch copy of the Makefile (never in the repository: .venv is shared)."""
    if not shutil.which("make"):
        pytest.skip("make is not installed")
    (tmp_path / "Makefile").write_text((ROOT / "Makefile").read_text())
    left = [".venv/bin", ".hypothesis/examples", ".pytest_cache", "wspc_planner.egg-info",
            "benchmarks/out", "planner/__pycache__", "build"]
    for d in left:
        (tmp_path / d).mkdir(parents=True)
    for f in ("demo_route.prg", "demo_route.png", "demo_route.html"):
        (tmp_path / f).write_text("x")
    keep = tmp_path / "benchmarks" / "results.json"
    keep.write_text("{}")
    subprocess.run(["make", "-s", "clean"], cwd=tmp_path, check=True, capture_output=True)
    gone = [".venv", ".hypothesis", ".pytest_cache", "wspc_planner.egg-info", "benchmarks/out",
            "planner/__pycache__", "build", "demo_route.prg", "demo_route.png", "demo_route.html"]
    assert [p for p in gone if (tmp_path / p).exists()] == []
    assert keep.exists()

