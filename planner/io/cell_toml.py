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
    urdf = ""                    # "" or absent: the UR5 of example-robot-data; a path, or
                                 # "example-robot-data:ur_description/urdf/ur10_robot.urdf"
    tool_frame = "tool0"         # the URDF frame the TCP is given in
    base = [0, 0, 0, 0, 0, 0]    # robot base pose in the world (workpiece) frame
    tcp = [0, 0, 0, 0, 0, 0]     # TCP pose in tool_frame
    start_joints = [0, -90, 90, -90, -90, 0]   # optional, degrees (6 for the UR5)
    srdf = ""                    # optional: the SRDF whose <disable_collisions> pairs are not
                                 # self-checked ("" : ur5.srdf for the default UR5, else none)
    velocity = 100               # programmed TCP speed of a move, mm/s (default 100)

    [robot.locked_joints]        # optional: joints held fixed (gripper fingers, extra axes)
    panda_finger_joint1 = 20     # degrees, or mm for a prismatic joint

    [[robot.capsules]]           # no longer used (read, then refused by the robot checks):
    link = "forearm_link"        # the collision geometry is the URDF's own <collision>
    radius = 45
    a = [0, 0, 0]
    b = [0, 0, 400]

    [[tool]]                     # zero or more shapes, in the TCP frame
    name = "gripper"             # optional
    shape = "cylinder"           # "box" | "sphere" | "cylinder" | "capsule" | "mesh"
    size = [20, 80]              # box [sx, sy, sz] (full edges); sphere [r];
                                 # cylinder / capsule [radius, length] along local z
                                 # a mesh: file = "gripper.stl" (STL/OBJ/DAE, vertices in mm)
                                 # and scale = 1 or [sx, sy, sz] (1000 for a file in metres)
    pose = [0, 0, -40, 0, 0, 0]  # optional, default all zero (shape centred on the pose)

    [[obstacles]]                # zero or more shapes, same keys, in the world frame
    name = "table"
    shape = "box"
    size = [600, 1000, 40]
    pose = [500, 0, -140, 0, 0, 0]

Every key not listed is an error (E302), never silently ignored. Sizes must be positive and
finite, poses six finite numbers. A path ending in ``.xml`` is read as a bare workspace set: a
``Cell`` with ``robot=None`` (no robot model, no tool, no obstacles).

Errors: E301 not TOML (with the line tomllib reports), E302 unknown key, E303 bad value, E304
missing key, E305 bad Euler convention, E306 bad tool/obstacle shape, size or pose; reading the
file may also give E100-E102, and the workspace XML its own 1xx/2xx errors.
"""
from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path

from planner.model import geometry as geo
from planner.model.cell import DEFAULT_ROBOT_NAME, Cell, Pose, RobotSpec, Shape
from planner.io.textfile import split_lines
from planner.io.workspace_xml import DEFAULT_MAX_BYTES, read_limited_text, read_workspace_xml
from planner.model.errors import Code, WspcError

__all__ = ["read_cell_file", "SHAPE_SIZES", "UR5_JOINTS"]

#: shape -> number of size values
SHAPE_SIZES = {"box": 3, "sphere": 1, "cylinder": 2, "capsule": 2, "mesh": 0}
UR5_JOINTS = 6
_KEYS = {
    "": {"cell", "robot", "tool", "obstacles"},
    "cell": {"name", "euler", "workspaces"},
    "robot": {"name", "urdf", "srdf", "tool_frame", "base", "tcp", "start_joints", "capsules",
              "locked_joints", "velocity"},
    "robot.capsules": {"link", "radius", "a", "b"},
    "shape": {"name", "shape", "size", "pose", "file", "scale"},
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
    pose = Pose()
    if "pose" in d:
        pose = Pose(*_numbers(ctx, d["pose"], 6, f"{where} pose", table, "pose", index, code=306))
    name = _string(ctx, d, "name", table, index, default="") or ""
    if kind == "mesh":
        for k in ("size",):
            if k in d:
                raise ctx.err(Code.BAD_OBSTACLE, f"{where}: a mesh has no 'size' (use 'scale')", table, k, index)
        file = _string(ctx, d, "file", table, index, required=True)
        path = (ctx.path.parent / file).resolve()
        if not path.is_file():
            raise ctx.err(Code.BAD_OBSTACLE, f"{where}: mesh file {str(path)!r} does not exist", table, "file", index)
        scale = (1.0, 1.0, 1.0)
        if "scale" in d:
            v = d["scale"]
            vals = _numbers(ctx, v if isinstance(v, list) else [v], None, f"{where} scale", table,
                            "scale", index, code=306, positive=True)
            if len(vals) not in (1, 3):
                raise ctx.err(Code.BAD_OBSTACLE, f"{where}: scale is one number or three", table, "scale", index)
            scale = tuple(vals * 3) if len(vals) == 1 else vals
        return Shape(kind, (), pose, name, str(path), scale)
    for k in ("file", "scale"):
        if k in d:
            raise ctx.err(Code.BAD_OBSTACLE, f"{where}: {k!r} is only for shape = \"mesh\"", table, k, index)
    if "size" not in d:
        raise ctx.err(Code.CELL_MISSING_KEY, f"{where}: missing key 'size'", table, None, index)
    size = _numbers(ctx, d["size"], SHAPE_SIZES[kind], f"{where} size of a {kind}", table,
                    "size", index, code=306, positive=True)
    return Shape(kind, size, pose, name)


#: a robot file of the example-robot-data package, wherever it is installed (resolved by the
#: robot layer): ``"example-robot-data:ur_description/urdf/ur10_robot.urdf"``
ROBOT_DATA_PREFIX = "example-robot-data:"


def _robot_file(name: str, base_dir: Path) -> str | None:
    if not name:
        return None
    if name.startswith(ROBOT_DATA_PREFIX):
        return name
    return str((base_dir / name).resolve())


def _robot(ctx: _Ctx, r: dict, base_dir: Path) -> RobotSpec:
    _check_keys(ctx, r, _KEYS["robot"], "robot", None)
    name = _string(ctx, r, "name", "robot", None, default=DEFAULT_ROBOT_NAME)
    if not _ROBOT_NAME.fullmatch(name):
        raise ctx.err(Code.CELL_BAD_VALUE, f"robot.name {name!r} is not a valid MC-Basic name (letters, digits, "
                           "underscore, not starting with a digit)", "robot", "name")
    urdf = _string(ctx, r, "urdf", "robot", None, default="")
    urdf_path = _robot_file(urdf, base_dir)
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
    srdf = _string(ctx, r, "srdf", "robot", None, default="")
    srdf_path = _robot_file(srdf, base_dir)
    locked = ()
    if "locked_joints" in r:
        lj = r["locked_joints"]
        if not isinstance(lj, dict) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in lj.values()):
            raise ctx.err(Code.CELL_BAD_VALUE, "robot.locked_joints must be a table of joint name = finite "
                          "number (degrees, or mm for a prismatic joint)", "robot", "locked_joints")
        locked = tuple((str(k), float(v)) for k, v in lj.items())
    velocity = 100.0
    if "velocity" in r:
        velocity = _numbers(ctx, [r["velocity"]], 1, "robot.velocity (mm/s)", "robot", "velocity", 0,
                            positive=True)[0]
    return RobotSpec(name, urdf_path, tool_frame, base, tcp, capsules, start, srdf_path, locked, velocity)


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
    xml_path = path.parent / ws_file
    wset, lines = read_workspace_xml(xml_path, convention=euler, max_bytes=max_bytes)
    return (Cell(wset, robot.name, robot, shapes["tool"], shapes["obstacles"], str(path), name),
            str(xml_path), lines)
