"""What the notebook widgets share: showing themselves in a cell and saying one line."""

from __future__ import annotations

import ipywidgets as w

from workbench.notebook import views


class WidgetView:
    """A notebook view: :attr:`widget` is displayed, :attr:`message` holds its one-line
    messages (an error is said there, never raised into the notebook)."""

    widget: w.Widget
    message: w.HTML

    def _ipython_display_(self):
        from IPython.display import display

        display(self.widget)

    def _say(self, line: str) -> None:
        """Show ``line`` as the widget's message (``""`` clears it)."""
        self.message.value = views.lines_html([line], "message") if line else ""


__all__ = ["WidgetView"]
