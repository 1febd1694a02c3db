"""The step screens' header and footer: one widget each, the screen's title and keys."""

from __future__ import annotations

from tests.workbench.tui_helpers import FAILING, SIZE, live_app, press, run, settle, widget_text
from workbench.tui.screens.live import LiveScreen
from workbench.tui.widgets.footer import StepFooter
from workbench.tui.widgets.header import StepHeader


def test_footer_shows_the_screens_keys_and_repaints_only_when_they_change():
    app = live_app(None, **FAILING)

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await settle(pilot)
            scr = app.screen
            assert isinstance(scr, LiveScreen)
            footer = scr.query_one(StepFooter)
            assert not footer.children              # no widget per key
            shown = {b.description for _, b, _, _ in scr.active_bindings.values() if b.show}
            assert {k.description for k in footer.keys} == shown - {""}
            assert [k.key for k in footer.keys][:2] == ["s", "r"]
            assert footer.palette is not None and footer.palette.description == "palette"
            drawn = widget_text(footer)
            assert " s step  r run to break " in drawn and drawn.rstrip().endswith("^p palette")
            # bindings announced again, the same keys: nothing to repaint
            keys = footer.keys
            scr.refresh_bindings()
            await settle(pilot)
            assert footer.keys is keys
            # a new key shown: drawn with it
            scr._bindings.bind("z", "app.bell", "zed")
            scr.refresh_bindings()
            await settle(pilot)
            assert "zed" in {k.description for k in footer.keys}
            assert " z zed " in widget_text(footer)

    run(go())


def test_a_click_on_a_footer_key_presses_it():
    app = live_app(None, **FAILING)

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await settle(pilot)
            footer = app.screen.query_one(StepFooter)
            x = widget_text(footer).index(" s step") + 1
            assert footer.key_at(x).key == "s"
            assert footer.key_at(SIZE[0] - 3) is footer.palette
            steps = len(app.driver.ex.events)
            await pilot.click(StepFooter, offset=(x, 0))
            await settle(pilot)
            for _ in range(50):
                if len(app.driver.ex.events) > steps:
                    break
                await pilot.pause(0.05)
            assert len(app.driver.ex.events) == steps + 1
            await press(pilot, "s")
            assert len(app.driver.ex.events) == steps + 2

    run(go())


def test_header_shows_the_title_and_where_the_episode_runs():
    app = live_app(None, **FAILING)

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await settle(pilot)
            header = app.screen.query_one(StepHeader)
            assert not header.children
            drawn = widget_text(header)
            assert drawn.startswith(" ⭘") and "hecg workbench — 27_2" in drawn
            assert "session (not recorded)" in drawn and len(drawn.rstrip("\n")) == SIZE[0]
            app.screen.sub_title = "somewhere else"
            await settle(pilot)
            assert "hecg workbench — somewhere else" in widget_text(header)

    run(go())
