"""The ``wspc`` command line. One module per subcommand; each defines ``add_parser`` and ``run``.

Exit codes: 0 success; 1 a checked program has an illegal motion; 2 bad input (a coded error,
never a traceback); 3 no legal route; 4 an internal error (a bug: please report it).
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys

from planner.model.errors import WspcError

EXIT_OK, EXIT_ILLEGAL, EXIT_BAD_INPUT, EXIT_NO_ROUTE, EXIT_INTERNAL = 0, 1, 2, 3, 4

#: Subcommand modules, in the order ``wspc --help`` lists them.
COMMANDS = ("validate", "check", "route", "graph", "recover", "batch")


def parse_workspace_numbers(text: str | None, option: str, code: int) -> tuple[int, ...] | None:
    """``"1,2,3"`` -> (1, 2, 3) for an option like --active; None when not given. Every item
    must be an integer, else ``WspcError(code)`` naming the option."""
    if text is None:
        return None
    from planner.model.numbers import parse_int_list  # ASCII digits only: "１" is refused

    try:
        return parse_int_list(text, option, code=code)
    except WspcError:
        raise WspcError(code, f"{option}: expected workspace numbers like 1,2,3, got {text!r}") from None


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="wspc", description="Plan and check robot motion under SoftMC WorkSpace areas.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"{__name__}.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"{__name__}.{name}":
                continue  # a subcommand not built yet
            raise
        p = module.add_parser(sub)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        code = args._run(args)
    except WspcError as err:
        print(f"error {err}", file=sys.stderr)
        code = EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        code = 130
    except Exception as exc:  # a bug, not bad input: still no traceback for the user
        print(f"internal error: {type(exc).__name__}: {exc} "
              "(please report it; set WSPC_DEBUG=1 for the traceback)", file=sys.stderr)
        if os.environ.get("WSPC_DEBUG"):
            raise
        code = EXIT_INTERNAL
    return code


def entry() -> None:  # pragma: no cover - process boundary
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    if "ompl" in sys.modules:
        # OMPL's nanobind bindings print "leaked" warnings at interpreter shutdown; they are
        # noise for a user. Everything is written and flushed, so leave without the teardown.
        os._exit(code)
    sys.exit(code)
