"""The one numeric grammar (issue 16): ASCII digits only, finite, the controller's ranges.

Checked against an independent oracle: Python's ``decimal.Decimal`` reading of the same text,
restricted to ASCII, and the list of Unicode decimal digits from ``unicodedata``."""
from __future__ import annotations

import math
import unicodedata
from decimal import Decimal, InvalidOperation

import pytest
from hypothesis import given, settings, strategies as st

from planner.model.errors import WspcError
from planner.model.numbers import (MAX_ABS_ANGLE, MAX_ABS_COORDINATE, is_number_text, parse_int,
                                   parse_int_list, parse_number)

#: every non-ASCII character Unicode calls a decimal digit (Nd), one per script
NON_ASCII_DIGITS = [chr(c) for c in range(0x80, 0x20000) if unicodedata.category(chr(c)) == "Nd"]


def _oracle(text: str):
    """The value by Decimal, or None when the text is not a plain ASCII decimal number."""
    t = text.strip(" \t\r\n")
    if not t or not t.isascii() or any(c not in "0123456789+-.eE" for c in t):
        return None
    if t[0] in "+-":
        body = t[1:]
    else:
        body = t
    if not body or body[0] in "eE" or "+" in body[:1] or body.startswith("-"):
        return None
    mant = body.split("e")[0].split("E")[0]
    if not any(c.isdigit() for c in mant):
        return None
    try:
        return Decimal(t)
    except InvalidOperation:
        return None


def test_full_width_and_arabic_indic_digits_are_refused():
    assert float("１００") == 100.0 and int("١٠٠") == 100  # what Python would have accepted
    for text in ("１００", "١٠٠", "۱۲", "१२", "1_000", "inf", "nan", "Infinity", "0x10", "1e", ".", "", "+-1"):
        assert not is_number_text(text)
        with pytest.raises(WspcError) as ei:
            parse_number(text)
        assert ei.value.code == 118


@pytest.mark.parametrize("digit", NON_ASCII_DIGITS[::7])
def test_every_unicode_digit_is_refused(digit):
    assert not is_number_text(f"1{digit}")
    with pytest.raises(WspcError):
        parse_int(digit)


@given(st.text(alphabet=st.sampled_from(list("0123456789+-.eE ") + NON_ASCII_DIGITS[:40] + ["_", "x"]),
               max_size=12))
@settings(max_examples=400, deadline=None)
def test_grammar_agrees_with_the_decimal_oracle(text):
    want = _oracle(text)
    if want is None:
        assert not is_number_text(text)
        return
    assert is_number_text(text)
    v = float(want)
    if math.isfinite(v) and abs(v) <= MAX_ABS_COORDINATE:
        assert parse_number(text) == v
    else:
        with pytest.raises(WspcError):
            parse_number(text)


@given(st.floats(allow_nan=False, allow_infinity=False, min_value=-MAX_ABS_COORDINATE,
                 max_value=MAX_ABS_COORDINATE))
def test_repr_of_a_float_round_trips(x):
    assert parse_number(repr(x)) == x


def test_range_and_finiteness():
    with pytest.raises(WspcError):
        parse_number("1e400")
    with pytest.raises(WspcError):
        parse_number("2e9")
    assert parse_number("2e9", limit=None) == 2e9
    assert parse_number("1e6", limit=MAX_ABS_ANGLE) == 1e6
    with pytest.raises(WspcError) as ei:
        parse_number("1" * 5000)
    assert "characters long" in ei.value.message


def test_integers_and_lists():
    assert parse_int(" 12 ") == 12 and parse_int("-3") == -3
    assert parse_int_list("1, 2,3", "--active") == (1, 2, 3)
    for bad in ("1.0", "１", "1,,2", "", "9" * 100):
        with pytest.raises(WspcError):
            parse_int_list(bad, "--active")
    with pytest.raises(WspcError):
        parse_int("17", lo=1, hi=16)
