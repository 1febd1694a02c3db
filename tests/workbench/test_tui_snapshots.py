"""Snapshots of the main screens at 120x40 (pytest-textual-snapshot; --snapshot-update to
accept a change after looking at it)."""

from __future__ import annotations

from tests.workbench.tui_helpers import (
    ESCALATING,
    EXAMPLE,
    EXPERIENCE,
    FAILING,
    SIZE,
    live_app,
    press,
)
from workbench.driver import LiveDriver, ReplayDriver
from workbench.tui.app import HecgApp


def test_live_after_a_failure(snap_compare):
    app = live_app(None, retrieval="ccgr", experience=str(EXPERIENCE), **FAILING)

    async def before(pilot):
        await press(pilot, "s", "s", "s", "s")

    assert snap_compare(app, terminal_size=SIZE, run_before=before)


def test_escalation_modal(snap_compare):
    app = live_app(None, **ESCALATING)

    async def before(pilot):
        await press(pilot, "r")

    assert snap_compare(app, terminal_size=SIZE, run_before=before)


def test_replay_screen(snap_compare):
    app = HecgApp(replay=ReplayDriver(EXAMPLE))

    async def before(pilot):
        await press(pilot, "right", "right", "right")

    assert snap_compare(app, terminal_size=SIZE, run_before=before)


def test_task_picker(snap_compare):
    from hecg.episodes.episode import EpisodeConfig

    app = HecgApp(start=lambda t: LiveDriver.start(EpisodeConfig(t), record=False))

    async def before(pilot):
        await pilot.press(*"wash")
        await pilot.pause()

    assert snap_compare(app, terminal_size=SIZE, run_before=before)


def test_replay_graph_drawn(snap_compare):
    app = HecgApp(replay=ReplayDriver(EXAMPLE))

    async def before(pilot):
        await press(pilot, "d", *["right"] * 5)

    assert snap_compare(app, terminal_size=SIZE, run_before=before)


def test_diff_at_the_divergence(snap_compare, tmp_path):
    from tests.workbench.tui_helpers import recorded
    from workbench.tui.app import diff_app

    cfg = dict(task_id="27_2", seed=1, fault_rate=0.3)     # they part at step 11
    a = recorded(tmp_path / "a", variant="full", **cfg).rename(tmp_path / "full.jsonl")
    b = recorded(tmp_path / "b", variant="no_transition", **cfg).rename(tmp_path / "nt.jsonl")
    app = diff_app(a, b)       # the files renamed: their names hold the time

    async def before(pilot):
        await press(pilot, "x")

    assert snap_compare(app, terminal_size=SIZE, run_before=before)


def test_task_picker_with_recent_sessions(snap_compare, tmp_path):
    from tests.workbench.test_tui_recent import picker_app, sessions_folder

    app = picker_app(sessions_folder(tmp_path))

    async def before(pilot):
        await press(pilot, "ctrl+r")

    assert snap_compare(app, terminal_size=SIZE, run_before=before)
