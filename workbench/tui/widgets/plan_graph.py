"""The plan graph panel: every node with its status, the current one highlighted."""

from __future__ import annotations

import re
from collections.abc import Callable
from itertools import groupby

from rich.text import Text

from hecg.io.termtext import pad, visible
from workbench.panels import EDGE_COLOUR, EDGE_GLYPH, NodeRow
from workbench.tui.widgets.panel import WindowPanel

STATUS_STYLE = {"pending": "dim", "current": "bold reverse", "awaiting": "bold reverse magenta",
                "ok": "green", "recovered": "yellow", "failed": "red", "retried": "bold red",
                "skipped": "dim italic"}
KIND_OF_GLYPH = {g: k for k, g in EDGE_GLYPH.items()}
_SCRIPT = re.compile(r"\[(\w+)\]|<([^>]+)>\s*\((\d+)\)")


def short_action(script: str) -> str:
    """``[PUTBACK] <soap> (1002) <sink> (3)`` -> ``PUTBACK soap.1002 sink.3``.

    >>> short_action("[WALK] <dining_room> (201)")
    'WALK dining_room.201'
    """
    parts = [m.group(1) or f"{m.group(2)}.{m.group(3)}" for m in _SCRIPT.finditer(script)]
    return " ".join(parts) or script


def shown_rows(rows: list[NodeRow]) -> list[NodeRow]:
    """The plan's nodes, the framework's, replanned ones, and correction / option nodes once
    they are used (the others are only targets of edges, listed by glyph on their source)."""
    return [r for r in rows if r.origin in ("plan", "framework", "replan") or r.current
            or r.status != "pending"]


def node_line(r: NodeRow) -> Text:
    style = STATUS_STYLE.get(r.status, "")
    t = Text()
    t.append(f"{r.glyph} ", style=style)
    if r.replanned:
        t.append("R ", style="bold blue")
    t.append(pad(r.id, 6), style=style)
    t.append(f" {visible(short_action(r.label))}", style="bold" if r.current else "")
    for glyph, group in groupby(out[0] for out in r.out_edges):
        t.append(" " + glyph * len(list(group)), style=EDGE_COLOUR.get(KIND_OF_GLYPH.get(glyph,
                                                                                        ""), ""))
    return t


def window_rows(rows: list[NodeRow], height: int | None = None,
                line: Callable[[NodeRow], Text] = node_line) -> list[Text]:
    """The shown rows as lines (``line`` makes each); with ``height``, a window of that
    many lines around the current node (the panel shows where the run is without
    scrolling)."""
    shown = shown_rows(rows)
    hidden = len(rows) - len(shown)
    if height is not None and len(shown) + (1 if hidden else 0) > height:
        room = max(1, height - 1)
        cur = next((i for i, r in enumerate(shown) if r.current), len(shown) - 1)
        first = min(max(0, cur - room // 3), max(0, len(shown) - room))
        after = len(shown) - first - room
        note = f"{first} above, {max(0, after)} below" + (
            f", {hidden} unused correction / option nodes" if hidden else "")
        shown = shown[first:first + room]
    else:
        note = f"+ {hidden} correction / option nodes, shown once used" if hidden else ""
    lines = [line(r) for r in shown]
    if note:
        lines.append(Text(note, style="dim"))
    return lines


def render_nodes(rows: list[NodeRow], height: int | None = None) -> Text:
    return Text("\n").join(window_rows(rows, height))


class PlanGraphPanel(WindowPanel):
    """Nodes (main path first), status glyphs, outgoing edge kinds by glyph and colour."""

    BORDER_TITLE = "plan graph (d: drawn)"

    def __init__(self, **kw):
        super().__init__(**kw)
        self._lines: dict[tuple, Text] = {}

    def node_line(self, r: NodeRow) -> Text:
        """:func:`node_line`, made once for a row that a step leaves as it was (most)."""
        key = (r.id, r.label, r.status, r.glyph, r.current, r.replanned, tuple(r.out_edges))
        t = self._lines.get(key)
        if t is None:
            if len(self._lines) > 4096:
                self._lines.clear()
            t = self._lines[key] = node_line(r)
        return t

    @property
    def rows(self) -> list[NodeRow]:
        return self.items

    def lines(self, items: list[NodeRow], height: int) -> list[Text]:
        return window_rows(items, height, self.node_line)
