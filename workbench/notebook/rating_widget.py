"""A rating campaign in a notebook: the same blinded item and verdicts as ``hecg-tui rate``.

:class:`RatingWidget` is a view over :class:`workbench.rating.RatingSession`: the item's
lines (task, steps so far, failed action, observation, the error matrix's class, the
alternatives in words, the one taken; never the method, a probability, a logit or a score),
three verdict buttons, a comment field for the next verdict, *back* and *next*, and a
progress bar of the rated items. Each verdict is appended to the rater's file at once; a
new widget for the same rater resumes at the first unrated item.
"""

from __future__ import annotations

import os

import ipywidgets as w

from hecg.exceptions import HECGError
from hecg.research.rating.ratings_file import VERDICT_TEXT
from workbench.notebook import views
from workbench.notebook.widget_base import WidgetView
from workbench.rating import RatingSession


class RatingWidget(WidgetView):
    """Rate the campaign in ``campaign`` as ``rater``."""

    def __init__(self, campaign: str | os.PathLike[str], rater: str):
        self.session = RatingSession(campaign, rater)
        n = len(self.session.items)
        self.status = w.HTML()
        self.progress = w.IntProgress(min=0, max=n, value=0, description="rated")
        self.item = w.HTML()
        self.verdict = w.HTML()
        self.comment = w.Text(description="comment", placeholder="optional, for the verdict",
                              layout=w.Layout(width="480px"))
        self.buttons = {v: w.Button(description=VERDICT_TEXT[v], button_style=style)
                        for v, style in (("sensible", "success"), ("not_sensible", "danger"),
                                         ("cannot_tell", ""))}
        for v, b in self.buttons.items():
            b.on_click(lambda _b, v=v: self.rate(v))
        self.back_button = w.Button(description="back", icon="arrow-left")
        self.next_button = w.Button(description="next", icon="arrow-right")
        self.back_button.on_click(lambda _b: self._move(self.session.back))
        self.next_button.on_click(lambda _b: self._move(self.session.forward))
        self.message = w.HTML()
        self.widget = w.VBox([
            w.HTML(views.title_html(f"Rating campaign, as {self.session.rater}")),
            self.status, self.progress, self.item, self.verdict,
            w.HBox(list(self.buttons.values())), self.comment,
            w.HBox([self.back_button, self.next_button]), self.message])
        if self.session.problems:
            self._say(self.session.problems[0])
        self.paint()

    def paint(self) -> None:
        s = self.session
        done = "; every item is rated" if s.done else ""
        self.status.value = views.lines_html([s.position() + done], "status")
        self.progress.value = s.rated
        self.item.value = views.lines_html(s.item.lines(), "item")
        self.verdict.value = views.lines_html([s.verdict_line()], "verdict")

    def rate(self, verdict: str) -> None:
        """Record ``verdict`` (with the comment field's text) and show the next item."""
        try:
            self.session.rate(verdict, self.comment.value)
        except HECGError as exc:
            self._say(str(exc))
            return
        self.comment.value = ""
        self._say("")
        self.paint()

    def _move(self, step) -> None:
        step()
        self.comment.value = ""
        self.paint()


__all__ = ["RatingWidget"]
