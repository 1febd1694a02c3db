"""The EMC panel: error type, source, severity, level, e against eps and eps_max.

When the error matrix gives a belief, the three most likely types follow the type, one row
each, the probability first (the panel is narrow; a long type name is cut at its end).
"""

from __future__ import annotations

from rich.text import Text

from hecg.io.termtext import visible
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
            if k == "belief":
                for i, (type_, p) in enumerate(f.belief_rows):
                    t = Text()
                    t.append(f"{'belief' if i == 0 else '':<9}", style="dim")
                    t.append(f"{p} ", style="bold" if i == 0 else "")
                    t.append(visible(type_))
                    rows.append(t)
                continue
            if k == "e":
                v = f"{f.e} vs eps {f.eps} / max {f.eps_max}"
            t = Text()
            t.append(f"{k:<9}", style="dim")
            t.append(visible(v), style=VERDICT_STYLE.get(v, "") if k == "guard" else "")
            rows.append(t)
        self.set_rows(rows)
