"""What the live and replay screens share: the layout of one step and the app-wide keys."""

from __future__ import annotations

from textual.binding import Binding
from textual.screen import Screen

from workbench.tui.text import PlainNotify
from workbench.tui.widgets.footer import StepFooter
from workbench.tui.widgets.header import StepHeader
from workbench.tui.widgets.panel import LinePanel
from workbench.tui.widgets.step_view import StepView

#: the keys that step through a recorded session (forward, back, first, last)
REPLAY_KEYS = [
    Binding("right,n", "forward", "next", priority=True),
    Binding("left,b", "back", "back", priority=True),
    Binding("home", "go(0)", "first", show=False, priority=True),
    Binding("end", "go(-1)", "last", show=False, priority=True),
]

#: the keys every step screen ends its footer with
APP_KEYS = [
    Binding("d", "toggle_drawing", "draw the graph", show=False),
    Binding("w", "app.screenshot_svg", "SVG"),
    Binding("question_mark,f1", "app.toggle_help", "help"),
    Binding("q", "app.quit", "quit"),
]


class StepScreen(PlainNotify, Screen):
    """A status line over the panels of one step (:class:`StepView`); ``painted`` counts the
    repaints (the latency benchmark waits on it)."""

    def __init__(self) -> None:
        super().__init__()
        self.painted = 0

    def compose(self):
        yield StepHeader()
        yield LinePanel(id="status")
        yield StepView()
        yield StepFooter()

    def action_toggle_drawing(self) -> None:
        """Draw the plan graph as a graph across the top row, or list it again."""
        view = self.query_one(StepView)
        view.toggle_drawing()
        self.repaint()

    def repaint(self) -> None:
        """Paint the shown step again (after a change of view).

        Each screen paints its own way (the live screen from the driver's last frame, the
        replay screen from the frame under the cursor), so each one defines this.
        """
        raise NotImplementedError(f"{type(self).__name__} does not define repaint()")
