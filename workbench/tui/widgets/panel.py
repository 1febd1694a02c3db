"""A fixed-size panel that repaints without a layout pass.

``Static.update`` asks for a new layout of the whole screen (its content may change its
size); the workbench's panels have their sizes from the stylesheet, so a repaint of the
changed panel is enough.
"""

from __future__ import annotations

from operator import attrgetter

from rich.cells import cell_len, set_cell_size
from rich.segment import Segment
from rich.style import Style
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


_start = attrgetter("start")


def row_segments(t: Text, width: int, style: Style, console) -> list[Segment]:
    """The segments of one row cut to ``width`` cells (an ellipsis where it is cut), on
    ``style``, one segment per run of a style: what ``Text.truncate`` and ``Text.render``
    give, in one pass for rows whose spans do not overlap (every row the panels make)."""
    plain, spans = t.plain, t.spans
    if cell_len(plain) > width:
        plain = set_cell_size(plain, width - 1) + "…"
        n = len(plain)
        spans = [s if s.end <= n else s._replace(end=n) for s in spans if s.start < n]
    get_style = console.get_style
    if not spans:    # Text.render takes the base style in only beside spans
        runs = [(plain, get_style(t.style) if t.style else None)]
    else:
        ordered = sorted((s for s in spans if s.end > s.start), key=_start)
        if any(a.end > b.start for a, b in zip(ordered, ordered[1:], strict=False)):
            return _rendered(plain, t, spans, style, console)   # overlapping spans
        base = get_style(t.style, default=Style.null())
        runs, at = [], 0
        for s in ordered:
            if s.start > at:
                runs.append((plain[at:s.start], base))
            runs.append((plain[s.start:s.end], base + get_style(s.style, default=Style.null())))
            at = s.end
        if at < len(plain):
            runs.append((plain[at:], base))
    segments: list[Segment] = []
    last_style, last_text = None, None
    for text, run_style in runs:      # style + run style; a run of one style kept as one
        seg_style = style + run_style if style else run_style
        if last_text is not None and seg_style == last_style:
            last_text += text
            continue
        if last_text is not None:
            segments.append(Segment(last_text, last_style))
        last_text, last_style = text, seg_style
    if last_text is not None:
        segments.append(Segment(last_text, last_style))
    return segments


def _rendered(plain: str, t: Text, spans: list, style: Style, console) -> list[Segment]:
    cut = Text(plain, style=t.style, end="")
    cut.spans = list(spans)
    return list(Segment.simplify(Segment.apply_style(cut.render(console, end=""), style)))


class LinePanel(Widget):
    """A fixed-size panel of one-line rows; a change repaints only the rows that changed.

    Between two steps only a few rows change (the node that ran, the new current one, the
    new log line): the others are neither rendered again nor composited again. The
    panel's lines with their border and padding are kept from Textual's last full render;
    a changed row is drawn into them between the border's pieces of that line (what
    Textual's styles cache does for each line of a widget on every frame it is in).
    """

    DEFAULT_CSS = "LinePanel { height: 1fr; }"

    def __init__(self, **kw):
        super().__init__(**kw)
        self._rows: list[Text] = []
        self._strips: dict = {}
        self._keys: dict[int, tuple[Text, tuple]] = {}
        self._shown: tuple[int, list[Text], list[tuple], object] | None = None
        self._row_width = 0
        # the widget's lines as last rendered whole, what they were rendered for, the
        # border pieces beside each content line, and the content rows changed since
        self._drawn: list[Strip] | None = None
        self._drawn_for: tuple | None = None
        self._sides: list[tuple[Strip, Strip]] = []
        self._changed_rows: set[int] = set()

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

    def _set_dirty(self, *regions: Region) -> None:
        super()._set_dirty(*regions)
        if not regions:             # a full repaint (theme, size, focus): read all again
            self._shown = None
            self._drawn = None
        elif self._drawn is not None:
            for r in regions:           # content coordinates
                self._changed_rows.update(range(r.y, r.bottom))

    def changed(self) -> None:
        """The rows changed: repaint the lines that differ from those shown."""
        old = self._shown
        if old is None or not old[0]:
            self.refresh()
            return
        height = old[0]
        rows = self.window(height)
        keys = [self._row_key(t) for t in rows]
        self._shown = (height, rows, keys, old[3])
        old_keys, width = old[2], self._row_width
        dirty = [Region(0, y, width, 1) for y in range(max(len(keys), len(old_keys)))
                 if y >= len(keys) or y >= len(old_keys) or keys[y] != old_keys[y]]
        if dirty:
            self.refresh(*dirty)    # content coordinates

    def render_line(self, y: int) -> Strip:
        shown = self._shown
        if shown is None:
            width, height = self.size
            self._row_width = width
            rows = self.window(height)   # the widget's style is read once per full repaint
            shown = self._shown = (height, rows, [self._row_key(t) for t in rows],
                                   self.rich_style)
        height, rows, keys, style = shown
        width = self._row_width
        if y >= len(rows):
            return Strip.blank(width, style)
        key = (keys[y], width, style)
        strip = self._strips.get(key)
        if strip is None:
            if len(self._strips) > 4096:
                self._strips.clear()
            # logged text: no control character reaches the screen
            segments = row_segments(visible_text(rows[y]), width, style, self.app.console)
            strip = Strip(segments).extend_cell_length(width, style)
            self._strips[key] = strip
        return strip

    def render_lines(self, crop: Region) -> list[Strip]:
        region = self.region
        size = region.size
        gutter = self.styles.gutter
        filters = tuple(self.app.get_line_filters())
        backgrounds = self.background_colors
        full = crop.x == 0 and crop.y == 0 and crop.size == size
        made_for = (size, gutter, filters, backgrounds)
        lines = self._drawn
        height = size.height - gutter.height
        if lines is None or not full or made_for != self._drawn_for or \
                any(not 0 <= y < height for y in self._changed_rows) or \
                (self.auto_links and self.hover_style._link_id):
            self._changed_rows.clear()
            strips = super().render_lines(crop)
            if full and self._shown is not None:
                self._keep(strips, size, gutter, made_for)
            else:
                self._drawn = None
            return strips
        if self._changed_rows:
            top = gutter.top
            content_width = size.width - gutter.width
            inner = self._styles_cache.get_inner_outer(*backgrounds)[0].rich_style
            background = backgrounds[1]
            for y in self._changed_rows:
                strip = self.render_line(y).adjust_cell_length(content_width, inner)
                for f in filters:
                    strip = strip.apply_filter(f, background)
                left, right = self._sides[y]
                lines[top + y] = Strip.join((left, strip, right))
            self._changed_rows.clear()
        return list(lines)

    def _keep(self, strips: list[Strip], size, gutter, made_for: tuple) -> None:
        """Keep the lines of a full render with the border's pieces beside each content
        line (Textual's own drawing of them; none for the effects Textual draws over the
        content: every render of those is left to Textual)."""
        styles = self.styles
        if styles.has_rule("hatch") or styles.tint.a or styles.text_opacity != 1 or \
                self.opacity != 1:
            self._drawn = None
            return
        self._drawn = list(strips)
        self._drawn_for = made_for
        left, right = gutter.left, size.width - gutter.right
        self._sides = [(s.crop(0, left), s.crop(right, size.width))
                       for s in strips[gutter.top:size.height - gutter.bottom]]
        self._changed_rows.clear()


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
