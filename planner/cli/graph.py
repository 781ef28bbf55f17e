"""``wspc graph CELL``: the route graph of a cell, as Graphviz DOT or node-link JSON.

``--level workspace`` (default): one node per workspace, transfer and crossing edges.
``--level points``: the point graph the router searches (exit/entry and crossing points).

Adding a format (the plotting engineer's ``png``): register a function in ``EXPORTERS``,
``EXPORTERS["png"] = (render, binary)`` where ``render(G, cell) -> str | bytes``; the
``--format`` choices and the writing (text or bytes, atomic for text) follow from the table.
"""
from __future__ import annotations

import sys
from pathlib import Path

from planner.model.errors import Code, WspcError
from . import EXIT_OK

__all__ = ["add_parser", "run", "EXPORTERS"]


def _dot(G, cell) -> str:
    from graphs.export import to_dot

    return to_dot(G, name=Path(cell.source or "cell").stem)


def _json(G, cell) -> str:
    from graphs.export import to_node_link_json

    return to_node_link_json(G) + "\n"


#: format -> (render(G, cell) -> str | bytes, is_binary). The hook for more formats (png).
def _png(G, cell) -> bytes:
    from planner.plot.figures import figure_bytes, plot_workspace_graph

    return figure_bytes(plot_workspace_graph(G, wset=cell.workspaces))


EXPORTERS: dict = {"dot": (_dot, False), "json": (_json, False), "png": (_png, True)}


def add_parser(sub):
    p = sub.add_parser("graph", help="export the workspace/route graph (DOT, JSON, PNG)",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("cell", metavar="CELL", help="cell file (.toml) or workspace-set XML (.xml)")
    p.add_argument("--format", choices=sorted(EXPORTERS), default="dot")
    p.add_argument("--level", choices=("workspace", "points"), default="workspace")
    p.add_argument("-o", "--output", metavar="FILE", help="write to FILE instead of stdout")
    return p


def _graph(cell, level: str):
    from planner.routing.router import RouteOptions, route_graph, workspace_route_graph

    if level == "workspace":
        return workspace_route_graph(cell.workspaces)
    G = route_graph(cell.workspaces, RouteOptions(max_workspaces=None)).G.copy()
    for n in G.nodes:
        G.nodes[n]["pos"] = tuple(round(float(c), 3) for c in G.nodes[n]["pos"])
    for u, v in G.edges:
        G.edges[u, v]["weight"] = round(float(G.edges[u, v]["weight"]), 3)
    G.graph.pop("members", None)
    return G


def run(args) -> int:
    from planner.io.atomic import atomic_write_bytes, atomic_write_text
    from planner.rules.validation import load_cell

    cell = load_cell(args.cell)
    if args.format == "png" and args.level != "workspace":
        raise WspcError(Code.BAD_ROUTE_OPTION, "--format png draws the workspace graph (--level workspace); "
                             "export the point graph as dot or json")
    render, binary = EXPORTERS[args.format]
    out = render(_graph(cell, args.level), cell)
    if args.output:
        (atomic_write_bytes if binary else atomic_write_text)(args.output, out)
    elif binary:
        if sys.stdout.isatty():
            raise WspcError(Code.BAD_ROUTE_OPTION, "--format png writes binary data: give -o FILE.png")
        sys.stdout.buffer.write(out)
    else:
        sys.stdout.write(out)
    return EXIT_OK
