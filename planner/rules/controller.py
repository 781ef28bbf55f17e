"""An emulation of the controller's WorkSpace rules and its ``WSPC_*`` functions, per robot.

A :class:`Controller` holds robots by name (rule 15: each robot has its own workspace set). Per
robot it keeps the loaded :class:`~planner.model.workspace.WorkspaceSet`, the enabled (powered) flag,
which workspaces are active, the conveyor-tracking flag, and the current TCP pose (6,)
(x, y, z mm; yaw, pitch, roll deg) and joints (deg) when they are known.

Functions and return values follow the spec's function table; each has a Pythonic name and the
spec's name as an alias (``WSPC_ACTIVATE_ALL = activate_all`` ...). A robot is named by its name
(case-insensitive, as MC-Basic) or by its element id (``<robot>.ElementID``).

Decisions (the spec is silent on these; they are the README's "controller rules" section)
----------------------------------------------------------------------------------------------
* **Failure values, never exceptions.** A call in the wrong state, on an unknown robot or on an
  unknown workspace returns the failure value: 1 for the 0/1 functions; for
  ``WSPC_PARSE_XML`` the error's code (E410 while enabled, E403 unknown robot, or the
  ``WspcError`` code of the XML); ``WSPC_GET_NUM`` and ``WSPC_GET_INDEX`` return -1 for an
  unknown robot. Only programming errors (wrong Python types) raise.
* **Rule 4 / rule 5.** ``WSPC_PARSE_XML`` and every activation are refused while the robot is
  enabled. **Deactivation is refused too** (``deactivate_while_enabled=False``, the default):
  the spec restricts only activation, but a checker must be conservative — if it let a powered
  robot drop its workspaces and the real controller did not, a program it called legal would be
  refused on the robot. Pass ``deactivate_while_enabled=True`` for the permissive reading.
* A freshly parsed set replaces the old one with **no workspace active** (activation is a
  separate call, rule 5). ``load_set`` (programmatic) may activate at once.
* ``WSPC_GET_INDEX`` is 0 when the TCP is unknown (no workspace can be said to hold it) and
  during conveyor tracking (rule 6: no workspace is active then).
* ``WSPC_FIND_ENTRY(r, ws, linked)`` is workspace ``ws``'s entry point *from* ``linked``;
  ``WSPC_FIND_EXIT(r, ws, linked)`` is ``ws``'s exit point *to* ``linked``. Both return
  ``(0, location)`` with the point in world coordinates and the **current TCP orientation**
  (zeros when the TCP is unknown), or ``(1, zeros)`` when ``ws`` or the point does not exist.
  They do not need the workspaces to be active (they only read the set).
* **Motion legality** (``check_motion``), with a reason for every verdict:

  - nothing is checked when no workspace is active, or during conveyor tracking (rule 6):
    every motion is legal with kind ``"unchecked"``;
  - MOVES / MOVESKD: exact, by ``planner.rules.legality`` — inside the union of active workspaces,
    or an exit->entry transfer (rules 11, 13);
  - MOVE (joint-interpolated) to a location or a joint vector: refused (rule 7);
  - single-axis ``Move A<n> <value>`` (rule 14): legal when the TCP starts outside every
    active workspace (the way back from a random location); from inside, legal only when the
    swept TCP arc stays inside the union. That needs a robot model (``kinematics``): a
    revolute joint moves the TCP on a circle, found from the model at three joint values per
    piece of < 180 deg, confirmed at two more, then checked like a CIRCLE. Without a model, or
    with the TCP or the joints unknown, a single-axis move from inside (or from an unknown
    start) is refused with the reason saying what is missing;
  - CIRCLE is never a way between workspaces (rule 13.1); it is legal only when the whole arc
    stays inside the union, checked conservatively: the arc is cut into chords whose sagitta
    is at most ``arc_tolerance_mm`` (0.05 mm), and every chord must lie (exactly, slab test)
    in the union of the boxes *eroded* by that sagitta — each arc point is then within the
    sagitta of a chord point deep enough inside a box. Arc samples outside the union give a
    definite refusal with the point; an arc that grazes a face closer than the tolerance is
    refused as "cannot prove" (conservative), after two refinements;
  - JOG is refused while any workspace is active: its travel is set by a velocity and a time,
    not by a target, and like MOVE it is an axis motion that is never a way between
    workspaces (rule 13.1).
* Executing a legal motion updates the TCP (and the joints when they can be known: a joint
  target, a single-axis move from known joints; a robot model then gives the TCP). A refused
  motion does not start (the state is unchanged). The powered state is modelled only for rules
  4 and 5: motions are checked whether or not the robot is enabled.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from planner.model import geometry as geo
from planner.rules import legality as leg
from planner.model.errors import Code, WspcError
from planner.model.workspace import Link, WorkspaceSet

__all__ = [
    "Controller",
    "RobotState",
    "Motion",
    "Verdict",
    "Arc",
    "Kinematics",
    "ModuleKinematics",
    "arc_from_points",
    "arc_from_center",
    "arc_inside",
    "MOTION_KINDS",
]

MOTION_KINDS = ("MOVES", "MOVESKD", "MOVE", "MOVE_AXIS", "CIRCLE", "JOG")
OK, FAILED = 0, 1


class Kinematics(Protocol):
    """What the controller needs from a robot model (mm, deg, world frame)."""

    def tcp_pose(self, q_deg) -> np.ndarray: ...  # (6,) -> (6,)

    def tcp_positions(self, Q_deg) -> np.ndarray: ...  # (k, 6) -> (k, 3)


@dataclass(frozen=True)
class ModuleKinematics:
    """Adapter from ``planner.robot.kinematics`` (functions of a loaded robot) to :class:`Kinematics`."""

    robot: object
    module: object

    def tcp_pose(self, q_deg) -> np.ndarray:
        return np.asarray(self.module.tcp_pose(self.robot, np.asarray(q_deg, dtype=float)), float)

    def tcp_positions(self, Q_deg) -> np.ndarray:
        return np.asarray(self.module.tcp_positions(self.robot, np.asarray(Q_deg, dtype=float)), float)

    def solve_ik(self, pose6, q_seed_deg=None):
        return self.module.solve_ik(self.robot, np.asarray(pose6, dtype=float), q_seed_deg)


@dataclass(frozen=True, eq=False)
class Motion:
    """One motion command, targets resolved to absolute world values (mm, deg).

    kind: MOVES, MOVESKD, MOVE (joint-interpolated, to ``target`` location or ``joints``),
    MOVE_AXIS (``axis`` 1-based, ``axis_value`` the axis's absolute target in deg), CIRCLE
    (``via`` + ``target``, or ``center`` + ``angle`` deg + ``plane`` 0 XY / 1 XZ / 2 YZ), JOG
    (``axis``, ``velocity``).
    """

    kind: str
    target: np.ndarray | None = None
    joints: np.ndarray | None = None
    axis: int | None = None
    axis_value: float | None = None
    via: np.ndarray | None = None
    center: np.ndarray | None = None
    angle: float | None = None
    plane: int = 0
    velocity: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in MOTION_KINDS:
            raise ValueError(f"unknown motion kind {self.kind!r}; expected one of {MOTION_KINDS}")

    @classmethod
    def moves(cls, target, kd: bool = False) -> "Motion":
        return cls("MOVESKD" if kd else "MOVES", target=_pose6(target))

    @classmethod
    def move(cls, target=None, joints=None) -> "Motion":
        return cls("MOVE", target=None if target is None else _pose6(target),
                   joints=None if joints is None else np.asarray(joints, dtype=float))

    @classmethod
    def single_axis(cls, axis: int, value: float) -> "Motion":
        return cls("MOVE_AXIS", axis=int(axis), axis_value=float(value))

    @classmethod
    def circle(cls, via, target) -> "Motion":
        return cls("CIRCLE", via=_pose6(via), target=_pose6(target))

    @classmethod
    def circle_center(cls, center, angle: float, plane: int = 0) -> "Motion":
        return cls("CIRCLE", center=np.asarray(center, dtype=float), angle=float(angle), plane=int(plane))

    @classmethod
    def jog(cls, axis: int | None, velocity: float) -> "Motion":
        return cls("JOG", axis=axis, velocity=float(velocity))


@dataclass(frozen=True)
class Verdict:
    """``kind``: "inside", "transfer", "recovery", "unchecked" (legal), "refused", or
    "unknown" (not legal, not refused: what it needs — a start, joints, a robot model — is not
    known; the checker's *undecided*)."""

    legal: bool
    kind: str
    reason: str
    link: Link | None = None


@dataclass
class RobotState:
    name: str
    element_id: int
    workspaces: WorkspaceSet | None = None
    active: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    enabled: bool = False
    conveyor_tracking: bool = False
    pose: np.ndarray | None = None
    joints: np.ndarray | None = None
    kinematics: Kinematics | None = None
    convention: str = geo.DEFAULT_CONVENTION

    @property
    def active_numbers(self) -> tuple[int, ...]:
        if self.workspaces is None:
            return ()
        return tuple(n for n, a in zip(self.workspaces.numbers, self.active) if a)

    @property
    def checking(self) -> bool:
        """Whether motions are checked now (rule 3: some workspace active; rule 6)."""
        return self.workspaces is not None and bool(self.active.any()) and not self.conveyor_tracking


def _pose6(p) -> np.ndarray:
    p = np.asarray(p, dtype=float).reshape(-1)
    if p.shape[0] == 3:
        p = np.concatenate([p, np.zeros(3)])
    if p.shape != (6,):
        raise ValueError(f"expected a pose (6,) or a point (3,), got shape {p.shape}")
    return p


def _fmt(p) -> str:
    return "(" + ", ".join(f"{v:.6g}" for v in np.asarray(p)[:3]) + ")"


# -- arcs ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Arc:
    """A circular arc c + r (cos phi e1 + sin phi e2), phi in [0, sweep] rad; e1 points at the
    start. ``r == 0`` is a point; ``sweep == 0`` with ``r < 0`` is never made."""

    center: np.ndarray
    radius: float
    e1: np.ndarray
    e2: np.ndarray
    sweep: float

    def points(self, k: int) -> np.ndarray:
        """k + 1 points at equal angles, (k + 1, 3)."""
        phi = np.linspace(0.0, self.sweep, k + 1)
        return (self.center + self.radius * (np.cos(phi)[:, None] * self.e1
                                             + np.sin(phi)[:, None] * self.e2))

    @property
    def end(self) -> np.ndarray:
        return self.points(1)[-1]


def arc_from_points(p0, via, p1, rel_tol: float = 1e-9) -> Arc | None:
    """The arc from p0 through via to p1 (3,) each, mm; None when they are collinear."""
    p0, via, p1 = (np.asarray(x, dtype=float)[:3] for x in (p0, via, p1))
    a, b = via - p0, p1 - p0
    n = np.cross(a, b)
    nn = float(n @ n)
    if nn <= rel_tol ** 2 * float(a @ a) * float(b @ b) or nn == 0.0:
        return None  # |sin| of the angle at p0 below rel_tol: collinear
    # Circumcentre of the triangle p0, via, p1.
    c = p0 + (np.cross(n, a) * (b @ b) + np.cross(b, n) * (a @ a)) / (2.0 * nn)
    r = float(np.linalg.norm(p0 - c))
    n = n / math.sqrt(nn)
    e1 = (p0 - c) / r
    e2 = np.cross(n, e1)
    phi_t = math.atan2(float((p1 - c) @ e2), float((p1 - c) @ e1)) % (2 * math.pi)
    if phi_t == 0.0:
        phi_t = 2 * math.pi
    return Arc(c, r, e1, e2, phi_t)


_PLANE_NORMAL = {0: (2, 0, 1), 1: (1, 2, 0), 2: (0, 1, 2)}  # plane -> (normal axis, u, v)


def arc_from_center(p0, center, angle_deg: float, plane: int = 0) -> Arc:
    """The arc from p0 about ``center`` by ``angle_deg`` in plane 0 XY, 1 XZ, 2 YZ.

    The centre's in-plane coordinates are used; its coordinate along the plane normal is taken
    from p0 (the arc lies in the plane through p0). Positive angles turn right-handed about
    +z (XY), +y (XZ) and +x (YZ).
    """
    if plane not in _PLANE_NORMAL:
        raise ValueError(f"CirclePlane must be 0 (XY), 1 (XZ) or 2 (YZ), got {plane}")
    p0 = np.asarray(p0, dtype=float)[:3]
    center = np.asarray(center, dtype=float).reshape(-1)
    k, iu, iv = _PLANE_NORMAL[plane]
    c = p0.copy()
    if center.shape[0] >= 3:
        c[iu], c[iv] = center[iu], center[iv]
    elif center.shape[0] == 2:
        c[iu], c[iv] = center[0], center[1]  # a 2-D centre in the plane's own (u, v)
    else:
        raise ValueError("CircleCenter needs 2 or 3 coordinates")
    normal = np.zeros(3)
    normal[k] = 1.0 if angle_deg >= 0 else -1.0
    r = float(np.linalg.norm(p0 - c))
    if r == 0.0:
        return Arc(c, 0.0, np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), 0.0)
    e1 = (p0 - c) / r
    e2 = np.cross(normal, e1)
    return Arc(c, r, e1, e2, math.radians(abs(angle_deg)))


def _eroded(o, R, d, eps, s):
    """Boxes shrunk by s mm on every face (grown by eps first); boxes that vanish are dropped."""
    d2 = d + 2 * eps[:, None] - 2 * s
    keep = np.all(d2 >= 0, axis=1)
    o2 = o - np.einsum("mij,mj->mi", R, np.repeat(eps[:, None], 3, axis=1)) \
        + np.einsum("mij,mj->mi", R, np.full((len(o), 3), s))
    return o2[keep], R[keep], d2[keep]


def arc_inside(wset: WorkspaceSet, arc: Arc, active=None, tol_mm: float = 0.05,
               max_pieces: int = 200_000) -> tuple[bool, str]:
    """Does the whole arc stay inside the union of the active workspaces? (conservative)

    Returns (ok, reason). See the module docstring for the method.
    """
    mask = leg.active_mask(wset, active)
    o, R, d, eps = (wset.origins[mask], wset.rotations[mask], wset.dims[mask],
                    wset.surface_eps[mask])
    if not mask.any():
        return False, "no workspace is active"
    if arc.radius == 0.0 or arc.sweep == 0.0:
        p = arc.center if arc.radius == 0.0 else arc.points(0)[0]
        inside = geo.points_in_boxes(p[None], o, R, d, eps)[0].any()
        return (True, "stays at a point inside the workspaces") if inside else \
            (False, f"the TCP {_fmt(p)} is outside every active workspace")
    s = tol_mm
    for _ in range(3):
        ratio = max(-1.0, min(1.0, 1.0 - s / arc.radius))
        half = math.acos(ratio)  # half angle of a piece whose sagitta is s
        k = max(1, math.ceil(arc.sweep / (2 * half))) if half > 0 else max_pieces
        k = min(k, max_pieces)
        s_eff = arc.radius * (1 - math.cos(arc.sweep / (2 * k)))
        P = arc.points(k)
        inside = geo.points_in_boxes(P, o, R, d, eps).any(axis=1)
        if not inside.all():
            bad = P[int(np.argmin(inside))]
            return False, f"the arc leaves the active workspaces at {_fmt(bad)}"
        oe, Re, de = _eroded(o, R, d, eps, s_eff)
        if len(oe):
            t_in, t_out = geo.clip_segments(P[:-1], P[1:], oe, Re, de, 0.0)
            if geo.intervals_cover(t_in, t_out).all():
                return True, f"the whole arc stays inside the workspaces (chords within {s_eff:.3g} mm)"
        s /= 10.0
    return False, (f"cannot prove the arc stays inside: it passes within {s_eff:.3g} mm of a "
                   "workspace boundary (conservative check)")


# -- WSPC_PARSE_XML, cached per file content -------------------------------------------------------
_PARSED: dict = {}
_PARSED_MAX = 64


def _parsed_set(xml: str, text: str | None, convention: str):
    """The validated set of an XML file (or text), or the error code. Cached by content, so a
    program calling WSPC_PARSE_XML in a loop reads and validates each distinct file once."""
    from planner.io.textfile import read_limited_text
    from planner.rules.validation import parse_xml as _parse

    try:
        if text is None:
            text = read_limited_text(xml, what="workspace XML")
    except WspcError as err:
        return err.code
    except OSError:
        return 100
    key = (text, convention)
    if key not in _PARSED:
        try:
            _PARSED[key] = _parse(xml, text=text, convention=convention)
        except WspcError as err:
            _PARSED[key] = err.code
        except OSError:
            _PARSED[key] = 100
        if len(_PARSED) > _PARSED_MAX:
            _PARSED.pop(next(iter(_PARSED)))
    return _PARSED[key]


# -- the controller ------------------------------------------------------------------------------
class Controller:
    """The controller's workspace feature, per robot. See the module docstring."""

    def __init__(self, *, deactivate_while_enabled: bool = False, arc_tolerance_mm: float = 0.05):
        self.robots: dict[str, RobotState] = {}
        self.deactivate_while_enabled = deactivate_while_enabled
        self.arc_tolerance_mm = float(arc_tolerance_mm)
        self._next_id = 1

    # -- robots -----------------------------------------------------------------------------
    def add_robot(self, name: str, workspaces: WorkspaceSet | None = None, *,
                  element_id: int | None = None, active="all", enabled: bool = False,
                  pose=None, joints=None, kinematics: Kinematics | None = None,
                  convention: str | None = None) -> int:
        """Register a robot; returns its element id. ``active``: "all", "none" or numbers."""
        key = name.lower()
        if key in self.robots:
            raise ValueError(f"robot {name!r} is already registered")
        eid = self._next_id if element_id is None else int(element_id)
        if any(r.element_id == eid for r in self.robots.values()):
            raise ValueError(f"element id {eid} is already used")
        self._next_id = max(self._next_id, eid + 1)
        conv = convention or (workspaces.convention if workspaces is not None else geo.DEFAULT_CONVENTION)
        st = RobotState(name, eid, kinematics=kinematics, convention=conv, enabled=enabled)
        self.robots[key] = st
        if workspaces is not None:
            self._install(st, workspaces, active)
        if joints is not None:
            self.set_joints(name, joints)
        if pose is not None:
            self.set_pose(name, pose)
        return eid

    def _install(self, st: RobotState, wset: WorkspaceSet, active="none") -> None:
        st.workspaces = wset
        if isinstance(active, str):
            flag = {"all": True, "none": False}[active]
            st.active = np.full(len(wset), flag, dtype=bool)
        else:
            st.active = leg.active_mask(wset, active).copy()

    def robot(self, robot) -> RobotState | None:
        """The robot by name (case-insensitive) or element id; None when unknown."""
        if isinstance(robot, RobotState):
            return robot
        if isinstance(robot, str):
            return self.robots.get(robot.lower())
        if isinstance(robot, (int, np.integer)) and not isinstance(robot, bool):
            return next((r for r in self.robots.values() if r.element_id == int(robot)), None)
        return None

    def _need(self, robot) -> RobotState:
        st = self.robot(robot)
        if st is None:
            raise WspcError(Code.PROGRAM_UNKNOWN_ROBOT, f"no robot {robot!r} (have {[r.name for r in self.robots.values()]})")
        return st

    def set_pose(self, robot, pose) -> None:
        self._need(robot).pose = _pose6(pose).copy()

    def set_joints(self, robot, joints, update_pose: bool = True) -> None:
        st = self._need(robot)
        st.joints = np.asarray(joints, dtype=float).reshape(-1).copy()
        if update_pose and st.kinematics is not None:
            st.pose = _pose6(st.kinematics.tcp_pose(st.joints))

    def set_enabled(self, robot, enabled: bool) -> int:
        st = self.robot(robot)
        if st is None:
            return FAILED
        st.enabled = bool(enabled)
        return OK

    def enable(self, robot) -> int:
        return self.set_enabled(robot, True)

    def disable(self, robot) -> int:
        return self.set_enabled(robot, False)

    def set_conveyor_tracking(self, robot, on: bool) -> int:
        """Rule 6: while tracking a conveyor, workspaces are not active (nothing is checked)."""
        st = self.robot(robot)
        if st is None:
            return FAILED
        st.conveyor_tracking = bool(on)
        return OK

    # -- the WSPC functions -----------------------------------------------------------------
    def parse_xml(self, robot, xml, *, text: str | None = None) -> int:
        """WSPC_PARSE_XML: load a set from an XML file (or ``text``). 0, or an error code.

        Refused while the robot is enabled (rule 4: E410). The new set has no workspace active.
        """
        st = self.robot(robot)
        if st is None:
            return 403
        if st.enabled:
            return 410
        got = _parsed_set(str(xml), text, st.convention)
        if isinstance(got, int):
            return got
        self._install(st, got, "none")
        return OK

    def load_set(self, robot, wset: WorkspaceSet, active="none") -> int:
        """Programmatic WSPC_PARSE_XML for an already-built set (same rule 4). 0 or E410/E403."""
        st = self.robot(robot)
        if st is None:
            return 403
        if st.enabled:
            return 410
        self._install(st, wset, active)
        return OK

    def get_num(self, robot) -> int:
        """WSPC_GET_NUM: how many workspaces the robot's set has (0 when none; -1 unknown robot)."""
        st = self.robot(robot)
        if st is None:
            return -1
        return 0 if st.workspaces is None else len(st.workspaces)

    def _set_active(self, robot, numbers, value: bool) -> int:
        st = self.robot(robot)
        if st is None or st.workspaces is None:
            return FAILED
        if st.enabled and (value or not self.deactivate_while_enabled):
            return FAILED  # rule 5 (and the conservative reading for deactivation)
        if numbers is None:
            st.active[:] = value
            return OK
        for n in numbers:
            if not isinstance(n, (int, np.integer)) or n not in st.workspaces:
                return FAILED
        for n in numbers:
            st.active[st.workspaces.position_of(int(n))] = value
        return OK

    def activate_all(self, robot) -> int:
        """WSPC_ACTIVATE_ALL: 0, or 1 (no set, unknown robot, robot enabled: rule 5)."""
        return self._set_active(robot, None, True)

    def deactivate_all(self, robot) -> int:
        return self._set_active(robot, None, False)

    def activate(self, robot, ws: int) -> int:
        return self._set_active(robot, [ws], True)

    def deactivate(self, robot, ws: int) -> int:
        return self._set_active(robot, [ws], False)

    def get_index(self, robot) -> int:
        """WSPC_GET_INDEX (rule 16): bit n-1 set for each active workspace n holding the TCP."""
        st = self.robot(robot)
        if st is None:
            return -1
        if st.workspaces is None or st.pose is None or not len(st.workspaces) \
                or st.conveyor_tracking:
            return 0  # rule 6: no workspace is active while tracking a conveyor
        return leg.index_bitmask(st.workspaces, st.pose[None, :3], st.active)

    def _find(self, robot, ws: int, linked: int, kind: str) -> tuple[int, np.ndarray]:
        st = self.robot(robot)
        zeros = np.zeros(6)
        if st is None or st.workspaces is None or ws not in st.workspaces:
            return FAILED, zeros
        w = st.workspaces[ws]
        point = w.entry_from(linked) if kind == "entry" else w.exit_to(linked)
        if point is None:
            return FAILED, zeros
        loc = zeros.copy()
        loc[:3] = st.workspaces.to_world(ws, point.local)
        if st.pose is not None:
            loc[3:] = st.pose[3:]
        return OK, loc

    def find_entry(self, robot, ws: int, linked_ws: int) -> tuple[int, np.ndarray]:
        """WSPC_FIND_ENTRY: (0, entry location of ``ws`` from ``linked_ws``) or (1, zeros)."""
        return self._find(robot, ws, linked_ws, "entry")

    def find_exit(self, robot, ws: int, linked_ws: int) -> tuple[int, np.ndarray]:
        """WSPC_FIND_EXIT: (0, exit location of ``ws`` to ``linked_ws``) or (1, zeros)."""
        return self._find(robot, ws, linked_ws, "exit")

    WSPC_PARSE_XML = parse_xml
    WSPC_GET_NUM = get_num
    WSPC_ACTIVATE_ALL = activate_all
    WSPC_DEACTIVATE_ALL = deactivate_all
    WSPC_ACTIVATE = activate
    WSPC_DEACTIVATE = deactivate
    WSPC_GET_INDEX = get_index
    WSPC_FIND_ENTRY = find_entry
    WSPC_FIND_EXIT = find_exit

    # -- motion legality --------------------------------------------------------------------
    def check_motion(self, robot, motion: Motion) -> Verdict:
        """Would the controller run this motion now? A verdict with its reason (no state change)."""
        st = self.robot(robot)
        if st is None:
            return Verdict(False, "refused", f"no robot {robot!r}")
        return self._check(st, motion)[0]

    def execute(self, robot, motion: Motion) -> Verdict:
        """Check, and when legal run the motion: the TCP (and joints when known) move."""
        st = self.robot(robot)
        if st is None:
            return Verdict(False, "refused", f"no robot {robot!r}")
        verdict, after = self._check(st, motion)
        if verdict.legal:
            pose, joints = after
            st.pose, st.joints = pose, joints
        return verdict

    def _after(self, st: RobotState, motion: Motion):
        """(pose, joints) after the motion, each None when it cannot be known."""
        kin = st.kinematics
        k = motion.kind
        if k in ("MOVES", "MOVESKD"):
            return motion.target.copy(), None
        if k == "MOVE":
            if motion.joints is not None:
                pose = _pose6(kin.tcp_pose(motion.joints)) if kin is not None else None
                return pose, motion.joints.copy()
            return motion.target.copy(), None
        if k == "MOVE_AXIS":
            if st.joints is None or not 1 <= motion.axis <= len(st.joints):
                return None, None
            q = st.joints.copy()
            q[motion.axis - 1] = motion.axis_value
            pose = _pose6(kin.tcp_pose(q)) if kin is not None else None
            return pose, q
        if k == "CIRCLE":
            if motion.target is not None:
                return motion.target.copy(), None
            if st.pose is None:
                return None, None
            arc = arc_from_center(st.pose, motion.center, motion.angle, motion.plane)
            pose = st.pose.copy()
            pose[:3] = arc.end
            return pose, None
        return None, None  # JOG: travel unknown

    def _check(self, st: RobotState, motion: Motion):
        after = self._after(st, motion)
        if not st.checking:
            why = ("conveyor tracking: workspaces are not active (rule 6)" if st.conveyor_tracking
                   else "no workspace is active: nothing is checked (rule 3)")
            return Verdict(True, "unchecked", why), after
        k = motion.kind
        if k in ("MOVES", "MOVESKD"):
            if st.pose is None:
                return Verdict(False, "unknown", "the start of the move is unknown "
                               "(give a start pose or joints)"), after
            return self._straight_verdict(st, st.pose, motion.target, k), after
        if k == "MOVE":
            return Verdict(False, "refused", "joint-interpolated MOVE is not allowed while "
                           f"workspaces {list(st.active_numbers)} are active (rule 7); use MOVES, "
                           "or single-axis moves (rule 14)"), after
        if k == "JOG":
            return Verdict(False, "refused", "JOG is not allowed while workspaces are active: "
                           "its travel is not a checked path and it is never a way between "
                           "workspaces (rule 13.1)"), after
        if k == "CIRCLE":
            return self._circle_verdict(st, motion), after
        return self._axis_verdict(st, motion), after

    def _inside_any(self, st: RobotState, p) -> tuple[int, ...]:
        w = st.workspaces
        hit = w.contains(np.asarray(p, dtype=float)[None, :3])[0] & st.active
        return tuple(n for n, h in zip(w.numbers, hit) if h)

    def _straight_verdict(self, st: RobotState, p0, p1, name: str) -> Verdict:
        w = st.workspaces
        v = leg.straight_verdicts(w, p0[None, :3], p1[None, :3], st.active)
        kind = int(v.kind[0])
        if kind == leg.KIND_INSIDE:
            nums = sorted(set(self._inside_any(st, p0)) | set(self._inside_any(st, p1)))
            return Verdict(True, "inside", f"{name} stays inside the active workspaces {nums}")
        if kind == leg.KIND_TRANSFER:
            link = w.links[int(v.link[0])]
            return Verdict(True, "transfer", f"{name} is the exit->entry path "
                           f"{link.src}->{link.dst} (rule 13)", link)
        return Verdict(False, "refused", self._straight_reason(st, p0, p1, name))

    def _straight_reason(self, st: RobotState, p0, p1, name: str) -> str:
        w = st.workspaces
        p0, p1 = np.asarray(p0, float)[:3], np.asarray(p1, float)[:3]
        # Near-misses of a transfer: starts at an exit point but does not end at its entry.
        for link in w.links:
            if not (st.active[w.position_of(link.src)] and st.active[w.position_of(link.dst)]):
                continue
            ex = w[link.src].exit_to(link.dst)
            if w.at_point(p0, link.src, ex):
                en = w[link.dst].entry_from(link.src)
                dist = float(np.linalg.norm(p1 - link.entry_world))
                if not w.at_point(p1, link.dst, en):
                    return (f"{name} starts at the exit point of workspace {link.src} towards "
                            f"{link.dst} but ends {dist:.3g} mm from its entry point "
                            f"{_fmt(link.entry_world)} (tolerance {w[link.dst].tolerance:g} mm "
                            "inside the workspace, rule 11), so it is no exit->entry path and "
                            "leaves the workspaces (rule 13)")
        if not self._inside_any(st, p0):
            return (f"{name} starts at {_fmt(p0)}, outside every active workspace and not at an "
                    "exit point (rule 13)")
        mask = st.active
        t_in, t_out = geo.clip_segments(p0[None], p1[None], w.origins[mask], w.rotations[mask],
                                        w.dims[mask], w.surface_eps[mask])
        t = _first_gap(t_in[0], t_out[0])
        where = p0 + t * (p1 - p0)
        target = "" if self._inside_any(st, p1) else f"; its end {_fmt(p1)} is outside them"
        return (f"{name} leaves the active workspaces at {_fmt(where)}{target}; only an "
                "exit->entry path may go between workspaces (rule 13)")

    def check_straight_batch(self, robot, targets, start=None):
        """Rule 13 for a chain of straight moves start -> targets[0] -> targets[1] ...

        targets (n, 3+) mm. Returns (kind int (n,), link int (n,)) as ``legality`` gives them
        (all KIND_INSIDE when nothing is checked). No state change.
        """
        st = self._need(robot)
        T = np.atleast_2d(np.asarray(targets, dtype=float))
        n = len(T)
        if not st.checking:
            return np.full(n, leg.KIND_INSIDE), np.full(n, -1)
        p_start = st.pose if start is None else _pose6(start)
        if p_start is None:
            raise ValueError("the start is unknown")
        P0 = np.vstack([p_start[None, :3], T[:-1, :3]])
        v = leg.straight_verdicts(st.workspaces, P0, T[:, :3], st.active)
        return v.kind, v.link

    def _circle_verdict(self, st: RobotState, motion: Motion) -> Verdict:
        if st.pose is None:
            return Verdict(False, "unknown", "the start of the CIRCLE is unknown")
        if motion.via is not None:
            arc = arc_from_points(st.pose, motion.via, motion.target)
            if arc is None:
                return Verdict(False, "refused", "CIRCLE points are collinear: no circle")
        else:
            arc = arc_from_center(st.pose, motion.center, motion.angle, motion.plane)
        ok, why = arc_inside(st.workspaces, arc, st.active, self.arc_tolerance_mm)
        if ok:
            return Verdict(True, "inside", "CIRCLE: " + why)
        return Verdict(False, "refused", f"CIRCLE: {why}; CIRCLE is never a way between "
                       "workspaces (rule 13.1)")

    def _axis_verdict(self, st: RobotState, motion: Motion) -> Verdict:
        name = f"single-axis Move A{motion.axis}"
        if st.pose is not None and not self._inside_any(st, st.pose):
            return Verdict(True, "recovery", f"{name} starts outside every active workspace: "
                           "the way back from a random location (rule 14)")
        if st.pose is None and st.kinematics is None:
            return Verdict(False, "unknown", f"{name}: the TCP position is unknown and there is "
                           "no robot model, so it cannot be told whether it starts outside the "
                           "workspaces (rule 14)")
        if st.kinematics is None:
            return Verdict(False, "unknown", f"{name} starts inside a workspace: checking its "
                           "swept TCP arc needs a robot model")
        if st.joints is None:
            return Verdict(False, "unknown", f"{name}: the joint positions are unknown "
                           "(give start joints)")
        if not 1 <= motion.axis <= len(st.joints):
            return Verdict(False, "refused", f"{name}: the robot has {len(st.joints)} axes")
        if st.pose is None:
            st.pose = _pose6(st.kinematics.tcp_pose(st.joints))
            if not self._inside_any(st, st.pose):
                return Verdict(True, "recovery", f"{name} starts outside every active workspace "
                               "(rule 14)")
        ok, why = self._axis_sweep_inside(st, motion.axis - 1, float(motion.axis_value))
        if ok:
            return Verdict(True, "inside", f"{name}: {why}")
        return Verdict(False, "refused", f"{name} starts inside a workspace and {why}")

    def _axis_sweep_inside(self, st: RobotState, i: int, value: float) -> tuple[bool, str]:
        q0 = st.joints
        dq = value - q0[i]
        if abs(dq) > 360.0:
            # A revolute joint turned by more than a full turn sweeps the whole circle: checking
            # one full turn covers every TCP point (and bounds the work: ``Move A1 1e12``).
            dq = math.copysign(360.0, dq)
        pieces = max(1, math.ceil(abs(dq) / 170.0))
        # Per piece: start, 1/4, 1/2, 3/4 (checks), end. One batched call to the model.
        s = np.linspace(0.0, 1.0, 4 * pieces + 1)
        Q = np.repeat(q0[None], len(s), axis=0)
        Q[:, i] = q0[i] + s * dq
        P = np.asarray(st.kinematics.tcp_positions(Q), dtype=float)[:, :3]
        scale = max(1.0, float(np.ptp(P, axis=0).max()))
        for k in range(pieces):
            a, qa, m, qb, b = P[4 * k: 4 * k + 5]
            if np.linalg.norm(b - a) < 1e-9 * scale and np.linalg.norm(m - a) < 1e-9 * scale:
                arc = Arc(a, 0.0, np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), 0.0)
            else:
                arc = arc_from_points(a, m, b)
                if arc is None:  # collinear: a straight sweep (prismatic-like)
                    inside = leg.segments_inside(st.workspaces, a[None], b[None], st.active)[0]
                    if not inside:
                        return False, "its swept TCP path leaves the active workspaces"
                    continue
                for p in (qa, qb):
                    if abs(np.linalg.norm(p - arc.center) - arc.radius) > 1e-6 * scale + 1e-9:
                        return False, "its swept TCP path is not a circular arc (cannot check)"
            ok, why = arc_inside(st.workspaces, arc, st.active, self.arc_tolerance_mm)
            if not ok:
                return False, "its swept TCP arc: " + why
        return True, "its swept TCP arc stays inside the workspaces"


def _first_gap(t_in: np.ndarray, t_out: np.ndarray) -> float:
    """The first parameter in [0, 1] that no interval [t_in, t_out] covers (1.0 if none)."""
    order = np.argsort(t_in)
    reach = 0.0
    for j in order:
        if t_in[j] > t_out[j]:
            continue
        if t_in[j] > reach:
            break
        reach = max(reach, t_out[j])
    return float(min(reach, 1.0))
