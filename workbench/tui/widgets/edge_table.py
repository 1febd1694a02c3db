"""The edge table of the decided node: every term of the policy, the chosen edge marked."""

from __future__ import annotations

from rich.text import Span, Text

from hecg.io.termtext import visible
from workbench.panels import P_DEFAULTS, P_POLICY, EdgeRow
from workbench.tui.widgets.panel import LinePanel

# p first so that it stays in view on a narrow terminal; the handler beside the kind
COLUMNS = ("*", "p", "kind/handler", "target", "Q", "C", "R", "Phi", "logit", "guard")
#: the columns when the policy's parameters are not the defaults: p under both side by side
COMPARED = ("*", P_POLICY, P_DEFAULTS) + COLUMNS[2:]
RIGHT = {"p", P_POLICY, P_DEFAULTS, "Q", "C", "R", "Phi", "logit"}
#: the columns of a method that chose by a rule (a peer): no softmax terms, each edge's reason
RULED = ("*", "kind/handler", "target", "reason")
TITLE = "edges of the decided node (Q C R Phi -> logit -> p)"


def columns(rows: list[EdgeRow]) -> tuple[str, ...]:
    """:data:`RULED` for a rule's decision, :data:`COMPARED` when the rows carry p under
    the defaults, else :data:`COLUMNS`."""
    if rows and not rows[0].softmax:
        return RULED
    return COMPARED if any(r.p_default is not None for r in rows) else COLUMNS


def cells(r: EdgeRow) -> list[str]:
    """The row's cells in :func:`columns` order, as shown (control characters visible)."""
    if not r.softmax:
        return [visible(c) for c in ("*" if r.chosen else "",
                                     f"{r.glyph} {r.kind}/{r.handler or '-'}", r.target,
                                     r.guard)]
    p = (r.p,) if r.p_default is None else (r.p, r.p_default)
    return [visible(c) for c in (
        "*" if r.chosen else "", *p, f"{r.glyph} {r.kind}/{r.handler or '-'}", r.target,
        r.Q, r.C, r.R, r.Phi, r.logit, ("" if r.admissible else "guarded: ") + r.guard)]


class EdgeTable(LinePanel):
    """Aligned rows, one per edge, each rendered once (a DataTable costs more per repaint)."""

    BORDER_TITLE = TITLE

    def __init__(self, **kw):
        super().__init__(**kw)
        self.rows: list[list[str]] = []
        self.headers: tuple[str, ...] = COLUMNS

    def on_mount(self) -> None:
        self.show([])

    def show(self, rows: list[EdgeRow]) -> None:
        self.rows = [cells(r) for r in rows]
        self.headers = head = columns(rows)
        title = visible(f"edges of the decided node (rule: {rows[0].rule})") \
            if rows and not rows[0].softmax else TITLE
        if self.border_title != title:
            self.border_title = title
        table = [list(head)] + self.rows
        widths = [max(len(row[i]) for row in table) for i in range(len(head))]
        right = [h in RIGHT for h in head]
        kind_col = head.index("kind/handler")
        lines = []
        for j, row in enumerate(table):
            r = rows[j - 1] if j else None
            style = "bold" if j == 0 or r.chosen else ("" if r.admissible else "dim")
            # one cell after another, each with its style (as Text.append would make it)
            cells_, spans, at = [], [], 0
            for i, (c, w) in enumerate(zip(row, widths, strict=True)):
                cell = (c.rjust(w) if right[i] else c.ljust(w)) + " "
                cell_style = (f"{r.colour} {style}".strip() if r is not None and i == kind_col
                              else style)
                cells_.append(cell)
                if cell_style:
                    spans.append(Span(at, at + len(cell), cell_style))
                at += len(cell)
            lines.append(Text("".join(cells_), spans=spans))
        if not rows:
            lines.append(Text("no decision yet: s steps", style="dim"))
        self.set_rows(lines)
