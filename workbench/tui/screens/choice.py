"""Small modal dialogs: pick one of a list, or type a line."""

from __future__ import annotations

from textual.binding import Binding
from textual.containers import Vertical
from textual.screen import ModalScreen
from textual.widgets import Input, Label, OptionList
from textual.widgets.option_list import Option

from workbench.tui.text import text


class ChoiceScreen(ModalScreen[str | None]):
    """A titled list; Enter returns the chosen option's id, Esc returns ``None``."""

    BINDINGS = [Binding("escape", "dismiss(None)", "cancel")]

    def __init__(self, title: str, choices: list[tuple[str, str]], note: str = ""):
        super().__init__()
        self.title_text, self.choices, self.note = title, choices, note

    def compose(self):
        with Vertical(id="dialog", classes="small"):
            yield Label(text(self.title_text, "b"))
            if self.note:
                yield Label(text(self.note), classes="note")
            yield OptionList(*[Option(text(label), id=key) for key, label in self.choices])

    def on_mount(self) -> None:
        self.query_one(OptionList).focus()

    def on_option_list_option_selected(self, event: OptionList.OptionSelected) -> None:
        event.stop()
        self.dismiss(event.option.id)


class PromptScreen(ModalScreen[str | None]):
    """A titled input line; Enter returns the text, Esc returns ``None``."""

    BINDINGS = [Binding("escape", "dismiss(None)", "cancel")]

    def __init__(self, title: str, placeholder: str = "", note: str = "", value: str = ""):
        super().__init__()
        self.title_text, self.placeholder, self.note, self.value = title, placeholder, note, value

    def compose(self):
        with Vertical(id="dialog", classes="small"):
            yield Label(text(self.title_text, "b"))
            if self.note:
                yield Label(text(self.note), classes="note")
            yield Input(value=self.value, placeholder=self.placeholder)

    def on_mount(self) -> None:
        self.query_one(Input).focus()

    def on_input_submitted(self, event: Input.Submitted) -> None:
        event.stop()
        self.dismiss(event.value)
