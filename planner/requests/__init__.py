"""The one request layer: a request per command -> a typed ``Answer`` -> one JSON envelope.

The CLI (``planner.cli``) and batch jobs (``planner.batch.jobs``) both build a request, call
``answer(request, loader)`` and render the same ``Answer``: the CLI as text or ``--json``, batch
as a result row (the ``--json`` answer plus ``id``, ``line``, ``elapsed_s``, ``worker``).

=============== =================== ===============================================
command          request             statuses
=============== =================== ===============================================
validate         ValidateRequest     ok, error (every violation in ``errors``)
check            CheckRequest        ok, refused, undecided, error
route            RouteRequest        ok, no_route, error
recover          RecoverRequest      ok, error
graph            GraphRequest        ok, error
=============== =================== ===============================================
"""
from __future__ import annotations

from planner.model.errors import WspcError
from planner.requests.answer import (
    EXIT_CODES,
    STATUSES,
    Answer,
    dumps,
    error_answer,
    json_safe,
)
from planner.requests.check import CheckRequest, check, check_status
from planner.requests.graph import GraphRequest, graph
from planner.requests.loading import LoadedCell, Loader, load
from planner.requests.recover import RecoverRequest, recover
from planner.requests.route import RouteRequest, route
from planner.requests.validate import ValidateRequest, validate

__all__ = [
    "EXIT_CODES",
    "KINDS",
    "STATUSES",
    "Answer",
    "CheckRequest",
    "GraphRequest",
    "LoadedCell",
    "Loader",
    "RecoverRequest",
    "RouteRequest",
    "ValidateRequest",
    "answer",
    "check_status",
    "dumps",
    "error_answer",
    "json_safe",
    "load",
]

_HANDLERS = {ValidateRequest: ("validate", validate), CheckRequest: ("check", check),
             RouteRequest: ("route", route), RecoverRequest: ("recover", recover),
             GraphRequest: ("graph", graph)}
KINDS = tuple(kind for kind, _ in _HANDLERS.values())


def answer(request, loader: Loader | None = None) -> Answer:
    """The answer to one request. Bad input is an ``error`` answer (never raised); a bug in
    the planner is raised (the face reports it as internal). ``loader``: path -> LoadedCell
    (default: read the cell afresh)."""
    kind, handler = _HANDLERS[type(request)]
    try:
        return handler(request, loader or load)
    except WspcError as err:
        if kind == "validate":
            return error_answer(kind, err, [err], valid=False)
        return error_answer(kind, err)
