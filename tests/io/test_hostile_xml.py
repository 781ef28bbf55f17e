"""Hostile and broken XML: every case gives its coded error, fast, never a crash."""
import os
import time

import numpy as np
import pytest

from planner.rules.validation import parse_xml, read_xml
from planner.model.errors import WspcError
from xml_helpers import SPEC_XML, line_of, linked_pair, set_xml, ws_xml

BILLION_LAUGHS = """<?xml version="1.0"?>
<!DOCTYPE lolz [
 <!ENTITY lol "lol">
 <!ENTITY lol2 "&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;">
 <!ENTITY lol3 "&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;">
 <!ENTITY lol9 "&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;">
]>
<workspace_set><workspace number="1" name="&lol9;"/></workspace_set>
"""


def code_of(text=None, path=None, **kw):
    with pytest.raises(WspcError) as ei:
        if path is not None:
            parse_xml(path, **kw)
        else:
            parse_xml("h.xml", text=text, **kw)
    return ei.value


def test_billion_laughs():
    t0 = time.process_time()
    e = code_of(BILLION_LAUGHS)
    assert e.code == 104 and e.line == 2
    assert time.process_time() - t0 < 2  # CPU s, bounded


def test_external_entity(tmp_path):
    secret = tmp_path / "secret.txt"
    secret.write_text("42")
    text = (f'<?xml version="1.0"?>\n<!DOCTYPE ws [<!ENTITY x SYSTEM "file://{secret}">]>\n'
            '<workspace_set>&x;</workspace_set>')
    assert code_of(text).code == 104


def test_external_dtd_and_parameter_entity():
    assert code_of('<!DOCTYPE workspace_set SYSTEM "http://example.com/x.dtd">'
                   '<workspace_set/>').code == 104
    assert code_of('<!DOCTYPE a [<!ENTITY % p SYSTEM "http://example.com/p">%p;]><a/>').code == 104


def test_undeclared_entity_reference():
    e = code_of(SPEC_XML.replace('name = "ToolCenter_pos"', 'name="&boom;"'))
    assert e.code == 104 and e.line == 2


def test_100_mb_file_fails_fast_without_reading(tmp_path):
    p = tmp_path / "huge.xml"
    with open(p, "wb") as fh:
        fh.truncate(100 * 2**20)  # sparse: no data written
    t0 = time.process_time()
    e = code_of(path=p)
    assert e.code == 101 and "104857600" in e.message and e.file == str(p)
    assert time.process_time() - t0 < 2  # CPU s: it must not read the file


def test_size_limit_is_an_option(tmp_path):
    p = tmp_path / "x.xml"
    p.write_text(linked_pair())
    assert code_of(path=p, max_bytes=100).code == 101
    assert code_of(linked_pair(), max_bytes=100).code == 101
    parse_xml(p)


@pytest.mark.skipif(not os.path.exists("/dev/zero"), reason="needs /dev/zero")
def test_endless_special_file_is_bounded():
    # was E101 (read up to the limit); issue 16: a device is refused before it is opened, E112
    t0 = time.process_time()
    assert code_of(path="/dev/zero", max_bytes=2**20).code == 112
    assert time.process_time() - t0 < 2  # CPU s, bounded


def test_missing_file_and_folder(tmp_path):
    e = code_of(path=tmp_path / "nope.xml")
    assert e.code == 100 and "nope.xml" in e.message
    assert code_of(path=tmp_path).code == 100


@pytest.mark.parametrize("cut", [10, 200, len(SPEC_XML) // 2, len(SPEC_XML) - 5])
def test_truncated_file(tmp_path, cut):
    p = tmp_path / "t.xml"
    p.write_text(SPEC_XML[:cut])
    e = code_of(path=p)
    assert e.code == 103 and e.line is not None


def test_empty_file():
    e = code_of("")
    assert e.code == 103 and "empty" in e.message
    assert code_of("   \n").code == 103


def test_binary_junk(tmp_path):
    p = tmp_path / "junk.xml"
    p.write_bytes(np.random.default_rng(3).bytes(4096))
    assert code_of(path=p).code == 102


def test_nul_byte_and_control_characters(tmp_path):
    p = tmp_path / "nul.xml"
    p.write_bytes(linked_pair().encode().replace(b"<dimensions", b"<dim\x00ensions", 1))
    e = code_of(path=p)
    assert e.code == 102 and e.line == 4
    e = code_of(linked_pair().replace('z="100"', 'z="1\x0700"', 1))
    assert e.code == 102 and "U+0007" in e.message and e.line == 4


def test_not_utf8(tmp_path):
    p = tmp_path / "latin.xml"
    p.write_bytes(set_xml(ws_xml(1, name="Stra\u00dfe")).encode("latin-1"))
    e = code_of(path=p)
    assert e.code == 102 and e.line == 2


def test_other_declared_encoding_refused():
    assert code_of('<?xml version="1.0" encoding="ISO-8859-1"?>' + linked_pair()).code == 102
    parse_xml("x", text='<?xml version="1.0" encoding="utf-8"?>' + linked_pair())


def test_bom_is_accepted(tmp_path):
    p = tmp_path / "bom.xml"
    p.write_bytes(b"\xef\xbb\xbf" + linked_pair().encode())
    assert len(parse_xml(p)) == 2


@pytest.mark.parametrize("value", ["NaN", "inf", "-Infinity", "1e308", "-1e10"])
def test_nan_inf_and_huge_numbers(value):
    e = code_of(set_xml(ws_xml(1, origin=(value, 0, 0, 0, 0, 0))))
    assert e.code == 204 and e.line == 3


def test_duplicate_attributes():
    text = linked_pair().replace('<dimensions x="100"', '<dimensions x="100" x="1"', 1)
    e = code_of(text)
    assert e.code == 109 and e.line == line_of(text, 'x="1"') and "'x'" in e.message
    text = linked_pair().replace('<workspace number="2"', '<workspace number="2"\n number="3"')
    e = code_of(text)
    assert e.code == 109 and e.line == line_of(text, 'number="3"') and "'number'" in e.message


def test_17_workspaces():
    text = set_xml(*(ws_xml(n) for n in range(1, 18)))
    e = code_of(text)
    assert e.code == 201 and e.line == line_of(text, 'number="17"')


@pytest.mark.parametrize("number, code", [("0", 202), ("-1", 202), ("1.5", 202), ("one", 107),
                                          ("", 107), ("0x1", 107), ("1 2", 107)])
def test_bad_indices(number, code):
    assert code_of(set_xml(ws_xml(number))).code == code


def test_unicode_names_accepted():
    text = set_xml(ws_xml(1, name="Greifer-Station Ü 工位 🤖 &amp; &lt;x&gt;"))
    w = parse_xml("u.xml", text=text)[1]
    assert w.name == "Greifer-Station Ü 工位 🤖 & <x>"


@pytest.mark.parametrize("old, new, missing", [
    ('<workspace number="1"', "<workspace", "number"),
    (' y="0" z="0" yaw', ' z="0" yaw', "y"),
    ('<tolerance radius="5"/>', "<tolerance/>", "radius"),
    ('<point ws_num="2"', "<point", "ws_num"),
])
def test_missing_attributes(old, new, missing):
    text = linked_pair().replace(old, new, 1)
    e = code_of(text)
    assert e.code == 106 and repr(missing) in e.message


@pytest.mark.parametrize("element", ["origin", "dimensions", "tolerance"])
def test_missing_elements(element):
    lines = [ln for ln in linked_pair().splitlines() if f"<{element}" not in ln]
    e = code_of("\n".join(lines))
    assert e.code == 106 and f"<{element}>" in e.message and "workspace 1" in e.message


@pytest.mark.parametrize("old, new, bad", [
    ("<tolerance", "<colour value='red'/><tolerance", "colour"),
    ("</workspace_set>", "<robot/></workspace_set>", "robot"),
    ('<point ws_num="2"', '<pt ws_num="2"', "pt"),
    ('<origin x="0" y="0" z="0" yaw="0" pitch="0" roll="0"/>',
     '<origin x="0" y="0" z="0" yaw="0" pitch="0" roll="0"><x/></origin>', "x"),
    ("<workspace number", '<ws:workspace xmlns:ws="urn:x" number="9"/><workspace number',
     "{urn:x}workspace"),
])
def test_unknown_elements(old, new, bad):
    text = linked_pair().replace(old, new, 1)
    e = code_of(text)
    assert e.code == 105 and f"<{bad}>" in e.message and e.line == line_of(text, new.split()[0][:6])


def test_unknown_attribute():
    text = linked_pair().replace("<tolerance", '<tolerance units="inch"', 1)
    e = code_of(text)
    assert e.code == 108 and "'units'" in e.message and e.line == line_of(text, "units")


def test_duplicate_element():
    text = linked_pair().replace("<tolerance", '<tolerance radius="2"/><tolerance', 1)
    e = code_of(text)
    assert e.code == 110 and "<tolerance> appears twice" in e.message


@pytest.mark.parametrize("text", ["<workspaces/>", "<workspace number='1'/>", "<x:workspace_set xmlns:x='u'/>"])
def test_wrong_root(text):
    assert code_of(text).code == 111


@pytest.mark.parametrize("attr, value", [("x", "abc"), ("y", "1,5"), ("z", "12mm"), ("yaw", "")])
def test_wrong_types(attr, value):
    text = linked_pair().replace(f'{attr}="0"', f'{attr}="{value}"', 1)
    e = code_of(text)
    assert e.code == 107 and repr(value) in e.message and e.line == 3


def test_deep_nesting_is_an_error_not_a_crash():
    text = "<workspace_set>" + "<a>" * 50000 + "</a>" * 50000 + "</workspace_set>"
    assert code_of(text).code == 105


def test_many_errors_are_all_listed():
    text = set_xml(*(ws_xml(n, tol=0) for n in range(1, 40)))
    wset, errors = read_xml("h.xml", text=text)
    assert len(wset) == 39 and len(errors) == 40  # 39 tolerances + rule 1
