"""``hecg-tui --env tabletop``: the live screen's 3D-view keys, under the real Textual Pilot."""

from __future__ import annotations

import asyncio

from workbench.tui.app import make_app


def test_v_opens_the_3d_view_and_e_exports_its_replay(tmp_path):
    app = make_app(["--env", "tabletop", "--task", "pick_place", "--seed", "1",
                    "--no-session", "--screenshots", str(tmp_path)])
    env = app.driver.ex.env

    async def go():
        async with app.run_test(size=(120, 40)) as pilot:
            await pilot.press("e")                 # nothing recorded yet: one clear notice
            await app.workers.wait_for_complete()  # (v and e run in a worker, as steps do)
            await pilot.pause()
            assert env.view is None
            await pilot.press("v")
            await app.workers.wait_for_complete()
            await pilot.pause()
            assert env.view is not None and env.view.url.startswith("http://127.0.0.1:")
            await pilot.press("s", "s")
            await app.workers.wait_for_complete()
            await pilot.pause()
            assert len(app.driver.ex.events) == 2
            await pilot.press("e")
            await app.workers.wait_for_complete()
            await pilot.pause()
            notes = [n.message for n in app._notifications]
            assert any("open the 3D view first" in m for m in notes)
            assert any("3D replay" in m for m in notes)

    proc = None
    try:
        asyncio.run(go())
        proc = env.view.vis.window.server_proc
        out = tmp_path / "pick_place-s1-3d.html"
        assert out.is_file() and "MeshCat.Viewer" in out.read_text()
    finally:
        env.close()
    assert proc is not None and proc.poll() is not None     # the server went with the env


def test_the_task_picker_lists_the_tabletop_tasks(tmp_path):
    from textual.widgets import OptionList

    from workbench.tui.screens.live import LiveScreen

    app = make_app(["--env", "tabletop", "--no-session", "--screenshots", str(tmp_path)])

    async def go():
        async with app.run_test(size=(120, 40)) as pilot:
            await pilot.pause()
            ol = app.screen.query_one("#task-list", OptionList)
            ids = [ol.get_option_at_index(i).id for i in range(ol.option_count)]
            assert ids == ["occluded_mug", "noisy_mug", "pick_place", "multi_object"]
            await pilot.press(*"place", "enter")
            await pilot.pause()
            assert isinstance(app.screen, LiveScreen)
            assert app.driver.ex.env.task_id == "pick_place"
            app.driver.ex.env.close()

    asyncio.run(go())
