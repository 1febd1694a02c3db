"""The plan graph drawn: node statuses, edge kinds, a layered layout, matplotlib figures.

Three layers, each reusable on its own by the TUI and the notebook:

- data from a session: :func:`node_status` (each node's status after a step, from the log),
  :func:`graph_at` (the plan graph as it stood after a step: replans and repairs spliced
  in);
- plain drawing data: :func:`layered_layout` (node -> (x, y): the main path down the first
  column, each node's corrections and alternatives in the columns beside it, every replan
  in its own column group, the framework's replan and human nodes in the last row) and
  :func:`graph_drawing` (nodes with label, status and colour; edges with kind, colour, line
  style and whether it is the edge just taken);
- :func:`draw_graph`, the matplotlib figure (Agg, no pyplot; no Graphviz), and
  :func:`write_graph_image` (PNG or SVG through :func:`hecg.io.safeio.atomic_write`);
  :class:`hecg.research.graph_figure.GraphFigure` keeps one figure across a widget's steps.

Node statuses (:data:`STATUS_COLOUR`, :data:`STATUS_LABEL`): ``pending`` not reached, ``ok``
done at the first try, ``recovered`` done after failing, ``failed`` failed at its last try,
``retried`` failed more than once, ``skipped`` skipped by a human, ``current`` the node the
executor goes to next, ``awaiting`` waiting for a human's answer. Edge kinds
(:data:`EDGE_STYLE`): main solid black, option dashed blue, correction dotted orange,
fallback dash-dot red.

Examples
--------
>>> from hecg.records.session import read_session
>>> s = read_session("sessions/examples/27_2-full-s3-faults0.3.jsonl")
>>> st = node_status(s, 4)           # n4 failed (a sensor dropout) and is retried next
>>> st["n3"], st["n4"], st["n5"]
('ok', 'current', 'pending')
>>> st = node_status(s, 5)
>>> st["n4"], st["n5"]
('recovered', 'current')
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hecg.core.graph import ACTION, CORR, FB, HUMAN_NODE, MAIN, OPT, REPLAN_NODE, Node, PlanGraph
from hecg.exceptions import ConfigError, HECGError
from hecg.io.jsonvalues import float_or_none
from hecg.io.termtext import visible
from hecg.records.session import Session
from hecg.records.step_records import step_event
from hecg.vocab import AnswerKind, Handler, Status, StepKind

STATUS_COLOUR = {"pending": "#eeeeee", "ok": "#a1d99b", "recovered": "#d9ef8b",
                 "failed": "#fc9272", "retried": "#ef3b2c", "skipped": "#dadaeb",
                 "current": "#6baed6", "awaiting": "#fdae6b"}
STATUS_LABEL = {"pending": "not reached", "ok": "done", "recovered": "recovered",
                "failed": "failed", "retried": "failed again", "skipped": "skipped",
                "current": "current", "awaiting": "waiting for a human"}
STATUSES = tuple(STATUS_COLOUR)
#: colour and matplotlib line style of each edge kind
EDGE_STYLE = {MAIN: ("#222222", "solid"), OPT: ("#1f77b4", "dashed"),
              CORR: ("#e6550d", "dotted"), FB: ("#d62728", "dashdot")}
EDGE_LABEL = {MAIN: "main", OPT: "option", CORR: "correction", FB: "fallback"}
DPI = 110
FORMATS = ("png", "svg")


# -- from a session -------------------------------------------------------------------------
def _events(session: Session, step: int | None) -> list[dict[str, Any]]:
    n = len(session.steps)
    last = n - 1 if step is None else step
    if not -1 <= last < n:
        raise ConfigError(f"{session.path} has steps 0 to {n - 1}; no step {step}"
                          if n else f"{session.path} has no steps; no step {step}")
    return [step_event(session, k, required=("kind", "node")) for k in range(last + 1)]


def _failed(ev: dict[str, Any]) -> bool:
    e, eps = float_or_none(ev.get("e", 0.0)), float_or_none(ev.get("eps", 0.0))
    return ev.get("kind") == StepKind.ACTION and e is not None and eps is not None and e > eps


def statuses_of(events: list) -> dict[str, str]:
    """The status of each node the ``events`` touched (see the module docstring), and the
    current or awaited node after the last of them.

    ``events``: logged step events (dicts, as in a session) or live
    :class:`~hecg.core.events.StepEvent` objects (``executor.events`` of a running episode).
    """
    events = [ev.to_json() if hasattr(ev, "to_json") else ev for ev in events]
    status: dict[str, str] = {}
    escalated = None
    for ev in events:
        kind, node = ev.get("kind"), ev.get("node")
        if kind == StepKind.ACTION:
            if _failed(ev):
                status[node] = "retried" if status.get(node) in ("failed", "retried") \
                    else "failed"
            else:
                status[node] = "ok" if node not in status else "recovered"
        elif kind == StepKind.REPLAN:
            status[REPLAN_NODE] = "ok" if ev.get("new_nodes") else "failed"
        elif kind == StepKind.ESCALATE:
            escalated = (ev.get("escalation") or {}).get("node")
        elif kind == StepKind.HUMAN:
            answer = (ev.get("answer") or {}).get("kind")
            status[HUMAN_NODE] = "failed" if answer == AnswerKind.ABORT else "ok"
            if answer == AnswerKind.SKIP and escalated:
                status[escalated] = "skipped"
    if events:
        last = events[-1]
        if last.get("state") == Status.AWAITING_HUMAN:
            status[last.get("node") or HUMAN_NODE] = "awaiting"
        elif last.get("state", Status.RUNNING) == Status.RUNNING and last.get("next_node"):
            status[last["next_node"]] = "current"
    return status


def node_status(session: Session, step: int | None = None,
                graph: PlanGraph | None = None) -> dict[str, str]:
    """The status of every node of the plan graph after step ``step`` (its index, as
    ``hecg replay`` prints it; ``None`` the last step, ``-1`` before the first).

    Every node of ``graph`` (default :func:`graph_at` the same step) is in the result,
    ``pending`` where the log has not reached it; before the first step the root is
    ``current``.

    Raises
    ------
    ConfigError
        No such step in the session.
    SessionCorruptError
        A step record or the header's plan graph cannot be read.
    """
    events = _events(session, step)
    graph = graph_at(session, step) if graph is None else graph
    out = {n.id: "pending" for n in graph.nodes()}
    out.update(statuses_of(events))
    if not events and graph.root is not None:
        out[graph.root] = "current"
    return out


def graph_at(session: Session, step: int | None = None, *, replay: bool = True) -> PlanGraph:
    """The plan graph as it stood after step ``step`` (``None``: the last).

    Until a step splices nodes in (a replan, a precondition repair) that is the header's
    graph. After one, the session is re-executed up to the step (:mod:`hecg.research.replay`; no
    model is needed) and the executor's graph returned; where that cannot be done
    (``replay=False``, or an environment that is not installed), the spliced nodes are
    added from the log alone: each replan's nodes on a chain of main edges, each repair's
    nodes beside the node they repair.
    """
    from hecg.research.replay import session_graph

    events = _events(session, step)
    graph = session_graph(session)
    if not any(ev.get("new_nodes") for ev in events):
        return graph
    if replay:
        try:
            from hecg.research.replay import SessionReplayer

            r = SessionReplayer.from_session(session)
            for _ in r.events(check=True, upto=len(events)):
                pass
            return r.executor.graph
        except HECGError:
            pass
    return _spliced(graph, events)


def _spliced(graph: PlanGraph, events: list[dict[str, Any]]) -> PlanGraph:
    """``graph`` with the nodes the log says were spliced in (their edges as far as the
    log tells them)."""
    from hecg.core.build import add_control_nodes, add_fallbacks
    from hecg.core.environment import Action

    add_control_nodes(graph)
    for ev in events:
        new = [n for n in ev.get("new_nodes") or [] if isinstance(n, str)]
        if not new:
            continue
        plan = ev.get("new_plan") or []
        replan = ev.get("kind") == StepKind.REPLAN
        for i, nid in enumerate(new):
            if graph.has_node(nid):
                continue
            action = None
            if replan and i < len(plan):
                try:
                    action = Action.from_script(str(plan[i])[:2000])
                except (HECGError, ValueError):
                    action = None
            node = Node(nid, action, subtask="" if action else nid,
                        origin="replan" if replan else "correction",
                        corrects=None if replan else ev.get("node"),
                        terminal=replan and i == len(new) - 1)
            graph.add_node(node)
        for i, nid in enumerate(new):
            nxt = new[i + 1] if i + 1 < len(new) else (None if replan else ev.get("node"))
            if nxt is not None and graph.has_node(nxt):
                graph.add_edge(nid, nxt, MAIN)
            add_fallbacks(graph, nid)
        if not replan and graph.has_node(str(ev.get("node"))):
            graph.add_edge(str(ev.get("node")), new[0], CORR, Handler.REPAIR_PRECONDITION)
    return graph


# -- layout ---------------------------------------------------------------------------------
def _chain(graph: PlanGraph, start: str) -> list[str]:
    out, seen, cur = [], set(), start
    while cur is not None and cur not in seen and graph.has_node(cur):
        seen.add(cur)
        out.append(cur)
        if graph.node(cur).terminal:
            break
        cur = graph.main_successor(cur)
    return out


def layered_layout(graph: PlanGraph, anchors: dict[str, int] | None = None
                   ) -> dict[str, tuple[float, float]]:
    """Positions of the nodes, one row (``y = -row``) per step along the plan.

    The main path from the root goes down column 0; a replan's chain of nodes (origin
    ``replan``) goes down a column group of its own, starting at the row ``anchors`` gives
    its first node (else the row after the main path's first node). Every other node sits
    in the row of the node it corrects (``corrects``) or that reaches it by an option or
    correction edge, in the columns to the right of its chain. The framework's replan and
    human nodes stand left of the main path (a third and two thirds of the way down),
    anything left
    over in a last row.

    Examples
    --------
    >>> from hecg.core.build import from_actions
    >>> from hecg.core.environment import Action
    >>> g = from_actions([Action("WALK", (("kitchen", 205),)), Action("GRAB", (("cup", 7),))])
    >>> pos = layered_layout(g)
    >>> pos["n0"], pos["n1"], pos["n1.refind"][1] == pos["n1"][1], pos["fb.human"][0]
    ((0.0, 0.0), (0.0, -1.0), True, -1.3)
    """
    anchors = anchors or {}
    row: dict[str, int] = {}
    chains: list[list[str]] = []
    if graph.root is not None and graph.has_node(graph.root):
        chains.append(_chain(graph, graph.root))
    on_chain = {n for c in chains for n in c}
    starts = [n for n in graph.nodes() if n.origin == "replan" and n.id not in on_chain
              and not any(e.kind == MAIN and graph.node(e.source).origin == "replan"
                          for e in _in_edges(graph, n.id) if graph.has_node(e.source))]
    for n in sorted(starts, key=lambda n: _natural(n.id)):
        c = [x for x in _chain(graph, n.id) if x not in on_chain]
        chains.append(c)
        on_chain.update(c)
    for ci, c in enumerate(chains):
        first = 0 if ci == 0 else anchors.get(c[0], 1) if c else 0
        for i, nid in enumerate(c):
            row[nid] = first + i
    side: dict[str, list[str]] = {}
    control = {REPLAN_NODE, HUMAN_NODE}
    pending = [n for n in graph.nodes() if n.id not in row and n.id not in control]
    for _ in range(3):   # a correction of a correction: its owner is placed in a pass before
        left = []
        for n in pending:
            owner = n.corrects if n.corrects in row else next(
                (e.source for e in _in_edges(graph, n.id)
                 if e.kind != FB and e.source in row and e.source != n.id), None)
            if owner is None:
                left.append(n)
                continue
            row[n.id] = row[owner]
            side.setdefault(owner, []).append(n.id)
        pending = left
    width = [1 + max((len(side.get(x, [])) for x in c), default=0) for c in chains]
    base = [sum(width[:i]) for i in range(len(chains))]
    pos: dict[str, tuple[float, float]] = {}
    for ci, c in enumerate(chains):
        for nid in c:
            pos[nid] = (float(base[ci]), float(-row[nid]))
            for j, sid in enumerate(sorted(side.get(nid, []), key=_natural)):
                pos[sid] = (float(base[ci] + 1 + j), float(-row[nid]))
    deepest = max(row.values(), default=0)
    for j, nid in enumerate(n for n in (REPLAN_NODE, HUMAN_NODE) if graph.has_node(n)):
        pos[nid] = (-1.3, -(deepest + 1) * (j + 1) / 3)   # left of the main path
    bottom = -(deepest + 1.5)
    last = sorted((n.id for n in graph.nodes() if n.id not in pos), key=_natural)
    for j, nid in enumerate(last):
        pos[nid] = (float(j), bottom)
    return pos


def _in_edges(graph: PlanGraph, node_id: str):
    return [d["edge"] for _, _, d in graph.g.in_edges(node_id, data=True)]


def _natural(text: str) -> tuple:
    import re

    return tuple(int(p) if p.isdigit() else p for p in re.split(r"(\d+)", text))


# -- drawing data ---------------------------------------------------------------------------
@dataclass(frozen=True)
class DrawnNode:
    id: str
    label: str
    status: str
    colour: str
    x: float
    y: float
    kind: str
    origin: str
    terminal: bool


@dataclass(frozen=True)
class DrawnEdge:
    key: str
    source: str
    target: str
    kind: str
    handler: str
    colour: str
    style: str
    chosen: bool
    loop: bool


@dataclass
class GraphDrawing:
    """What :func:`draw_graph` draws, as plain data (for a test, a TUI or a web view)."""

    nodes: list[DrawnNode] = field(default_factory=list)
    edges: list[DrawnEdge] = field(default_factory=list)
    title: str = ""

    def status(self, node_id: str) -> str:
        return next(n.status for n in self.nodes if n.id == node_id)


def node_label(node: Node, limit: int = 36) -> str:
    """``id`` and its action (or kind) on two lines, control characters made visible."""
    what = node.action.script() if node.action is not None else (node.subtask or node.kind)
    what = visible(what)
    return f"{visible(node.id)}\n{what if len(what) <= limit else what[:limit - 1] + '…'}"


def graph_drawing(graph: PlanGraph, statuses: dict[str, str] | None = None,
                  chosen: str | None = None, title: str = "",
                  layout: dict[str, tuple[float, float]] | None = None) -> GraphDrawing:
    """The drawing data of ``graph``: each node with its status colour at its place, each
    edge with its kind's colour and style (``chosen``: the key of the edge just taken)."""
    statuses = statuses or {}
    pos = layout or layered_layout(graph)
    d = GraphDrawing(title=title)
    for n in graph.nodes():
        st = statuses.get(n.id, "pending")
        x, y = pos[n.id]
        d.nodes.append(DrawnNode(n.id, node_label(n), st, STATUS_COLOUR.get(st, "#ffffff"),
                                 x, y, n.kind, n.origin, n.terminal))
    for e in graph.edges():
        colour, style = EDGE_STYLE.get(e.kind, ("#777777", "solid"))
        d.edges.append(DrawnEdge(e.key, e.source, e.target, e.kind, e.handler, colour, style,
                                 e.key == chosen, e.source == e.target))
    return d


def session_drawing(session: Session, step: int | None = None) -> GraphDrawing:
    """The drawing of a session's plan graph after step ``step``: statuses from the log,
    the edge taken at that step marked, each replan's column starting beside the node that
    fell back to it."""
    from hecg.research.timeline import session_title

    events = _events(session, step)
    graph = graph_at(session, step)
    statuses = node_status(session, step, graph=graph)
    pos = layered_layout(graph, _replan_anchors(graph, events))
    k = len(events) - 1
    title = session_title(session) + (f", after step {k}" if k >= 0 else ", before step 0")
    return graph_drawing(graph, statuses, events[-1].get("chosen") if events else None,
                         title, pos)


def _replan_anchors(graph: PlanGraph, events: list[dict[str, Any]]) -> dict[str, int]:
    """For each replan's first node, the row after the last plan node the log tried."""
    rows = {nid: i for i, nid in enumerate(_chain(graph, graph.root))} if graph.root else {}
    out, last = {}, 0
    for ev in events:
        if ev.get("kind") == StepKind.ACTION and ev.get("node") in rows:
            last = rows[ev["node"]]
        if ev.get("kind") == StepKind.REPLAN and ev.get("new_nodes"):
            out[ev["new_nodes"][0]] = last + 1
    return out


# -- matplotlib -----------------------------------------------------------------------------
def _check_fallbacks(fallbacks: str) -> None:
    if fallbacks not in ("all", "plan", "none"):
        raise ConfigError(f"fallbacks must be all, plan or none, not {fallbacks!r}")


def _new_figure(drawing: GraphDrawing, dpi: int, layout: str | None = "constrained"):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    xs = [n.x for n in drawing.nodes] or [0.0]
    ys = [n.y for n in drawing.nodes] or [0.0]
    w = max(6.0, 2.3 * (max(xs) - min(xs) + 1) + 2.2)
    h = max(3.5, 0.8 * (max(ys) - min(ys) + 1) + 1.2)
    fig = Figure(figsize=(min(w, 60.0), min(h, 120.0)), dpi=dpi, facecolor="white",
                 layout=layout)
    FigureCanvasAgg(fig)
    return fig.add_subplot()


def _edge_artist(ax, e: DrawnEdge, where: dict[str, tuple[float, float]], chosen: bool):
    """The artist of one edge (thick where ``chosen``), added to ``ax``."""
    lw = 2.6 if chosen else (0.6 if e.kind == FB else 1.2)
    alpha = 1.0 if chosen or e.kind != FB else 0.35
    if e.loop:
        from matplotlib.patches import Arc

        x, y = where[e.source]
        return ax.add_patch(Arc((x + 0.36, y + 0.2), 0.22, 0.3, theta1=-60, theta2=240,
                                color=e.colour, ls=e.style, lw=lw,
                                gid=visible(f"edge:{e.key}")))
    (x0, y0), (x1, y1) = where[e.source], where[e.target]
    rad = 0.0 if e.kind == MAIN and x0 == x1 and y1 < y0 else (0.25 if y1 >= y0 else 0.12)
    return ax.annotate("", xy=(x1, y1), xytext=(x0, y0), gid=visible(f"edge:{e.key}"),
                       arrowprops={"arrowstyle": "-|>", "color": e.colour, "ls": e.style,
                                   "lw": lw, "alpha": alpha, "shrinkA": 16, "shrinkB": 16,
                                   "connectionstyle": f"arc3,rad={rad}"})


def _drawn_edges(drawing: GraphDrawing, fallbacks: str, chosen: bool = True):
    """The edges drawn (``chosen=False``: the edge just taken is not drawn specially)."""
    origin = {n.id: n.origin for n in drawing.nodes}
    for e in drawing.edges:
        if e.source not in origin or e.target not in origin:
            continue
        if e.kind == FB and not (chosen and e.chosen) and (
                fallbacks == "none" or (fallbacks == "plan"
                                        and origin.get(e.source) not in ("plan", "replan"))):
            continue
        yield e


def _node_artist(ax, n: DrawnNode, **kw):
    box = "round,pad=0.35" if n.kind == ACTION else "sawtooth,pad=0.35"
    return ax.text(n.x, n.y, n.label, ha="center", va="center", fontsize=7, zorder=4,
                   parse_math=False, gid=visible(f"node:{n.id}"),
                   bbox={"boxstyle": box, "fc": n.colour,
                         "ec": "black", "lw": 1.8 if n.terminal else 0.8}, **kw)


def _frame(ax, drawing: GraphDrawing, statuses) -> None:
    """Limits, title and legend (``statuses``: those in the legend)."""
    xs = [n.x for n in drawing.nodes] or [0.0]
    ys = [n.y for n in drawing.nodes] or [0.0]
    ax.set_xlim(min(xs) - 0.6, max(xs) + 0.6)
    ax.set_ylim(min(ys) - 0.6, max(ys) + 0.6)
    ax.set_axis_off()
    if drawing.title:
        ax.set_title(visible(drawing.title), parse_math=False, fontsize=10)
    _legend(ax, drawing, statuses)


def _legend(ax, drawing: GraphDrawing, statuses):
    """The legend: the ``statuses`` and the edge kinds drawn."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = [Patch(fc=STATUS_COLOUR[s], ec="black", lw=0.6, label=STATUS_LABEL[s])
               for s in STATUSES if s in statuses]
    kinds = [k for k in EDGE_STYLE if any(e.kind == k for e in drawing.edges)]
    handles += [Line2D([], [], color=EDGE_STYLE[k][0], ls=EDGE_STYLE[k][1],
                       label=f"{EDGE_LABEL[k]} edge") for k in kinds]
    legend = ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.0, 1.0),
                       fontsize=7, frameon=False)
    for t in legend.get_texts():
        t.set_parse_math(False)
    return legend


def draw_graph(drawing: GraphDrawing, ax=None, *, fallbacks: str = "plan"):
    """Draw ``drawing`` with matplotlib; the figure (a new one on an Agg canvas without
    ``ax``).

    Every action node has a fallback edge to the replan node and one to the human node;
    ``fallbacks`` says whose are drawn: ``"all"``, ``"plan"`` (those of the plan's and the
    replans' own nodes, not of their corrections and alternatives: the default) or
    ``"none"``; the edge just taken is always drawn. Nodes carry ``gid="node:<id>"``, edges
    ``"edge:<key>"``; no text is read as math."""
    _check_fallbacks(fallbacks)
    ax = _new_figure(drawing, DPI) if ax is None else ax
    where = {n.id: (n.x, n.y) for n in drawing.nodes}
    for e in _drawn_edges(drawing, fallbacks):
        _edge_artist(ax, e, where, e.chosen)
    for n in drawing.nodes:
        _node_artist(ax, n)
    _frame(ax, drawing, {n.status for n in drawing.nodes})
    return ax.figure


def write_graph_image(drawing: GraphDrawing, out: str | os.PathLike[str],
                      fmt: str | None = None, *, fallbacks: str = "plan") -> Path:
    """Draw into ``out`` (PNG or SVG, by ``fmt`` or the suffix), atomically."""
    from hecg.io.safeio import atomic_write
    from hecg.research.timeline import figure_bytes, figure_format

    fmt = figure_format(out, fmt)
    fig = draw_graph(drawing, fallbacks=fallbacks)
    return atomic_write(out, figure_bytes(fig, fmt), error=ConfigError)


__all__ = ["STATUS_COLOUR", "STATUS_LABEL", "STATUSES", "EDGE_STYLE", "statuses_of",
           "node_status", "graph_at", "layered_layout", "DrawnNode",
           "DrawnEdge", "GraphDrawing", "node_label", "graph_drawing", "session_drawing",
           "draw_graph", "write_graph_image", "FORMATS"]
