"""Hostile numbers (issue 16): what Python's float()/int() accept but the controller would refuse,
and numbers that once crashed a command (exit 4). Each reproduced the defect before the fix."""
from __future__ import annotations

from pathlib import Path

import pytest

from planner.cli import main, parse_workspace_numbers
from planner.io.mcbasic import parse_location
from planner.model.errors import WspcError
from planner.rules.validation import parse_xml
from tests.xml_helpers import linked_pair

ROOT = Path(__file__).resolve().parents[2]
SPEC = str(ROOT / "configs" / "spec_example.xml")


def _code(fn, *a, **kw) -> int:
    with pytest.raises(WspcError) as ei:
        fn(*a, **kw)
    return ei.value.code


@pytest.mark.parametrize("digits", ["１００", "١٠٠"])
def test_xml_full_width_and_arabic_indic_digits_are_e107(tmp_path, digits):
    text = linked_pair()
    assert 'x="100"' in text
    p = tmp_path / "set.xml"
    p.write_text(text.replace('x="100"', f'x="{digits}"', 1), encoding="utf-8")
    assert _code(parse_xml, p) == 107


@pytest.mark.parametrize("digits", ["１００", "١٠٠"])
def test_start_location_full_width_digits_are_refused(digits):
    assert _code(parse_location, f"#{{{digits},0,0,0,180,0}}") == 405


def test_start_with_angle_1e308_is_a_coded_error_not_exit_4(capsys):
    assert _code(parse_location, "#{500,0,0,1e308,0,0}") == 406
    code = main(["route", SPEC, "--start", "#{50,50,50,1e308,0,0}", "--to-ws", "2"])
    out, err = capsys.readouterr()
    assert code == 2 and "E406" in err and "Traceback" not in out + err


@pytest.mark.parametrize("text", ["１,2", "1,٢", "1_0"])
def test_active_full_width_digits_are_refused(text):
    assert _code(parse_workspace_numbers, text, "--active", 504) == 504


def test_cli_active_full_width_is_exit_2(capsys):
    code = main(["route", SPEC, "--from-ws", "1", "--to-ws", "2", "--active", "１,2"])
    out, err = capsys.readouterr()
    assert code == 2 and "E504" in err


def test_toml_integer_of_5000_digits_is_e301(tmp_path):
    from planner.rules.validation import read_cell
    p = tmp_path / "cell.toml"
    p.write_text(f'[cell]\nworkspaces = "{SPEC}"\nname = "x"\nbig = {"1" * 5000}\n')
    assert _code(read_cell, p) == 301


def test_program_with_a_15_mb_line_is_e407_before_parsing(tmp_path):
    from planner.io.mcbasic import read_program
    p = tmp_path / "long.prg"
    p.write_text("Program\n' " + "x" * (15 * 2**20) + "\nEnd Program\n")
    with pytest.raises(WspcError) as ei:
        read_program(p)
    assert ei.value.code == 407 and ei.value.line == 2
