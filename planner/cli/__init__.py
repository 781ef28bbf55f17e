"""The ``wspc`` command line. One module per subcommand; each defines ``add_parser`` and
``run(args) -> Answer`` (``planner.requests``); ``main`` renders the answer.

Exit codes (README "Exit codes"): 0 ok; 1 refused (check: a motion the controller refuses);
2 bad input, usage errors included (one coded line ``error E...``, never a traceback); 3 no
legal route; 4 an internal error (a bug: the traceback only with ``WSPC_DEBUG=1``); 5
undecided (check: not decidable offline); 141 stdout was closed or full (quietly, nothing on
stderr); 130 interrupted.

With ``--json`` the answer, an error included, is one JSON object on stdout
(``{"kind", "status", ...}``, schemas in ``planner/schemas``); the error line still goes to
stderr. Negative numbers work as option values (``--joints -12.6,-90,90,0,90,0``), ``-`` names
stdin (a program) or stdout (``-o -``).
"""
from __future__ import annotations

import argparse
import difflib
import importlib
import os
import re
import sys

from planner.model.errors import Code, WspcError

EXIT_OK, EXIT_REFUSED, EXIT_BAD_INPUT, EXIT_NO_ROUTE, EXIT_INTERNAL, EXIT_UNDECIDED = 0, 1, 2, 3, 4, 5
EXIT_ILLEGAL = EXIT_REFUSED  # the former name
EXIT_STDOUT_LOST = 141
EXIT_INTERRUPTED = 130

#: Subcommand modules, in the order ``wspc --help`` lists them.
COMMANDS = ("validate", "check", "route", "graph", "recover", "view", "batch")

# Any token starting with "-" and a digit (or "-.5") is a value, not an option: no wspc option
# looks like that, and "--joints -12.6,-90,..." is how robot programmers write joints.
_NEGATIVE = re.compile(r"^-\.?\d")


def parse_workspace_numbers(text, option: str, code: int):
    """``"1,2,3"`` -> (1, 2, 3) for an option like --active (``validators.workspace_numbers``)."""
    from planner.model.validators import workspace_numbers

    return workspace_numbers(text, option, code)


class Parser(argparse.ArgumentParser):
    """argparse with coded usage errors (E801, with a suggestion) and negative values."""

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self._negative_number_matcher = _NEGATIVE

    def error(self, message: str):
        m = re.search(r"invalid choice: '([^']*)' \(choose from (.*)\)", message)
        if m:
            choices = re.findall(r"'([^']*)'", m.group(2))
            near = difflib.get_close_matches(m.group(1), choices, n=1)
            if near:
                message += f"; did you mean {near[0]!r}?"
        raise WspcError(Code.USAGE, f"{self.prog}: {message} (see {self.prog} --help)")


def common_options() -> argparse.ArgumentParser:
    """--quiet / --verbose, shared by every subcommand."""
    p = argparse.ArgumentParser(add_help=False)
    g = p.add_mutually_exclusive_group()
    g.add_argument("-q", "--quiet", action="store_true",
                   help="print only the answer (no notes, no 'wrote ...' lines)")
    g.add_argument("-v", "--verbose", action="store_true",
                   help="print more: notes, assumptions, and the text summary next to -o output")
    return p


def add_command(sub, name: str, help: str, doc: str) -> argparse.ArgumentParser:
    """A subcommand's parser: its help, its module's docstring as description, the common
    options."""
    return sub.add_parser(name, help=help, description=doc, parents=[common_options()],
                          formatter_class=argparse.RawDescriptionHelpFormatter)


def build_parser() -> Parser:
    from planner import __version__

    parser = Parser(prog="wspc", description="Plan and check robot motion under SoftMC WorkSpace "
                    "areas. Exit codes: 0 ok, 1 refused, 2 bad input, 3 no route, 4 internal "
                    "error, 5 undecided, 141 stdout closed or full.")
    parser.add_argument("--version", action="version", version=f"wspc {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                parser_class=Parser)
    parser._wspc_subparsers = {}
    for name in COMMANDS:
        module = importlib.import_module(f"{__name__}.{name}")
        p = module.add_parser(sub)
        p.set_defaults(_run=module.run)
        parser._wspc_subparsers[name] = p
    return parser


def _unknown_options(parser, args, extra: list[str]) -> WspcError:
    sub = parser._wspc_subparsers.get(getattr(args, "command", None), parser)
    token = extra[0]
    options = [o for o in sub._option_string_actions if o.startswith("--")]
    near = difflib.get_close_matches(token.split("=")[0], options, n=1)
    hint = f"; did you mean {near[0]}?" if near else ""
    what = "option" if token.startswith("-") else "argument"
    return WspcError(Code.USAGE, f"{sub.prog}: unknown {what} {token!r}{hint} (see {sub.prog} --help)")


def _print_error(err: WspcError) -> None:
    try:
        print(f"error {err}", file=sys.stderr, flush=True)
    except (OSError, ValueError, AttributeError):
        pass


def _render(args, answer) -> int:
    from planner.cli import output

    if getattr(args, "json", False):
        output.write(answer.dumps() + "\n")
    if answer.status == "error":
        for err in answer.detail:  # every violation (validate), one line each
            _print_error(err)
    return answer.exit_code


def main(argv: list[str] | None = None) -> int:
    """Run one command in this process; returns the exit code (never raises, but for
    ``WSPC_DEBUG=1`` internal errors)."""
    try:
        # (the request layer's imports take ~1 s: a Ctrl-C in them is an interruption too,
        # not a traceback)
        from planner.cli import output
        from planner.requests import error_answer
    except KeyboardInterrupt:
        _print_error_text("interrupted")
        return EXIT_INTERRUPTED

    args = None
    try:
        with output.native_output_silenced():
            parser = build_parser()
            try:
                args, extra = parser.parse_known_args(argv)
            except SystemExit as stop:  # --help, --version: argparse printed them
                return int(stop.code or 0)
            if extra:
                raise _unknown_options(parser, args, extra)
            try:
                result = args._run(args)
            except WspcError as err:
                if not getattr(args, "json", False):
                    raise
                result = error_answer(args.command, err)
            if isinstance(result, int):
                return result
            return _render(args, result)
    except output.StdoutLost:
        return EXIT_STDOUT_LOST
    except WspcError as err:
        _print_error(err)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        _print_error_text("interrupted")
        return EXIT_INTERRUPTED
    except Exception as exc:  # a bug, not bad input: still no traceback for the user
        if isinstance(exc, OSError) and getattr(exc, "errno", None) == 32:
            return EXIT_STDOUT_LOST
        _print_error_text(f"internal error: {type(exc).__name__}: {exc} "
                          "(please report it; set WSPC_DEBUG=1 for the traceback)")
        if os.environ.get("WSPC_DEBUG"):
            raise
        return EXIT_INTERNAL


def _print_error_text(text: str) -> None:
    try:
        print(text, file=sys.stderr, flush=True)
    except (OSError, ValueError, AttributeError):
        pass


def entry() -> None:  # pragma: no cover - process boundary
    code = main()
    try:
        if sys.stdout is not None:
            sys.stdout.flush()
    except (OSError, ValueError):
        code = EXIT_STDOUT_LOST if code == EXIT_OK else code
    if code == EXIT_STDOUT_LOST or "ompl" in sys.modules:
        # A lost stdout: nothing more to say, and no "Exception ignored" at shutdown. OMPL's
        # nanobind bindings print "leaked" warnings at interpreter teardown: noise for a user.
        # Everything is written and flushed, so leave without the teardown.
        try:
            sys.stderr.flush()
        except (OSError, ValueError, AttributeError):
            pass
        os._exit(code)
    sys.exit(code)
