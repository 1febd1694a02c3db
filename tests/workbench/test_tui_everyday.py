"""Pilot tests of what the workbench tells a newcomer: the fork notice and where a fork
lands, the edge table after an override, the task picker's example searches and an empty
result, the ``d`` key in the live footer, and the remembered author of annotations."""

from __future__ import annotations

import asyncio
import re
import subprocess
import sys

import pytest
from textual.widgets import Input, OptionList

from hecg.records.annotations import read_annotations
from hecg.records.author import author_file
from hecg.records.session import read_session
from tests.hecg.cli_helpers import hecg_env
from tests.workbench.tui_helpers import FAILING, SIZE, live_app, press, recorded
from workbench.tui.app import HecgApp, make_app
from workbench.tui.screens.live import LiveScreen
from workbench.tui.screens.picker import search_example, task_options
from workbench.tui.widgets.footer import StepFooter


@pytest.fixture()
def config_home(tmp_path, monkeypatch):
    """A configuration folder of this test's own (the remembered author is written there)."""
    d = tmp_path / "config"
    monkeypatch.setenv("HECG_CONFIG_DIR", str(d))
    return d


@pytest.fixture()
def session(tmp_path):
    return recorded(tmp_path / "runs", **FAILING)


# -- 19: the fork notice and the header agree; the fork lands in sessions/ -----------------
def test_fork_notice_matches_the_header_and_lands_in_the_sessions_folder(session, tmp_path,
                                                                         monkeypatch):
    monkeypatch.chdir(tmp_path)
    app = make_app(["replay", str(session)])

    async def go():
        async with app.run_test(size=SIZE, notifications=True) as pilot:
            await press(pilot, "right", "right", "right", "f")
            assert isinstance(app.screen, LiveScreen)
            return [str(n.message) for n in app._notifications]

    notes = asyncio.run(go())
    (child,) = (tmp_path / "sessions").glob("*.jsonl")
    assert sorted(p.name for p in session.parent.glob("*.jsonl")) == [session.name]
    parent_step = read_session(child).header["parent"]["step"]
    (note,) = [n for n in notes if n.startswith("forked")]
    assert parent_step == 4
    assert re.match(rf"forked at step {parent_step} \(steps 0\.\.{parent_step - 1} of the "
                    rf"parent kept\): sessions/{re.escape(child.name)}$", note), note


# -- 20: the edge table marks the edge the override took -----------------------------------
def test_edge_table_marks_the_overriding_edge(tmp_path):
    app = live_app(None, **FAILING)

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await press(pilot, "s", "s", "s", "s")
            policy_choice = app.driver.ex.events[-1].chosen
            await press(pilot, "o")
            ol = app.screen.query_one(OptionList)
            keys = [ol.get_option_at_index(i).id for i in range(ol.option_count)]
            target = next(k for k in keys if k != policy_choice and "fb.replan" in k)
            await press(pilot, *["down"] * keys.index(target), "enter")
            assert app.driver.ex.events[-1].kind == "override"
            rows = app.screen.last_frame.edges
            shown = app.screen.query_one("#edges").rows
            return policy_choice, target, rows, shown

    policy_choice, target, rows, shown = asyncio.run(go())
    marked = [r.key for r in rows if r.chosen]
    assert marked == [target] and policy_choice != target
    assert [c[0] for c in shown].count("*") == 1
    assert shown[[r.key for r in rows].index(target)][0] == "*"


# -- 21: the picker's example searches find tasks; an empty result says so -----------------
@pytest.mark.parametrize("env", ["virtualhome", "tabletop"])
def test_picker_examples_find_tasks(env):
    word, tid = search_example(env)
    assert task_options(word, env) and task_options(tid, env)


def test_picker_placeholder_and_empty_result():
    from hecg.episodes.episode import EpisodeConfig
    from workbench.driver import LiveDriver

    app = HecgApp(start=lambda t: LiveDriver.start(EpisodeConfig(t), record=False))

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await pilot.pause()
            placeholder = app.screen.query_one("#task-search", Input).placeholder
            await pilot.press(*"zzzzz")
            await pilot.pause()
            count = str(app.screen.query_one("#task-count").render())
            return placeholder, count

    placeholder, count = asyncio.run(go())
    suggested = re.findall(r"'([^']+)'", placeholder)
    assert len(suggested) == 2, placeholder
    assert all(task_options(q) for q in suggested), placeholder
    assert "no task matches 'zzzzz'" in count, count


# -- 27: the live footer shows d; the author is an option, remembered ----------------------
def test_live_footer_shows_the_drawing_key(tmp_path):
    app = live_app(None, **FAILING)

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await pilot.pause()
            footer = app.screen.query_one(StepFooter)
            keys = [k.key for k in footer.keys]
            await press(pilot, "d")
            drawn = app.screen.driver.draw
            return keys, drawn

    keys, drawn = asyncio.run(go())
    assert "d" in keys and drawn


def test_annotation_author_is_an_option_and_remembered(session, config_home):
    async def annotate(app):
        async with app.run_test(size=SIZE) as pilot:
            await press(pilot, "right", "a")
            title = app.screen.title_text
            await press(pilot, "enter", "enter")
            return title

    title = asyncio.run(annotate(make_app(["replay", str(session), "--author", "Ada"])))
    assert author_file() == config_home / "author"
    assert author_file().read_text() == "Ada\n" and "as Ada" in title
    asyncio.run(annotate(make_app(["replay", str(session)])))            # no --author: remembered
    assert [a.author for a in read_annotations(session)] == ["Ada", "Ada"]


def test_bad_author_is_one_error_line(session, config_home):
    p = subprocess.run([sys.executable, "-m", "workbench.tui.app", "replay", str(session),
                        "--author", " "], env={**hecg_env(), "HECG_CONFIG_DIR": str(config_home)},
                       capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL)
    assert p.returncode != 0
    assert p.stderr.strip() == ("hecg-tui: error: --author must be one line of printable "
                                "text, 1 to 64 characters")
    assert not config_home.exists()


# -- 15: the EMC panel says which edge was taken when the matrix's handler was not there ----
def test_emc_panel_names_the_edge_taken_instead_of_the_matrix_handler():
    from hecg.cli.formatting import handler_gap
    from tests.workbench.tui_helpers import widget_text

    app = live_app(None, **FAILING)

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await press(pilot, "s", "s", "s", "s")
            ev = app.driver.ex.events[-1]
            return ev, widget_text(app.screen.query_one("#emc")), app.screen.last_frame.emc

    ev, shown, emc = asyncio.run(go())
    gap = handler_gap(ev)
    assert ev.failed and gap is not None, ev
    row = next(ln for ln in shown.splitlines() if ln.lstrip("│ ").startswith("taken"))
    assert f"{gap[1]} ({ev.report.handler}" in row, row     # the panel's width cuts the rest
    assert emc.taken == f"{gap[1]} ({ev.report.handler} {gap[0]})"
