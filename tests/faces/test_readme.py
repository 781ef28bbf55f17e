"""The README is the user's manual: its error table is the code's, its commands exist."""
from pathlib import Path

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
    import re

    monkeypatch.chdir(Path(__file__).resolve().parents[2])
    blocks = re.findall(r"```python\n(.*?)```", README, re.S)
    assert blocks
    scope: dict = {}
    for block in blocks:
        exec(compile(block, "README.md", "exec"), scope)  # noqa: S102 - our own manual
