"""The error timeline panel: ``e_i`` per step against ``eps`` / ``eps_max`` as a sparkline.

One bar per step (:func:`hecg.research.timeline.sparkline`): green up to ``eps``, yellow up to
``eps_max``, red above it, ``·`` for a step that measured nothing. Under each bar the
correction level of a failure (``1``..``4``), or what a step without a measure was
(``R`` replan, ``E`` escalation, ``H`` human answer, ``O`` override); then the numbers of
the shown step.
"""

from __future__ import annotations

from rich.text import Text

from hecg.cli.formatting import num
from hecg.io.termtext import visible
from hecg.research.timeline import TimelinePoint, sparkline
from hecg.vocab import StepKind
from workbench.tui.widgets.panel import WindowPanel

KIND_MARK = {StepKind.REPLAN: "R", StepKind.ESCALATE: "E", StepKind.HUMAN: "H",
             StepKind.OVERRIDE: "O"}


def bar_style(p: TimelinePoint) -> str:
    if not p.measured:
        return "dim"
    return "green" if p.e <= p.eps else ("yellow" if p.e <= p.eps_max else "bold red")


def mark(p: TimelinePoint) -> str:
    """The character under a step's bar (a space for a step that went well)."""
    if not p.measured:
        return KIND_MARK.get(p.kind, "?")
    if p.failed:
        return p.correction[-1:] if p.correction else "!"
    return " "


def point_line(p: TimelinePoint) -> Text:
    t = Text(f"step {p.step} ", style="bold")
    if not p.measured:
        t.append(visible(f"{p.kind} at {p.node}" + (f": {p.answer}" if p.answer else "")))
        return t
    t.append(f"e {num(p.e)}", style=bar_style(p))
    t.append(f" vs eps {num(p.eps)} / max {num(p.eps_max)}  ")
    t.append(visible(p.emc_type), style="" if p.emc_type == "None" else "bold")
    if p.failed:
        t.append(visible(f"  {p.correction or '-'} {p.chosen_kind or '-'}/{p.handler or '-'}"))
    return t


def timeline_lines(points: list[TimelinePoint], width: int, height: int = 3) -> list[Text]:
    """The panel's lines: the bars of the last ``width`` steps, their marks, the last step."""
    if not points:
        return [Text("no step yet", style="dim")]
    shown = points[-width:] if width > 0 else points
    bars, marks = Text(), Text()
    for p, ch in zip(shown, sparkline(shown), strict=True):
        bars.append(ch, style=bar_style(p))
        marks.append(mark(p), style="magenta" if not p.measured else "bold")
    return [bars, marks, point_line(points[-1])][:height]


class TimelinePanel(WindowPanel):
    """The error of every step so far, one bar per step (newest on the right)."""

    BORDER_TITLE = "error timeline (e vs eps / eps_max)"

    def lines(self, items: list[TimelinePoint], height: int) -> list[Text]:
        return timeline_lines(items, self.content_size.width, height)
