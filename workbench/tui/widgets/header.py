"""The step screens' header: the icon, then the screen's title and sub-title, on one line.

Textual's :class:`~textual.widgets.Header` is three widgets (icon, title, clock space) in a
fourth, each styled and laid out apart; this header draws the same line as one widget. A
click on the icon opens the command palette.
"""

from __future__ import annotations

from textual import events
from textual.content import Content
from textual.widget import Widget

ICON = "⭘"
ICON_WIDTH = 8      # Textual's header icon: 8 cells, padded by one
CLOCK_WIDTH = 10    # the clock's place on the right, left empty as Textual's header does


class StepHeader(Widget):
    """The app's icon at the left, ``title — sub_title`` centred (the screen's, else the
    app's, formatted by :meth:`App.format_title`)."""

    ALLOW_SELECT = False
    DEFAULT_CSS = """
    StepHeader {
        dock: top;
        width: 100%;
        height: 1;
        background: $panel;
        color: $foreground;
    }
    """

    def on_mount(self) -> None:
        for obj in (self.app, self.screen):
            self.watch(obj, "title", self._titled, init=False)
            self.watch(obj, "sub_title", self._titled, init=False)

    def _titled(self) -> None:
        self.refresh()

    def title_content(self) -> Content:
        """The centred part: the screen's title and sub-title, as the app formats them."""
        screen, app = self.screen, self.app
        title = screen.title if screen.title is not None else app.title
        sub_title = screen.sub_title if screen.sub_title is not None else app.sub_title
        return app.format_title(title, sub_title)

    def render(self) -> Content:
        width = self.size.width
        room = max(0, width - ICON_WIDTH - CLOCK_WIDTH)
        title = self.title_content()
        if title.cell_length > room:
            title = title.truncate(room, ellipsis=True)
        left = (room - title.cell_length) // 2
        return Content.assemble(
            Content(f" {ICON}".ljust(ICON_WIDTH)), Content(" " * left), title,
            Content(" " * (width - ICON_WIDTH - left - title.cell_length)))

    def on_click(self, event: events.Click) -> None:
        if event.x < ICON_WIDTH and self.app.ENABLE_COMMAND_PALETTE:
            event.stop()
            self.app.action_command_palette()
