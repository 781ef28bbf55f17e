"""URDFs checked before the native parser (urdfdom, inside Pinocchio) sees them.

urdfdom is C++: a 50,000-link URDF once took the process down (exit 139, no message) and a
2,000-link one needed 1 GB. So the file goes through the input boundary (``textfile``: regular
file, no loop, no NUL in the path, size) and a streaming ``expat`` pass that counts and checks,
in bounded memory, before anything native runs:

- at most ``MAX_LINKS`` links and ``MAX_JOINTS`` joints, elements nested at most ``MAX_NESTING``
  deep, a kinematic tree at most ``MAX_TREE_DEPTH`` joints deep (E119);
- no DTD or entities (E104, as for the workspace XML);
- the joints form a tree: every link is the child of at most one joint, and no cycles (E601);
- every ``<limit lower= upper=>`` is two numbers of the grammar with lower <= upper (E120);
- every ``<mesh filename=...>`` names an existing regular file (E121): relative to the URDF,
  absolute, ``file://``, or ``package://NAME/rest`` found under ``ROS_PACKAGE_PATH`` or a folder
  above the URDF that holds ``NAME``.

A robot arm has tens of links; the limits leave ample room and keep urdfdom's memory small.
"""
from __future__ import annotations

import os
import stat
from pathlib import Path
from xml.parsers import expat

from planner.io.textfile import MAX_BYTES, check_path, read_limited_bytes
from planner.model.errors import Code, WspcError
from planner.model.numbers import parse_number

__all__ = ["MAX_LINKS", "MAX_JOINTS", "MAX_NESTING", "MAX_TREE_DEPTH", "check_urdf"]

MAX_LINKS = 256
MAX_JOINTS = 256
MAX_NESTING = 32
MAX_TREE_DEPTH = MAX_LINKS  # a chain of every link; kept separate for a raised MAX_LINKS


class _Stop(Exception):
    def __init__(self, err: WspcError):
        self.err = err


def check_urdf(path) -> str:
    """Check the URDF at ``path`` (see the module docstring); returns the path as ``str``.

    Raises ``WspcError`` E100/E112/E113/E114 (the file), E119 (too large), E104 (DTD), E601
    (not XML, not a tree), E120 (limits), E121 (a missing mesh).
    """
    name = check_path(path, "robot URDF")
    data = read_limited_bytes(name, MAX_BYTES["URDF"], "robot URDF", too_large_code=Code.URDF_TOO_LARGE)
    parser = expat.ParserCreate()
    state = {"depth": 0, "links": 0, "joints": 0, "joint": None}
    parent_of: dict[str, str] = {}
    meshes: list[tuple[str, int]] = []

    def fail(code, msg):
        raise _Stop(WspcError(code, msg, file=name, line=parser.CurrentLineNumber))

    def start(tag, attrs):
        state["depth"] += 1
        if state["depth"] > MAX_NESTING:
            fail(Code.URDF_TOO_LARGE, f"elements nested more than {MAX_NESTING} deep")
        if tag == "link" and state["depth"] == 2:
            state["links"] += 1
            if state["links"] > MAX_LINKS:
                fail(Code.URDF_TOO_LARGE, f"more than {MAX_LINKS} links")
        elif tag == "joint" and state["depth"] == 2:
            state["joints"] += 1
            if state["joints"] > MAX_JOINTS:
                fail(Code.URDF_TOO_LARGE, f"more than {MAX_JOINTS} joints")
            state["joint"] = {"name": attrs.get("name", "?"), "parent": None, "child": None}
        elif state["joint"] is not None and tag in ("parent", "child") and state["depth"] == 3:
            state["joint"][tag] = attrs.get("link")
        elif state["joint"] is not None and tag == "limit" and state["depth"] == 3:
            j = state["joint"]["name"]
            try:
                lo = parse_number(attrs.get("lower", "0"), f"joint {j!r} limit lower", limit=None,
                                  code=Code.URDF_BAD_LIMITS)
                hi = parse_number(attrs.get("upper", "0"), f"joint {j!r} limit upper", limit=None,
                                  code=Code.URDF_BAD_LIMITS)
            except WspcError as err:
                fail(err.code, err.message)
            if lo > hi:
                fail(Code.URDF_BAD_LIMITS, f"joint {j!r}: lower limit {lo:g} is above the upper limit {hi:g}")
        elif tag == "mesh" and "filename" in attrs:
            meshes.append((attrs["filename"], parser.CurrentLineNumber))

    def end(tag):
        if tag == "joint" and state["depth"] == 2 and state["joint"] is not None:
            j = state["joint"]
            state["joint"] = None
            if j["child"] is not None:
                if j["child"] in parent_of:
                    fail(Code.URDF_LOAD, f"link {j['child']!r} is the child of two joints: not a tree")
                parent_of[j["child"]] = j["parent"]
        state["depth"] -= 1

    def refuse_dtd(*_args):
        fail(Code.XML_FORBIDDEN, "the URDF uses a DTD or entities (refused for safety)")

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    parser.StartDoctypeDeclHandler = refuse_dtd
    parser.EntityDeclHandler = refuse_dtd
    try:
        parser.Parse(data, True)
    except _Stop as stop:
        raise stop.err from None
    except expat.ExpatError as exc:
        raise WspcError(Code.URDF_LOAD, f"robot URDF is not well-formed XML: {expat.ErrorString(exc.code)}",
                        file=name, line=exc.lineno) from None
    _check_tree(parent_of, name)
    folder = Path(name).parent
    for mesh, line in meshes:
        _check_mesh(mesh, folder, name, line)
    return name


def _check_tree(parent_of: dict[str, str], name: str) -> None:
    """E601 for a cycle, E119 for a chain deeper than ``MAX_TREE_DEPTH`` (iterative: no recursion)."""
    depth: dict[str, int] = {}
    for link in parent_of:
        chain, cur = [], link
        while cur in parent_of and cur not in depth:
            if len(chain) > len(parent_of):
                raise WspcError(Code.URDF_LOAD, f"the joints form a cycle through link {link!r}: not a tree", file=name)
            chain.append(cur)
            cur = parent_of[cur]
        d = depth.get(cur, 0)
        for c in reversed(chain):
            d += 1
            depth[c] = d
        if d > MAX_TREE_DEPTH:
            raise WspcError(Code.URDF_TOO_LARGE, f"the kinematic tree is {d} joints deep, more than "
                            f"{MAX_TREE_DEPTH}", file=name)


def _package_roots() -> list[Path]:
    return [Path(p) for p in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if p]


def _check_mesh(filename: str, folder: Path, name: str, line: int) -> None:
    if "\x00" in filename:
        raise WspcError(Code.BAD_PATH, f"mesh filename {filename!r} holds a NUL byte", file=name, line=line)
    if filename.startswith("package://"):
        pkg, _, rest = filename[len("package://"):].partition("/")
        candidates = [r / pkg / rest for r in _package_roots()]
        candidates += [p / pkg / rest for p in [folder, *folder.parents]]
        candidates += [p / rest for p in [folder, *folder.parents] if p.name == pkg]
    else:
        rel = filename.removeprefix("file://")
        candidates = [folder / rel]
    for c in candidates:
        try:
            if stat.S_ISREG(os.stat(c).st_mode):
                return
        except (OSError, ValueError):
            continue
    raise WspcError(Code.URDF_MISSING_MESH, f"mesh {filename!r} does not exist (or is not a regular file)",
                    file=name, line=line)
