"""The one answer type of every request, and its JSON envelope.

Every command (validate, check, route, recover, graph) answers with an ``Answer``: ``kind`` (the
command), ``status`` and a ``body`` of JSON-ready fields. ``Answer.to_json()`` is the envelope
the CLI prints with ``--json`` and batch writes (plus ``id``, ``line``, ``elapsed_s``,
``worker``)::

    {"kind": "route", "status": "ok", "robot": "ROBOT", "workspaces": [1, 2, 3], ...}
    {"kind": "check", "status": "error", "error": {"code", "name", "message", "file", "line"}}

Statuses and exit codes (``EXIT_CODES``): ok 0, refused 1 (check: a motion the controller
refuses), error 2 (bad input), no_route 3, undecided 5 (check: not decidable offline).
Names carry their units (``length_mm``, ``clearance_mm``, ``target_deg``); ``workspaces`` is
always a list of workspace numbers. No NaN or infinity: a figure that is not finite is null.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np

from planner.model.errors import WspcError

__all__ = ["EXIT_CODES", "STATUSES", "Answer", "dumps", "error_answer", "json_safe"]

STATUSES = ("ok", "refused", "error", "no_route", "undecided")
#: status -> the CLI's exit code (README "Exit codes")
EXIT_CODES = {"ok": 0, "refused": 1, "error": 2, "no_route": 3, "undecided": 5}


@dataclass(frozen=True)
class Answer:
    """kind: the command; status: one of ``STATUSES``; body: the JSON-ready figures.
    ``detail``: the domain objects behind the answer (route, check result, graph bytes ...)
    for a face that renders more than JSON (text, pictures); never serialised."""

    kind: str
    status: str
    body: dict = field(default_factory=dict, hash=False)
    detail: object = field(default=None, compare=False, repr=False, hash=False)

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(f"unknown status {self.status!r}")

    @property
    def exit_code(self) -> int:
        return EXIT_CODES[self.status]

    def to_json(self) -> dict:
        return {"kind": self.kind, "status": self.status, **json_safe(self.body)}

    def dumps(self) -> str:
        return dumps(self.to_json())


def error_answer(kind: str, err: WspcError, errors: list[WspcError] | None = None, **extra) -> Answer:
    """The envelope of bad input: ``error`` (the first), and ``errors`` when there are several.
    ``detail`` is the list of ``WspcError`` (for the CLI's one line per error)."""
    body = {**extra, "error": err.to_json()}
    if errors is not None:
        body["errors"] = [e.to_json() for e in errors]
    return Answer(kind, "error", body, detail=list(errors) if errors else [err])


def json_safe(obj):
    """numpy scalars and arrays to Python, tuples to lists, non-finite floats to None,
    -0.0 to 0.0 (so two equal answers are equal texts)."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v + 0.0 if math.isfinite(v) else None
    return obj


def dumps(obj: dict) -> str:
    """One line of JSON, never ``NaN``/``Infinity``."""
    return json.dumps(obj, allow_nan=False, ensure_ascii=False)
