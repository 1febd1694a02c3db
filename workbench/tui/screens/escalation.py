"""The L4 escalation modal: why it escalated, and the human's answer."""

from __future__ import annotations

from rich.text import Text
from textual.binding import Binding
from textual.containers import Vertical, VerticalScroll
from textual.screen import ModalScreen
from textual.widgets import Input, Label, OptionList, Static
from textual.widgets.option_list import Option

from hecg.core.events import HumanAnswer
from hecg.vocab import AnswerKind
from workbench.tui.text import PlainNotify, line, text

#: the key of each answer, and its description in the footer
ANSWER_KEYS = {AnswerKind.RETRY: ("r", "retry"), AnswerKind.SKIP: ("s", "skip"),
               AnswerKind.ALTERNATIVE: ("a", "alternative edge"),
               AnswerKind.REPLAN: ("p", "replan with hint"), AnswerKind.ABORT: ("x", "abort")}


class EscalationScreen(PlainNotify, ModalScreen[HumanAnswer]):
    """Shows the failure history, the EMC report and the retrieved cases; returns an answer.

    Keys: ``r`` retry, ``s`` skip the node, ``a`` take an alternative edge (then pick it),
    ``p`` replan with a hint (type it, Enter), ``x`` abort.
    """

    BINDINGS = [*(Binding(key, f"answer('{kind}')", desc)
                  for kind, (key, desc) in ANSWER_KEYS.items()),
                Binding("escape", "cancel_sub", "back", show=False)]

    def __init__(self, lines: dict[str, list[str]], alternatives: list[tuple[str, str]]):
        super().__init__()
        self.lines = lines
        self.alternatives = alternatives
        self.mode = "choose"

    def compose(self):
        opts = self.lines.get("options", [])
        with Vertical(id="dialog"):
            yield Label("[b magenta]L4 escalation[/]: a human is needed", id="esc-title")
            with VerticalScroll(id="esc-body"):
                for title, key in (("why", "reason"), ("EMC report", "emc"),
                                   ("failure history", "history"),
                                   ("retrieved cases", "retrieved")):
                    body = self.lines.get(key) or ["-"]
                    yield Static(Text("\n").join([text(title, "b"), *map(text, body)]),
                                 classes="esc-section")
            keys = [line((ANSWER_KEYS[o][0], "b"), f" {o}") for o in opts if o in ANSWER_KEYS]
            yield Static(Text("answer: ").append_text(Text("  ").join(keys)), id="esc-keys")
            yield OptionList(*[Option(text(label), id=key) for key, label in self.alternatives],
                             id="esc-alternatives")
            yield Input(placeholder="hint for the replanner (Enter to send, Esc to go back)",
                        id="esc-hint")

    def on_mount(self) -> None:
        self.query_one("#esc-alternatives").display = False
        self.query_one("#esc-hint").display = False

    def check_action(self, action: str, parameters) -> bool | None:
        if action == "answer" and self.mode != "choose":
            return False
        return True

    def action_answer(self, kind: str) -> None:
        if kind not in self.lines.get("options", []):
            self.notify(f"{kind} is not possible here", severity="warning")
            return
        if kind == AnswerKind.ALTERNATIVE:
            if not self.alternatives:
                self.notify("no alternative edge", severity="warning")
                return
            self.mode = AnswerKind.ALTERNATIVE
            ol = self.query_one("#esc-alternatives", OptionList)
            ol.display = True
            ol.focus()
        elif kind == AnswerKind.REPLAN:
            self.mode = AnswerKind.REPLAN
            inp = self.query_one("#esc-hint", Input)
            inp.display = True
            inp.focus()
        else:
            self.dismiss(HumanAnswer(AnswerKind(kind)))

    def action_cancel_sub(self) -> None:
        self.mode = "choose"
        self.query_one("#esc-alternatives").display = False
        self.query_one("#esc-hint").display = False
        self.set_focus(None)

    def on_option_list_option_selected(self, event: OptionList.OptionSelected) -> None:
        event.stop()
        self.dismiss(HumanAnswer(AnswerKind.ALTERNATIVE, edge=event.option.id))

    def on_input_submitted(self, event: Input.Submitted) -> None:
        event.stop()
        self.dismiss(HumanAnswer(AnswerKind.REPLAN, hint=event.value.strip() or None))
