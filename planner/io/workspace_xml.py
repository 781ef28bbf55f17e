"""The controller's workspace-set XML: read it (``WSPC_PARSE_XML``) and write it back.

Format (the spec's, element and attribute names exact; every number in mm or degrees)::

    <workspace_set>
      <workspace number="1" name="ToolCenter_pos">
        <origin x="450" y="-50" z="-50" yaw="0" pitch="0" roll="0"/>
        <dimensions x="100" y="100" z="100"/>
        <entry_points>
          <point ws_num="3" x="0" y="0" z="50"/>
        </entry_points>
        <exit_points>
          <point ws_num="2" x="0" y="100" z="50"/>
        </exit_points>
        <tolerance radius="5"/>
      </workspace>
    </workspace_set>

Decisions where the spec is silent:

- ``workspace``: ``number`` required, ``name`` optional (default ``""``, any Unicode).
- ``origin``: ``x``, ``y``, ``z`` required; ``yaw``, ``pitch``, ``roll`` optional, default 0.
- ``dimensions``: ``x`` (W), ``y`` (L), ``z`` (H) required.
- ``entry_points`` / ``exit_points``: optional (absent = no points), at most once each; each
  ``point`` needs ``ws_num``, ``x``, ``y``, ``z``.
- ``tolerance``: required, once, with ``radius``.
- ``origin`` and ``dimensions`` required, once each. Children may come in any order.
- Text between elements, comments and processing instructions are ignored; any other element or
  attribute is an error (E105/E108). Namespaced names are unknown names.
- Numbers are decimal (``-12``, ``1.5``, ``2e3``; surrounding blanks allowed). ``nan``/``inf``
  are read so that validation can report them as E204; anything else is E107.
- The file must be UTF-8 (a BOM is allowed); DTDs, entities and external references are refused
  (E104), as is any encoding declaration other than UTF-8 (E102).

Every element's line is recorded (``Workspace.line``, ``LinkPoint.line``), and an attribute error
carries the line of the attribute itself, also in a start tag spread over several lines.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from xml.etree.ElementTree import ParseError
from xml.parsers import expat

from defusedxml import DefusedXmlException
from defusedxml.ElementTree import DefusedXMLParser

from planner.model import geometry as geo
from planner.io.atomic import atomic_write_text
from planner.model.errors import Code, WspcError
from planner.model.numbers import INTEGER_PATTERN, NUMBER_PATTERN
from planner.io.textfile import BINARY_CHARS, DEFAULT_MAX_BYTES, check_text, read_limited_text
from planner.model.workspace import LinkPoint, Workspace, WorkspaceSet

__all__ = ["read_workspace_xml", "to_xml_string", "write_xml", "read_limited_text",
           "format_number", "DEFAULT_MAX_BYTES"]


#: element -> (required attributes, optional attributes with defaults)
_ATTRS: dict[str, tuple[tuple[str, ...], dict[str, str]]] = {
    "workspace_set": ((), {}),
    "workspace": (("number",), {"name": ""}),
    "origin": (("x", "y", "z"), {"yaw": "0", "pitch": "0", "roll": "0"}),
    "dimensions": (("x", "y", "z"), {}),
    "entry_points": ((), {}),
    "exit_points": ((), {}),
    "point": (("ws_num", "x", "y", "z"), {}),
    "tolerance": (("radius",), {}),
}
_WS_CHILDREN = {"origin": True, "dimensions": True, "tolerance": True,
                "entry_points": False, "exit_points": False}  # name -> required
# the one numeric grammar (planner.model.numbers): ASCII digits only, so "１００" is E107
_NUMBER = re.compile(NUMBER_PATTERN, re.ASCII)
_INTEGER = re.compile(INTEGER_PATTERN, re.ASCII)
_NONFINITE = re.compile(r"[+-]?(?:nan|inf|infinity)", re.IGNORECASE)
_ENCODING_DECL = re.compile(r"""^\ufeff?<\?xml[^>]*?encoding\s*=\s*["']([^"']*)["']""")


# -- reading bytes ------------------------------------------------------------------------------
# -- the raw tree, with lines -------------------------------------------------------------------
@dataclass
class _Node:
    tag: str
    attrib: dict[str, str]
    line: int
    offset: int  # byte offset of the start tag in the UTF-8 document
    children: list["_Node"] = field(default_factory=list)


class _Builder:
    """ElementTree target that keeps each element's line and byte offset (read from the expat
    parser while its start handler runs, so it is the position of that start tag)."""

    def __init__(self) -> None:
        self.parser: DefusedXMLParser | None = None
        self.stack: list[_Node] = []
        self.root: _Node | None = None

    def start(self, tag, attrib):
        p = self.parser.parser  # the expat parser inside the pure-Python XMLParser
        node = _Node(tag, dict(attrib), p.CurrentLineNumber, p.CurrentByteIndex)
        if self.stack:
            self.stack[-1].children.append(node)
        else:
            self.root = node
        self.stack.append(node)

    def end(self, tag):
        self.stack.pop()

    def data(self, data):
        pass

    def close(self):
        return self.root


def _parse_tree(text: str, name: str) -> tuple[_Node, bytes]:
    m = _ENCODING_DECL.match(text)
    if m and m.group(1).strip().lower().replace("_", "-") not in ("utf-8", "utf8"):
        raise WspcError(Code.NOT_TEXT, f"encoding {m.group(1)!r} declared; only UTF-8 is accepted",
                        file=name, line=1)
    raw = text.encode("utf-8")
    builder = _Builder()
    parser = DefusedXMLParser(target=builder, forbid_dtd=True, forbid_entities=True,
                              forbid_external=True)
    builder.parser = parser
    try:
        parser.feed(raw)
        root = parser.close()
    except DefusedXmlException as exc:
        line = parser.parser.CurrentLineNumber
        raise WspcError(Code.XML_FORBIDDEN, f"refused for safety: {type(exc).__name__} "
                             "(DTDs, entities and external references are not allowed)",
                        file=name, line=line) from None
    except ParseError as exc:
        line = exc.position[0] if exc.position else None
        what = expat.ErrorString(exc.code) if exc.code else str(exc)
        if exc.code == expat.errors.codes[expat.errors.XML_ERROR_DUPLICATE_ATTRIBUTE]:
            attr = _attr_at(text, *exc.position)
            what = f" {attr!r}" if attr else ""
            raise WspcError(Code.XML_DUPLICATE_ATTRIBUTE, f"attribute{what} given twice on one element "
                                 f"(column {exc.position[1] + 1})", file=name, line=line) from None
        if exc.code in (expat.errors.codes[expat.errors.XML_ERROR_UNDEFINED_ENTITY],
                        expat.errors.codes[expat.errors.XML_ERROR_EXTERNAL_ENTITY_HANDLING]):
            raise WspcError(Code.XML_FORBIDDEN, f"entity reference refused: {what}", file=name, line=line) from None
        if exc.code == expat.errors.codes[expat.errors.XML_ERROR_NO_ELEMENTS] and not text.strip():
            raise WspcError(Code.XML_MALFORMED, "the file is empty", file=name, line=line) from None
        raise WspcError(Code.XML_MALFORMED, f"XML not well formed: {exc}", file=name, line=line) from None
    if root is None:  # pragma: no cover - expat reports "no element found" first
        raise WspcError(Code.XML_MALFORMED, "no root element", file=name)
    return root, raw


def _attr_at(text: str, line: int, column: int) -> str | None:
    """The attribute name expat points at (line 1-based, column 0-based)."""
    lines = text.split("\n")
    if not 1 <= line <= len(lines):
        return None
    m = re.match(r"[^\s=/>]+", lines[line - 1][column:])
    return m.group() if m else None


# -- from the tree to the model -----------------------------------------------------------------
class _Reader:
    def __init__(self, name: str, raw: bytes) -> None:
        self.name = name
        self.raw = raw
        #: (workspace position, element) -> line, for validation messages
        self.lines: dict[tuple[int, str], int] = {}

    def err(self, code: int, message: str, line: int | None, ws=None) -> WspcError:
        return WspcError(code, message, file=self.name, line=line, workspace=ws)

    def attr_line(self, node: _Node, attr: str) -> int:
        """Line of ``attr=`` inside ``node``'s start tag (the tag's line if not found)."""
        m = re.compile(rb"\s" + re.escape(attr.encode()) + rb"\s*=").search(
            self.raw, node.offset, node.offset + 65536)
        if not m:
            return node.line
        return node.line + self.raw.count(b"\n", node.offset, m.start() + 1)

    def check_attrs(self, node: _Node, where: str, ws=None) -> dict[str, str]:
        required, optional = _ATTRS[node.tag]
        for a in node.attrib:
            if a not in required and a not in optional:
                allowed = ", ".join(required + tuple(optional)) or "none"
                raise self.err(Code.XML_UNKNOWN_ATTRIBUTE, f"{where}: unknown attribute {a!r} on <{node.tag}> "
                                    f"(allowed: {allowed})", self.attr_line(node, a), ws)
        for a in required:
            if a not in node.attrib:
                raise self.err(Code.XML_MISSING_ATTRIBUTE, f"{where}: <{node.tag}> lacks the required attribute {a!r}",
                               node.line, ws)
        return {**optional, **node.attrib}

    def number(self, node: _Node, attrs: dict[str, str], a: str, where: str, ws=None) -> float:
        s = attrs[a].strip()
        if _NUMBER.fullmatch(s):
            return float(s)
        if _NONFINITE.fullmatch(s):
            return float(s)  # reported by validation as E204
        raise self.err(Code.XML_BAD_NUMBER, f"{where}: <{node.tag}> {a}={attrs[a]!r} is not a number",
                       self.attr_line(node, a), ws)

    def index(self, node: _Node, attrs: dict[str, str], a: str, where: str, ws=None):
        s = attrs[a].strip()
        if _INTEGER.fullmatch(s):
            if len(s) > 18:  # far beyond any index; int() of thousands of digits is refused
                raise self.err(Code.NOT_FINITE, f"{where}: {a}={s[:20]}... is too large", node.line, ws)
            return int(s)
        return self.number(node, attrs, a, where, ws)  # a float: validation says E202/E215

    def no_children(self, node: _Node, where: str, ws=None) -> None:
        if node.children:
            c = node.children[0]
            raise self.err(Code.XML_UNKNOWN_ELEMENT, f"{where}: unknown element <{c.tag}> inside <{node.tag}>",
                           c.line, ws)

    def workspace_set(self, root: _Node, convention: str) -> WorkspaceSet:
        if root.tag != "workspace_set":
            raise self.err(Code.XML_BAD_ROOT, f"the root element is <{root.tag}>, expected <workspace_set>",
                           root.line)
        self.check_attrs(root, "workspace_set")
        out = []
        for pos, node in enumerate(root.children):
            if node.tag != "workspace":
                raise self.err(Code.XML_UNKNOWN_ELEMENT, f"unknown element <{node.tag}> in <workspace_set> "
                                    "(expected <workspace>)", node.line)
            out.append(self.workspace(pos, node))
        return WorkspaceSet(tuple(out), convention, self.name)

    def workspace(self, pos: int, node: _Node) -> Workspace:
        where = f"workspace #{pos + 1} (line {node.line})"
        attrs = self.check_attrs(node, where)
        number = self.index(node, attrs, "number", where)
        ws = number
        where = f"workspace {number}"
        seen: dict[str, _Node] = {}
        for c in node.children:
            if c.tag not in _WS_CHILDREN:
                raise self.err(Code.XML_UNKNOWN_ELEMENT, f"{where}: unknown element <{c.tag}> (expected one of "
                                    f"{', '.join(sorted(_WS_CHILDREN))})", c.line, ws)
            if c.tag in seen:
                raise self.err(Code.XML_DUPLICATE_ELEMENT, f"{where}: <{c.tag}> appears twice (first at line "
                                    f"{seen[c.tag].line})", c.line, ws)
            seen[c.tag] = c
            self.lines[(pos, c.tag)] = c.line
        for tag, required in _WS_CHILDREN.items():
            if required and tag not in seen:
                raise self.err(Code.XML_MISSING_ATTRIBUTE, f"{where}: missing <{tag}>", node.line, ws)
        o = seen["origin"]
        oa = self.check_attrs(o, where, ws)
        self.no_children(o, where, ws)
        origin = tuple(self.number(o, oa, a, where, ws)
                       for a in ("x", "y", "z", "yaw", "pitch", "roll"))
        d = seen["dimensions"]
        da = self.check_attrs(d, where, ws)
        self.no_children(d, where, ws)
        dims = tuple(self.number(d, da, a, where, ws) for a in ("x", "y", "z"))
        t = seen["tolerance"]
        ta = self.check_attrs(t, where, ws)
        self.no_children(t, where, ws)
        tol = self.number(t, ta, "radius", where, ws)
        points = {}
        for kind in ("entry", "exit"):
            lst = seen.get(f"{kind}_points")
            pts = []
            if lst is not None:
                self.check_attrs(lst, where, ws)
                for p in lst.children:
                    if p.tag != "point":
                        raise self.err(Code.XML_UNKNOWN_ELEMENT, f"{where}: unknown element <{p.tag}> in "
                                            f"<{kind}_points> (expected <point>)", p.line, ws)
                    pw = f"{where} {kind} point #{len(pts) + 1}"
                    pa = self.check_attrs(p, pw, ws)
                    self.no_children(p, pw, ws)
                    ws_num = self.index(p, pa, "ws_num", pw, ws)
                    local = tuple(self.number(p, pa, a, pw, ws) for a in ("x", "y", "z"))
                    pts.append(LinkPoint(kind, ws_num, local, p.line))
            points[kind] = tuple(pts)
        return Workspace(number, origin, dims, tol, points["entry"], points["exit"],
                         attrs["name"], node.line)


def read_workspace_xml(source, *, text: str | None = None, convention: str = geo.DEFAULT_CONVENTION,
                       max_bytes: int = DEFAULT_MAX_BYTES) -> tuple[WorkspaceSet, dict]:
    """Read a workspace set, **not** validated: ``(set, lines)`` where ``lines`` locates every
    element for the rule checks of ``planner.rules.validation`` (which owns ``read_xml`` and
    ``parse_xml``, the reading *and* checking that ``WSPC_PARSE_XML`` does).

    A file that cannot be read as a workspace set at all (1xx: missing, too large, not text,
    malformed, forbidden, unknown element or attribute, missing attribute, not a number) raises
    ``WspcError`` at once.
    """
    name = str(source)
    if convention not in geo.EULER_CONVENTIONS:
        raise WspcError(Code.BAD_EULER_CONVENTION, f"unknown Euler convention {convention!r}; expected one of "
                             f"{sorted(geo.EULER_CONVENTIONS)}", file=name)
    if text is None:
        text = read_limited_text(source, max_bytes, "workspace file", keep_bom=True)
    else:
        if len(text) > max_bytes or len(text.encode("utf-8", "surrogatepass")) > max_bytes:
            raise WspcError(Code.FILE_TOO_LARGE, f"the XML text is larger than the limit of {max_bytes} bytes",
                            file=name)
        try:
            text.encode("utf-8")
        except UnicodeEncodeError as exc:
            raise WspcError(Code.NOT_TEXT, f"not valid Unicode text (lone surrogate at {exc.start})",
                            file=name) from None
        check_text(text, name)
    root, raw = _parse_tree(text, name)
    reader = _Reader(name, raw)
    return reader.workspace_set(root, convention), reader.lines


# -- writing ------------------------------------------------------------------------------------
def format_number(x) -> str:
    """Shortest text that reads back as exactly ``x``: ``repr`` without a trailing ``.0``."""
    if isinstance(x, bool):
        raise TypeError("a boolean is not a number")
    if isinstance(x, int):
        return str(x)
    s = repr(float(x))
    return s[:-2] if s.endswith(".0") else s


def _quote(s: str) -> str:
    if BINARY_CHARS.search(s):  # characters XML 1.0 cannot carry
        raise WspcError(Code.NOT_TEXT, f"name {s!r} holds a character XML cannot carry")
    s = (s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
         .replace('"', "&quot;").replace("\n", "&#10;").replace("\r", "&#13;")
         .replace("\t", "&#9;"))
    return f'"{s}"'


def to_xml_string(wset: WorkspaceSet) -> str:
    """The set as the controller's XML; ``parse_xml(text=to_xml_string(s)) == s``."""
    f = format_number
    out = ['<?xml version="1.0" encoding="UTF-8"?>', "<workspace_set>"]
    for w in wset:
        name = f" name={_quote(w.name)}" if w.name else ""
        x, y, z, yaw, pitch, roll = w.origin
        out.append(f'  <workspace number="{f(w.number)}"{name}>')
        out.append(f'    <origin x="{f(x)}" y="{f(y)}" z="{f(z)}" '
                   f'yaw="{f(yaw)}" pitch="{f(pitch)}" roll="{f(roll)}"/>')
        dx, dy, dz = w.dimensions
        out.append(f'    <dimensions x="{f(dx)}" y="{f(dy)}" z="{f(dz)}"/>')
        for kind, pts in (("entry", w.entry_points), ("exit", w.exit_points)):
            if not pts:
                continue
            out.append(f"    <{kind}_points>")
            for p in pts:
                px, py, pz = p.local
                out.append(f'      <point ws_num="{f(p.ws_num)}" x="{f(px)}" y="{f(py)}" '
                           f'z="{f(pz)}"/>')
            out.append(f"    </{kind}_points>")
        out.append(f'    <tolerance radius="{f(w.tolerance)}"/>')
        out.append("  </workspace>")
    out.append("</workspace_set>")
    return "\n".join(out) + "\n"


def write_xml(wset: WorkspaceSet, path) -> None:
    """Write the set to ``path`` atomically (never a half-written file). Raises E100."""
    atomic_write_text(Path(path), to_xml_string(wset))
