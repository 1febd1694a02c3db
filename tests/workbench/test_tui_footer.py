"""The step screens' footer: the screen's keys, recomposed only when they change."""

from __future__ import annotations

from tests.workbench.tui_helpers import FAILING, SIZE, live_app, press, run, settle
from workbench.tui.screens.live import LiveScreen
from workbench.tui.widgets.footer import StepFooter


def _keys(app) -> list:
    return list(app.screen.query_one(StepFooter).query("FooterKey"))


def test_footer_keys_are_the_screens_and_stay_while_they_do():
    app = live_app(None, **FAILING)

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await settle(pilot)
            scr = app.screen
            assert isinstance(scr, LiveScreen)
            shown = {b.description for _, b, _, _ in scr.active_bindings.values() if b.show}
            keys = _keys(app)
            assert {k.description for k in keys} >= shown - {""}
            assert "step" in {k.description for k in keys}
            # bindings announced again, the same keys: the footer keeps its widgets
            scr.refresh_bindings()
            await settle(pilot)
            assert _keys(app) == keys
            await press(pilot, "s")
            assert _keys(app) == keys
            # a new key shown: composed again, with it
            scr._bindings.bind("z", "app.bell", "zed")
            scr.refresh_bindings()
            await settle(pilot)
            assert "zed" in {k.description for k in _keys(app)}

    run(go())
