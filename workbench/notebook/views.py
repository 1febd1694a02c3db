"""HTML of the workbench panels, for ipywidgets ``HTML`` widgets.

Every value shown comes from :mod:`workbench.panels` (the one number format of every UI,
:mod:`hecg.cli.formatting`); this module only lays the rows out as HTML tables, from a
:class:`~workbench.driver.Frame`'s rows or from one event. Cells carry ``data-col`` attributes so a
test (or a reader of the saved notebook) can read the numbers back. Every text is escaped
for HTML, its control characters made visible (:func:`hecg.io.termtext.visible`).

Examples
--------
>>> from hecg.core.events import StepEvent
>>> html = fields_html([("e", "1.000"), ("guard", "e > eps_max")])
>>> '<td data-col="e">1.000</td>' in html
True
"""

from __future__ import annotations

from html import escape
from typing import Any

from hecg.core.events import StepEvent
from hecg.io.termtext import visible
from workbench import panels

TABLE_STYLE = ("border-collapse:collapse;font-family:monospace;font-size:12px;"
               "margin:2px 0")
CELL_STYLE = "padding:1px 6px;border-bottom:1px solid #ddd;text-align:left"
NOWRAP = ";white-space:nowrap"


def _h(value: object) -> str:
    """Logged text as HTML: shown as it is, no control character."""
    return escape(visible(value))


def table_html(headers: list[str], rows: list[list[str]], row_styles: list[str] | None = None,
               name: str = "", nowrap: bool = True) -> str:
    """An HTML table; every cell is escaped and tagged with its column header."""
    cell = CELL_STYLE + (NOWRAP if nowrap else "")
    head = "".join(f'<th style="{cell}">{escape(h)}</th>' for h in headers)
    body = []
    for i, row in enumerate(rows):
        style = f' style="{row_styles[i]}"' if row_styles and row_styles[i] else ""
        cells = "".join(f'<td data-col="{escape(h)}" style="{cell}">{_h(c)}</td>'
                        for h, c in zip(headers, row, strict=True))
        body.append(f"<tr{style}>{cells}</tr>")
    return (f'<table class="hecg-{escape(name)}" style="{TABLE_STYLE}"><tr>{head}</tr>'
            + "".join(body) + "</table>")


def fields_html(pairs: list[tuple[str, str]], name: str = "fields") -> str:
    """A two-column table of ``(label, value)`` pairs; the value cell is tagged by label."""
    rows = "".join(f'<tr><th style="{CELL_STYLE}">{escape(k)}</th>'
                   f'<td data-col="{escape(k)}">{_h(v)}</td></tr>' for k, v in pairs)
    return f'<table class="hecg-{escape(name)}" style="{TABLE_STYLE}">{rows}</table>'


def lines_html(lines: list[str], name: str = "lines", empty: str = "-") -> str:
    """Preformatted lines (the event log, a world-state diff)."""
    text = "\n".join(map(visible, lines)) if lines else empty
    return (f'<pre class="hecg-{escape(name)}" style="font-size:12px;margin:2px 0">'
            f"{escape(text)}</pre>")


def title_html(text: str) -> str:
    return f"<b>{_h(text)}</b>"


def edge_table_html(ev: StepEvent | dict[str, Any] | None) -> str:
    """The edge table (kind, target, handler, Q, C, R, Phi, logit, p, guard) of a decision."""
    if ev is None:
        return lines_html([], "edges", "no decision yet")
    rows = panels.edge_rows(ev)
    if not rows:
        return lines_html([], "edges", "no edge scored at this step")
    return edge_rows_html(rows)


def edge_rows_html(rows: list[panels.EdgeRow]) -> str:
    """The edge table of rows (a frame's ``edges``): ``p (policy)`` and ``p (defaults)``
    side by side where the rows compare with the defaults (:func:`panels.edge_columns`)."""
    if not rows:
        return lines_html([], "edges", "no decision yet")
    styles = [("font-weight:bold;" if r.chosen else "")
              + ("" if r.admissible else "color:#999;") + f"border-left:3px solid {r.colour}"
              for r in rows]
    return table_html(list(panels.edge_columns(rows)), [list(r.cells()) for r in rows],
                      styles, name="edges")


def emc_html(ev: StepEvent | dict[str, Any] | None) -> str:
    """The EMC panel: type, source, severity, level, handler, e against eps / eps_max."""
    return emc_fields_html(panels.emc_panel(ev) if ev is not None else None)


def emc_fields_html(emc: panels.EmcFields | None) -> str:
    """The EMC panel of its fields (a frame's ``emc``)."""
    if emc is None:
        return lines_html([], "emc", "no step yet")
    return fields_html(emc.lines(), name="emc")


def retrieval_html(ev: StepEvent | dict[str, Any] | None) -> str:
    """The retrieved subgraphs as text: score, semantic / structural parts, reason."""
    return retrieval_items_html(panels.retrieval_items(ev) if ev is not None else [])


def retrieval_items_html(items: list[panels.RetrievalItem]) -> str:
    """The retrieval table of its items (a frame's ``retrieved``)."""
    if not items:
        return lines_html([], "retrieval", "nothing retrieved at this step")
    rows = [[f"#{it.rank}", it.score, it.semantic, it.structural, it.recovery, it.task,
             it.reason] for it in items]
    return table_html(["rank", "score", "semantic", "structural", "recovery", "task", "reason"],
                      rows, name="retrieval", nowrap=False)


def goal_html(report: Any | None) -> str:
    return goal_progress_html(panels.goal_progress(report) if report is not None else None)


def goal_progress_html(g: panels.GoalProgress | None) -> str:
    """Goal progress (a frame's ``goal``)."""
    if g is None:
        return lines_html([], "goal", "goals: -")
    lines = [g.text] + [f"unmet: {u}" for u in g.unmet]
    return lines_html(lines, "goal")


def step_html(ev: StepEvent | dict[str, Any] | None) -> str:
    """One line on the step shown: index, kind, node, action, error, chosen edge."""
    if ev is None:
        return lines_html([], "step", "not started: press step or run")
    return lines_html([panels.step_line(ev)], "step")
