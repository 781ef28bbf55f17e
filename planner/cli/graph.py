"""``wspc graph CELL``: the route graph of a cell, as Graphviz DOT, node-link JSON or a PNG.

``--level workspace`` (default): one node per workspace, transfer and crossing edges.
``--level points``: the point graph the router searches (exit/entry and crossing points).
``--format dot`` (default), ``json`` (networkx node-link data) or ``png`` (a picture of the
workspace graph; needs ``-o FILE.png`` or a stdout that is not a terminal).
``-o FILE`` writes the file atomically and says so in one line on stderr.

Adding a format: register it in ``EXPORTERS``, ``EXPORTERS["svg"] = (render, binary,
suffixes)`` where ``render(G, cell) -> str | bytes``.
"""
from __future__ import annotations

import sys

from planner.model.errors import Code, WspcError
from planner.requests import GraphRequest, answer
from planner.requests.graph import render

from . import add_command, output

__all__ = ["EXPORTERS", "add_parser", "run"]


def _png(G, cell) -> bytes:
    from planner.plot.figures import figure_bytes, plot_workspace_graph

    return figure_bytes(plot_workspace_graph(G, wset=cell.workspaces))


#: format -> (render(G, cell) -> str | bytes, is_binary, file suffixes accepted by -o)
EXPORTERS: dict = {"dot": (lambda G, cell: render(G, cell, "dot"), False, (".dot", ".gv", ".txt")),
                   "json": (lambda G, cell: render(G, cell, "json"), False, (".json",)),
                   "png": (_png, True, (".png",))}


def add_parser(sub):
    p = add_command(sub, "graph", "export the workspace/route graph (DOT, JSON, PNG)", __doc__)
    p.add_argument("cell", metavar="CELL", help="cell file (.toml) or workspace-set XML (.xml)")
    p.add_argument("--format", choices=sorted(EXPORTERS), default="dot",
                   help="dot: Graphviz text (default); json: node-link JSON; png: a picture "
                        "of the workspace graph (with -o FILE.png)")
    p.add_argument("--level", choices=("workspace", "points"), default="workspace",
                   help="workspace: one node per workspace (default); points: the exit, entry "
                        "and crossing points the router searches")
    p.add_argument("-o", "--output", metavar="FILE", help="write to FILE instead of stdout")
    return p


def run(args):
    fn, binary, suffixes = EXPORTERS[args.format]
    target = output.prepare_target(args.output, inputs=[args.cell], suffixes=suffixes)
    ans = answer(GraphRequest(args.cell, args.level, args.format))
    if ans.status != "ok":
        return ans
    G, cell = ans.detail["graph"], ans.detail["cell"]
    data = fn(G, cell)
    if target is None or target == "-":
        if binary and target is None and sys.stdout is not None and sys.stdout.isatty():
            raise WspcError(Code.OUTPUT_NOT_HERE, "--format png writes binary data: give -o FILE.png")
        if binary:
            output.write_bytes(data)
        else:
            output.write(data)
    else:
        output.put(args, target, data, f"the {args.level} graph ({args.format})")
    return 0
