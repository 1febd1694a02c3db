"""The task picker: search an environment's tasks by id or name, Enter starts the task;
beside it the recent sessions (:func:`hecg.records.sessions_index.list_sessions`), Enter replays one."""

from __future__ import annotations

from pathlib import Path

from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.screen import Screen
from textual.widgets import Footer, Header, Input, Label, OptionList
from textual.widgets.option_list import Option

from hecg.exceptions import HECGError
from hecg.records.sessions_index import SessionInfo, list_sessions
from workbench.tui.text import line, text

RECENT = 30      # sessions listed
HEADER = f"  {'date':<16} {'task':<7} {'variant':<13} {'seed':<4} {'outcome':<10} {'steps':>5}"


def task_options(query: str = "", env: str = "virtualhome") -> list[tuple[str, str]]:
    from hecg.episodes.registry import get_env

    family = get_env(env)
    q = query.strip().lower()
    out = []
    for tid in family.task_ids():
        name = family.task_name(tid)
        if not q or q in tid.lower() or q in name.lower():
            out.append((tid, f"{tid:<8} {name}"))
    return out


def search_example(env: str = "virtualhome") -> tuple[str, str]:
    """Two searches that find tasks of ``env``: the word most task names hold (four letters
    or more), and the first task id; the search box suggests them."""
    from collections import Counter

    from hecg.episodes.registry import get_env

    family = get_env(env)
    ids = list(family.task_ids())
    words = Counter(w for tid in ids for w in set(family.task_name(tid).lower().split())
                    if len(w) >= 4 and w.isalpha())
    word = words.most_common(1)[0][0] if words else ""
    return word, ids[0] if ids else ""


def no_match_note(query: str) -> str:
    """What the picker and ``hecg tasks`` say when a search finds no task."""
    return (f"no task matches {query.strip()!r}: search by a task id or a word of its name")


def session_label(s: SessionInfo) -> str:
    """One line of the recent sessions: date, task, variant, seed, outcome, steps."""
    when = s.created[:16].replace("T", " ") if s.created else "?"
    seed = "-" if s.seed is None else s.seed
    steps = "?" if s.steps is None else s.steps
    return f"{when} {s.task_id:<7} {s.variant:<13} s{seed:<3} {s.outcome:<11} {steps:>4}"


def recent_sessions(folder: str | Path | None, limit: int = RECENT
                    ) -> tuple[list[SessionInfo], str]:
    """The newest sessions under ``folder``, and a line saying what was found."""
    if folder is None:
        return [], ""
    try:
        found = list_sessions(folder)
    except HECGError as exc:
        return [], str(exc)
    n = len(found.sessions)
    note = f"{n} sessions in {Path(folder).name}/" + (f", {len(found.damaged)} unreadable"
                                          if found.damaged else "")
    return found.sessions[:limit], note


class TaskPickerScreen(Screen[str | Path]):
    """Returns the chosen task id (of ``env``, an environment registry name), or the path
    of a recent session (under ``sessions``) to replay."""

    BINDINGS = [Binding("down", "focus_list", "list", show=False),
                Binding("ctrl+r", "focus_recent", "recent sessions"),
                Binding("escape", "app.quit", "quit")]

    def __init__(self, env: str = "virtualhome", sessions: str | Path | None = None):
        super().__init__()
        self.env_name = env
        self.sessions_dir = sessions
        self.recent: list[SessionInfo] = []

    def compose(self):
        yield Header()
        with Horizontal(id="picker-row"):
            with Vertical(id="picker"):
                what = "VirtualHome" if self.env_name == "virtualhome" else self.env_name
                yield Label(line((f"Choose a {what} task", "b"),
                                 " (type to search by id or name, Enter to start)"))
                word, tid = search_example(self.env_name)
                yield Input(placeholder=f"search, e.g. '{word}' or '{tid}'", id="task-search")
                yield OptionList(id="task-list")
                yield Label("", id="task-count")
            if self.sessions_dir is not None:
                with Vertical(id="recent"):
                    yield Label(line(("Recent sessions", "b"), " (ctrl+r, Enter replays)"))
                    yield Label(text(HEADER), classes="note")
                    yield OptionList(id="recent-list")
                    yield Label("", id="recent-count")
        yield Footer()

    def on_mount(self) -> None:
        self._fill("")
        if self.sessions_dir is not None:
            self.recent, note = recent_sessions(self.sessions_dir)
            ol = self.query_one("#recent-list", OptionList)
            ol.add_options([Option(text(session_label(s)), id=f"session:{i}")
                            for i, s in enumerate(self.recent)])
            self.query_one("#recent-count", Label).update(text(note or "no sessions yet"))
        self.query_one("#task-search", Input).focus()

    def check_action(self, action: str, parameters) -> bool | None:
        # no sessions folder given: no recent list, and no key for it in the footer
        return not (action == "focus_recent" and self.sessions_dir is None)

    def action_focus_recent(self) -> None:
        if self.recent:
            ol = self.query_one("#recent-list", OptionList)
            ol.highlighted = ol.highlighted or 0
            ol.focus()

    def _fill(self, query: str) -> None:
        opts = task_options(query, self.env_name)
        ol = self.query_one("#task-list", OptionList)
        ol.clear_options()
        ol.add_options([Option(text(label), id=tid) for tid, label in opts])
        if opts:
            ol.highlighted = 0
        self.query_one("#task-count", Label).update(
            text(f"{len(opts)} tasks" if opts else no_match_note(query)))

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
        oid = event.option.id or ""
        if oid.startswith("session:"):
            self.dismiss(self.recent[int(oid.removeprefix("session:"))].path)
        else:
            self.dismiss(oid)
