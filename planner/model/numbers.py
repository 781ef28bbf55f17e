"""The one numeric grammar of every text number we read: XML attributes, program and ``--start``
locations, ``--active`` lists, cell values given as text.

A number is what the controller's own parser reads: ASCII only — an optional sign, ASCII digits
``0-9`` with an optional decimal point, an optional exponent — and nothing else. Python's
``float()`` and ``int()`` also take full-width (``１００``), Arabic-Indic (``١٠٠``) and other
Unicode digits, underscores (``1_000``), ``inf`` and ``nan``; none of those is a number here.
Values must be finite and inside the controller's ranges (``MAX_ABS_COORDINATE`` mm for
coordinates and lengths, ``MAX_ABS_ANGLE`` degrees for angles). A text longer than
``MAX_NUMBER_CHARS`` is refused before any conversion (``int()`` of 5,000 digits is slow or
raises).

``NUMBER_PATTERN`` / ``INTEGER_PATTERN`` are the grammar as regular-expression text for
tokenizers (ASCII classes, no ``\\d``).
"""
from __future__ import annotations

import math
import re

from planner.model.errors import Code, WspcError

__all__ = ["NUMBER_PATTERN", "INTEGER_PATTERN", "MAX_ABS_COORDINATE", "MAX_ABS_ANGLE",
           "MAX_NUMBER_CHARS", "is_number_text", "parse_number", "parse_int", "parse_int_list",
           "check_range"]

NUMBER_PATTERN = r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?"
INTEGER_PATTERN = r"[+-]?[0-9]+"
_NUMBER = re.compile(NUMBER_PATTERN, re.ASCII)
_INTEGER = re.compile(INTEGER_PATTERN, re.ASCII)
#: |coordinate| in mm; the workspace rules (E204) use the same bound.
MAX_ABS_COORDINATE = 1e9
#: |angle| in degrees. Beyond it a double's step exceeds 1e-10 deg and the trigonometry of a
#: pose stops meaning anything (1e308 deg once made the SVD of a rotation fail).
MAX_ABS_ANGLE = 1e6
#: The longest number text read at all (a double needs 17 significant digits; 64 leaves room
#: for leading zeros and an exponent).
MAX_NUMBER_CHARS = 64


def is_number_text(text: str) -> bool:
    """True when ``text`` (stripped of ASCII blanks) is a number of the grammar."""
    t = text.strip(" \t\r\n")
    return len(t) <= MAX_NUMBER_CHARS and _NUMBER.fullmatch(t) is not None


def _err(code, msg, file, line):
    return WspcError(code, msg, file=file, line=line)


def check_range(value: float, what: str, *, limit: float = MAX_ABS_COORDINATE,
                code: int = Code.BAD_NUMBER, file: str | None = None, line: int | None = None) -> float:
    """``value`` when finite and ``|value| <= limit``, else ``WspcError(code)``."""
    if not math.isfinite(value):
        raise _err(code, f"{what}: {value!r} is not a finite number", file, line)
    if abs(value) > limit:
        raise _err(code, f"{what}: {value!r} is outside the range ±{limit:g}", file, line)
    return float(value)


def parse_number(text: str, what: str = "number", *, limit: float | None = MAX_ABS_COORDINATE,
                 code: int = Code.BAD_NUMBER, range_code: int | None = None,
                 file: str | None = None, line: int | None = None) -> float:
    """The float a number text stands for.

    Parameters
    ----------
    text : str, e.g. ``" -1.5e3 "`` (surrounding ASCII blanks are ignored)
    what : str, names the value in the message (``"location"``, ``"<origin> x"``)
    limit : float or None, the largest magnitude allowed (None: any finite value)
    code : int, the error for text that is not a number; ``range_code`` (default ``code``) for
        a number that is not finite or is out of range

    Raises
    ------
    WspcError ``code`` (not ASCII digits, words, ``inf``/``nan``, ``1_000``, too long) or
    ``range_code`` (overflows to infinity, beyond ``limit``).
    """
    if not isinstance(text, str):
        raise _err(code, f"{what}: expected a number as text, got {type(text).__name__}", file, line)
    t = text.strip(" \t\r\n")
    if len(t) > MAX_NUMBER_CHARS:
        raise _err(code, f"{what}: {t[:20]}... is {len(t)} characters long, not a number", file, line)
    if not _NUMBER.fullmatch(t):
        raise _err(code, f"{what}: {t!r} is not a number (ASCII digits, point, exponent)", file, line)
    v = float(t)
    rc = code if range_code is None else range_code
    if not math.isfinite(v):
        raise _err(rc, f"{what}: {t!r} is too large to be a number", file, line)
    if limit is not None and abs(v) > limit:
        raise _err(rc, f"{what}: {t!r} is outside the range ±{limit:g}", file, line)
    return v


def parse_int(text: str, what: str = "integer", *, lo: int | None = None, hi: int | None = None,
              code: int = Code.BAD_NUMBER, file: str | None = None, line: int | None = None) -> int:
    """The int an integer text stands for (ASCII digits, optional sign), in ``[lo, hi]``."""
    if not isinstance(text, str):
        raise _err(code, f"{what}: expected an integer as text, got {type(text).__name__}", file, line)
    t = text.strip(" \t\r\n")
    if len(t) > MAX_NUMBER_CHARS or not _INTEGER.fullmatch(t):
        shown = t if len(t) <= 20 else t[:20] + "..."
        raise _err(code, f"{what}: {shown!r} is not an integer (ASCII digits)", file, line)
    v = int(t)
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise _err(code, f"{what}: {v} is outside {lo if lo is not None else '-inf'}..{hi if hi is not None else 'inf'}",
                   file, line)
    return v


def parse_int_list(text: str, what: str, *, lo: int | None = None, hi: int | None = None,
                   code: int = Code.BAD_NUMBER) -> tuple[int, ...]:
    """``"1, 2,3"`` -> (1, 2, 3): comma-separated integers of the grammar (``--active``)."""
    if not isinstance(text, str) or not text.strip():
        raise WspcError(code, f"{what}: expected numbers like 1,2,3, got {text!r}")
    return tuple(parse_int(x, what, lo=lo, hi=hi, code=code) for x in text.split(","))
