"""controller_xml: the spec's format, round trips, recorded lines."""
import os
from pathlib import Path

import pytest
from hypothesis import given, strategies as st

from planner.io.workspace_xml import format_number, to_xml_string, write_xml

from planner.rules.validation import parse_xml, read_xml
from planner.model.errors import WspcError
from planner.model.workspace import LinkPoint, Workspace, WorkspaceSet
from xml_helpers import SPEC_XML, line_of, linked_pair, set_xml, ws_xml

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def test_spec_xml_example_parses_exactly():
    wset, errors = read_xml("spec.xml", text=SPEC_XML)
    w = wset[1]
    assert w.name == "ToolCenter_pos"
    assert w.origin == (450, -50, -50, 0, 0, 0)
    assert w.dimensions == (100, 100, 100) and w.tolerance == 5
    assert w.entry_points == (LinkPoint("entry", 3, (0, 0, 50)),)
    assert w.exit_points == (LinkPoint("exit", 2, (0, 100, 50)),)
    assert w.line == 2 and w.entry_points[0].line == 6 and w.exit_points[0].line == 9
    # alone, its points name workspaces 2 and 3 that the one-workspace excerpt lacks
    assert [e.code for e in errors] == [207, 207]
    with pytest.raises(WspcError) as ei:
        parse_xml("spec.xml", text=SPEC_XML)
    assert ei.value.code == 207 and ei.value.line == 6 and ei.value.file == "spec.xml"


def test_spec_example_config_contains_the_spec_workspace_verbatim():
    full = parse_xml(CONFIGS / "spec_example.xml")
    alone = parse_xml("spec.xml", text=SPEC_XML, validate=False)
    assert full[1] == alone[1]
    assert [(k.src, k.dst) for k in full.links] == [(1, 2), (2, 3), (3, 1), (3, 2)]


def test_optional_attributes_and_elements_default():
    text = set_xml('<workspace number="4"><origin x="1" y="2" z="3"/>'
                   '<dimensions x="1" y="2" z="3"/><tolerance radius="1"/></workspace>')
    w = parse_xml("t.xml", text=text)[4]
    assert w.origin == (1, 2, 3, 0, 0, 0) and w.name == ""
    assert w.entry_points == () and w.exit_points == ()


def test_children_in_any_order_and_blank_numbers():
    text = set_xml('<workspace number=" 1 "><tolerance radius="2.5e0"/>'
                   '<dimensions x="+1" y=".5" z="3."/><origin x="-0" y="1E2" z="0"/></workspace>')
    w = parse_xml("t.xml", text=text)[1]
    assert w.dimensions == (1, 0.5, 3) and w.origin[:3] == (0, 100, 0) and w.tolerance == 2.5


@pytest.mark.parametrize("name", ["spec_example.xml", "intersecting.xml"])
def test_round_trip_configs(tmp_path, name):
    a = parse_xml(CONFIGS / name)
    out = tmp_path / name
    write_xml(a, out)
    assert parse_xml(out) == a
    assert to_xml_string(parse_xml(out)) == out.read_text(encoding="utf-8")


def test_format_number_is_shortest_round_trip():
    assert format_number(5.0) == "5"
    assert format_number(0.1) == "0.1"
    assert format_number(-50.0) == "-50"
    assert format_number(1e16) == "1e+16"
    assert format_number(7) == "7"
    assert float(format_number(0.1 + 0.2)) == 0.1 + 0.2


def test_write_is_atomic_and_reports_bad_folder(tmp_path):
    wset = parse_xml(CONFIGS / "spec_example.xml")
    with pytest.raises(WspcError) as ei:
        write_xml(wset, tmp_path / "missing" / "x.xml")
    assert ei.value.code == 100
    target = tmp_path / "x.xml"
    target.write_text("old")
    write_xml(wset, target)
    assert parse_xml(target) == wset
    assert os.listdir(tmp_path) == ["x.xml"]  # no temporary file left


def test_names_with_markup_and_unicode_round_trip():
    w = Workspace(1, (0, 0, 0, 0, 0, 0), (1, 1, 1), 1, name='a<b>&"c"\n\tÜ 工位 🤖')
    s = WorkspaceSet((w,))
    assert parse_xml("x", text=to_xml_string(s)) == s


# -- hypothesis round trip over random sets --------------------------------------------------------
finite = st.floats(allow_nan=False, allow_infinity=False)
xml_text = st.text(st.characters(min_codepoint=0x20, blacklist_categories=("Cs",),
                                 blacklist_characters="\ufffe\uffff",
                                 whitelist_characters="\t\n\r"), max_size=12)
point = st.tuples(st.integers(1, 40), finite, finite, finite)


@st.composite
def workspace_sets(draw):
    numbers = draw(st.lists(st.integers(1, 10**6), min_size=1, max_size=6, unique=True))
    out = []
    for n in numbers:
        out.append(Workspace(
            n, tuple(draw(finite) for _ in range(6)), tuple(draw(finite) for _ in range(3)),
            draw(finite),
            tuple(LinkPoint("entry", j, (x, y, z)) for j, x, y, z in draw(st.lists(point, max_size=3))),
            tuple(LinkPoint("exit", j, (x, y, z)) for j, x, y, z in draw(st.lists(point, max_size=3))),
            draw(xml_text)))
    return WorkspaceSet(tuple(out), draw(st.sampled_from(["zyx", "xyz"])))


@given(workspace_sets())
def test_round_trip_random_sets(wset):
    text = to_xml_string(wset)
    back = parse_xml("rt.xml", text=text, convention=wset.convention, validate=False)
    assert back == wset
    assert to_xml_string(back) == text


# -- lines -------------------------------------------------------------------------------------------
def test_lines_of_elements_are_recorded():
    text = linked_pair()
    wset = parse_xml("t.xml", text=text)
    assert wset[2].line == line_of(text, 'number="2"')
    assert wset[2].entry_points[0].line == line_of(text, 'ws_num="1"')
    assert wset[2].exit_points[0].line == line_of(text, 'ws_num="1"', 1)


def test_attribute_error_line_in_a_multi_line_tag():
    text = set_xml('<workspace number="1">\n<origin\n x="0"\n y="0"\n z="oops"/>\n'
                   '<dimensions x="1" y="1" z="1"/><tolerance radius="1"/></workspace>')
    with pytest.raises(WspcError) as ei:
        parse_xml("t.xml", text=text)
    assert ei.value.code == 107 and ei.value.line == line_of(text, 'z="oops"')
    assert "z='oops'" in ei.value.message and "workspace 1" in ei.value.message


def test_unknown_attribute_line_in_a_multi_line_tag():
    text = set_xml(ws_xml(1).replace('<dimensions x="100"', '<dimensions\n\n colour="red" x="100"'))
    with pytest.raises(WspcError) as ei:
        parse_xml("t.xml", text=text)
    assert ei.value.code == 108 and ei.value.line == line_of(text, "colour")


def test_validation_error_lines_point_at_the_element():
    text = set_xml(ws_xml(1, dims=(100, -1, 100)))
    _, errors = read_xml("t.xml", text=text)
    assert [(e.code, e.line) for e in errors] == [(205, line_of(text, "<dimensions"))]
    text = set_xml(ws_xml(1, tol=0))
    _, errors = read_xml("t.xml", text=text)
    assert [(e.code, e.line) for e in errors] == [(213, line_of(text, "<tolerance"))]


def test_file_name_is_in_every_error(tmp_path):
    p = tmp_path / "bad.xml"
    p.write_text(set_xml(ws_xml(1, tol=-1)))
    with pytest.raises(WspcError) as ei:
        parse_xml(p)
    assert ei.value.file == str(p) and str(p) in str(ei.value)


def test_convention_is_recorded_and_checked():
    assert parse_xml("t", text=linked_pair(), convention="xyz").convention == "xyz"
    with pytest.raises(WspcError) as ei:
        parse_xml("t", text=linked_pair(), convention="zxz")
    assert ei.value.code == 305
