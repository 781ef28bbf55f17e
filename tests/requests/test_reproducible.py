"""Issue 13 item 3 end to end: the same request gives byte-identical --json output in one
process and in fresh processes (batch local == Ray == CLI is tests/requests/test_batch_rows.py)."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

from planner.cli import main

ROOT = Path(__file__).resolve().parents[2]
SPEC = str(ROOT / "configs" / "spec_example.xml")
UR5 = str(ROOT / "configs" / "ur5_cell.toml")
BLOCKED = str(ROOT / "configs" / "ur5_cell_blocked.toml")
QUERIES = {
    "tcp": ["route", SPEC, "--from-ws", "2", "--to-ws", "1"],
    "robot": ["route", UR5, "--from-ws", "1", "--to-ws", "3", "--joint-path"],
    "validate": ["validate", UR5],
}
BLOCKED_QUERY = ["route", BLOCKED, "--start", "#{416.46,281.568,0,0,180,0}",
                 "--goal", "#{349.61,361.236,0,0,180,0}"]


def in_process(capsys, argv) -> str:
    main([*argv, "--json"])
    return capsys.readouterr().out


def fresh(argv) -> str:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    r = subprocess.run([sys.executable, "-c", "from planner.cli import entry; entry()", *argv, "--json"],
                       env=env, capture_output=True, text=True)
    return r.stdout


@pytest.mark.parametrize("name", sorted(QUERIES))
def test_same_bytes_in_one_process_and_in_fresh_ones(capsys, name):
    argv = QUERIES[name]
    first = in_process(capsys, argv)
    assert first.startswith('{"kind"')
    assert [in_process(capsys, argv) for _ in range(2)] == [first] * 2
    # One fresh process against the in-process answers: nothing carried over from a process's
    # history (three fresh ones agree on the blocked cell's detour below).
    assert fresh(argv) == first


def test_blocked_cell_query_gives_one_program_in_three_fresh_processes():
    outs = [fresh(BLOCKED_QUERY) for _ in range(3)]
    assert outs[0].startswith('{"kind"') and outs == [outs[0]] * 3
