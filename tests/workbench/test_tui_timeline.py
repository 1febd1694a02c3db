"""The error timeline panel shows the values of the session log, live and in replay."""

from __future__ import annotations

import asyncio

from hecg.cli.formatting import num
from hecg.records.session import read_session
from hecg.research.timeline import error_timeline, sparkline
from tests.workbench.tui_helpers import (
    EXAMPLE,
    FAILING,
    SIZE,
    live_app,
    press,
    replay_app,
    run,
    widget_text,
)
from workbench.tui.widgets.timeline_panel import mark


def _panel_lines(app) -> list[str]:
    """The lines the panel shows (inside its border)."""
    w = app.screen.query_one("#timeline")
    assert "error timeline" in widget_text(w)
    return [t.plain.rstrip() for t in w.window(w.size.height)]


def test_replay_timeline_is_the_logs():
    logged = error_timeline(read_session(EXAMPLE))

    async def go():
        app = replay_app(EXAMPLE)
        async with app.run_test(size=SIZE) as pilot:
            for k in (0, 4, len(logged) - 1):
                await press(pilot, "home" if k == 0 else "end")
                if k == 4:
                    await press(pilot, "home", *["right"] * 4)
                bars, marks, last = _panel_lines(app)
                assert bars == sparkline(logged[: k + 1])
                assert marks.rstrip() == "".join(mark(p) for p in logged[: k + 1]).rstrip()
                p = logged[k]
                assert last.startswith(f"step {p.step} ")
                if p.measured:
                    assert f"e {num(p.e)} vs eps {num(p.eps)} / max {num(p.eps_max)}" in last
                    assert p.emc_type in last
            # step 4: a sensor failure, corrected at L1 (the example's docstring)
            assert logged[4].emc_type == "SensorFailure" and logged[4].correction == "L1"

    run(go())


def test_live_timeline_equals_the_recorded_session(tmp_path):
    app = live_app(tmp_path, **FAILING)

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await press(pilot, *"sssss")
            return _panel_lines(app), app.screen.last_frame.timeline

    (bars, _, last), shown = asyncio.run(go())
    path = app.driver.session_path
    logged = error_timeline(read_session(path))
    assert len(logged) >= 5
    assert shown == tuple(logged[:5])     # the live points are the logged ones
    assert bars == sparkline(logged[:5])
    assert last.startswith(f"step {logged[4].step} ")
