"""The JSON Schemas (draft 2020-12) of every answer and of batch job and result lines, shipped
as package data in ``planner/schemas/*.schema.json``.

``schema(name)`` reads one ("validate", "check", "route", "recover", "graph", "batch-job",
"batch-result", "common"); ``validator(name)`` is a ``jsonschema`` validator that resolves the
references between them (``urn:wspc-planner:schema:<name>``). jsonschema is imported only here,
and only when a validator is asked for.
"""
from __future__ import annotations

import json
from functools import cache
from importlib import resources

__all__ = ["NAMES", "check", "schema", "validator"]

NAMES = ("common", "validate", "check", "route", "recover", "graph", "batch-job", "batch-result")


@cache
def _text(name: str) -> str:
    if name not in NAMES:
        raise KeyError(f"no schema {name!r} (have {', '.join(NAMES)})")
    return (resources.files("planner") / "schemas" / f"{name}.schema.json").read_text("utf-8")


def schema(name: str) -> dict:
    return json.loads(_text(name))


@cache
def _registry():
    from referencing import Registry, Resource

    return Registry().with_resources(
        (f"urn:wspc-planner:schema:{n}", Resource.from_contents(schema(n))) for n in NAMES)


def validator(name: str):
    """A ``jsonschema.Draft202012Validator`` for one schema."""
    from jsonschema import Draft202012Validator

    return Draft202012Validator(schema(name), registry=_registry())


def check(obj, name: str) -> None:
    """Raise ``jsonschema.ValidationError`` (the best match) when ``obj`` does not fit."""
    from jsonschema.exceptions import best_match

    err = best_match(validator(name).iter_errors(obj))
    if err is not None:
        raise err
