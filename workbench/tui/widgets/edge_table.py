"""The edge table of the decided node: every term of the policy, the chosen edge marked."""

from __future__ import annotations

from rich.text import Text

from hecg.termtext import visible
from workbench.panels import EdgeRow
from workbench.tui.widgets.panel import LinePanel

# p first so that it stays in view on a narrow terminal; the handler beside the kind
COLUMNS = ("*", "p", "kind/handler", "target", "Q", "C", "R", "Phi", "logit", "guard")
RIGHT = {"p", "Q", "C", "R", "Phi", "logit"}


def cells(r: EdgeRow) -> list[str]:
    """The row's cells in :data:`COLUMNS` order, as shown (control characters visible)."""
    return [visible(c) for c in (
        "*" if r.chosen else "", r.p, f"{r.glyph} {r.kind}/{r.handler or '-'}", r.target,
        r.Q, r.C, r.R, r.Phi, r.logit, ("" if r.admissible else "guarded: ") + r.guard)]


class EdgeTable(LinePanel):
    """Aligned rows, one per edge, each rendered once (a DataTable costs more per repaint)."""

    BORDER_TITLE = "edges of the decided node (Q C R Phi -> logit -> p)"

    def __init__(self, **kw):
        super().__init__(**kw)
        self.rows: list[list[str]] = []

    def on_mount(self) -> None:
        self.show([])

    def show(self, rows: list[EdgeRow]) -> None:
        self.rows = [cells(r) for r in rows]
        table = [list(COLUMNS)] + self.rows
        widths = [max(len(row[i]) for row in table) for i in range(len(COLUMNS))]
        lines = []
        for j, row in enumerate(table):
            r = rows[j - 1] if j else None
            style = "bold" if j == 0 or r.chosen else ("" if r.admissible else "dim")
            t = Text()
            for i, (c, w) in enumerate(zip(row, widths, strict=True)):
                cell = c.rjust(w) if COLUMNS[i] in RIGHT else c.ljust(w)
                colour = f"{r.colour} " if r is not None and i == 2 else ""
                t.append(cell + " ", style=(colour + style).strip())
            lines.append(t)
        if not rows:
            lines.append(Text("no decision yet: s steps", style="dim"))
        self.set_rows(lines)
