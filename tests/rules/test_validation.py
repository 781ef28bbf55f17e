"""validation: one test per rule of the spec; each checks the code, the message and the line."""
import pytest

from planner.rules.validation import parse_xml, read_xml
from planner.model.errors import WspcError
from planner.rules.validation import check, validate
from planner.model.workspace import LinkPoint, Workspace, WorkspaceSet
from xml_helpers import line_of, linked_pair, set_xml, ws_xml


def errors_of(text, **options):
    return read_xml("t.xml", text=text, **options)[1]


def only(text, code):
    errs = errors_of(text)
    assert [e.code for e in errs] == [code], [str(e) for e in errs]
    e = errs[0]
    assert e.file == "t.xml"
    return e


def test_valid_pair_has_no_errors():
    assert errors_of(linked_pair()) == []


def test_rule_1_at_most_16_workspaces():
    text = set_xml(*(ws_xml(n, origin=(200 * n, 0, 0, 0, 0, 0)) for n in range(1, 18)))
    e = only(text, 201)
    assert "17 workspaces" in e.message and "16" in e.message and "workspace 17" in e.message
    assert e.line == line_of(text, 'number="17"')
    # relaxable for design studies
    assert read_xml("t.xml", text=text, max_workspaces=17)[1] == []
    assert errors_of(set_xml(*(ws_xml(n) for n in range(1, 17)))) == []


@pytest.mark.parametrize("number", ["0", "-3", "1.5", "2.0", "nan"])
def test_rule_2_indices_are_positive_integers(number):
    text = set_xml(ws_xml(number))
    e = only(text, 202)
    assert "positive integer" in e.message and "rule 2" in e.message
    assert e.line == line_of(text, "<workspace ")


def test_rule_2_indices_fit_the_get_index_bitmask():
    # 3 workspaces, but one numbered 17: WSPC_GET_INDEX has no bit for it.
    text = set_xml(ws_xml(1), ws_xml(2, origin=(300, 0, 0, 0, 0, 0)),
                   ws_xml(17, origin=(600, 0, 0, 0, 0, 0)))
    e = only(text, 202)
    assert "17 is above 16" in e.message and e.workspace == 17
    assert e.line == line_of(text, 'number="17"')
    # Relaxed for design studies, the same set is valid.
    assert errors_of(text, max_workspaces=1000) == []


def test_rule_2_unique_indices():
    text = set_xml(ws_xml(1), ws_xml(2), ws_xml(1, origin=(500, 0, 0, 0, 0, 0)))
    e = only(text, 203)
    assert "workspace number 1 is used twice" in e.message
    first = line_of(text, 'number="1"')
    assert f"first at line {first}" in e.message
    assert e.line == line_of(text, 'number="1"', 1) and e.workspace == 1


def test_rule_8_ws_num_names_a_workspace_of_the_set():
    text = set_xml(ws_xml(1, exits=[(7, 100, 50, 50)]))
    e = only(text, 207)
    assert "workspace 1 exit point (ws_num=7) at (100, 50, 50)" in e.message
    assert "names no workspace" in e.message and e.line == line_of(text, 'ws_num="7"')


def test_rule_8_point_does_not_name_its_own_workspace():
    text = set_xml(ws_xml(1, entries=[(1, 0, 50, 50)]))
    e = only(text, 208)
    assert "workspace 1 entry point (ws_num=1) at (0, 50, 50)" in e.message
    assert e.line == line_of(text, 'ws_num="1"')


@pytest.mark.parametrize("ws_num", ["0", "-2", "1.5"])
def test_rule_8_ws_num_is_a_positive_integer(ws_num):
    text = set_xml(ws_xml(1, exits=[(ws_num, 100, 50, 50)]), ws_xml(2))
    e = only(text, 215)
    assert "workspace 1 exit point" in e.message and e.line == line_of(text, "<point")


def test_rule_8_exit_needs_the_matching_entry():
    text = set_xml(ws_xml(1, exits=[(2, 100, 50, 50)]), ws_xml(2, origin=(200, 0, 0, 0, 0, 0)))
    e = only(text, 211)
    assert "workspace 1 exit point (ws_num=2) at (100, 50, 50)" in e.message
    assert "exit 1 -> 2 has no entry point in workspace 2 with ws_num=1" in e.message
    assert e.line == line_of(text, 'ws_num="2"') and e.workspace == 1 and e.point == "exit"


def test_rule_8_entry_needs_the_matching_exit():
    text = set_xml(ws_xml(1), ws_xml(2, origin=(200, 0, 0, 0, 0, 0), entries=[(1, 0, 50, 50)]))
    e = only(text, 212)
    assert "workspace 2 entry point (ws_num=1) at (0, 50, 50)" in e.message
    assert "entry 1 -> 2 has no exit point in workspace 1 with ws_num=2" in e.message
    assert e.line == line_of(text, 'ws_num="1"')


@pytest.mark.parametrize("local, where", [((50, 50, 50), "inside"), ((150, 50, 50), "outside"),
                                          ((100.001, 50, 50), "outside")])
def test_rule_10_points_on_surface(local, where):
    text = set_xml(ws_xml(1, exits=[(2, *local)]), ws_xml(2, entries=[(1, 0, 0, 0)]))
    e = only(text, 206)
    assert "rule 10" in e.message and "workspace 1 exit point (ws_num=2)" in e.message
    assert where in e.message and e.line == line_of(text, 'ws_num="2"')


def test_rule_10_surface_tolerance_is_relative_to_the_box():
    # 1e-6 of the largest side (1000 mm -> 1e-3 mm) counts as on the surface
    ok = set_xml(ws_xml(1, dims=(1000, 10, 10), exits=[(2, 500, 5, 10.0009)]),
                 ws_xml(2, entries=[(1, 0, 0, 0)]))
    assert errors_of(ok) == []
    bad = ok.replace("10.0009", "10.0011")
    assert only(bad, 206).workspace == 1
    # corners and edges are on the surface
    assert errors_of(set_xml(ws_xml(1, exits=[(2, 0, 0, 0)]), ws_xml(2, entries=[(1, 100, 100, 100)]))) == []


@pytest.mark.parametrize("tol", ["0", "-5"])
def test_rule_11_tolerance_positive(tol):
    text = set_xml(ws_xml(3, tol=tol))
    e = only(text, 213)
    assert "rule 11" in e.message and "workspace 3" in e.message and "tolerance" in e.message
    assert e.line == line_of(text, "<tolerance")


def test_rule_12_one_path_per_pair_exit():
    text = set_xml(ws_xml(1, exits=[(2, 100, 50, 50), (2, 100, 20, 20)]),
                   ws_xml(2, origin=(200, 0, 0, 0, 0, 0), entries=[(1, 0, 50, 50)]))
    e = only(text, 209)
    assert "workspace 1 exit point (ws_num=2) at (100, 20, 20)" in e.message
    assert "second exit point for the path 1 -> 2" in e.message
    assert e.line == line_of(text, 'ws_num="2"', 1)


def test_rule_12_one_path_per_pair_entry():
    text = set_xml(ws_xml(1, exits=[(2, 100, 50, 50)]),
                   ws_xml(2, origin=(200, 0, 0, 0, 0, 0), entries=[(1, 0, 50, 50), (1, 0, 0, 0)]))
    e = only(text, 210)
    assert "workspace 2 entry point (ws_num=1) at (0, 0, 0)" in e.message
    assert "second entry point for the path 1 -> 2" in e.message
    assert e.line == line_of(text, 'ws_num="1"', 1)


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "1e308", "1e999", "1000000001"])
def test_numbers_are_finite(value):
    text = set_xml(ws_xml(1, origin=(0, value, 0, 0, 0, 0)))
    e = only(text, 204)
    assert "workspace 1" in e.message and "origin" in e.message and "y=" in e.message
    assert e.line == line_of(text, "<origin")
    e = only(set_xml(ws_xml(1, exits=[(2, 100, value, 0)]), ws_xml(2, entries=[(1, 0, 0, 0)])), 204)
    assert "workspace 1 exit point (ws_num=2)" in e.message
    assert only(set_xml(ws_xml(1, tol=value)), 204).line == 5


@pytest.mark.parametrize("dims", [(0, 10, 10), (10, -1, 10)])
def test_dimensions_positive(dims):
    text = set_xml(ws_xml(1, dims=dims))
    e = only(text, 205)
    assert "workspace 1: dimensions must be positive" in e.message
    assert e.line == line_of(text, "<dimensions")


def test_empty_set():
    e = only("<workspace_set/>", 214)
    assert "no workspace" in e.message


def test_all_violations_are_reported_in_line_order():
    text = set_xml(ws_xml(1, tol=0, exits=[(9, 50, 50, 50)]), ws_xml(1, dims=(1, 0, 1)))
    errs = errors_of(text)
    assert {e.code for e in errs} == {213, 207, 206, 203, 205}
    assert [e.line for e in errs] == sorted(e.line for e in errs)
    with pytest.raises(WspcError) as ei:
        parse_xml("t.xml", text=text)
    assert ei.value.code == errs[0].code and ei.value.line == errs[0].line


def test_validate_and_check_on_a_model_built_in_code():
    w1 = Workspace(1, (0, 0, 0, 0, 0, 0), (10, 10, 10), 1,
                   exit_points=(LinkPoint("exit", 2, (10, 5, 5)),), line=3)
    w2 = Workspace(2, (20, 0, 0, 0, 0, 0), (10, 10, 10), 1,
                   entry_points=(LinkPoint("entry", 1, (0, 5, 5)),))
    ok = WorkspaceSet((w1, w2))
    assert validate(ok) == [] and check(ok) is ok
    bad = WorkspaceSet((w1, Workspace(2, (20, 0, 0, 0, 0, 0), (10, 10, 10), 1)))
    errs = validate(bad)
    assert [(e.code, e.line) for e in errs] == [(211, None)]
    with pytest.raises(WspcError) as ei:
        check(bad)
    assert ei.value.code == 211 and ei.value.workspace == 1
