"""The task picker: search an environment's tasks by id or name, Enter starts the task."""

from __future__ import annotations

from textual.binding import Binding
from textual.containers import Vertical
from textual.screen import Screen
from textual.widgets import Footer, Header, Input, Label, OptionList
from textual.widgets.option_list import Option

from workbench.tui.text import line, text


def task_options(query: str = "", env: str = "virtualhome") -> list[tuple[str, str]]:
    from hecg.envs.registry import get_env

    family = get_env(env)
    q = query.strip().lower()
    out = []
    for tid in family.task_ids():
        name = family.task_name(tid)
        if not q or q in tid.lower() or q in name.lower():
            out.append((tid, f"{tid:<8} {name}"))
    return out


class TaskPickerScreen(Screen[str]):
    """Returns the chosen task id (of ``env``, an environment registry name)."""

    BINDINGS = [Binding("down", "focus_list", "list", show=False),
                Binding("escape", "app.quit", "quit")]

    def __init__(self, env: str = "virtualhome"):
        super().__init__()
        self.env_name = env

    def compose(self):
        yield Header()
        with Vertical(id="picker"):
            what = "VirtualHome" if self.env_name == "virtualhome" else self.env_name
            yield Label(line((f"Choose a {what} task", "b"),
                             " (type to search by id or name, Enter to start)"))
            yield Input(placeholder="search, e.g. 'laundry' or '27_'", id="task-search")
            yield OptionList(id="task-list")
            yield Label("", id="task-count")
        yield Footer()

    def on_mount(self) -> None:
        self._fill("")
        self.query_one("#task-search", Input).focus()

    def _fill(self, query: str) -> None:
        opts = task_options(query, self.env_name)
        ol = self.query_one("#task-list", OptionList)
        ol.clear_options()
        ol.add_options([Option(text(label), id=tid) for tid, label in opts])
        if opts:
            ol.highlighted = 0
        self.query_one("#task-count", Label).update(f"{len(opts)} tasks")

    def on_input_changed(self, event: Input.Changed) -> None:
        self._fill(event.value)

    def on_input_submitted(self, event: Input.Submitted) -> None:
        ol = self.query_one("#task-list", OptionList)
        if ol.option_count:
            opt = ol.get_option_at_index(ol.highlighted or 0)
            self.dismiss(opt.id)

    def action_focus_list(self) -> None:
        self.query_one("#task-list", OptionList).focus()

    def on_option_list_option_selected(self, event: OptionList.OptionSelected) -> None:
        self.dismiss(event.option.id)
