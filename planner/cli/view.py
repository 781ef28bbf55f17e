"""``wspc view CELL -o FILE.html``: the cell in 3D, as one self-contained page for the browser.

The page (workspaces, points and paths, obstacles, the robot) is drawn by
``planner.plot.html.page_html``; ``wspc route ... --html FILE.html`` adds the route. When that
module is not installed, both say so with E804 and write nothing.
"""
from __future__ import annotations

from planner.model.errors import Code, WspcError

from . import add_command, output

__all__ = ["add_parser", "html_page", "run"]


def html_page(cell, route=None, verified=None) -> str:
    """The page's text from ``planner.plot.html.page_html``; E804 when it is not available."""
    import importlib

    try:
        module = importlib.import_module("planner.plot.html")
    except ModuleNotFoundError as exc:
        if exc.name not in ("planner.plot.html", "plotly"):
            raise
        raise WspcError(Code.NOT_AVAILABLE, f"the 3D page needs planner.plot.html ({exc.name} is not "
                        "installed)") from None
    return module.page_html(cell, route=route, verified=verified,
                            title=cell.name or cell.source)


def add_parser(sub):
    p = add_command(sub, "view", "write a self-contained 3D page of a cell (HTML)", __doc__)
    p.add_argument("cell", metavar="CELL", help="cell file (.toml) or workspace-set XML (.xml)")
    p.add_argument("-o", "--output", required=True, metavar="FILE.html",
                   help="the page to write (.html)")
    return p


def run(args):
    from planner.rules.validation import load_cell

    target = output.prepare_target(args.output, inputs=[args.cell], suffixes=(".html", ".htm"))
    cell = load_cell(args.cell)
    page = html_page(cell)
    output.put(args, target, page, "the 3D page")
    return 0
