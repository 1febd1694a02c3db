"""The replay screen: a recorded session step by step, annotate, fork, export."""

from __future__ import annotations

from rich.text import Text
from textual.binding import Binding

from hecg.error_types import ErrorType
from hecg.exceptions import HECGError
from hecg.records.annotations import LABELS
from hecg.records.author import default_author
from hecg.records.session import DEFAULT_FOLDER
from workbench.driver import ReplayDriver
from workbench.jumps import JUMP_KINDS, JUMP_LABELS
from workbench.panels import fork_note
from workbench.tui.screens.base import APP_KEYS, REPLAY_KEYS, StepScreen
from workbench.tui.screens.choice import ChoiceScreen, PromptScreen
from workbench.tui.text import text, visible
from workbench.tui.widgets.panel import LinePanel
from workbench.tui.widgets.step_view import StepView

LABEL_TEXT = {"emc_correct": "EMC class correct", "emc_wrong": "EMC class wrong (give the right one)",
              "transition_good": "transition good", "transition_bad": "transition bad",
              "comment": "comment only"}
EXPORTS = [("jsonl", "annotations as JSONL"), ("csv", "annotations as CSV"),
           ("parquet", "annotations as Parquet"), ("mcap", "the session as MCAP (Foxglove)")]


class ReplayScreen(StepScreen):
    """The same panels as live, from the log alone."""

    BINDINGS = [
        *REPLAY_KEYS,
        Binding("g", "jump", "go to step"),
        Binding("right_square_bracket", "find(1)", "next mark", key_display="]"),
        Binding("left_square_bracket", "find(-1)", "previous mark", key_display="[", show=False),
        Binding("t", "cycle_mark", "mark"),
        *(Binding(str(i + 1), f"mark('{kind}')", f"next {JUMP_LABELS[kind]}", show=False)
          for i, kind in enumerate(JUMP_KINDS)),
        Binding("a", "annotate", "annotate"),
        Binding("f", "fork", "fork here"),
        Binding("e", "export", "export"),
        *APP_KEYS,
    ]

    def __init__(self, driver: ReplayDriver, fork_dir=None):
        super().__init__()
        self.driver = driver
        self.fork_dir = fork_dir
        self.mark = JUMP_KINDS[0]     # what ] and [ jump to

    def on_mount(self) -> None:
        world = f"  |  world {self.driver.world}" if self.driver.world else ""
        self.sub_title = visible(f"replay {self.driver.path.name}  |  {self.driver.task}{world}")
        try:
            self.driver.annotations()
        except HECGError as exc:
            self.driver.annotation_problem = str(exc)
            self.notify(str(exc), severity="error", timeout=10)
        if self.driver.problem:
            self.notify(self.driver.problem, severity="warning", timeout=10)
        self.paint()

    def repaint(self) -> None:
        self.paint()

    def paint(self) -> None:
        f = self.driver.frame()
        self.query_one(StepView).show(f)
        n = len(self.driver)
        parts = [Text.assemble("replay step ", (str(self.driver.position), "bold"),
                               f" of {n} (0..{n - 1})"), text(f"state {f.state}")]
        try:
            anns = [a for a in self.driver.annotations() if a.step == f.index]
            if anns:
                parts.append(text("annotated: " + ", ".join(
                    a.label + (f"={a.right_class}" if a.right_class else "") for a in anns)))
        except HECGError:
            parts.append(Text("annotation file unreadable", style="red"))
        if not self.driver.session.complete:
            parts.append(Text("no footer: the run was interrupted", style="yellow"))
        if self.driver.problem:
            parts.append(text(self.driver.problem, style="yellow"))
        parts.append(Text.assemble("[ ] ", (JUMP_LABELS[self.mark], "bold")))
        self.query_one("#status", LinePanel).set_rows([Text("  |  ").join(parts)])
        self.painted += 1

    def _go(self, fn, *args) -> None:
        try:
            fn(*args)
        except HECGError as exc:
            self.notify(str(exc), severity="error")
        self.paint()

    def action_forward(self) -> None:
        self._go(self.driver.forward)

    def action_back(self) -> None:
        self._go(self.driver.back)

    def action_go(self, n: int) -> None:
        self._go(self.driver.go, n if n >= 0 else len(self.driver) - 1)

    # -- the steps that matter (workbench.jumps) --------------------------------------------
    def action_find(self, direction: int) -> None:
        """Go to the next / previous step of the chosen kind (:attr:`mark`)."""
        try:
            found = self.driver.jump(self.mark, direction)
        except HECGError as exc:
            self.notify(str(exc), severity="error")
            return
        if found is None:
            way = "after" if direction > 0 else "before"
            self.notify(f"no {JUMP_LABELS[self.mark]} {way} step {self.driver.position}")
        self.paint()

    def action_mark(self, kind: str) -> None:
        """Choose what ``]`` and ``[`` jump to, and jump to the next one."""
        self.mark = kind
        self.action_find(1)

    def action_cycle_mark(self) -> None:
        self.mark = JUMP_KINDS[(JUMP_KINDS.index(self.mark) + 1) % len(JUMP_KINDS)]
        self.paint()

    def action_jump(self) -> None:
        self.app.push_screen(PromptScreen("Go to step", f"0..{len(self.driver) - 1}"),
                             self._jump)

    def _jump(self, text: str | None) -> None:
        if text is None or not text.strip():
            return
        try:
            n = int(text)
        except ValueError:
            self.notify(f"not a step number: {text!r}", severity="error")
            return
        self._go(self.driver.go, n)

    # -- annotate ---------------------------------------------------------------------------
    def action_annotate(self) -> None:
        if not len(self.driver):
            return
        f = self.driver.frame()
        self.app.push_screen(ChoiceScreen(
            f"Annotate step {f.index} ({f.event.kind} at {f.event.node}) as {default_author()}",
            [(k, LABEL_TEXT[k]) for k in LABELS],
            f"EMC said {f.emc.type if f.emc else '-'}; chosen {f.event.chosen or '-'}"),
            self._label)

    def _label(self, label: str | None) -> None:
        if label is None:
            return
        if label == "emc_wrong":
            self.app.push_screen(ChoiceScreen("The right EMC class",
                                              [(t.value, t.value) for t in ErrorType]),
                                 lambda cls: cls and self._comment(label, cls))
        else:
            self._comment(label, None)

    def _comment(self, label: str, right_class: str | None) -> None:
        self.app.push_screen(PromptScreen(
            "Comment" + (" (required)" if label == "comment" else " (optional, Enter to skip)"),
            "free text"), lambda text: self._save(label, right_class, text))

    def _save(self, label: str, right_class: str | None, text: str | None) -> None:
        if text is None:
            return
        try:
            path = self.driver.annotate(label, right_class, text.strip())
        except HECGError as exc:
            self.notify(f"not saved: {exc}", severity="error", timeout=10)
            return
        self.notify(f"annotation saved to {path}")
        self.paint()

    # -- fork / export ----------------------------------------------------------------------
    def action_fork(self) -> None:
        if not len(self.driver):
            return
        from workbench.tui.screens.live import LiveScreen

        try:
            live = self.driver.fork(self.fork_dir or DEFAULT_FOLDER)
        except HECGError as exc:
            self.notify(f"cannot fork: {exc}", severity="error", timeout=10)
            return
        self.notify(fork_note(self.driver.position + 1, live.session_path))
        self.app.push_screen(LiveScreen(live))

    def action_export(self) -> None:
        self.app.push_screen(ChoiceScreen("Export", EXPORTS), self._export)

    def _export(self, fmt: str | None) -> None:
        if fmt is None:
            return
        try:
            out = self.driver.export(fmt)
        except HECGError as exc:
            self.notify(f"export failed: {exc}", severity="error", timeout=10)
            return
        self.notify(f"exported: {out}")
