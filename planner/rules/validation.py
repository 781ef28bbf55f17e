"""The spec's rules for a workspace set, each with its own error code (2xx).

``validate`` returns every violation, ordered by XML line; ``check`` raises the first one.
Rule numbers in messages are the spec's ("WorkSpace Properties", rules 1-16).

==== ========================================================================================
code rule
==== ========================================================================================
E214 the set has at least one workspace
E201 rule 1: at most ``max_workspaces`` (16) workspaces
E202 rule 2: numbers are positive integers
E203 rule 2: numbers are unique
E204 every number is finite and at most 1e9 in magnitude
E205 dimensions are positive
E213 rule 11: the tolerance radius is positive
E215 ``ws_num`` is a positive integer
E207 rule 8: ``ws_num`` names a workspace of the set
E208 rule 8: ``ws_num`` is not the point's own workspace
E206 rule 10: points lie on the surface, within ``WorkspaceSet.surface_eps`` (1e-6 x largest side)
E209 rule 12: at most one exit point per ordered pair (i -> j)
E210 rule 12: at most one entry point per ordered pair
E211 rule 8: exit i -> j has its entry point of j from i
E212 rule 8: entry of j from i has its exit point of i to j
==== ========================================================================================
"""
from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from planner.model import geometry as geo
from planner.model.errors import WspcError
from planner.model.workspace import MAX_WORKSPACES, LinkPoint, Workspace, WorkspaceSet
from planner.io.cell_toml import read_cell_file
from planner.io.textfile import DEFAULT_MAX_BYTES
from planner.io.workspace_xml import read_workspace_xml

__all__ = ["validate", "check", "MAX_ABS_COORDINATE", "read_xml", "parse_xml", "read_cell", "load_cell"]

#: Larger magnitudes are not coordinates in mm (and would ruin the geometry's precision).
from planner.model.numbers import MAX_ABS_COORDINATE  # noqa: E402 - one bound, written once


def _fmt(x) -> str:
    if isinstance(x, float) and x.is_integer() and abs(x) < 1e15:
        return str(int(x))
    return repr(x) if isinstance(x, float) else str(x)


def _point_label(owner, p: LinkPoint) -> str:
    xyz = ", ".join(_fmt(c) for c in p.local)
    return f"workspace {owner} {p.kind} point (ws_num={_fmt(p.ws_num)}) at ({xyz})"


def _is_index(x) -> bool:
    if isinstance(x, bool):
        return False
    if isinstance(x, (int, np.integer)):
        return x >= 1
    return False


def _finite(x) -> bool:
    try:
        return math.isfinite(x) and abs(x) <= MAX_ABS_COORDINATE
    except TypeError:
        return False


def validate(wset: WorkspaceSet, *, max_workspaces: int = MAX_WORKSPACES,
             lines: Mapping[tuple[int, str], int] | None = None) -> list[WspcError]:
    """Every rule violation of ``wset``, ordered by line (errors without a line last).

    Parameters
    ----------
    wset : the set (need not be valid; numbers may be of any type)
    max_workspaces : rule 1's limit, 16; raise it only for design studies and benchmarks
    lines : optional ``{(position of the workspace in the set, element name): line}`` from the
        XML reader, so that e.g. a bad ``<dimensions>`` is reported at its own line rather than
        the workspace's.

    Returns
    -------
    list of WspcError (empty: the set is valid)
    """
    lines = lines or {}
    errs: list[WspcError] = []
    src = wset.source

    def add(code, msg, line, ws=None, point=None):
        errs.append(WspcError(code, msg, src, line, ws if _is_index(ws) else None, point))

    if len(wset) == 0:
        add(214, "the workspace set has no workspace (at least one is needed)", None)
        return errs
    if len(wset) > max_workspaces:
        extra = wset.workspaces[max_workspaces]
        add(201, f"rule 1: {len(wset)} workspaces in one set, at most {max_workspaces} allowed "
                 f"(workspace {_fmt(extra.number)} is number {max_workspaces + 1})",
            extra.line, extra.number)

    first_line: dict[object, Workspace] = {}
    for w in wset:
        n = w.number
        if not _is_index(n):
            add(202, f"rule 2: workspace number {_fmt(n)} is not a positive integer (1, 2, 3, ...)",
                w.line)
        elif n > max_workspaces and len(wset) <= max_workspaces:  # else E201 says it
            # WSPC_GET_INDEX reports workspace n as bit n-1 of a long: with at most 16
            # workspaces per set, the numbers are 1..16.
            add(202, f"rule 2: workspace number {n} is above {max_workspaces} (numbers are "
                     f"1..{max_workspaces}, one bit each in WSPC_GET_INDEX)", w.line, n)
        elif n in first_line:
            prev = first_line[n]
            at = f" (first at line {prev.line})" if prev.line is not None else ""
            add(203, f"rule 2: workspace number {n} is used twice{at}", w.line, n)
        else:
            first_line[n] = w
    numbers = set(first_line)

    for pos, w in enumerate(wset):
        n = w.number
        label = f"workspace {_fmt(n)}"

        def line_of(tag, _pos=pos, _w=w):
            return lines.get((_pos, tag), _w.line)

        names = ("x", "y", "z", "yaw", "pitch", "roll")
        bad = [f"{a}={_fmt(v)}" for a, v in zip(names, w.origin) if not _finite(v)]
        if bad:
            add(204, f"{label}: origin has non-finite or out-of-range values "
                     f"({', '.join(bad)}; |value| must be <= {MAX_ABS_COORDINATE:g})",
                line_of("origin"), n)
        dims_ok = True
        bad = [f"{a}={_fmt(v)}" for a, v in zip("xyz", w.dimensions) if not _finite(v)]
        if bad:
            dims_ok = False
            add(204, f"{label}: dimensions have non-finite or out-of-range values "
                     f"({', '.join(bad)})", line_of("dimensions"), n)
        else:
            bad = [f"{a}={_fmt(v)}" for a, v in zip("xyz", w.dimensions) if not v > 0]
            if bad:
                dims_ok = False
                add(205, f"{label}: dimensions must be positive ({', '.join(bad)})",
                    line_of("dimensions"), n)
        if not _finite(w.tolerance):
            add(204, f"{label}: tolerance radius {_fmt(w.tolerance)} is not finite or out of "
                     "range", line_of("tolerance"), n)
        elif not w.tolerance > 0:
            add(213, f"rule 11: {label}: tolerance radius must be positive, got "
                     f"{_fmt(w.tolerance)}", line_of("tolerance"), n)

        seen: dict[tuple[str, object], LinkPoint] = {}
        for p in w.points:
            plabel = _point_label(_fmt(n), p)
            if not all(_finite(c) for c in p.local):
                add(204, f"{plabel}: coordinates are not finite or out of range", p.line, n,
                    p.kind)
            elif dims_ok:
                dist = float(geo.distance_to_surface(np.asarray(p.local, float),
                                                     np.asarray(w.dimensions, float)))
                eps = 1e-6 * max(w.dimensions)
                if dist > eps:
                    d = np.asarray(w.dimensions, float)
                    u = np.asarray(p.local, float)
                    where = "inside" if np.all((u > 0) & (u < d)) else "outside"
                    add(206, f"rule 10: {plabel} is not on the surface of the "
                             f"{_fmt(w.dimensions[0])}x{_fmt(w.dimensions[1])}x"
                             f"{_fmt(w.dimensions[2])} box: it is {where}, {dist:.6g} mm away "
                             f"(allowed {eps:.3g} mm)", p.line, n, p.kind)
            j = p.ws_num
            if not _is_index(j):
                add(215, f"{plabel}: ws_num {_fmt(j)} is not a positive integer", p.line, n,
                    p.kind)
                continue
            if _is_index(n) and j == n:
                add(208, f"rule 8: {plabel} links the workspace to itself", p.line, n, p.kind)
                continue
            if j not in numbers:
                have = ", ".join(str(k) for k in sorted(numbers))
                add(207, f"rule 8: {plabel}: ws_num {j} names no workspace of the set "
                         f"(have {have})", p.line, n, p.kind)
                continue
            key = (p.kind, j)
            if key in seen:
                prev = seen[key]
                code = 209 if p.kind == "exit" else 210
                pair = f"{n} -> {j}" if p.kind == "exit" else f"{j} -> {n}"
                add(code, f"rule 12: {plabel} is a second {p.kind} point for the path {pair} "
                          f"(the first is at line {prev.line})", p.line, n, p.kind)
                continue
            seen[key] = p
            if not _is_index(n) or first_line.get(n) is not w:
                continue  # the owner's number is broken: pairing would be guesswork
            other = first_line[j]
            if p.kind == "exit" and other.entry_from(n) is None:
                add(211, f"rule 8: {plabel}: exit {n} -> {j} has no entry point in workspace "
                         f"{j} with ws_num={n}", p.line, n, p.kind)
            if p.kind == "entry" and other.exit_to(n) is None:
                add(212, f"rule 8: {plabel}: entry {j} -> {n} has no exit point in workspace "
                         f"{j} with ws_num={n}", p.line, n, p.kind)

    big = float("inf")
    return sorted(errs, key=lambda e: (big if e.line is None else e.line))


def check(wset: WorkspaceSet, *, max_workspaces: int = MAX_WORKSPACES,
          lines: Mapping[tuple[int, str], int] | None = None) -> WorkspaceSet:
    """Raise the first violation of ``validate`` (as ``WspcError``); return ``wset`` if valid."""
    errs = validate(wset, max_workspaces=max_workspaces, lines=lines)
    if errs:
        raise errs[0]
    return wset


# -- reading and checking together: what WSPC_PARSE_XML does -------------------------------------
def read_xml(source, *, text: str | None = None, convention: str = geo.DEFAULT_CONVENTION,
             max_workspaces: int = MAX_WORKSPACES, max_bytes: int = DEFAULT_MAX_BYTES,
             ) -> tuple[WorkspaceSet, list[WspcError]]:
    """Read a workspace set and return it with ALL its rule violations (possibly none).

    A file that cannot be read as a workspace set at all (1xx) raises ``WspcError`` at once
    (``planner.io.workspace_xml.read_workspace_xml``); the spec's set rules (2xx) are returned as
    a list ordered by line.
    """
    wset, lines = read_workspace_xml(source, text=text, convention=convention, max_bytes=max_bytes)
    errors = validate(wset, max_workspaces=max_workspaces, lines=lines)
    return wset, [e.with_source(file=str(source)) for e in errors]


def parse_xml(source, *, text: str | None = None, convention: str = geo.DEFAULT_CONVENTION,
              max_workspaces: int = MAX_WORKSPACES, max_bytes: int = DEFAULT_MAX_BYTES,
              validate: bool = True) -> WorkspaceSet:
    """``WSPC_PARSE_XML``: read a workspace-set XML file and check every rule of the spec.

    Parameters
    ----------
    source : path, or the display name of ``text``
    text : the XML itself (then ``source`` is only used in messages)
    convention : how (yaw, pitch, roll) become a rotation ("zyx" or "xyz")
    max_workspaces : rule 1's limit (16); raise it only for design studies
    max_bytes : files larger than this are refused before reading (E101)
    validate : False returns the set even if it breaks a 2xx rule (see ``read_xml``)

    Raises
    ------
    WspcError
        the first problem, with code, file and line.
    """
    if not validate:
        return read_workspace_xml(source, text=text, convention=convention, max_bytes=max_bytes)[0]
    wset, errors = read_xml(source, text=text, convention=convention,
                            max_workspaces=max_workspaces, max_bytes=max_bytes)
    if errors:
        raise errors[0]
    return wset


def read_cell(path, *, max_workspaces: int = MAX_WORKSPACES, max_bytes: int = DEFAULT_MAX_BYTES):
    """The cell (TOML, or a bare XML) and every rule violation of its workspace set.

    Errors in the cell file itself, and 1xx errors of the XML, raise ``WspcError`` at once.
    """
    cell, xml_name, lines = read_cell_file(path, max_bytes=max_bytes)
    errors = validate(cell.workspaces, max_workspaces=max_workspaces, lines=lines)
    return cell, [e.with_source(file=xml_name) for e in errors]


def load_cell(path, *, max_workspaces: int = MAX_WORKSPACES, max_bytes: int = DEFAULT_MAX_BYTES):
    """Read a cell and raise the first rule violation of its workspace set (``WspcError``)."""
    cell, errors = read_cell(path, max_workspaces=max_workspaces, max_bytes=max_bytes)
    if errors:
        raise errors[0]
    return cell
