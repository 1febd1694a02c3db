"""A fixed-size panel that repaints without a layout pass.

``Static.update`` asks for a new layout of the whole screen (its content may change its
size); the workbench's panels have their sizes from the stylesheet, so a repaint of the
changed panel is enough.
"""

from __future__ import annotations

import unicodedata
from operator import attrgetter

from rich.cells import cell_len, set_cell_size
from rich.segment import Segment
from rich.style import Style
from rich.text import Text
from textual.geometry import Region
from textual.strip import Strip
from textual.widget import Widget

from hecg.io.termtext import visible_text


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
    """What a row's rendering depends on (equal keys: the same cells)."""
    return (t.plain, t.style, tuple(t.spans))


_start = attrgetter("start")
_NARROW: set[str] = set()      # characters known to be one cell wide, joining no other
_WIDE: set[str] = set()        # and those known not to be


def _narrow_char(ch: str) -> bool:
    ok = (ord(ch) < 0x1F000 and cell_len(ch) == 1 and ch.isprintable()
          and not unicodedata.combining(ch)
          and unicodedata.category(ch) not in ("Mn", "Me", "Mc", "Cf"))
    (_NARROW if ok else _WIDE).add(ch)
    return ok


def _narrow(plain: str) -> bool:
    """Whether every character of ``plain`` is one cell wide on its own and joins no other
    (its cells are its characters: cut by slicing it, as Rich would cut it by cells)."""
    if plain.isascii():
        return plain.isprintable()
    chars = set(plain)
    if chars <= _NARROW:
        return True
    if not chars.isdisjoint(_WIDE):
        return False
    return all([_narrow_char(ch) for ch in chars - _NARROW])


def row_segments(t: Text, width: int, style: Style, console) -> list[Segment]:
    """The segments of one row cut to ``width`` cells (an ellipsis where it is cut), on
    ``style``, one segment per run of a style: what ``Text.truncate`` and ``Text.render``
    give, in one pass for rows whose spans do not overlap (every row the panels make)."""
    plain, spans = t.plain, t.spans
    narrow = _narrow(plain)
    if (len(plain) if narrow else cell_len(plain)) > width:
        plain = (plain[:width - 1] if narrow else set_cell_size(plain, width - 1)) + "…"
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
    _shown = None
    _drawn = None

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
        self._filtered: dict[tuple, list[Segment]] = {}   # rows' segments, filtered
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

    def on_resize(self) -> None:
        self.refresh()              # a new size: every line is read again

    def notify_style_update(self) -> None:
        super().notify_style_update()
        self._shown = None          # a new style (theme, focus, class): read again
        self._drawn = None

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
            self.repaint_rows(dirty)

    def repaint_rows(self, regions: list[Region]) -> None:
        """Repaint ``regions`` (content coordinates) on the next frame."""
        self.refresh(*regions)

    def refresh(self, *regions: Region, **kw):
        """Textual's ``refresh``, noting what it repaints: the rows of ``regions`` are drawn
        into the kept lines (:meth:`render_lines`); no region, every line is read again."""
        if not regions:
            self._shown = None
            self._drawn = None
        elif self._drawn is not None:
            for r in regions:           # content coordinates
                self._changed_rows.update(range(r.y, r.bottom))
        return super().refresh(*regions, **kw)

    def render_line(self, y: int) -> Strip:
        shown = self._shown
        if shown is None:
            width, height = self.size
            self._row_width = width
            rows = self.window(height)   # the widget's style is read once per full repaint
            shown = self._shown = (height, rows, [self._row_key(t) for t in rows],
                                   self.rich_style)
        if y >= len(shown[1]):
            return Strip.blank(self._row_width, shown[3])
        return Strip(self._row_segments(y), self._row_width)

    def _row_segments(self, y: int) -> list[Segment]:
        """The segments of content line ``y`` (a shown row), the width of the content."""
        _, rows, keys, style = self._shown
        width = self._row_width
        key = (keys[y], width, style)
        segments = self._strips.get(key)
        if segments is None:
            if len(self._strips) > 4096:
                self._strips.clear()
            # logged text: no control character reaches the screen
            segments = row_segments(visible_text(rows[y]), width, style, self.app.console)
            used = sum(len(s.text) for s in segments) if _narrow(rows[y].plain) else \
                Strip(segments).cell_length
            if used < width:
                segments.append(Segment(" " * (width - used), style))
            self._strips[key] = segments
        return segments

    def render_lines(self, crop: Region) -> list[Strip]:
        drawn, made = self._drawn, self._drawn_for
        filters = self.app.get_line_filters()
        if drawn is None or made[0] != crop or made[1] != self.outer_size or made[2] != filters \
                or (self.auto_links and self.hover_style.link_id):
            return self._render_whole(crop, filters)
        changed = self._changed_rows
        if changed:
            sides, width = self._sides, made[1].width
            top, content_width, background = made[3:]
            if content_width != self._row_width or \
                    not all(0 <= y < len(sides) for y in changed):
                return self._render_whole(crop, filters)   # a border or padding line
            n_rows, filtered = len(self._shown[1]), self._filtered
            for y in changed:
                if y >= n_rows:
                    line = Strip.blank(content_width, self._shown[3])
                    for f in filters:
                        line = line.apply_filter(f, background)
                    segments = list(line)
                else:
                    key = (self._shown[2][y], content_width)
                    segments = filtered.get(key)
                    if segments is None:
                        if len(filtered) > 4096:
                            filtered.clear()
                        segments = self._row_segments(y)
                        for f in filters:
                            segments = f.apply(segments, background)
                        filtered[key] = segments
                left, right = sides[y]
                drawn[top + y] = Strip([*left, *segments, *right], width)
            changed.clear()
        return list(drawn)

    def _render_whole(self, crop: Region, filters: list) -> list[Strip]:
        """Textual's render of the lines in ``crop``; of the whole widget, kept with the
        border's pieces beside each content line (none for the effects Textual draws over
        the content: every render of those is left to Textual)."""
        self._changed_rows.clear()
        strips = super().render_lines(crop)
        size, styles = self.outer_size, self.styles
        if crop != size.region or self._shown is None or styles.has_rule("hatch") or \
                styles.tint.a or styles.text_opacity != 1 or self.opacity != 1:
            self._drawn = None
            return strips
        gutter = styles.gutter
        backgrounds = self.background_colors
        self._drawn = list(strips)
        self._drawn_for = (crop, size, filters, gutter.top, size.width - gutter.width,
                           backgrounds[1])
        left, right = gutter.left, size.width - gutter.right
        self._sides = [(list(s.crop(0, left)), list(s.crop(right, size.width)))
                       for s in strips[gutter.top:size.height - gutter.bottom]]
        self._filtered = {}
        return strips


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
