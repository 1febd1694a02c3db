"""The retrieval panel's picture: each retrieved experience subgraph drawn with networkx.

Drawn on a bare :class:`matplotlib.figure.Figure` (no pyplot state, safe from a worker
thread) and returned as PNG bytes for an ``ipywidgets.Image``. Every label is logged text:
drawn as it is, never read as mathtext (a handler named ``$x^$`` is those characters), its
control characters made visible.

Examples
--------
>>> item = {"score": 0.8, "nodes": [{"id": "ep0/a3", "type": "action", "name": "WALK"},
...                                 {"id": "ep0/o3", "type": "outcome", "error": "Timeout"}],
...         "edges": [{"source": "ep0/a3", "target": "ep0/o3", "type": "causes"}],
...         "recovery": {"kind": "corr", "handler": "retry"}}
>>> png = retrieval_png([item])
>>> png[:8] == b"\\x89PNG\\r\\n\\x1a\\n"
True
"""

from __future__ import annotations

import io
from typing import Any

import networkx as nx
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from hecg.io.termtext import visible
from hecg.vocab import StepKind
from workbench import panels

#: node colour by the experience graph's node kind
NODE_COLOUR = {"task": "#bbbbbb", "state": "#9ecae1", "action": "#a1d99b", "outcome": "#fc9272",
               "recovery": "#fdd0a2"}
#: edge colour by the experience graph's edge type
EDGE_COLOUR = {"causes": "#555555", "enables": "#31a354", "failure_leads_to_recovery": "#e6550d",
               "next": "#3182bd"}


def subgraph(item: dict[str, Any]) -> nx.MultiDiGraph:
    """One retrieved item's nodes and typed edges as a graph."""
    g = nx.MultiDiGraph()
    for n in item.get("nodes", []):
        if isinstance(n, dict) and "id" in n:
            g.add_node(str(n["id"]), **{k: v for k, v in n.items() if k != "id"})
        else:
            g.add_node(str(n))
    for e in item.get("edges", []):
        if isinstance(e, dict):
            g.add_edge(str(e.get("source")), str(e.get("target")),
                       type=e.get("type", e.get("kind", "")))
    return g


def _kind(data: dict[str, Any]) -> str:
    return str(data.get("type") or data.get("kind") or "")


def _label(node: str, data: dict[str, Any]) -> str:
    kind = _kind(data)
    keys = {"state": ("action", "error"), "action": ("name",), "outcome": ("error",),
            "recovery": ("kind", "handler"), "task": ("task",)}.get(kind, ("name", "error"))
    words = [str(data[k]) for k in keys if data.get(k) not in (None, "")]
    return "\n".join([visible(node.rsplit("/", 1)[-1]), visible(" ".join(words))[:18]])


def layout(g: nx.MultiDiGraph) -> dict[str, Any]:
    """Left to right along the causal order (layers of a DAG), else a seeded spring layout."""
    if not g.number_of_nodes():
        return {}
    if nx.is_directed_acyclic_graph(g):
        for layer, nodes in enumerate(nx.topological_generations(g)):
            for v in nodes:
                g.nodes[v]["_layer"] = layer
        return nx.multipartite_layout(g, subset_key="_layer")
    return nx.spring_layout(g, seed=0)


def retrieval_png(retrieved: list[dict[str, Any]], width: float = 5.0,
                  height: float = 3.2, dpi: int = 80) -> bytes:
    """PNG of the retrieved subgraphs, one panel each (titled with rank, score, recovery).

    An empty list gives a small picture saying nothing was retrieved.
    """
    fig = retrieval_figure(retrieved, width, height, dpi)
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def retrieval_figure(retrieved: list[dict[str, Any]], width: float = 5.0,
                     height: float = 3.2, dpi: int = 80) -> Figure:
    """The figure :func:`retrieval_png` draws (see there)."""
    n = max(1, len(retrieved))
    fig = Figure(figsize=(width * n, height), dpi=dpi)
    FigureCanvasAgg(fig)
    items = panels.retrieval_items({"index": 0, "kind": StepKind.ACTION, "node": "",
                                    "retrieved": retrieved})
    if not retrieved:
        ax = fig.add_subplot(1, 1, 1)
        ax.text(0.5, 0.5, "nothing retrieved at this step", ha="center", va="center")
        ax.set_axis_off()
    for i, (item, shown) in enumerate(zip(retrieved, items, strict=True)):
        ax = fig.add_subplot(1, n, i + 1)
        g = subgraph(item)
        pos = layout(g)
        colours = [NODE_COLOUR.get(_kind(d), "#dddddd") for _, d in g.nodes(data=True)]
        nx.draw_networkx_nodes(g, pos, ax=ax, node_color=colours, node_size=900)
        drawn = nx.draw_networkx_labels(g, pos, ax=ax, font_size=6,
                                        labels={v: _label(v, d) for v, d in g.nodes(data=True)})
        for label in drawn.values():
            label.set_parse_math(False)      # a "$" in a name is a dollar sign
        edges = [(u, v) for u, v in g.edges()]
        colours = [EDGE_COLOUR.get(d.get("type"), "#999999") for _, _, d in g.edges(data=True)]
        if edges:
            nx.draw_networkx_edges(g, pos, ax=ax, edgelist=edges, edge_color=colours,
                                   arrows=True, node_size=900)
        ax.set_title(visible(shown.title), fontsize=8, parse_math=False)
        ax.margins(0.18)
        ax.set_axis_off()
    fig.subplots_adjust(left=0.01, right=0.99, bottom=0.01, top=0.9, wspace=0.05)
    return fig
