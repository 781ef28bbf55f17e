"""The workspace model: oriented cuboids with entry/exit points, grouped in a frozen set per robot.

Units are mm and degrees. A workspace's origin O = #{X,Y,Z,Yaw,Pitch,Roll} places its corner;
the cuboid is [0,W]x[0,L]x[0,H] in O's frame (W along local x, L along y, H along z). Entry and
exit points are given in O's frame (rule 9). How (yaw, pitch, roll) become a rotation is the
set's ``convention`` (see ``geometry.EULER_CONVENTIONS``), a cell setting.

These objects hold data and answer geometric questions; the rules of the spec that a set must
satisfy are checked by ``planner.rules.validation``, the controller's run-time rules by
``planner.rules.legality`` and ``planner.rules.controller``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from itertools import chain
from typing import Iterator, Literal

import numpy as np

from planner.model import geometry as geo
from planner.model import pairs_kernel

__all__ = ["LinkPoint", "Workspace", "WorkspaceSet", "Link", "MAX_WORKSPACES"]

from planner.model.conventions import MAX_WORKSPACES  # noqa: E402  (rule 1; re-exported)
PointKind = Literal["entry", "exit"]


@dataclass(frozen=True)
class LinkPoint:
    """An entry or exit point: ``ws_num`` is the linked workspace, ``local`` the point in the
    owning workspace's frame (mm). ``line`` is the XML line it came from (not compared)."""

    kind: PointKind
    ws_num: int
    local: tuple[float, float, float]
    line: int | None = field(default=None, compare=False)

    def label(self, owner: int) -> str:
        return f"workspace {owner} {self.kind} point (ws_num={self.ws_num})"


@dataclass(frozen=True)
class Workspace:
    """One oriented cuboid. ``origin`` = (x, y, z, yaw, pitch, roll), ``dimensions`` = (W, L, H)."""

    number: int
    origin: tuple[float, float, float, float, float, float]
    dimensions: tuple[float, float, float]
    tolerance: float
    entry_points: tuple[LinkPoint, ...] = ()
    exit_points: tuple[LinkPoint, ...] = ()
    name: str = ""
    line: int | None = field(default=None, compare=False)

    @property
    def points(self) -> tuple[LinkPoint, ...]:
        return self.entry_points + self.exit_points

    def rotation(self, convention: str = geo.DEFAULT_CONVENTION) -> np.ndarray:
        return geo.rotation_from_euler(self.origin[3:], convention)

    def position(self) -> np.ndarray:
        return np.asarray(self.origin[:3], dtype=float)

    def entry_from(self, ws: int) -> LinkPoint | None:
        return next((p for p in self.entry_points if p.ws_num == ws), None)

    def exit_to(self, ws: int) -> LinkPoint | None:
        return next((p for p in self.exit_points if p.ws_num == ws), None)


@dataclass(frozen=True, slots=True)  # slots: a 10,000-box set holds ~20,000 of them
class Link:
    """The one path i -> j (rule 12): exit of ``src`` and entry of ``dst``, world mm."""

    src: int
    dst: int
    exit_world: np.ndarray = field(compare=False)
    entry_world: np.ndarray = field(compare=False)

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.entry_world - self.exit_world))


@dataclass(frozen=True)
class WorkspaceSet:
    """The workspaces of one robot, frozen. Geometry arrays are computed once and cached.

    Constructing a set does not validate it (so that a broken set can be reported rule by rule):
    use ``planner.rules.validation.validate`` or ``planner.rules.validation.parse_xml``.
    """

    workspaces: tuple[Workspace, ...]
    convention: str = geo.DEFAULT_CONVENTION
    source: str | None = field(default=None, compare=False)

    # -- lookup -----------------------------------------------------------------------------
    def __iter__(self) -> Iterator[Workspace]:
        return iter(self.workspaces)

    def __len__(self) -> int:
        return len(self.workspaces)

    @cached_property
    def numbers(self) -> tuple[int, ...]:
        return tuple(w.number for w in self.workspaces)

    @cached_property
    def _index(self) -> dict[int, int]:
        return {n: i for i, n in enumerate(self.numbers)}

    def __contains__(self, number: object) -> bool:
        return number in self._index

    def __getitem__(self, number: int) -> Workspace:
        """The workspace with this number (not position)."""
        try:
            return self.workspaces[self._index[number]]
        except KeyError:
            raise KeyError(f"no workspace {number} in the set (have {list(self.numbers)})") from None

    def position_of(self, number: int) -> int:
        return self._index[number]

    # -- geometry arrays (m = number of workspaces) -------------------------------------------
    @cached_property
    def origins(self) -> np.ndarray:
        """(m, 3) float, mm: the corner of each box."""
        return np.array([w.origin[:3] for w in self.workspaces], dtype=float).reshape(-1, 3)

    @cached_property
    def rotations(self) -> np.ndarray:
        """(m, 3, 3): columns are each box's local axes in world coordinates."""
        if not self.workspaces:
            return np.zeros((0, 3, 3))
        ypr = np.array([w.origin[3:] for w in self.workspaces], dtype=float)
        return geo.rotation_from_euler(ypr, self.convention).reshape(-1, 3, 3)

    @cached_property
    def dims(self) -> np.ndarray:
        """(m, 3) float, mm: (W, L, H) of each box."""
        return np.array([w.dimensions for w in self.workspaces], dtype=float).reshape(-1, 3)

    @cached_property
    def tolerances(self) -> np.ndarray:
        return np.array([w.tolerance for w in self.workspaces], dtype=float)

    @cached_property
    def surface_eps(self) -> np.ndarray:
        """(m,) mm: how far off the surface a point may be and still count as on it
        (1e-6 of the box's largest dimension), also the containment slack."""
        return 1e-6 * self.dims.max(axis=1) if len(self) else np.zeros(0)

    def centre(self, number: int) -> np.ndarray:
        i = self._index[number]
        return self.origins[i] + self.rotations[i] @ (self.dims[i] / 2.0)

    def to_world(self, number: int, local) -> np.ndarray:
        i = self._index[number]
        return geo.local_to_world(local, self.origins[i], self.rotations[i])

    def to_local(self, number: int, world) -> np.ndarray:
        i = self._index[number]
        return geo.world_to_local(world, self.origins[i], self.rotations[i])

    @cached_property
    def _origins_local(self) -> np.ndarray:
        """(m, 3) mm: each origin in its own box frame (``o . R``), the per-box term of every
        containment test, computed once per (frozen) set."""
        return np.einsum("mk,mkj->mj", self.origins, self.rotations)

    def contains(self, points, eps: float | None = None) -> np.ndarray:
        """Which points are in which workspace. points (n, 3) mm -> bool (n, m).
        ``eps`` defaults to each box's ``surface_eps``."""
        return geo.points_in_boxes(points, self.origins, self.rotations, self.dims,
                                   self.surface_eps if eps is None else eps, self._origins_local)

    def containing(self, point) -> tuple[int, ...]:
        """Numbers of the workspaces that contain one point (x, y, z)."""
        mask = self.contains(np.asarray(point, dtype=float)[None, :3])[0]
        return tuple(n for n, inside in zip(self.numbers, mask) if inside)

    def at_point(self, tcp, owner: int, point: LinkPoint) -> bool:
        """Rule 11: is the TCP within the tolerance half-sphere of ``point`` of ``owner``?"""
        i = self._index[owner]
        c = self.to_world(owner, point.local)
        return bool(geo.ball_box_hit(np.asarray(tcp, dtype=float)[None, :3], c, self.tolerances[i],
                                     self.origins[i], self.rotations[i], self.dims[i],
                                     self.surface_eps[i])[0])

    @cached_property
    def links(self) -> tuple[Link, ...]:
        """Every exit->entry path whose both ends exist, sorted by (src, dst)."""
        pos_src, pos_dst, ex_w, en_w = self.link_arrays
        nums = np.array(self.numbers, dtype=np.int64)
        return tuple(map(Link, nums[pos_src].tolist(), nums[pos_dst].tolist(), ex_w, en_w))

    @cached_property
    def link_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The links as arrays, in the order of ``links``: (src positions int (L,), dst
        positions int (L,), exit points (L, 3) world mm, entry points (L, 3) world mm).
        Positions index ``workspaces`` (and ``origins``...), not numbers. Read-only."""
        src, dst, ex_local, en_local = [], [], [], []
        index = self._index
        # (owner position, from number) -> entry point, one dict for the whole set.
        entries = {(j, p.ws_num): p for j, w in enumerate(self.workspaces) for p in w.entry_points}
        for i, w in enumerate(self.workspaces):
            for ex in w.exit_points:
                j = index.get(ex.ws_num)
                if j is None:
                    continue
                en = entries.get((j, w.number))
                if en is None:
                    continue
                src.append(i)
                dst.append(j)
                ex_local.append(ex.local)
                en_local.append(en.local)
        if not src:
            none = np.zeros(0, dtype=np.int64)
            return none, none.copy(), np.zeros((0, 3)), np.zeros((0, 3))
        # All points to world in two batched products (the same product as ``to_world``,
        # u @ R.T + o, per point: tests/model/test_workspace.py compares them bit for bit),
        # and the (src, dst) order by one lexsort instead of a Python sort of Link objects.
        k = len(src)
        si, di = np.array(src), np.array(dst)
        ex_u = np.fromiter(chain.from_iterable(ex_local), dtype=float, count=3 * k).reshape(k, 3)
        en_u = np.fromiter(chain.from_iterable(en_local), dtype=float, count=3 * k).reshape(k, 3)
        nums = np.array(self.numbers)
        order = np.lexsort((nums[di], nums[si]))
        si, di = si[order], di[order]
        ex_w = _to_world_rows(ex_u[order], self.origins[si], self.rotations[si])
        en_w = _to_world_rows(en_u[order], self.origins[di], self.rotations[di])
        out = (si.astype(np.int64), di.astype(np.int64), ex_w, en_w)
        for a in out:
            a.flags.writeable = False  # shared with the Link objects (their points are rows)
        return out

    def link(self, src: int, dst: int) -> Link | None:
        return self._link_index.get((src, dst))

    @cached_property
    def _link_index(self) -> dict[tuple[int, int], Link]:
        return {(k.src, k.dst): k for k in self.links}

    @cached_property
    def intersecting_pairs(self) -> tuple[tuple[int, int], ...]:
        """Pairs (a, b), a < b by number, of workspaces whose cuboids intersect (closed:
        touching faces count; separating-axis test). Broad phase ``geo.aabb_overlap_pairs``
        (k-d tree), exact SAT on its candidates in blocks; ~0.1 s at 10,000 sparse boxes."""
        pa, pb = self.intersecting_positions
        nums = np.array(self.numbers, dtype=np.int64)
        return tuple(zip(nums[pa].tolist(), nums[pb].tolist()))

    @cached_property
    def intersecting_positions(self) -> tuple[np.ndarray, np.ndarray]:
        """``intersecting_pairs`` as positions in the set (int64 (P,), (P,); same order, the
        first of each pair the one with the smaller number). Read-only."""
        m = len(self)
        none = np.zeros(0, dtype=np.int64)
        if m >= 2 and pairs_kernel.worth_it(m):
            out = self._compiled_pairs()
        else:
            ia = ib = none
            if m >= 2:
                ia, ib = geo.aabb_overlap_pairs(*geo.boxes_aabb(self.origins, self.rotations,
                                                                self.dims))
            if not len(ia):
                out = (none, none.copy())
            else:
                hit = self._intersect_blocks(ia, ib)
                out = self._by_numbers(ia[hit], ib[hit])
        for a in out:
            a.flags.writeable = False
        return out

    def _compiled_pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """``intersecting_positions`` by ``pairs_kernel``: the same pairs as the numpy path
        (that module's docstring); its undecided pairs are answered by ``boxes_intersect``."""
        o, R, d = self.origins, self.rotations, self.dims
        sweep = len(self) <= pairs_kernel.SWEEP_MAX
        if sweep:  # candidates, tests and the sort by numbers in one compiled call
            ia, ib, verdict = pairs_kernel.set_pairs(o, R, d, self.numbers)
        else:
            ia, ib = geo.aabb_overlap_pairs(*geo.boxes_aabb(o, R, d))
            verdict = pairs_kernel.pair_verdicts(o, R, d, ia, ib)
        ask = np.flatnonzero(verdict == 2)
        if sweep and not len(ask):
            return ia, ib
        hit = verdict == 1
        if len(ask):  # the smaller position first, as the numpy path asks (box A's frame)
            a, b = ia[ask], ib[ask]
            hit[ask] = self._intersect_blocks(np.minimum(a, b), np.maximum(a, b))
        return (ia[hit], ib[hit]) if sweep else self._by_numbers(ia[hit], ib[hit])

    def _intersect_blocks(self, ia: np.ndarray, ib: np.ndarray) -> np.ndarray:
        """``geo.boxes_intersect`` of the pairs of positions ia, ib (k,), bool (k,)."""
        # In blocks: its temporaries are ~1 kB per candidate pair, so a dense set raised far
        # past 16 workspaces (--max-workspaces) once needed gigabytes at once.
        block = 8192
        o, R, d = self.origins, self.rotations, self.dims
        return np.concatenate([
            geo.boxes_intersect(o[ia[k:k + block]], R[ia[k:k + block]], d[ia[k:k + block]],
                                o[ib[k:k + block]], R[ib[k:k + block]], d[ib[k:k + block]])
            for k in range(0, len(ia), block)])

    def _by_numbers(self, ia: np.ndarray, ib: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pairs of positions as (smaller number first), sorted by (number, number); int64."""
        nums = np.array(self.numbers)
        swap = nums[ia] > nums[ib]
        pa, pb = np.where(swap, ib, ia), np.where(swap, ia, ib)
        order = np.lexsort((nums[pb], nums[pa]))
        return pa[order].astype(np.int64), pb[order].astype(np.int64)

    def with_workspace(self, ws: Workspace) -> "WorkspaceSet":
        """A new set with ``ws`` replacing the workspace of the same number (or added)."""
        rest = tuple(w for w in self.workspaces if w.number != ws.number)
        return WorkspaceSet(tuple(sorted(rest + (ws,), key=lambda w: w.number)), self.convention,
                            self.source)


def _to_world_rows(u: np.ndarray, o: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Row k: local point u[k] (3,) of the box (o[k], R[k]) in world mm, computed as
    ``geo.local_to_world`` computes one point (u @ R.T + o), so the numbers are the same."""
    return np.matmul(u[:, None, :], np.swapaxes(R, 1, 2))[:, 0, :] + o
