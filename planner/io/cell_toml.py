"""Reading a cell file (TOML) — or a bare workspace-set XML — into a ``Cell``.

Cell file format (all lengths mm, angles degrees; poses are ``[x, y, z, yaw, pitch, roll]`` in
the cell's Euler convention; relative paths are relative to the cell file)::

    [cell]
    name = "ur5 demo"            # optional, default: the file name without extension
    euler = "zyx"                # optional, "zyx" (default: R = Rz(yaw) Ry(pitch) Rx(roll))
                                 #           or "xyz" (R = Rx(roll) Ry(pitch) Rz(yaw))
    workspaces = "spec_example.xml"   # required: the workspace-set XML

    [robot]                      # optional table; absent = a UR5 with every default below
    name = "ROBOT"               # the robot group name used in programs (default "ROBOT")
    urdf = ""                    # "" or absent: the UR5 of example-robot-data
    tool_frame = "tool0"         # the URDF frame the TCP is given in
    base = [0, 0, 0, 0, 0, 0]    # robot base pose in the world (workpiece) frame
    tcp = [0, 0, 0, 0, 0, 0]     # TCP pose in tool_frame
    start_joints = [0, -90, 90, -90, -90, 0]   # optional, degrees (6 for the UR5)

    [[robot.capsules]]           # optional: replaces the built-in UR5 link capsules
    link = "forearm_link"        # URDF link name
    radius = 45
    a = [0, 0, 0]                # capsule axis end points in the link frame
    b = [0, 0, 400]

    [[tool]]                     # zero or more shapes, in the TCP frame
    name = "gripper"             # optional
    shape = "cylinder"           # "box" | "sphere" | "cylinder" | "capsule"
    size = [20, 80]              # box [sx, sy, sz] (full edges); sphere [r];
                                 # cylinder / capsule [radius, length] along local z
    pose = [0, 0, -40, 0, 0, 0]  # optional, default all zero (shape centred on the pose)

    [[obstacles]]                # zero or more shapes, same keys, in the world frame
    name = "table"
    shape = "box"
    size = [600, 1000, 40]
    pose = [500, 0, -140, 0, 0, 0]

    [points]                     # optional named teach points (wspc route --to-point NAME)
    home = [500, 0, 50, 0, 180, 0]              # a world pose
    pick = {ws = 3, pose = [50, 50, 10, 0, 180, 0]}   # a pose in workspace 3's own frame

Every key not listed is an error (E302), never silently ignored. Sizes must be positive and
finite, poses six finite numbers. A path ending in ``.xml`` is read as a bare workspace set: a
``Cell`` with ``robot=None`` (no robot model, no tool, no obstacles).

Errors: E301 not TOML (with the line tomllib reports), E302 unknown key, E303 bad value, E304
missing key, E305 bad Euler convention, E306 bad tool/obstacle shape, size or pose; reading the
file may also give E100-E102, and the workspace XML its own 1xx/2xx errors.
"""
from __future__ import annotations

import math
import os
import re
import tomllib
from pathlib import Path

from planner.model import geometry as geo
from planner.model.cell import DEFAULT_ROBOT_NAME, Cell, Pose, RobotSpec, Shape, TeachPoint
from planner.io.textfile import split_lines
from planner.io.workspace_xml import DEFAULT_MAX_BYTES, read_limited_text, read_workspace_xml
from planner.model.errors import Code, WspcError

__all__ = ["read_cell_file", "SHAPE_SIZES", "UR5_JOINTS"]

#: shape -> number of size values
SHAPE_SIZES = {"box": 3, "sphere": 1, "cylinder": 2, "capsule": 2}
UR5_JOINTS = 6
_KEYS = {
    "": {"cell", "robot", "tool", "obstacles", "points"},
    "point": {"ws", "pose"},
    "cell": {"name", "euler", "workspaces"},
    "robot": {"name", "urdf", "tool_frame", "base", "tcp", "start_joints", "capsules"},
    "robot.capsules": {"link", "radius", "a", "b"},
    "shape": {"name", "shape", "size", "pose"},
}
_ROBOT_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


class _Ctx:
    """Where values come from: the file name and its text (to find a key's line)."""

    def __init__(self, path: Path, text: str) -> None:
        self.path = path
        self.name = str(path)
        self.lines = split_lines(text)

    def line_of(self, table: str, key: str | None = None, index: int = 0) -> int | None:
        """Line of ``key`` in the ``index``-th ``[table]`` / ``[[table]]`` (a best effort: dotted
        keys and inline tables are not followed). ``table`` "" is the top level."""
        header = re.compile(r"\s*\[\[?\s*([^\]\s]+)\s*\]\]?")
        current, count, start = "", {"": 0}, None
        if table == "":
            start = 0
        for i, raw in enumerate(self.lines):
            m = header.match(raw)
            if m:
                current = m.group(1).strip("\"'")
                count[current] = count.get(current, -1) + 1
                if current == table and count[current] == index:
                    if key is None:
                        return i + 1
                    start = i
                elif start is not None and i > start:
                    return None
                continue
            if start is not None and key is not None and current == table:
                if re.match(rf"\s*[\"']?{re.escape(key)}[\"']?\s*=", raw):
                    return i + 1
        return None

    def err(self, code: int, message: str, table: str = "", key: str | None = None,
            index: int = 0) -> WspcError:
        line = self.line_of(table, key, index)
        if line is None and key is not None:  # a sub-table: its own header
            line = self.line_of(f"{table}.{key}" if table else key, None, 0)
        if line is None and key is not None:
            line = self.line_of(table, None, index)
        return WspcError(code, message, file=self.name, line=line)


def _where(table: str, index: int | None) -> str:
    return f"[{table}]" if index is None else f"[[{table}]] #{index + 1}"


def _check_keys(ctx: _Ctx, d: dict, allowed: set[str], table: str, index: int | None) -> None:
    for k in d:
        if k not in allowed:
            raise ctx.err(Code.CELL_UNKNOWN_KEY, f"{_where(table, index) if table else 'top level'}: unknown key "
                               f"{k!r} (allowed: {', '.join(sorted(allowed))})",
                          table, k, index or 0)


def _numbers(ctx, value, n, what, table, key, index, code=303, positive=False):
    """A list of ``n`` finite numbers (any length if ``n`` is None)."""
    ok = isinstance(value, list) and (n is None or len(value) == n) and len(value) > 0 and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
        for v in value)
    if ok and positive:
        ok = all(v > 0 for v in value)
    if not ok:
        shape = f"{n} " if n is not None else ""
        kind = "positive finite" if positive else "finite"
        raise ctx.err(code, f"{what}: expected a list of {shape}{kind} numbers, got {value!r}",
                      table, key, index)
    return tuple(float(v) for v in value)


def _string(ctx, d, key, table, index, default=None, required=False):
    if key not in d:
        if required:
            raise ctx.err(Code.CELL_MISSING_KEY, f"{_where(table, index if table != 'cell' else None)}: missing "
                               f"key {key!r}", table, None, index or 0)
        return default
    v = d[key]
    if not isinstance(v, str):
        what = f"{table}.{key}" if index is None else f"{_where(table, index)} {key}"
        raise ctx.err(Code.CELL_BAD_VALUE, f"{what}: expected a string, got {v!r}", table, key, index or 0)
    return v


def _no_nul(ctx, value: str, table: str, key: str) -> None:
    """E114 for a path value holding NUL (the operating system would refuse it with a ValueError)."""
    if "\x00" in value:
        raise ctx.err(Code.BAD_PATH, f"{table}.{key}: the path {value!r} holds a NUL byte", table, key)


def _table(ctx, data, key, table_name, index=None):
    v = data.get(key, {})
    if not isinstance(v, dict):
        raise ctx.err(Code.CELL_BAD_VALUE, f"{key!r} must be a table ([{key}]), got {type(v).__name__}",
                      "", key)
    return v


def _shape(ctx: _Ctx, d, table: str, index: int) -> Shape:
    if not isinstance(d, dict):
        raise ctx.err(Code.CELL_BAD_VALUE, f"{_where(table, index)} must be a table", table, None, index)
    _check_keys(ctx, d, _KEYS["shape"], table, index)
    where = _where(table, index)
    kind = _string(ctx, d, "shape", table, index, required=True)
    if kind not in SHAPE_SIZES:
        raise ctx.err(Code.BAD_OBSTACLE, f"{where}: unknown shape {kind!r} (expected one of "
                           f"{', '.join(SHAPE_SIZES)})", table, "shape", index)
    if "size" not in d:
        raise ctx.err(Code.CELL_MISSING_KEY, f"{where}: missing key 'size'", table, None, index)
    size = _numbers(ctx, d["size"], SHAPE_SIZES[kind], f"{where} size of a {kind}", table,
                    "size", index, code=306, positive=True)
    pose = Pose()
    if "pose" in d:
        pose = Pose(*_numbers(ctx, d["pose"], 6, f"{where} pose", table, "pose", index, code=306))
    name = _string(ctx, d, "name", table, index, default="") or ""
    return Shape(kind, size, pose, name)


def _robot(ctx: _Ctx, r: dict, base_dir: Path) -> RobotSpec:
    _check_keys(ctx, r, _KEYS["robot"], "robot", None)
    name = _string(ctx, r, "name", "robot", None, default=DEFAULT_ROBOT_NAME)
    if not _ROBOT_NAME.fullmatch(name):
        raise ctx.err(Code.CELL_BAD_VALUE, f"robot.name {name!r} is not a valid MC-Basic name (letters, digits, "
                           "underscore, not starting with a digit)", "robot", "name")
    urdf = _string(ctx, r, "urdf", "robot", None, default="")
    _no_nul(ctx, urdf, "robot", "urdf")
    # abspath, not resolve(): a symbolic-link loop is the reader's E113, not a RuntimeError here
    urdf_path = os.path.abspath(base_dir / urdf) if urdf else None
    tool_frame = _string(ctx, r, "tool_frame", "robot", None, default="tool0")
    if not tool_frame:
        raise ctx.err(Code.CELL_BAD_VALUE, "robot.tool_frame must not be empty", "robot", "tool_frame")
    base = Pose(*_numbers(ctx, r["base"], 6, "robot.base", "robot", "base", 0)) \
        if "base" in r else Pose()
    tcp = Pose(*_numbers(ctx, r["tcp"], 6, "robot.tcp", "robot", "tcp", 0)) \
        if "tcp" in r else Pose()
    start = None
    if "start_joints" in r:
        n = None if urdf_path else UR5_JOINTS
        start = _numbers(ctx, r["start_joints"], n, "robot.start_joints (degrees)", "robot",
                         "start_joints", 0)
    capsules = None
    if "capsules" in r:
        caps = r["capsules"]
        if not isinstance(caps, list):
            raise ctx.err(Code.CELL_BAD_VALUE, "robot.capsules must be an array of tables ([[robot.capsules]])",
                          "robot", "capsules")
        out = []
        for i, c in enumerate(caps):
            t = "robot.capsules"
            if not isinstance(c, dict):
                raise ctx.err(Code.CELL_BAD_VALUE, f"{_where(t, i)} must be a table", t, None, i)
            _check_keys(ctx, c, _KEYS[t], t, i)
            for k in ("link", "radius", "a", "b"):
                if k not in c:
                    raise ctx.err(Code.CELL_MISSING_KEY, f"{_where(t, i)}: missing key {k!r}", t, None, i)
            link = _string(ctx, c, "link", t, i)
            radius = _numbers(ctx, [c["radius"]] if not isinstance(c["radius"], list)
                              else c["radius"], 1, f"{_where(t, i)} radius", t, "radius", i,
                              positive=True)[0]
            a = _numbers(ctx, c["a"], 3, f"{_where(t, i)} a", t, "a", i)
            b = _numbers(ctx, c["b"], 3, f"{_where(t, i)} b", t, "b", i)
            out.append((link, radius, a, b))
        capsules = tuple(out)
    return RobotSpec(name, urdf_path, tool_frame, base, tcp, capsules, start)


def _points(ctx: _Ctx, data: dict, wset) -> tuple[TeachPoint, ...]:
    """The ``[points]`` table: ``NAME = [6 numbers]`` (world) or ``NAME = {ws = N, pose = [...]}``
    (workspace N's frame); N must be a workspace of the set."""
    table = _table(ctx, data, "points", "points")
    out = []
    for name, v in table.items():
        if not _ROBOT_NAME.fullmatch(name):
            raise ctx.err(Code.CELL_BAD_VALUE, f"points: {name!r} is not a name (letters, digits, _)",
                          "points", name)
        ws = None
        if isinstance(v, dict):
            _check_keys(ctx, v, _KEYS["point"], f"points.{name}", None)
            ws = v.get("ws")
            if isinstance(ws, bool) or not isinstance(ws, int) or ws not in wset:
                raise ctx.err(Code.CELL_BAD_VALUE, f"points.{name}.ws: expected a workspace number of the "
                              f"set {list(wset.numbers)}, got {ws!r}", "points", name)
            v = v.get("pose")
        pose = _numbers(ctx, v, 6, f"points.{name}", "points", name, None)
        out.append(TeachPoint(name, pose, ws))
    return tuple(out)


def read_cell_file(path, *, max_bytes: int = DEFAULT_MAX_BYTES) -> tuple[Cell, str, dict]:
    """Read a cell file (TOML, format above) or a bare workspace-set XML, **not** validated:
    ``(cell, xml_name, lines)``. ``planner.rules.validation.read_cell`` / ``load_cell`` add the
    workspace-set rules (2xx).

    Errors in the cell file itself (3xx), and 1xx errors of the XML, raise ``WspcError`` at once.
    """
    path = Path(path)
    if path.suffix.lower() == ".xml":
        wset, lines = read_workspace_xml(path, max_bytes=max_bytes)
        return Cell(wset, DEFAULT_ROBOT_NAME, None, (), (), str(path), path.stem), str(path), lines
    text = read_limited_text(path, max_bytes, "cell file")
    ctx = _Ctx(path, text)
    try:
        data = tomllib.loads(text)
    except RecursionError:
        raise WspcError(Code.CELL_MALFORMED, "not valid TOML: nesting too deep", file=str(path)) from None
    except tomllib.TOMLDecodeError as exc:
        m = re.search(r"at line (\d+)", str(exc))
        raise WspcError(Code.CELL_MALFORMED, f"not valid TOML: {exc}", file=str(path),
                        line=int(m.group(1)) if m else None) from None
    except ValueError as exc:  # int() of a 5,000-digit integer: Python's own digit limit
        raise WspcError(Code.CELL_MALFORMED, f"not valid TOML: a number is too long ({str(exc)[:80]})",
                        file=str(path)) from None
    _check_keys(ctx, data, _KEYS[""], "", None)
    if "cell" not in data:
        raise WspcError(Code.CELL_MISSING_KEY, "missing table [cell] (with at least workspaces = \"....xml\")",
                        file=str(path), line=None)
    cell = _table(ctx, data, "cell", "cell")
    _check_keys(ctx, cell, _KEYS["cell"], "cell", None)
    name = _string(ctx, cell, "name", "cell", None, default=path.stem)
    euler = _string(ctx, cell, "euler", "cell", None, default=geo.DEFAULT_CONVENTION)
    if euler not in geo.EULER_CONVENTIONS:
        raise ctx.err(Code.BAD_EULER_CONVENTION, f"cell.euler {euler!r} is not a supported Euler convention "
                           f"(expected one of {', '.join(sorted(geo.EULER_CONVENTIONS))})",
                      "cell", "euler")
    ws_file = _string(ctx, cell, "workspaces", "cell", None, required=True)
    if not ws_file:
        raise ctx.err(Code.CELL_BAD_VALUE, "cell.workspaces must name the workspace-set XML file", "cell",
                      "workspaces")
    robot_table = _table(ctx, data, "robot", "robot")
    robot = _robot(ctx, robot_table, path.parent)
    shapes = {}
    for key in ("tool", "obstacles"):
        lst = data.get(key, [])
        if not isinstance(lst, list):
            raise ctx.err(Code.CELL_BAD_VALUE, f"{key!r} must be an array of tables ([[{key}]])", "", key)
        shapes[key] = tuple(_shape(ctx, d, key, i) for i, d in enumerate(lst))
    _no_nul(ctx, ws_file, "cell", "workspaces")
    xml_path = path.parent / ws_file
    wset, lines = read_workspace_xml(xml_path, convention=euler, max_bytes=max_bytes)
    points = _points(ctx, data, wset)
    return (Cell(wset, robot.name, robot, shapes["tool"], shapes["obstacles"], str(path), name,
                 points), str(xml_path), lines)
