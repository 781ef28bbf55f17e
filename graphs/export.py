"""Export route graphs: Graphviz DOT (written here, no pydot) and node-link JSON.

Attribute values are written as they are: numbers plainly (floats to 6 significant digits in
DOT, exactly in JSON), tuples and lists as ``"1,2"`` in DOT and as JSON arrays in JSON.
"""
from __future__ import annotations

import json
import math

import networkx as nx

__all__ = ["to_dot", "to_node_link_json", "from_node_link_json"]

# The hues of the pictures (planner.plot.figures.COLOURS: matplotlib's tab:orange, tab:purple,
# tab:blue), so a DOT rendering and a PNG of the same graph agree; a test keeps them equal.
_EDGE_STYLE = {"transfer": 'style="solid", color="#ff7f0e"', "crossing": 'style="dashed", color="#9467bd"',
               "inside": 'color="#1f77b4"'}


def _quote(value) -> str:
    s = str(value).replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")
    return f'"{s}"'


def _fmt(value) -> str:
    if isinstance(value, bool):
        return _quote("true" if value else "false")
    if isinstance(value, float):
        return _quote(f"{value:.6g}" if math.isfinite(value) else str(value))
    if isinstance(value, (tuple, list)):
        return _quote(",".join(f"{x:.6g}" if isinstance(x, float) else str(x) for x in value))
    return _quote(value)


def _dot_values(d: dict) -> dict:
    """Graphviz's ``weight`` must be an integer (dot refuses a fraction): the rounded value,
    at least 1, with the exact one kept as ``weight_exact``."""
    w = d.get("weight")
    if isinstance(w, float) and math.isfinite(w) and not w.is_integer():
        d = {**d, "weight": max(1, round(w)), "weight_exact": w}
    return d


def _attrs(d: dict, extra: str = "") -> str:
    d = _dot_values(d)
    parts = [f"{k}={_fmt(v)}" for k, v in d.items() if v is not None and not str(k).startswith("_")]
    if extra:
        parts.append(extra)
    return f" [{', '.join(parts)}]" if parts else ""


def to_dot(G: nx.Graph, name: str = "G") -> str:
    """The graph in Graphviz DOT.

    Node and edge attributes become DOT attributes; edges get a style by their ``kind``.
    Nodes without a ``label`` are labelled by their name.

    Parameters
    ----------
    G : nx.Graph or nx.DiGraph
    name : str

    Returns
    -------
    text : str

    Examples
    --------
    >>> G = nx.DiGraph()
    >>> G.add_edge(1, 2, kind="transfer")
    >>> print(to_dot(G), end="")
    digraph "G" {
      "1" [label="1"];
      "2" [label="2"];
      "1" -> "2" [kind="transfer", style="solid", color="#ff7f0e"];
    }
    """
    directed = G.is_directed()
    arrow = "->" if directed else "--"
    lines = [f"{'digraph' if directed else 'graph'} {_quote(name)} {{"]
    for key, value in G.graph.items():
        if isinstance(value, (str, int, float)) and not str(key).startswith("_"):
            lines.append(f"  {key}={_fmt(value)};")
    for n, d in G.nodes(data=True):
        d = dict(d)
        d.setdefault("label", n)
        lines.append(f"  {_quote(n)}{_attrs(d)};")
    for u, v, d in G.edges(data=True):
        lines.append(f"  {_quote(u)} {arrow} {_quote(v)}{_attrs(d, _EDGE_STYLE.get(d.get('kind'), ''))};")
    lines.append("}")
    return "\n".join(lines) + "\n"


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (tuple, list)):
        return [_jsonable(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    if hasattr(x, "tolist"):
        return x.tolist()
    return x


def to_node_link_json(G: nx.Graph, indent: int | None = None) -> str:
    """The graph as node-link JSON (``nx.node_link_data`` with ``edges="edges"``).

    Tuples become arrays; graph attributes that are mappings keyed by non-strings (such as
    ``members``) get string keys.

    Examples
    --------
    >>> G = nx.DiGraph([(1, 2, {"weight": 1.5})])
    >>> H = from_node_link_json(to_node_link_json(G))
    >>> list(H.edges(data=True))
    [(1, 2, {'weight': 1.5})]
    """
    data = nx.node_link_data(G, edges="edges")
    return json.dumps(_jsonable(data), indent=indent, sort_keys=False)


def from_node_link_json(text: str) -> nx.Graph:
    """Inverse of ``to_node_link_json`` (arrays stay lists).

    Examples
    --------
    >>> from_node_link_json('{"directed": true, "multigraph": false, "graph": {}, '
    ...                     '"nodes": [{"id": "a"}], "edges": []}').nodes
    NodeView(('a',))
    """
    return nx.node_link_graph(json.loads(text), edges="edges")
