"""The L4 escalation as an in-widget form: why the executor asks, and the answer to give.

The form shows the escalation's reason, EMC report and failure history
(:func:`workbench.panels.escalation_lines`) and sends a
:class:`~hecg.core.events.HumanAnswer` (retry / skip / alternative EDGE / replan HINT / abort)
to the callback it was made with, which calls ``Executor.resume``.
"""

from __future__ import annotations

from collections.abc import Callable

import ipywidgets as w

from hecg.core.events import Escalation, HumanAnswer, StepEvent
from hecg.exceptions import ConfigError
from hecg.vocab import AnswerKind, StepKind
from workbench import panels
from workbench.notebook import views


class EscalationForm:
    """Hidden until :meth:`open`; *answer* calls ``on_answer(HumanAnswer(...))``."""

    def __init__(self, on_answer: Callable[[HumanAnswer], object]):
        self.on_answer = on_answer
        self.escalation: Escalation | None = None
        self.why = w.HTML()
        self.kind = w.ToggleButtons(description="answer", options=[AnswerKind.RETRY],
                                   value=AnswerKind.RETRY)
        self.edge = w.Dropdown(description="edge", options=[], layout=w.Layout(width="360px"))
        self.hint = w.Text(description="hint", placeholder="what the replanner should know")
        self.answer_button = w.Button(description="answer", icon="check", button_style="warning")
        self.error = w.HTML()
        self.answer_button.on_click(lambda _b: self.submit())
        self.kind.observe(lambda _c: self._show_inputs(), names="value")
        self.widget = w.VBox([w.HTML(views.title_html("L4 escalation: a human decides")),
                              self.why, self.kind, self.edge, self.hint, self.answer_button,
                              self.error],
                             layout=w.Layout(display="none", border="2px solid #d62",
                                             padding="4px"))

    @property
    def is_open(self) -> bool:
        return self.widget.layout.display != "none"

    def open(self, esc: Escalation, edges: list[str], event: StepEvent | None = None) -> None:
        """Show ``esc``; ``edges`` are the failed node's outgoing edges (for *alternative*)."""
        if self.escalation is esc and self.is_open:
            return
        self.escalation = esc
        ev = event if event is not None and event.escalation is esc else \
            StepEvent(0, StepKind.ESCALATE, "", escalation=esc)
        parts = panels.escalation_lines(ev)
        lines = parts["reason"] + parts["emc"] + [f"  {h}" for h in parts["history"][-5:]]
        self.why.value = views.lines_html(lines, "escalation")
        options = list(esc.options) or [AnswerKind.RETRY, AnswerKind.SKIP, AnswerKind.ABORT]
        self.kind.options = options
        self.kind.value = options[0]
        self.edge.options = edges
        self.edge.value = edges[0] if edges else None
        self.hint.value = ""
        self.error.value = ""
        self._show_inputs()
        self.widget.layout.display = "flex"

    def close(self) -> None:
        self.escalation = None
        self.widget.layout.display = "none"

    def answer(self) -> HumanAnswer:
        """The answer the form holds now."""
        kind = self.kind.value
        return HumanAnswer(kind, edge=self.edge.value if kind == AnswerKind.ALTERNATIVE else None,
                           hint=(self.hint.value.strip() or None) if kind == AnswerKind.REPLAN
                           else None,
                           by="human")

    def submit(self) -> None:
        """Send the answer (the *answer* button)."""
        if self.escalation is None:
            return
        try:
            answer = self.answer()
        except ConfigError as exc:
            self.error.value = views.lines_html([str(exc)], "message")
            return
        self.on_answer(answer)

    def _show_inputs(self) -> None:
        self.edge.layout.display = "flex" if self.kind.value == AnswerKind.ALTERNATIVE else "none"
        self.hint.layout.display = "flex" if self.kind.value == AnswerKind.REPLAN else "none"
