"""The plan graph drawn as a graph (d): the layered layout in text, the list's statuses."""

from __future__ import annotations

from hecg.records.session import read_session
from hecg.research.graph_draw import graph_at, layered_layout, session_drawing
from tests.workbench.tui_helpers import (
    EXAMPLE,
    FAILING,
    SIZE,
    live_app,
    press,
    replay_app,
    run,
)
from workbench.panels import STATUS_GLYPH
from workbench.tui.widgets.graph_view import GraphView


def _drawn(app) -> list[str]:
    w = app.screen.query_one(GraphView)
    assert w.display
    return [t.plain for t in w.window(w.size.height)]


def _line_of(lines: list[str], node: str) -> str:
    """The line whose first column is ``node``."""
    return next(ln for ln in lines if ln[:2] in ("│ ", "↓ ") and ln[4:].startswith(f"{node} "))


def test_d_draws_the_replayed_graph_with_the_list_statuses():
    s = read_session(EXAMPLE)

    async def go():
        app = replay_app(EXAMPLE)
        async with app.run_test(size=SIZE) as pilot:
            scr = app.screen
            await press(pilot, "d")
            assert not scr.query_one("#graph").display and not scr.query_one("#right").display
            for k in (0, 4, 5):
                await press(pilot, "home", *["right"] * k)
                lines = _drawn(app)
                frame = scr.driver.frame()
                assert lines[0].startswith("fallbacks:")
                main = [r for r in frame.nodes if r.origin == "plan"]
                for r in main:         # each plan node on its own line, the list's glyph
                    line = _line_of(lines, r.id)
                    assert line[:2] in ("│ ", "↓ ")
                    assert line[2:].startswith(f"{STATUS_GLYPH[r.status]} {r.id} ")
                # the statuses are the session's (hecg.research.graph_draw) where the list has them
                drawn = session_drawing(s, k)
                assert all(drawn.status(r.id) == r.status for r in main
                           if r.status not in ("current", "awaiting"))
            # after step 4 (n4 failed, retried next): n4 current, its retry loop marked
            await press(pilot, "home", *["right"] * 4)
            lines = _drawn(app)
            assert "▶ n4 " in _line_of(lines, "n4") and "↺" in _line_of(lines, "n4")
            # one line per row of the layout, columns by its x (a correction beside n3)
            pos = layered_layout(graph_at(s, 4))
            assert pos["n3.reposition"][1] == pos["n3"][1]
            assert "n3.reposition" in _line_of(lines, "n3")
            await press(pilot, "d")
            assert scr.query_one("#graph").display and not scr.query_one(GraphView).display

    run(go())


def test_live_drawing_follows_the_steps():
    app = live_app(None, **FAILING)

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            scr = app.screen
            assert scr.last_frame.drawing is None          # not drawn: not computed
            await press(pilot, "d")
            assert scr.driver.draw and scr.last_frame.drawing is not None
            assert "▶ n0 " in _line_of(_drawn(app), "n0")
            await press(pilot, *"ssss")                    # step 3 fails at n3
            lines = _drawn(app)
            assert "✓ n0 " in _line_of(lines, "n0") and "▶ n3 " in _line_of(lines, "n3")
            await press(pilot, "d")
            assert not scr.driver.draw

    run(go())
