"""hecg-tui without arguments: the recent sessions beside the task picker, Enter replays."""

from __future__ import annotations

import shutil
from pathlib import Path

from textual.widgets import OptionList

from hecg.episodes.episode import EpisodeConfig
from hecg.records.sessions_index import list_sessions
from tests.workbench.tui_helpers import EXAMPLE, REPO, SIZE, press, run
from workbench.driver import LiveDriver
from workbench.tui.app import HecgApp, make_app
from workbench.tui.screens.picker import session_label
from workbench.tui.screens.replay import ReplayScreen

V1 = REPO / "tests" / "hecg" / "data" / "sessions-v1"


def sessions_folder(tmp_path: Path) -> Path:
    d = tmp_path / "sessions"
    (d / "v1").mkdir(parents=True)
    shutil.copy(EXAMPLE, d / EXAMPLE.name)
    for f in sorted(V1.glob("*.jsonl")):
        shutil.copy(f, d / "v1" / f.name)
    (d / "broken.jsonl").write_text("not json\n")
    return d


def picker_app(folder: Path) -> HecgApp:
    return HecgApp(start=lambda t: LiveDriver.start(EpisodeConfig(t), record=False),
                   sessions=folder)


def test_recent_sessions_listed_newest_first_and_enter_replays(tmp_path):
    folder = sessions_folder(tmp_path)
    want = list_sessions(folder)

    async def go():
        app = picker_app(folder)
        async with app.run_test(size=SIZE) as pilot:
            await pilot.pause()
            ol = app.screen.query_one("#recent-list", OptionList)
            shown = [str(ol.get_option_at_index(i).prompt) for i in range(ol.option_count)]
            assert shown == [session_label(s) for s in want.sessions]
            assert len(shown) == 4 and "27_2" in shown[-1]     # the example is the oldest
            count = str(app.screen.query_one("#recent-count").render())
            assert "4 sessions" in count and "1 unreadable" in count
            await press(pilot, "ctrl+r", "down", "enter")     # the second newest
            assert isinstance(app.screen, ReplayScreen)
            assert app.screen.driver.path == want.sessions[1].path
            await press(pilot, "right")
            assert app.screen.driver.position == 1

    run(go())


def test_hecg_tui_without_arguments_looks_in_sessions(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert make_app([]).sessions_dir == Path("sessions")
    assert make_app(["--sessions", str(tmp_path / "x")]).sessions_dir == tmp_path / "x"

    async def go():          # no sessions folder yet: said, the task list still there
        app = make_app([])
        async with app.run_test(size=SIZE) as pilot:
            await pilot.pause()
            assert "no such folder" in str(app.screen.query_one("#recent-count").render())
            assert app.screen.query_one("#task-list", OptionList).option_count > 0

    run(go())
