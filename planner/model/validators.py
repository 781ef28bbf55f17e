"""One validator per input kind that a user types or a job file holds.

Requests, the CLI and batch jobs all go through these, so the same text is accepted (or refused,
with the same code) whichever face it came in by.

- ``pose6``: a TCP pose, ``"#{x, y, z, yaw, pitch, roll}"`` (the ``#`` and braces may be left
  out) or a sequence of six numbers -> (6,) float, mm and deg. E405 for anything but six
  numbers, E406 for NaN/infinity. Never padded: three numbers are an error, not a pose.
- ``joints``: ``"a1,...,an"`` (braces allowed) or a sequence -> (n,) float, deg. E408.
- ``workspace_numbers``: ``"1,2,3"`` or ``[1, 2, 3]`` -> a tuple of ints (None passes through);
  the code to raise is the caller's (503 router, 504 route options, ...).
- ``ws_frame_pose``: ``"ws3:#{x,y,z,yaw,pitch,roll}"`` -> (3, (6,)) a pose in workspace 3's
  own frame; a plain pose -> (None, (6,)).
- ``positive`` / ``non_negative``: one finite number of a unit.

Numbers follow the one numeric grammar of ``planner.model.numbers`` (ASCII digits only: a
full-width ``１００`` or an Arabic-Indic digit is refused, as the controller refuses it) and a
pose's values its ranges (``MAX_ABS_COORDINATE`` mm, ``MAX_ABS_ANGLE`` deg; E406 beyond).
"""
from __future__ import annotations

import math
import re
from collections.abc import Sequence

import numpy as np

from planner.model.errors import Code, WspcError
from planner.model.numbers import MAX_ABS_ANGLE, MAX_ABS_COORDINATE, is_number_text

__all__ = [
    "joints",
    "non_negative",
    "number",
    "pose6",
    "positive",
    "workspace_numbers",
    "ws_frame_pose",
]

_NONFINITE_RE = re.compile(r"[+-]?(?:nan|inf|infinity)\Z", re.IGNORECASE)
_WS_PREFIX = re.compile(r"\s*ws\s*([0-9]+)\s*:\s*(.*)\Z", re.IGNORECASE | re.DOTALL)


def number(text: str, what: str, *, bad: int = Code.BAD_LOCATION,
           nonfinite: int = Code.LOCATION_NOT_FINITE) -> float:
    """One ASCII number -> float; ``bad`` for a non-number, ``nonfinite`` for NaN/inf/overflow."""
    t = text.strip()
    if is_number_text(t):  # the one numeric grammar (planner.model.numbers)
        v = float(t)
        if math.isfinite(v):
            return v
        raise WspcError(nonfinite, f"{what}: {t!r} is too large to be a number")
    if _NONFINITE_RE.match(t):
        raise WspcError(nonfinite, f"{what}: {t!r} is not a finite number")
    raise WspcError(bad, f"{what}: {t!r} is not a number")


def _strip_braces(text: str, what: str, code: int) -> str:
    t = text.strip()
    if t.startswith("#"):
        t = t[1:].strip()
        if not t.startswith("{"):
            raise WspcError(code, f"{what} {text!r}: expected '{{' after '#'")
    if t.startswith("{") or t.endswith("}"):
        if not (t.startswith("{") and t.endswith("}")):
            raise WspcError(code, f"{what} {text!r}: unbalanced braces")
        t = t[1:-1]
    return t


def _sequence(value, what: str, bad: int, nonfinite: int) -> np.ndarray:
    if isinstance(value, str):
        body = _strip_braces(value, what, bad)
        parts = body.split(",")
        if parts == [""] or any(not p.strip() for p in parts):
            raise WspcError(bad, f"{what} {value!r}: empty value")
        return np.array([number(p, what, bad=bad, nonfinite=nonfinite) for p in parts], dtype=float)
    if isinstance(value, np.ndarray) and value.dtype.kind in "iuf":
        v = value.astype(float).reshape(-1)
    elif isinstance(value, Sequence) and all(
            isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool) for x in value):
        v = np.array([float(x) for x in value], dtype=float)
    else:
        raise WspcError(bad, f"{what}: expected text like \"1,2,3\" or a list of numbers, got {value!r}")
    if not np.all(np.isfinite(v)):
        raise WspcError(nonfinite, f"{what} {value!r}: NaN or infinite value")
    return v


def pose6(value, what: str = "location") -> np.ndarray:
    """A pose -> (6,) float (x, y, z mm; yaw, pitch, roll deg). E405 / E406."""
    v = _sequence(value, what, Code.BAD_LOCATION, Code.LOCATION_NOT_FINITE)
    if v.shape != (6,):
        raise WspcError(Code.BAD_LOCATION, f"{what} {value!r} has {v.size} values; expected 6: "
                        "#{x, y, z, yaw, pitch, roll}")
    for i, (x, lim) in enumerate(zip(v, (MAX_ABS_COORDINATE,) * 3 + (MAX_ABS_ANGLE,) * 3)):
        if abs(x) > lim:  # 1e308 deg once made a rotation's SVD fail
            raise WspcError(Code.LOCATION_NOT_FINITE, f"{what} {value!r}: "
                            f"{['x', 'y', 'z', 'yaw', 'pitch', 'roll'][i]} = {x:g} is outside ±{lim:g}")
    return v


def joints(value, n: int | None = None, what: str = "joints") -> np.ndarray:
    """Joint angles -> (n,) float, deg. E408 on a bad value or length."""
    v = _sequence(value, what, Code.BAD_JOINTS, Code.BAD_JOINTS)
    if v.size == 0 or (n is not None and v.size != n):
        raise WspcError(Code.BAD_JOINTS, f"{what} {value!r}: expected {n or 'some'} values, got {v.size}")
    return v


def workspace_numbers(value, what: str, code: int) -> tuple[int, ...] | None:
    """``"1,2,3"`` / ``[1, 2, 3]`` -> (1, 2, 3); None -> None. ``WspcError(code)`` otherwise."""
    if value is None:
        return None
    msg = f"{what}: expected workspace numbers like 1,2,3, got {value!r}"
    if isinstance(value, str):
        parts = [p.strip() for p in value.split(",")]
        if not parts or any(not re.fullmatch(r"[+-]?[0-9]+", p) for p in parts):
            raise WspcError(code, msg)
        return tuple(int(p) for p in parts)
    if isinstance(value, Sequence) and all(isinstance(x, int) and not isinstance(x, bool) for x in value):
        return tuple(value)
    raise WspcError(code, msg)


def ws_frame_pose(value, what: str = "location") -> tuple[int | None, np.ndarray]:
    """``"ws3:#{...}"`` -> (3, pose in workspace 3's frame); anything else -> (None, pose6)."""
    if isinstance(value, str):
        m = _WS_PREFIX.match(value)
        if m:
            return int(m.group(1)), pose6(m.group(2), what)
    return None, pose6(value, what)


def _one(value, what: str, code: int) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise WspcError(code, f"{what} must be a number, got {value!r}")
    return float(value)


def positive(value, what: str, code: int) -> float:
    """A finite number > 0, else ``WspcError(code)``."""
    v = _one(value, what, code)
    if not (math.isfinite(v) and v > 0):
        raise WspcError(code, f"{what} must be a positive number, got {value}")
    return v


def non_negative(value, what: str, code: int, unit: str = "mm") -> float:
    """A finite number >= 0, else ``WspcError(code)``."""
    v = _one(value, what, code)
    if not (math.isfinite(v) and v >= 0):
        raise WspcError(code, f"{what} must be a number of {unit} >= 0, got {value}")
    return v
