"""Small text panels: the world-state diff, goal progress, the event log."""

from __future__ import annotations

from rich.text import Text

from hecg.io.termtext import text, visible
from workbench.panels import GoalProgress
from workbench.tui.widgets.panel import LinePanel, WindowPanel


class DiffPanel(LinePanel):
    BORDER_TITLE = "world-state diff"

    def show(self, lines: list[str]) -> None:
        self.set_rows([text(ln, style={"+": "green", "-": "red"}.get(ln[:1], "dim"))
                       for ln in lines or ["(no change in the world state)"]])


class GoalPanel(LinePanel):
    BORDER_TITLE = "goal progress"

    def show(self, g: GoalProgress | None) -> None:
        if g is None:
            self.placeholder("unknown (replay stopped matching the log)")
            return
        width = 10
        filled = round(width * g.met / g.total) if g.total else width
        t = Text()
        t.append("█" * filled + "░" * (width - filled), style="green" if g.success else "yellow")
        t.append(f" {visible(g.text)}")
        self.set_rows([t] + [text(f"unmet {u}", style="dim") for u in g.unmet[:4]])


class EventLog(WindowPanel):
    """The last steps, newest at the bottom, as many as the panel has lines."""

    BORDER_TITLE = "event log"

    def __init__(self, **kw):
        super().__init__(**kw)
        self._texts: dict[str, Text] = {}

    def lines(self, items: list[str], height: int) -> list[Text]:
        if not height:
            return []
        texts = self._texts      # a line's Text made once: the log moves up a line a step
        if len(texts) > 4096:
            texts.clear()
        return [texts.get(ln) or texts.setdefault(ln, text(ln)) for ln in items[-height:]]
