"""The panels' own drawing of their rows: the same segments as Rich's, the same lines as
Textual's full render, step after step."""

from __future__ import annotations

from rich.segment import Segment
from rich.style import Style
from rich.text import Span, Text
from textual.geometry import Region
from textual.strip import Strip
from textual.widget import Widget

from hecg.episodes.episode import EpisodeConfig
from hecg.io.termtext import visible_text
from hecg.research.timeline import timeline_point
from tests.workbench.tui_helpers import FAILING, SIZE, live_app, press, run, settle
from workbench.driver import LiveDriver, _timeline_fields
from workbench.tui.widgets.panel import LinePanel, row_segments

ROWS = [Text("abc"), Text(""), Text("", style="bold"), Text("x" * 50, style="red"),
        Text.assemble(("ab", "bold"), ("cd", "red"), "ef"),
        Text("  |  ").join([Text("a", style="bold"), Text.assemble(("x", "red"), "yy")]),
        Text.assemble(("日本語テキスト", "bold"), "z" * 40),
        Text("e\u0301tude " * 8, style="dim"), Text("✓ n0 → ↺↺ ⇢ " * 5, style="green"),
        Text("abcdefghij", spans=[Span(5, 9, "red"), Span(0, 3, "bold")]),
        Text("abcdefghij", spans=[Span(0, 4, "bold"), Span(2, 6, "red")]),
        Text("abcdefghij", spans=[Span(0, 6, "bold"), Span(3, 3, "italic"), Span(5, 9, "red")]),
        Text("abcdefghij" * 5, style="dim", spans=[Span(30, 50, "red"), Span(3, 3, "bold")]),
        Text("a\x1bb\tc" * 10, spans=[Span(2, 12, "blue")])]


def rich_segments(t: Text, width: int, style: Style, console) -> list[Segment]:
    """What Rich makes of a row: cut with an ellipsis, rendered, on the panel's style."""
    t = visible_text(t)
    if t.cell_len > width:
        t = t.copy()
        t.truncate(width, overflow="ellipsis")
    if t.spans:
        segments = t.render(console, end="")
    else:
        segments = [Segment(t.plain, console.get_style(t.style) if t.style else None)]
    return list(Segment.simplify(Segment.apply_style(segments, style)))


def test_rows_are_the_segments_rich_makes():
    from rich.console import Console

    console = Console()
    style = Style(color="white", bgcolor="black")
    for t in ROWS:
        for width in (5, 10, 30, 60, 200):
            assert row_segments(visible_text(t), width, style, console) == \
                rich_segments(t, width, style, console), (t.plain, width)


def _cells(strips: list[Strip]) -> list[list[tuple[str, Style | None]]]:
    return [[(ch, seg.style) for seg in s for ch in seg.text] for s in strips]


def test_a_steps_lines_are_textuals_full_render():
    app = live_app(None, **FAILING)

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await settle(pilot)
            for _ in range(6):
                await press(pilot, "s")
                for w in app.screen.query(LinePanel):
                    if not w.display:
                        continue
                    r = w.region
                    shown = w.render_lines(Region(0, 0, r.width, r.height))
                    w._styles_cache.clear()
                    whole = Widget.render_lines(w, Region(0, 0, r.width, r.height))
                    assert _cells(shown) == _cells(whole), w.id

    run(go())


def test_timeline_points_from_the_fields_they_read():
    d = LiveDriver.start(EpisodeConfig("27_2", seed=1, fault_rate=0.3), record=False)
    while not d.done and d.state != "AWAITING_HUMAN":
        d.step()
    for k, ev in enumerate(d.ex.events):
        assert timeline_point(_timeline_fields(ev), k) == timeline_point(ev.to_json(), k)
