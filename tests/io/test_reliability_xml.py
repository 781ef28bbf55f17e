"""Reliability of reading workspace sets and cells (issue 8).

* round trip: parse(write(set)) == set on random valid cells from tests/strategies.py;
* fuzz: byte-level mutations of valid XML and TOML files (flips, truncations, insertions of
  DOCTYPEs, entities, NUL, huge numbers, ...) only ever give a WorkspaceSet / Cell or a
  WspcError with a declared code, in bounded time;
* hostile files the library tests (test_hostile_xml.py) check in-process are also run through
  the CLI (``wspc validate``: exit 2, one ``error E<code>`` line, no traceback), with time and
  memory bounds; plus the cases that file lacks (quadratic blowup, bombs behind a cell file,
  UTF-16, a file just under the size limit, unicode file names, ...).
"""
from __future__ import annotations

import os
import re
import resource
import shutil
import tempfile
import time
import tracemalloc
from pathlib import Path

import pytest
from hypothesis import event, given, note, settings
from hypothesis import strategies as st

from planner.model.cell import Cell
from planner.rules.validation import load_cell
from planner.cli import main
from planner.io.workspace_xml import to_xml_string, write_xml
from planner.rules.validation import parse_xml
from planner.model.errors import CODES, WspcError
from planner.model.workspace import WorkspaceSet
from strategies import cells
from xml_helpers import SPEC_XML, linked_pair, set_xml, ws_xml

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
SPEC_EXAMPLE = (CONFIGS / "spec_example.xml").read_text(encoding="utf-8")
UR5_CELL = (CONFIGS / "ur5_cell.toml").read_text(encoding="utf-8")
#: Time bounds are CPU seconds of this process (time.process_time), so that other jobs on a
#: busy machine cannot make them flaky; a hang or a blowup still fails them.
PER_EXAMPLE_S = 2.0


# -- round trip -------------------------------------------------------------------------------------
@given(cells(max_size=16))
def test_parse_of_write_is_identity_on_random_valid_cells(cell):
    wset = cell.wset
    text = to_xml_string(wset)
    back = parse_xml("rt.xml", text=text, convention=cell.convention)  # validated too
    assert back == wset
    assert to_xml_string(back) == text
    event(f"placements: {sorted(set(cell.kinds))}")


@settings(max_examples=25)
@given(cells(max_size=6))
def test_write_xml_then_read_file_is_identity(cell):
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "ws.xml"
        write_xml(cell.wset, p)
        assert parse_xml(p, convention=cell.convention) == cell.wset
        assert os.listdir(d) == ["ws.xml"]


# -- fuzz: byte mutations ------------------------------------------------------------------------------
SNIPPETS = [
    b'<!DOCTYPE workspace_set [<!ENTITY a "b">]>', b"<!DOCTYPE x SYSTEM 'file:///etc/passwd'>",
    b'<!ENTITY % p SYSTEM "http://example.com/p">%p;', b"&", b"&a;", b"&amp;", b"&#0;", b"&#x41;",
    b"&#1114112;", b"\x00", b"\xff\xfe", b"\xef\xbb\xbf", b"\xc3", b"\r", b"\t", b"<", b">", b'"',
    b"'", b"=", b"/>", b"</workspace>", b"<workspace number='2'>", b"<point ws_num='1' x='0'/>",
    b"<![CDATA[x]]>", b"<!--", b"-->", b"<?pi x?>", b"<?xml version='1.0' encoding='latin-1'?>",
    b"1e308", b"-1e308", b"1e400", b"nan", b"-inf", b"Infinity", b"0", b"-1", b"0.5", b"1e-320",
    b"9" * 400, b"xmlns:a='u'", b" a:x='1'", b"\xe5\xb7\xa5\xe4\xbd\x8d", b"\xf0\x9f\xa4\x96",
]


@st.composite
def mutated(draw, base: bytes, snippets=SNIPPETS, max_ops: int = 4):
    """``base`` with 1..max_ops random edits; positions drawn as fractions of the length."""
    data = bytearray(base)
    ops = draw(st.lists(st.sampled_from(["flip", "byte", "truncate", "insert", "delete", "dup",
                                         "value", "value", "value"]),
                        min_size=1, max_size=max_ops))
    for op in ops:
        n = len(data)
        pos = int(draw(st.floats(0, 1)) * n) if n else 0
        pos = min(pos, max(n - 1, 0))
        if op == "flip" and n:
            data[pos] ^= 1 << draw(st.integers(0, 7))
        elif op == "byte" and n:
            data[pos] = draw(st.integers(0, 255))
        elif op == "truncate":
            del data[pos:]
        elif op == "insert":
            data[pos:pos] = draw(st.sampled_from(snippets))
        elif op == "delete":
            del data[pos:pos + draw(st.integers(1, 40))]
        elif op == "dup":
            chunk = data[pos:pos + draw(st.integers(1, 200))]
            data[pos:pos] = chunk * draw(st.integers(1, 3))
        elif op == "value":
            # Replace one quoted value (an attribute, a TOML string or number) by a hostile one.
            spans = [m.span(m.lastindex) for m in _VALUE.finditer(bytes(data))]
            if spans:
                a, b = draw(st.sampled_from(spans))
                data[a:b] = draw(st.sampled_from(VALUES))
    return bytes(data)


_VALUE = re.compile(rb'"([^"]*)"|= *([-+0-9.e]+)')
VALUES = [b"", b"0", b"-0", b"1", b"-1", b"17", b"0.5", b"1e-320", b"1e308", b"-1e308", b"1e400",
          b"nan", b"NaN", b"inf", b"-Infinity", b" 5 ", b"5mm", b"1,5", b"0x10", b"9" * 400,
          b"2", b"3", b"\xc3\xa9", b"&amp;", b"&#0;", b"&x;", b"<", b'"', rb"\u0000"]


XML_BASES = [SPEC_EXAMPLE.encode(), SPEC_XML.encode(), linked_pair().encode()]


def _xml_outcome(call):
    """Run ``call``; the outcome must be a WorkspaceSet or a declared WspcError, in time."""
    t0 = time.process_time()
    try:
        out = call()
    except WspcError as err:
        assert err.code in CODES, err
        out = err
    dt = time.process_time() - t0
    assert dt < PER_EXAMPLE_S, f"took {dt:.2f} s"
    if isinstance(out, WspcError):
        event(f"E{out.code}")
        note(str(out))
    else:
        assert isinstance(out, WorkspaceSet), type(out)
        event("accepted")
        # What is accepted is a valid set, and writes back to itself.
        assert parse_xml("again.xml", text=to_xml_string(out), convention=out.convention) == out
    return out


@given(st.sampled_from(XML_BASES).flatmap(mutated))
def test_fuzz_mutated_xml_text(data):
    text = data.decode("utf-8", "surrogateescape")  # lone surrogates for undecodable bytes
    _xml_outcome(lambda: parse_xml("fuzz.xml", text=text))


@given(st.sampled_from(XML_BASES).flatmap(mutated))
def test_fuzz_mutated_xml_file(data):
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "fuzz.xml"
        p.write_bytes(data)
        _xml_outcome(lambda: parse_xml(p))


@settings(max_examples=50)
@given(st.binary(max_size=2000))
def test_fuzz_arbitrary_bytes(data):
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "junk.xml"
        p.write_bytes(data)
        _xml_outcome(lambda: parse_xml(p))


TOML_SNIPPETS = [b"[", b"]", b"{", b"}", b'"', b"'''", b'"""', b"\\u0000", b"\\", b"nan", b"inf",
                 b"-inf", b"1e308", b"1e400", b"9" * 400, b"= 1", b"= true", b"=", b",", b"#",
                 b"\n[cell]\n", b"\n[robot]\n", b"\n[[obstacles]]\n", b"\n[[tool]]\n",
                 b"\nfoo = 1\n", b"\x00", b"\xff", b"\r", b"\n", b"[[[[[[[[", b"]]]]]]]]",
                 b'"../../nowhere.xml"', b'"spec_example.xml"', b"1979-05-27T07:32:00Z",
                 b"0x1F", b"1_000", b"\xe5\xb7\xa5"]


@given(mutated(UR5_CELL.encode(), TOML_SNIPPETS))
def test_fuzz_mutated_cell_toml(data):
    with tempfile.TemporaryDirectory() as d:
        shutil.copy(CONFIGS / "spec_example.xml", Path(d) / "spec_example.xml")
        p = Path(d) / "cell.toml"
        p.write_bytes(data)
        t0 = time.process_time()
        try:
            out = load_cell(p)
        except WspcError as err:
            assert err.code in CODES, err
            event(f"E{err.code}")
            note(str(err))
        else:
            assert isinstance(out, Cell)
            event("accepted")
        assert time.process_time() - t0 < PER_EXAMPLE_S


# -- hostile files, library and CLI -------------------------------------------------------------------
def _laughs(levels: int = 9) -> bytes:
    ents = ['<!ENTITY lol0 "lol">']
    ents += [f'<!ENTITY lol{i} "' + f"&lol{i - 1};" * 10 + '">' for i in range(1, levels + 1)]
    return ('<?xml version="1.0"?>\n<!DOCTYPE workspace_set [\n' + "\n".join(ents) + "\n]>\n"
            f'<workspace_set><workspace number="1" name="&lol{levels};"/></workspace_set>\n').encode()


def _quadratic(size: int = 100_000, refs: int = 10_000) -> bytes:
    # One big entity referenced many times: linear text, quadratic expansion (no nesting).
    return ('<?xml version="1.0"?>\n<!DOCTYPE workspace_set [<!ENTITY a "' + "x" * size + '">]>\n'
            '<workspace_set><workspace number="1" name="' + "&a;" * refs + '"/></workspace_set>\n'
            ).encode()


def _spec_with(old: str, new: str) -> bytes:
    assert old in SPEC_EXAMPLE
    return SPEC_EXAMPLE.replace(old, new, 1).encode()


HOSTILE = {
    # name: (file bytes, expected code)
    "billion_laughs": (_laughs(), 104),
    "quadratic_blowup": (_quadratic(), 104),
    "external_entity": (b'<?xml version="1.0"?>\n<!DOCTYPE ws [<!ENTITY x SYSTEM '
                        b'"file:///etc/passwd">]>\n<workspace_set>&x;</workspace_set>', 104),
    "external_dtd": (b'<!DOCTYPE workspace_set SYSTEM "http://example.com/x.dtd">'
                     b"<workspace_set/>", 104),
    "parameter_entity": (b'<!DOCTYPE a [<!ENTITY % p SYSTEM "http://example.com/p">%p;]><a/>', 104),
    "internal_dtd_without_entities": (b"<!DOCTYPE workspace_set []>" + SPEC_XML.encode(), 104),
    "undeclared_entity": (SPEC_XML.replace("ToolCenter_pos", "&boom;").encode(), 104),
    "truncated_half": (SPEC_EXAMPLE.encode()[:len(SPEC_EXAMPLE) // 2], 103),
    "truncated_last_byte": (SPEC_EXAMPLE.encode().rstrip()[:-1], 103),
    "binary_junk": (bytes(range(256)) * 16, 102),
    "utf16_with_bom": (b"\xff\xfe" + SPEC_XML.encode("utf-16-le"), 102),
    "nul_inside": (SPEC_XML.encode().replace(b"<tolerance", b"<tol\x00erance"), 102),
    "nan_origin": (_spec_with('x="450"', 'x="NaN"'), 204),
    "inf_dimension": (_spec_with('<dimensions x="100"', '<dimensions x="inf"'), 204),
    "1e308_tolerance": (_spec_with('radius="5"', 'radius="1e308"'), 204),
    "1e400_point": (_spec_with('x="0" y="0" z="50"', 'x="1e400" y="0" z="50"'), 204),
    "duplicate_attribute": (_spec_with('<origin x="450"', '<origin x="450" x="451"'), 109),
    "17_workspaces": (set_xml(*(ws_xml(n, origin=(200 * n, 0, 0, 0, 0, 0))
                                for n in range(1, 18))).encode(), 201),
    "index_0": (set_xml(ws_xml(0)).encode(), 202),
    "index_negative": (set_xml(ws_xml(-3)).encode(), 202),
    "index_fraction": (set_xml(ws_xml("2.5")).encode(), 202),
    "deep_nesting": (b"<workspace_set>" + b"<a>" * 50000 + b"</a>" * 50000 + b"</workspace_set>",
                     105),
    "empty": (b"", 103),
}


def _cli(capsys, path):
    t0 = time.process_time()
    rc = main(["validate", str(path)])
    dt = time.process_time() - t0
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return rc, out, err, dt


@pytest.mark.parametrize("name", sorted(HOSTILE))
def test_hostile_file_code_and_cli(name, tmp_path, capsys):
    data, code = HOSTILE[name]
    p = tmp_path / f"{name}.xml"
    p.write_bytes(data)
    t0 = time.process_time()
    with pytest.raises(WspcError) as ei:
        parse_xml(p)
    assert ei.value.code == code, str(ei.value)
    assert ei.value.file == str(p)
    assert time.process_time() - t0 < 1.0
    rc, out, err, dt = _cli(capsys, p)
    assert rc == 2
    assert err.startswith(f"error E{code}: "), err
    assert out == "" and dt < 2.0


@pytest.mark.parametrize("name, limit_mb", [("billion_laughs", 5), ("quadratic_blowup", 20)])
def test_entity_bombs_use_bounded_memory(name, limit_mb):
    text = HOSTILE[name][0].decode()
    tracemalloc.start()
    try:
        with pytest.raises(WspcError) as ei:
            parse_xml("bomb.xml", text=text)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert ei.value.code == 104
    # The bomb expands to ~3 GB (laughs) / ~1 GB (quadratic); the refusal costs a few MB.
    assert peak < limit_mb * 2**20, f"peak {peak / 2**20:.1f} MB"


def _maxrss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux: KiB


def test_100_mb_file_via_cli_is_refused_without_reading_it(tmp_path, capsys):
    p = tmp_path / "huge.xml"
    with open(p, "wb") as fh:
        fh.write(SPEC_EXAMPLE.encode())
        fh.truncate(100 * 2**20)  # sparse: 100 MB on paper
    before = _maxrss_mb()
    rc, out, err, dt = _cli(capsys, p)
    assert rc == 2 and err.startswith("error E101: ") and "104857600" in err
    assert dt < 1.0
    assert _maxrss_mb() - before < 50  # never read whole


def test_dense_file_over_the_limit_is_refused(tmp_path, capsys):
    # Real bytes on disk (not sparse): 16 MiB + 1 of a valid document padded with blanks.
    p = tmp_path / "big.xml"
    body = SPEC_EXAMPLE.encode()
    p.write_bytes(body + b" " * (16 * 2**20 + 1 - len(body)))
    rc, _, err, dt = _cli(capsys, p)
    assert rc == 2 and err.startswith("error E101: ") and dt < 2.0


def test_file_just_under_the_limit_parses_in_bounded_time(tmp_path, capsys):
    # 15 MiB of comment around a valid set: accepted, linear time.
    p = tmp_path / "padded.xml"
    pad = b"<!--" + b"x" * (15 * 2**20) + b"-->\n"
    p.write_bytes(SPEC_EXAMPLE.encode() + pad)
    t0 = time.process_time()
    assert len(parse_xml(p)) == 3
    assert time.process_time() - t0 < 5.0
    rc, out, err, dt = _cli(capsys, p)
    assert rc == 0 and err == "" and "workspaces: 3" in out and dt < 5.0


def test_unicode_names_and_paths_via_cli(tmp_path, capsys):
    name = "Greifer-Station Ü 工位 🤖 &amp; &lt;x&gt;"
    folder = tmp_path / "zelle Ü 工位"
    folder.mkdir()
    p = folder / "wörk 🤖.xml"
    p.write_text(set_xml(ws_xml(1, name=name)), encoding="utf-8")
    assert parse_xml(p)[1].name == "Greifer-Station Ü 工位 🤖 & <x>"
    rc, out, err, _ = _cli(capsys, p)
    assert rc == 0 and err == "" and "工位 🤖 & <x>" in out


@pytest.mark.parametrize("name", ["billion_laughs", "external_entity", "truncated_half",
                                  "nan_origin", "17_workspaces"])
def test_hostile_workspace_file_behind_a_cell_file(name, tmp_path, capsys):
    data, code = HOSTILE[name]
    (tmp_path / "ws.xml").write_bytes(data)
    cell = tmp_path / "cell.toml"
    cell.write_text('[cell]\nworkspaces = "ws.xml"\n')
    with pytest.raises(WspcError) as ei:
        load_cell(cell)
    assert ei.value.code == code and ei.value.file == str(tmp_path / "ws.xml")
    rc, out, err, dt = _cli(capsys, cell)
    assert rc == 2 and err.startswith(f"error E{code}: ") and dt < 2.0


@pytest.mark.parametrize("data, code", [
    (b"\xff\xfe[\x00c\x00", 102),            # UTF-16
    (b"[cell]\nworkspaces = \"ws.xml\"\x00\n", 102),
    (b"[cell\nworkspaces = 1\n", 301),
    (b"[cell]\nworkspaces = \"ws.xml\"\n[cell]\n", 301),  # table defined twice
    (b"[cell]\nworkspaces = \"ws.xml\"\n[robot]\nbase = [nan, 0, 0, 0, 0, 0]\n", 303),
    (b"[cell]\nworkspaces = \"ws.xml\"\n[robot]\nbase = [1e400, 0, 0, 0, 0, 0]\n", 303),
    (b"[cell]\nworkspaces = \"missing.xml\"\n", 100),
    (b"[cell]\nworkspaces = \".\"\n", 100),
])
def test_hostile_cell_files_via_cli(data, code, tmp_path, capsys):
    (tmp_path / "ws.xml").write_text(SPEC_EXAMPLE)
    p = tmp_path / "cell.toml"
    p.write_bytes(data)
    with pytest.raises(WspcError) as ei:
        load_cell(p)
    assert ei.value.code == code, str(ei.value)
    rc, out, err, _ = _cli(capsys, p)
    assert rc == 2 and err.startswith(f"error E{code}: ")


# -- regression tests for bugs found by these tests (fixed) ------------------------------------------------
@pytest.mark.parametrize("attr", ["number", "ws_num"])
def test_regression_integer_attribute_with_5000_digits_is_a_coded_error(attr, tmp_path, capsys):
    huge = "9" * 5000
    text = linked_pair().replace(f'{attr}="2"', f'{attr}="{huge}"', 1)
    p = tmp_path / "huge_int.xml"
    p.write_text(text)
    rc, _, err, _ = _cli(capsys, p)
    assert rc == 2 and err.startswith("error E"), err
    with pytest.raises(WspcError):
        parse_xml(p)


def test_regression_deeply_nested_toml_is_e301(tmp_path, capsys):
    (tmp_path / "ws.xml").write_text(SPEC_EXAMPLE)
    p = tmp_path / "cell.toml"
    p.write_text('[cell]\nworkspaces = "ws.xml"\nname = ' + "[" * 100_000 + "]" * 100_000 + "\n")
    rc, _, err, _ = _cli(capsys, p)
    assert rc == 2 and err.startswith("error E301: "), err
    with pytest.raises(WspcError) as ei:
        load_cell(p)
    assert ei.value.code == 301
