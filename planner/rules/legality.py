"""Exact legality of straight TCP motions under the controller's workspace rules (rule 13).

A straight move (MOVES, MOVESKD) from p0 to p1 is legal when

* the whole segment stays inside the union of the active workspaces — decided exactly: the
  segment is clipped against every active cuboid (slab test in the box frame) and the parameter
  intervals must cover [0, 1]; or
* it is a transfer: it starts "at" the exit point of an active workspace i towards j (within the
  tolerance half-sphere of rule 11) and ends at the linked entry point of active workspace j
  (within j's tolerance). A transfer may cross any other workspace or none (second figure).

Boxes are closed, and grown by ``WorkspaceSet.surface_eps`` (1e-6 of the box's largest
dimension) so that a move ending on a face — a corner of a route, an exit point — is not refused
for floating-point noise. The router and the program checker both call this module, so what the
router emits is legal by the checker's own test.

Two implementations with the same verdicts (tests/rules/test_legality.py compares them on
random and hard inputs: on faces, edges, tolerance edges, masks, NaN):

* ``straight_verdicts`` / ``segments_inside``: one call of the compiled kernel
  (``legality_kernel``, numba, one thread) per batch, on the set's packed arrays, which are
  built once per set and kept on the set object itself (``_cache``).
* ``straight_verdicts_reference`` / ``segments_inside_reference`` / ``transfer_links``: numpy,
  vectorised over n segments x m boxes (x L links). They answer when the kernel is not loaded
  yet and the call is small (a fresh process's one-off check: importing numba costs ~1 s, see
  ``legality_kernel.MIN_WORK_TO_LOAD``; ``legality_kernel.warm()`` loads it up front), and for
  non-finite input.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.model import geometry as geo
from planner.model.workspace import WorkspaceSet
from planner.rules import legality_kernel as kernel

__all__ = [
    "KIND_INSIDE",
    "KIND_REFUSED",
    "KIND_TRANSFER",
    "StraightVerdicts",
    "active_mask",
    "index_bitmask",
    "segments_inside",
    "segments_inside_reference",
    "straight_verdicts",
    "straight_verdicts_reference",
    "transfer_links",
]

KIND_REFUSED, KIND_INSIDE, KIND_TRANSFER = 0, 1, 2


def active_mask(wset: WorkspaceSet, active=None) -> np.ndarray:
    """bool (m,): ``active`` is None (all), a bool mask (m,), or an iterable of numbers
    (numbers not in the set are ignored)."""
    m = len(wset)
    if active is None:
        return np.ones(m, dtype=bool)
    if isinstance(active, (list, tuple, set, frozenset, range)):
        vals = active  # numbers (the common case: skip numpy's conversion)
    else:
        arr = np.asarray(active)
        if arr.dtype == bool and arr.shape == (m,):
            return arr
        vals = active if arr.dtype == object else arr.ravel()  # a generator: as given
    index = wset._index  # number -> position: O(len(active)), not O(m), on large sets
    out = np.zeros(m, dtype=bool)
    for a in vals:
        i = index.get(int(a))
        if i is not None:
            out[i] = True
    return out


class _SetCache:
    """What the legality test needs of one frozen set, computed once per set and kept on the
    set itself (never a module-level cache shared between sets)."""

    __slots__ = ("all_active", "boxes", "links", "no_links")

    def __init__(self, wset: WorkspaceSet):
        self.boxes = kernel.pack_boxes(wset.origins, wset.rotations, wset.dims, wset.surface_eps,
                                       wset.tolerances)
        self.links = kernel.pack_links(*_all_link_arrays(wset))
        self.no_links = self.links[:0]
        self.all_active = np.ones(len(wset), dtype=bool)  # private: handed to the kernel only


def _cache(wset: WorkspaceSet) -> _SetCache:
    c = wset.__dict__.get("_legality_cache")
    if c is None:
        c = _SetCache(wset)
        wset.__dict__["_legality_cache"] = c  # frozen dataclass: as functools.cached_property does
    return c


_F64 = np.dtype(np.float64)


def _as_points(p, name: str) -> np.ndarray:
    """(n, 3) float64 C-contiguous view (no copy when it already is one) of (n, 3+) points.
    The checks are ordered cheapest first: a small call (8 segments, ~2 us in the kernel)
    should not spend more here than in the kernel."""
    if type(p) is np.ndarray and p.dtype is _F64 and p.ndim == 2:
        if p.shape[1] == 3:
            return p if p.flags.c_contiguous else np.ascontiguousarray(p)
        if p.shape[1] > 3:
            return np.ascontiguousarray(p[:, :3])
    p = np.atleast_2d(np.asarray(p, dtype=float))
    if p.ndim != 2 or p.shape[1] < 3:
        raise ValueError(f"{name}: expected (n, 3) or (n, 6) points in mm, got shape {p.shape}")
    return np.ascontiguousarray(p[:, :3])


def _compiled(wset: WorkspaceSet, p0: np.ndarray, p1: np.ndarray, active, links: bool):
    """int64 (2, n) (kind, link) from the compiled kernel, or None when the numpy reference
    must answer (kernel not loaded and the work too small to load it, or non-finite input)."""
    if not kernel.loaded() and not kernel.worth_it(len(p0) * len(wset)):
        return None
    c = _cache(wset)
    mask = c.all_active if active is None else np.ascontiguousarray(active_mask(wset, active))
    return kernel.straight_verdicts_compiled(p0, p1, c.boxes, mask,
                                             c.links if links else c.no_links)


def segments_inside(wset: WorkspaceSet, p0, p1, active=None) -> np.ndarray:
    """Does each straight segment p0[k] -> p1[k] stay inside the union of active workspaces?

    p0, p1 : (n, 3) float, mm (extra pose columns are ignored). Returns bool (n,).
    Runs the compiled kernel (``planner.rules.legality_kernel``) once it is loaded;
    ``segments_inside_reference`` is the numpy version it is compared with in the tests (0
    differing verdicts) and the one that answers small calls in a process that has not loaded
    numba (see ``legality_kernel.MIN_WORK_TO_LOAD``) and non-finite input.
    """
    p0, p1 = _as_points(p0, "p0"), _as_points(p1, "p1")
    if p0.shape != p1.shape:  # one end for many others: broadcast, as the reference does
        p0, p1 = (np.ascontiguousarray(a) for a in np.broadcast_arrays(p0, p1))
    res = _compiled(wset, p0, p1, active, links=False)
    if res is not None:
        return res[0] == KIND_INSIDE
    return segments_inside_reference(wset, p0, p1, active)


def segments_inside_reference(wset: WorkspaceSet, p0, p1, active=None) -> np.ndarray:
    """The numpy version of ``segments_inside`` (slab clipping, interval cover), kept as the
    reference the compiled kernel is tested against. Same arguments and result."""
    p0, p1 = _as_points(p0, "p0"), _as_points(p1, "p1")
    mask = active_mask(wset, active)
    if not mask.any():
        return np.zeros(len(p0), dtype=bool)
    t_in, t_out = geo.clip_segments(p0, p1, wset.origins[mask], wset.rotations[mask],
                                    wset.dims[mask], wset.surface_eps[mask])
    # A box no segment meets gives only empty intervals and cannot change a verdict; dropping
    # it keeps the cover test (a loop over boxes) short on large sets.
    hit = (t_in <= t_out).any(axis=0)
    return geo.intervals_cover(t_in[:, hit], t_out[:, hit])


def _link_arrays(wset: WorkspaceSet, mask: np.ndarray):
    """Indices into ``wset.links`` of the links whose both workspaces are active (rule 3),
    and their exit/entry owners (positions) and world points."""
    src, dst, ex, en = _all_link_arrays(wset)
    ok = mask[src] & mask[dst] if len(src) else np.zeros(0, dtype=bool)
    ids = np.flatnonzero(ok)
    return ids, src[ids], dst[ids], ex[ids], en[ids]


def _all_link_arrays(wset: WorkspaceSet):
    """(src positions, dst positions, exit points, entry points) of every link, in the order
    of ``wset.links``: the set's own cached arrays (``WorkspaceSet.link_arrays``, read-only)."""
    return wset.link_arrays


def _near_point(p: np.ndarray, c: np.ndarray, owner_idx: np.ndarray, wset: WorkspaceSet) -> np.ndarray:
    """bool (n, L): point p[k] within the tolerance half-sphere of point c[l] of box owner_idx[l]."""
    r = wset.tolerances[owner_idx]
    near = np.linalg.norm(p[:, None, :] - c[None], axis=-1) < r[None]
    o, R, d, e = (wset.origins[owner_idx], wset.rotations[owner_idx], wset.dims[owner_idx],
                  wset.surface_eps[owner_idx])
    u = np.einsum("nk,lkj->nlj", p, R) - np.einsum("lk,lkj->lj", o, R)[None]
    inside = np.all((u >= -e[None, :, None]) & (u <= d[None] + e[None, :, None]), axis=-1)
    return near & inside


def transfer_links(wset: WorkspaceSet, p0, p1, active=None) -> np.ndarray:
    """For each segment, the index into ``wset.links`` of the exit->entry path it realises, or -1.

    p0, p1 : (n, 3) float, mm. Returns int (n,). A segment realises link i->j when p0 is at the
    exit point of i to j and p1 at the entry point of j from i (rule 11 half-spheres).
    """
    p0, p1 = _as_points(p0, "p0"), _as_points(p1, "p1")
    mask = active_mask(wset, active)
    ids, src, dst, ex, en = _link_arrays(wset, mask)
    out = np.full(len(p0), -1, dtype=int)
    if not len(ids) or not len(p0):
        return out
    hit = _near_point(p0, ex, src, wset) & _near_point(p1, en, dst, wset)
    any_hit = hit.any(axis=1)
    out[any_hit] = ids[hit[any_hit].argmax(axis=1)]
    return out


@dataclass(frozen=True)
class StraightVerdicts:
    """Verdicts for n straight moves: ``kind`` int (n,) is KIND_INSIDE, KIND_TRANSFER or
    KIND_REFUSED; ``link`` int (n,) indexes ``wset.links`` for transfers, else -1."""

    kind: np.ndarray
    link: np.ndarray

    @property
    def legal(self) -> np.ndarray:
        return self.kind != KIND_REFUSED


def straight_verdicts(wset: WorkspaceSet, p0, p1, active=None) -> StraightVerdicts:
    """Rule 13 for straight moves, batched. See the module docstring.

    One compiled call per batch once the kernel is loaded (``straight_verdicts_reference``,
    the numpy version, otherwise — same verdicts, tested)."""
    p0, p1 = _as_points(p0, "p0"), _as_points(p1, "p1")
    if p0.shape != p1.shape:
        raise ValueError(f"p0 and p1 must have the same shape, got {p0.shape} and {p1.shape}")
    res = _compiled(wset, p0, p1, active, links=True)
    if res is not None:
        return StraightVerdicts(kind=res[0], link=res[1])
    return straight_verdicts_reference(wset, p0, p1, active)


def straight_verdicts_reference(wset: WorkspaceSet, p0, p1, active=None) -> StraightVerdicts:
    """The numpy version of ``straight_verdicts`` (reference inside test, then the link
    scan of ``transfer_links``); the compiled kernel is tested against it."""
    p0, p1 = _as_points(p0, "p0"), _as_points(p1, "p1")
    if p0.shape != p1.shape:
        raise ValueError(f"p0 and p1 must have the same shape, got {p0.shape} and {p1.shape}")
    inside = segments_inside_reference(wset, p0, p1, active)
    link = np.full(len(p0), -1, dtype=int)
    rest = ~inside
    if rest.any():
        link[rest] = transfer_links(wset, p0[rest], p1[rest], active)
    kind = np.where(inside, KIND_INSIDE, np.where(link >= 0, KIND_TRANSFER, KIND_REFUSED))
    return StraightVerdicts(kind=kind, link=link)


def index_bitmask(wset: WorkspaceSet, point, active=None) -> int:
    """Rule 16 / WSPC_GET_INDEX: bit n-1 set for every active workspace n containing the TCP."""
    mask = active_mask(wset, active)
    inside = wset.contains(_as_points(point, "point"))[0] & mask
    return sum(1 << (n - 1) for n, hit in zip(wset.numbers, inside) if hit)
