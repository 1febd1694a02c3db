"""``hecg-tui rate CAMPAIGN --rater NAME``: one blinded item at a time, a verdict each.

The screen shows what an item holds (:meth:`hecg.research.rating.items.Item.lines`: the task,
the steps so far, the failed action, what was observed, the error matrix's class, the
alternatives in words and the one taken) and never the method, a probability, a logit or a
score. Keys: ``s`` sensible, ``x`` not sensible, ``c`` cannot tell, ``m`` a comment for the
next verdict, ``b`` / left back to the previous item, ``n`` / right the next one; the
progress bar counts the rated items. Each verdict is appended to the rater's file at once,
so quitting and starting again resumes at the first unrated item.
"""

from __future__ import annotations

from rich.text import Text
from textual.binding import Binding
from textual.containers import VerticalScroll
from textual.screen import Screen
from textual.widgets import Footer, Header, ProgressBar, Static

from hecg.exceptions import HECGError
from workbench.rating import RatingSession
from workbench.tui.screens.choice import PromptScreen
from workbench.tui.text import PlainNotify, text
from workbench.tui.widgets.panel import LinePanel


class RatingScreen(PlainNotify, Screen):
    """A :class:`~workbench.rating.RatingSession` on screen."""

    CSS_PATH = "../rate.tcss"
    BINDINGS = [
        Binding("s", "rate('sensible')", "sensible"),
        Binding("x", "rate('not_sensible')", "not sensible"),
        Binding("c", "rate('cannot_tell')", "cannot tell"),
        Binding("m", "comment", "comment"),
        Binding("b,left", "back", "back"),
        Binding("n,right", "forward", "next", show=False),
        Binding("question_mark,f1", "app.toggle_help", "help"),
        Binding("q", "app.quit", "quit"),
    ]

    def __init__(self, session: RatingSession):
        super().__init__()
        self.session = session
        self.painted = 0

    def compose(self):
        yield Header(show_clock=False)
        yield LinePanel(id="rate-status")
        yield ProgressBar(total=len(self.session.items), show_eta=False, show_percentage=False,
                          id="rate-progress")
        with VerticalScroll(id="rate-body"):
            yield Static(id="rate-item")
        yield LinePanel(id="rate-verdict")
        yield Footer()

    def on_mount(self) -> None:
        self.sub_title = f"rating as {self.session.rater}"
        for p in self.session.problems[:3]:
            self.notify(p, severity="warning", timeout=10)
        self.paint()

    def paint(self) -> None:
        s = self.session
        status = Text.assemble((s.position(), "bold"))
        if s.done:
            status.append("  |  every item is rated (b goes back to change one, q quits)",
                          style="green")
        self.query_one("#rate-status", LinePanel).set_rows([status])
        self.query_one("#rate-progress", ProgressBar).update(progress=s.rated)
        body = Text()
        for k, ln in enumerate(s.item.lines()):
            style = "bold" if ln.startswith(("task:", "taken:")) else ""
            body.append_text(text(ln, style=style))
            if k + 1 < len(s.item.lines()):
                body.append("\n")
        self.query_one("#rate-item", Static).update(body)
        rows = [text(s.verdict_line())]
        if s.comment:
            rows.append(text(f"comment for the next verdict: {s.comment}", style="italic"))
        self.query_one("#rate-verdict", LinePanel).set_rows(rows)
        self.query_one("#rate-body", VerticalScroll).scroll_home(animate=False)
        self.painted += 1

    def action_rate(self, verdict: str) -> None:
        try:
            self.session.rate(verdict)
        except HECGError as exc:
            self.notify(str(exc), severity="error")
            return
        self.paint()

    def action_back(self) -> None:
        self.session.back()
        self.paint()

    def action_forward(self) -> None:
        self.session.forward()
        self.paint()

    def action_comment(self) -> None:
        self.app.push_screen(PromptScreen("Comment for this item's verdict (Enter to keep, "
                                          "Esc to cancel)", "free text",
                                          value=self.session.comment), self._commented)

    def _commented(self, value: str | None) -> None:
        if value is not None:
            self.session.comment = value
        self.paint()
