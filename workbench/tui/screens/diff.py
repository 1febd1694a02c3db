"""``hecg-tui diff A B``: two replays side by side, stepping together, the divergence marked.

Both sessions are aligned step by step (:func:`hecg.research.diff.diff_sessions`); each side shows
its error timeline, the edge table of the decided node and its event log at the same step.
The status line names the first step where they part and the fields that differ there;
from that step on, the event logs mark their lines with ``≠``.
"""

from __future__ import annotations

from typing import Any

from rich.text import Text
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.screen import Screen
from textual.widgets import Footer, Header

from hecg.io.termtext import text, visible
from workbench.driver import ReplayDriver
from workbench.tui.screens.base import APP_KEYS, REPLAY_KEYS
from workbench.tui.text import PlainNotify
from workbench.tui.widgets.edge_table import EdgeTable
from workbench.tui.widgets.panel import LinePanel
from workbench.tui.widgets.text_panels import EventLog
from workbench.tui.widgets.timeline_panel import TimelinePanel

SIDES = ("a", "b")


class DiffLog(EventLog):
    """An event log whose lines from the first divergence on are marked ``≠``."""

    def __init__(self, **kw):
        super().__init__(**kw)
        self.diverges: int | None = None

    def lines(self, items: list[str], height: int) -> list[Text]:
        if not height:
            return []
        first = max(0, len(items) - height)
        out = []
        for k, ln in enumerate(items[first:], start=first):
            apart = self.diverges is not None and k >= self.diverges
            t = Text("≠ " if apart else "  ", style="bold red" if apart else "")
            t.append_text(text(ln, style="red" if k == self.diverges else ""))
            out.append(t)
        return out


class DiffScreen(PlainNotify, Screen):
    """Two :class:`~workbench.driver.ReplayDriver` s at the same step."""

    BINDINGS = [
        *REPLAY_KEYS,
        Binding("x", "divergence", "first divergence"),
        *[k for k in APP_KEYS if k.action != "toggle_drawing"],
    ]

    def __init__(self, a: ReplayDriver, b: ReplayDriver, diff: dict[str, Any]):
        super().__init__()
        self.drivers = {"a": a, "b": b}
        self.diff = diff
        div = diff.get("first_divergence")
        self.diverges: int | None = div["step"] if div else None
        self.position = 0
        self.painted = 0

    @property
    def length(self) -> int:
        return max(len(d) for d in self.drivers.values())

    def compose(self):
        yield Header(show_clock=False)
        yield LinePanel(id="status")
        with Horizontal(id="diff-sides"):
            for side in SIDES:
                with Vertical(classes="diff-side", id=f"side-{side}"):
                    yield LinePanel(id=f"title-{side}", classes="diff-title")
                    yield TimelinePanel(id=f"timeline-{side}", classes="diff-timeline")
                    yield EdgeTable(id=f"edges-{side}", classes="diff-edges")
                    yield DiffLog(id=f"log-{side}", classes="diff-log")
        yield Footer()

    def on_mount(self) -> None:
        a, b = self.drivers["a"], self.drivers["b"]
        self.sub_title = visible(f"diff {a.path.name}  |  {b.path.name}")
        for side in SIDES:
            d = self.drivers[side]
            info = self.diff.get(side, {})
            world = f"world {d.world}, " if d.world else ""
            self.query_one(f"#title-{side}", LinePanel).set_rows([Text.assemble(
                (f"{side.upper()} ", "bold reverse"), text(
                    f" variant {info.get('variant', '?')}, seed {info.get('seed', '?')}, {world}"
                    f"{len(d)} steps  {d.path.name}"))])
            self.query_one(f"#log-{side}", DiffLog).diverges = self.diverges
        self.paint()

    def paint(self) -> None:
        k = self.position
        for side in SIDES:
            d = self.drivers[side]
            f = d.frame(min(k, len(d) - 1)) if len(d) else d.frame(-1)
            self.query_one(f"#timeline-{side}", TimelinePanel).show(list(f.timeline))
            self.query_one(f"#edges-{side}", EdgeTable).show(f.edges if k < len(d) else [])
            self.query_one(f"#log-{side}", DiffLog).show(f.log)
        parts = [Text.assemble("step ", (str(k), "bold"), f" of {self.length} (0..{self.length - 1})")]
        if self.diverges is None:
            parts.append(Text("the sessions never part", style="green"))
        else:
            fields = ", ".join(self.diff["first_divergence"].get("differs", []))
            style = "bold red" if k >= self.diverges else "yellow"
            parts.append(Text.assemble((f"first divergence: step {self.diverges}", style),
                                       text(f" ({fields})"), "  x goes there"))
            if k == self.diverges:
                parts.append(Text("here", style="bold reverse red"))
        for note in self.diff.get("notes", [])[:1]:
            parts.append(text(note, style="dim"))
        self.query_one("#status", LinePanel).set_rows([Text("  |  ").join(parts)])
        self.painted += 1

    def action_go(self, k: int) -> None:
        self.position = max(0, min(self.length - 1, k if k >= 0 else self.length - 1))
        self.paint()

    def action_forward(self) -> None:
        self.action_go(self.position + 1)

    def action_back(self) -> None:
        self.action_go(max(0, self.position - 1))

    def action_divergence(self) -> None:
        if self.diverges is None:
            self.notify("the sessions never part")
            return
        self.action_go(self.diverges)
