"""``graph``: the route graph of a cell (workspace level or point level) as DOT, node-link
JSON or a PNG picture of the workspace graph."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from planner.model.errors import Code, WspcError
from planner.requests.answer import Answer

__all__ = ["FORMATS", "LEVELS", "GraphRequest", "graph"]

FORMATS = ("dot", "json", "png")
LEVELS = ("workspace", "points")


@dataclass(frozen=True)
class GraphRequest:
    """level: "workspace" (one node per workspace) or "points" (the router's point graph);
    format: "dot", "json" or "png" (workspace level only)."""

    cell: str
    level: str = "workspace"
    format: str = "dot"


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


def render(G, cell, fmt: str):
    """The graph as text: "dot" or "json" (png is the plot face's: requests draw nothing)."""
    if fmt == "dot":
        from graphs.export import to_dot

        return to_dot(G, name=Path(cell.source or "cell").stem)
    from graphs.export import to_node_link_json

    return to_node_link_json(G) + "\n"


def graph(req: GraphRequest, loader) -> Answer:
    """ok with the counts (``nodes``, ``edges``) and, in ``detail["data"]``, the rendering of
    dot/json (text); png is drawn by the plot face (``planner.cli.graph``)."""
    if req.level not in LEVELS:
        raise WspcError(Code.BAD_ROUTE_OPTION, f"level {req.level!r}: expected one of {', '.join(LEVELS)}")
    if req.format not in FORMATS:
        raise WspcError(Code.BAD_ROUTE_OPTION, f"format {req.format!r}: expected one of {', '.join(FORMATS)}")
    if req.format == "png" and req.level != "workspace":
        raise WspcError(Code.BAD_ROUTE_OPTION, "--format png draws the workspace graph (--level workspace); "
                        "export the point graph as dot or json")
    cell = loader(req.cell).valid()
    G = _graph(cell, req.level)
    data = None if req.format == "png" else render(G, cell, req.format)
    body = {"level": req.level, "format": req.format, "nodes": G.number_of_nodes(),
            "edges": G.number_of_edges(), "workspaces": list(cell.workspaces.numbers)}
    return Answer("graph", "ok", body, detail={"graph": G, "cell": cell, "data": data})
