"""The plan graph drawn as a graph: :func:`hecg.research.graph_draw.layered_layout` in text.

The main path runs down the first column, one node a line; each node's corrections and
options stand on its line in the columns beside it, joined by the glyph of the edge kind
(``⇢`` option, ``↺`` correction); a replan's nodes form a column group of their own, from
the line of the node that fell back. The framework's replan and human nodes are on the top
line. Nodes carry the status glyph and colour of the list view; the edge just taken is
marked (a main edge by ``↓`` before its target, a retry of the node itself by ``↺`` after
its label). Taller graphs show a window of
lines around the current node.
"""

from __future__ import annotations

from rich.text import Text

from hecg.core.graph import REPLAN_NODE
from hecg.io.termtext import visible
from hecg.research.graph_draw import DrawnEdge, DrawnNode, GraphDrawing
from hecg.vocab import EdgeKind
from workbench.panels import EDGE_COLOUR, EDGE_GLYPH, STATUS_GLYPH
from workbench.tui.widgets.panel import WindowPanel
from workbench.tui.widgets.plan_graph import STATUS_STYLE, short_action

MIN_COLUMN = 18


def _cell(n: DrawnNode, width: int) -> Text:
    ident, _, what = n.label.partition("\n")
    t = Text()
    t.append(f"{STATUS_GLYPH.get(n.status, '?')} ", style=STATUS_STYLE.get(n.status, ""))
    t.append(visible(ident), style=STATUS_STYLE.get(n.status, ""))
    t.append(" " + visible(short_action(what)), style="bold" if n.status in
             ("current", "awaiting") else "")
    if t.cell_len > width:
        t.truncate(width, overflow="ellipsis")
    return t


def _link(e: DrawnEdge | None) -> Text:
    if e is None:
        return Text("   ")
    style = EDGE_COLOUR.get(e.kind, "") + (" bold reverse" if e.chosen else "")
    return Text(f" {EDGE_GLYPH.get(e.kind, '?')} ", style=style.strip())


def drawing_lines(d: GraphDrawing, width: int) -> tuple[list[Text], int]:
    """The lines of the drawing (the framework's nodes first) and the line of the current
    (or awaited) node."""
    main = [n for n in d.nodes if n.x >= 0]
    framework = [n for n in d.nodes if n.x < 0]
    xs = sorted({n.x for n in main})
    col = {x: i for i, x in enumerate(xs)}
    cw = max(MIN_COLUMN, (width - 2 - 3 * max(0, len(xs) - 1)) // max(1, len(xs)))
    place = {n.id: (n.x, n.y) for n in main}
    into: dict[str, DrawnEdge] = {}     # side node -> the edge from its owner on its line
    taken_loop = {e.source for e in d.edges if e.loop and e.chosen}
    taken_main = {e.target for e in d.edges if e.chosen and e.kind == EdgeKind.MAIN}
    for e in d.edges:
        a, b = place.get(e.source), place.get(e.target)
        if a and b and a[1] == b[1] and b[0] > a[0] and (e.target not in into or e.chosen):
            into[e.target] = e
    lines: list[Text] = []
    if framework:
        top = Text()
        top.append("fallbacks: ", style="dim")
        for n in sorted(framework, key=lambda n: n.id != REPLAN_NODE):
            top.append_text(_cell(n, cw))
            top.append("   ")
        lines.append(top)
    at = {(n.x, n.y): n for n in main}
    current = 0
    for y in sorted({n.y for n in main}, reverse=True):
        first = at.get((xs[0], y)) if xs else None
        t = Text()
        if first is not None and first.id in taken_main:
            t.append("↓", style="bold reverse green")
            t.append(" ")
        else:
            t.append("│ ", style="dim")
        used = 2
        for x in xs:
            n = at.get((x, y))
            if n is None:
                continue
            if col[x]:
                t.append(" " * max(0, 2 + col[x] * (cw + 3) - 3 - used))
                t.append_text(_link(into.get(n.id)))
            cell = _cell(n, cw - (2 if n.id in taken_loop else 0))
            if n.id in taken_loop:
                cell.append(" ↺", style=EDGE_COLOUR[EdgeKind.CORR] + " bold reverse")
            t.append_text(cell)
            used = t.cell_len
            if n.status in ("current", "awaiting"):
                current = len(lines)
        lines.append(t)
    return lines, current


def window(lines: list[Text], current: int, height: int, keep: int = 1) -> list[Text]:
    """``height`` of ``lines`` around line ``current``, the first ``keep`` always shown."""
    if len(lines) <= height:
        return lines
    head, body = lines[:keep], lines[keep:]
    room = max(1, height - keep - 1)
    cur = max(0, current - keep)
    first = min(max(0, cur - room // 3), max(0, len(body) - room))
    note = Text(f"{first} lines above, {max(0, len(body) - first - room)} below", style="dim")
    return head + body[first:first + room] + [note]


class GraphView(WindowPanel):
    """The layered drawing of the plan graph (``d`` toggles it with the list)."""

    BORDER_TITLE = "plan graph, drawn (d: list)   ⇢ option  ↺ correction  bold: edge taken"

    def show(self, drawing: GraphDrawing | None) -> None:
        super().show([drawing] if drawing is not None else [])

    def lines(self, items: list[GraphDrawing], height: int) -> list[Text]:
        if not items:
            return [Text("no graph yet", style="dim")]
        rows, current = drawing_lines(items[0], self.content_size.width)
        return window(rows, current, height, keep=1 if rows and rows[0].plain.startswith(
            "fallbacks") else 0)
