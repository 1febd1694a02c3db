"""A fixed-size panel that repaints without a layout pass.

``Static.update`` asks for a new layout of the whole screen (its content may change its
size); the workbench's panels have their sizes from the stylesheet, so a repaint of the
changed panel is enough.
"""

from __future__ import annotations

from rich.segment import Segment
from rich.text import Text
from textual.geometry import Region
from textual.strip import Strip
from textual.widget import Widget

from hecg.termtext import visible_text


class Panel(Widget):
    DEFAULT_CSS = "Panel { height: 1fr; }"

    def __init__(self, **kw):
        super().__init__(**kw)
        self._content = ""

    def render(self):
        return self._content

    def set(self, content) -> None:
        self._content = content
        self.refresh()


def _key(t: Text) -> tuple:
    return (t.plain, str(t.style), tuple((s.start, s.end, str(s.style)) for s in t.spans))


class LinePanel(Widget):
    """A fixed-size panel of one-line rows; a change repaints only the rows that changed.

    Between two steps only a few rows change (the node that ran, the new current one, the
    new log line): the others are neither rendered again nor composited again.
    """

    DEFAULT_CSS = "LinePanel { height: 1fr; }"

    def __init__(self, **kw):
        super().__init__(**kw)
        self._rows: list[Text] = []
        self._strips: dict = {}
        self._keys: dict[int, tuple[Text, tuple]] = {}
        self._shown: tuple[int, list[Text], list[tuple], object] | None = None

    def set_rows(self, rows: list[Text]) -> None:
        self._rows = rows
        self.changed()

    def placeholder(self, message: str) -> None:
        """One dim line in place of the content (nothing to show yet)."""
        self.set_rows([Text(message, style="dim")])

    def window(self, height: int) -> list[Text]:
        """The rows shown in ``height`` lines (default: the first ones)."""
        return self._rows[:height]

    def _row_key(self, t: Text) -> tuple:
        """:func:`_key` of a row, once for a row shown again (a panel that keeps the lines
        of its unchanged items hands the same Text objects in)."""
        known = self._keys.get(id(t))
        if known is not None and known[0] is t:
            return known[1]
        if len(self._keys) > 4096:
            self._keys.clear()
        key = _key(t)
        self._keys[id(t)] = (t, key)     # the row kept: its id is not reused meanwhile
        return key

    def refresh(self, *regions, **kw):
        if not regions:             # a full repaint (theme, size, focus): read all again
            self._shown = None
        return super().refresh(*regions, **kw)

    def changed(self) -> None:
        """The rows changed: repaint the lines that differ from those shown."""
        height = self.size.height
        old = self._shown
        if not height or old is None or old[0] != height:
            self.refresh()
            return
        rows = self.window(height)
        keys = [self._row_key(t) for t in rows]
        self._shown = (height, rows, keys, old[3])
        for y in range(max(len(keys), len(old[2]))):
            if y >= len(keys) or y >= len(old[2]) or keys[y] != old[2][y]:
                self.refresh(Region(0, y, self.size.width, 1))   # content coordinates

    def render_line(self, y: int) -> Strip:
        width, height = self.size
        if self._shown is None or self._shown[0] != height:
            rows = self.window(height)   # the widget's style is read once per full repaint
            self._shown = (height, rows, [self._row_key(t) for t in rows], self.rich_style)
        _, rows, keys, style = self._shown
        if y >= len(rows):
            return Strip.blank(width, style)
        key = (keys[y], width, style)
        strip = self._strips.get(key)
        if strip is None:
            if len(self._strips) > 4096:
                self._strips.clear()
            t = visible_text(rows[y])   # logged text: no control character reaches the screen
            if t.cell_len > width:
                t = t.copy()
                t.truncate(width, overflow="ellipsis")
            console = self.app.console
            if t.spans:   # Text.render takes the base style in only beside spans
                segments = t.render(console, end="")
            else:
                segments = [Segment(t.plain, console.get_style(t.style) if t.style else None)]
            # one segment per run of a style (a row of bars is a span per bar): the
            # compositor divides and filters each segment of a changed line again
            segments = Segment.simplify(Segment.apply_style(segments, style))
            strip = Strip(list(segments)).extend_cell_length(width, style)
            self._strips[key] = strip
        return strip


class WindowPanel(LinePanel):
    """A :class:`LinePanel` over a list of items that shows as many lines as it has room
    for: :meth:`show` keeps the items, :meth:`lines` makes the lines of ``height`` rows."""

    def __init__(self, **kw):
        super().__init__(**kw)
        self.items: list = []

    def show(self, items: list) -> None:
        self.items = items
        self.changed()

    def lines(self, items: list, height: int) -> list[Text]:
        """The lines that show ``items`` in ``height`` rows; each panel defines its own."""
        raise NotImplementedError(f"{type(self).__name__} does not define lines()")

    def window(self, height: int) -> list[Text]:
        return self.lines(self.items, height)
