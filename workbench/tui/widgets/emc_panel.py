"""The EMC panel: error type, source, severity, level, e against eps and eps_max."""

from __future__ import annotations

from rich.text import Text

from hecg.termtext import visible
from workbench.panels import EmcFields
from workbench.tui.widgets.panel import LinePanel

VERDICT_STYLE = {"e <= eps": "green", "eps < e <= eps_max": "yellow", "e > eps_max": "red"}


class EmcPanel(LinePanel):
    BORDER_TITLE = "error matrix (EMC)"

    def show(self, f: EmcFields | None) -> None:
        if f is None:
            self.placeholder("no step yet")
            return
        rows = []
        for k, v in f.lines():
            if k == "e":
                v = f"{f.e} vs eps {f.eps} / max {f.eps_max}"
            t = Text()
            t.append(f"{k:<9}", style="dim")
            t.append(visible(v), style=VERDICT_STYLE.get(v, "") if k == "guard" else "")
            rows.append(t)
        self.set_rows(rows)
