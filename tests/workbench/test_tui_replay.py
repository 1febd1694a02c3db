"""Pilot tests of replay: forward and back, jump, annotate, fork, export, broken files."""

from __future__ import annotations

import csv
import shutil

import pytest
from textual.widgets import OptionList

from hecg.error_types import ErrorType
from hecg.records.annotations import annotations_path, read_annotations
from hecg.records.session import read_session
from hecg.research.replay import check_session
from tests.workbench.tui_helpers import (
    FAILING,
    SIZE,
    press,
    recorded,
    replay_app,
    run,
    widget_text,
)
from workbench import panels
from workbench.tui.app import main
from workbench.tui.screens.choice import ChoiceScreen, PromptScreen
from workbench.tui.screens.live import LiveScreen
from workbench.tui.widgets.edge_table import cells


@pytest.fixture()
def session(tmp_path):
    return recorded(tmp_path, **FAILING)


def _shown_edges(app):
    return app.screen.query_one("#edges").rows


def test_forward_back_and_jump_show_the_logged_step(session):
    app = replay_app(session)
    logged = read_session(session).steps

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            d = app.screen.driver
            assert d.position == 0 and d.problem is None
            await press(pilot, "right", "right", "right", "right", "left")
            assert d.position == 3
            ev = panels.as_event(logged[3])
            assert _shown_edges(app) == [cells(r) for r in panels.edge_rows(ev)]
            assert ev.report.type in widget_text(app.screen.query_one("#emc"))
            await press(pilot, "g")
            assert isinstance(app.screen, PromptScreen)
            await pilot.press("7")
            await press(pilot, "enter")
            assert d.position == 7
            await press(pilot, "end")
            assert d.position == len(logged) - 1
            assert "goals" in widget_text(app.screen.query_one("#goal"))
            await press(pilot, "home", "b")
            assert d.position == 0
            await press(pilot, "g")
            await pilot.press(*"999")
            await press(pilot, "enter")              # out of range: a message, no move
            assert d.position == 0

    run(go())


def test_replay_graph_and_goal_follow_the_position(session):
    app = replay_app(session)

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            d = app.screen.driver
            first = d.frame()
            await press(pilot, "end")
            last = d.frame()
            assert last.goal.success and not first.goal.success
            assert [r.status for r in first.nodes][:1] == ["ok"]
            assert sum(r.status != "pending" for r in last.nodes) > \
                sum(r.status != "pending" for r in first.nodes)

    run(go())


def test_annotate_every_label_never_touches_the_session(session):
    before = session.read_bytes()
    app = replay_app(session)
    timeout_row = [t.value for t in ErrorType].index("Timeout")

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await press(pilot, "right", "right", "right", "a")
            assert isinstance(app.screen, ChoiceScreen)
            await press(pilot, "down", "enter")                       # emc_wrong
            await press(pilot, *["down"] * timeout_row, "enter")      # the right class
            await pilot.press(*"was a timeout")
            await press(pilot, "enter")
            await press(pilot, "a", "down", "down", "enter", "enter")  # transition_good, no comment
            await press(pilot, "left", "a", "enter", "enter")          # emc_correct at step 2
            await press(pilot, "a", *["down"] * 4, "enter", "enter")   # comment without text
            assert isinstance(app.screen.driver, object)
            await press(pilot, "a", *["down"] * 3, "enter")            # transition_bad
            await pilot.press(*"costly")
            await press(pilot, "enter")
            assert "annotated" in widget_text(app.screen.query_one("#status"))

    run(go())
    anns = read_annotations(session)
    assert [(a.step, a.label, a.right_class, a.comment) for a in anns] == [
        (3, "emc_wrong", "Timeout", "was a timeout"), (3, "transition_good", None, ""),
        (2, "emc_correct", None, ""), (2, "transition_bad", None, "costly")]
    assert session.read_bytes() == before


def test_fork_continues_live_as_a_linked_session(session, tmp_path):
    forks = tmp_path / "forks"
    app = replay_app(session, fork_dir=forks)
    parent = read_session(session)

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await press(pilot, "right", "right", "right", "f")
            assert isinstance(app.screen, LiveScreen)
            live = app.screen.driver
            assert len(live.ex.events) == 4
            await press(pilot, "o")          # another choice than the log's at step 3
            ol = app.screen.query_one(OptionList)
            keys = [ol.get_option_at_index(i).id for i in range(ol.option_count)]
            pick = next(k for k in keys if k != parent.steps[3]["event"]["chosen"])
            await press(pilot, *["down"] * keys.index(pick), "enter", "s", "s")

    run(go())
    (child,) = list(forks.glob("*.jsonl"))
    s = read_session(child)
    assert s.header["parent"] == {"session_id": parent.session_id, "path": str(session),
                                  "step": 4}
    assert [r["event"] for r in s.steps[:4]] == [r["event"] for r in parent.steps[:4]]
    assert s.steps[4]["event"]["kind"] == "override"
    assert len(s.steps) == 7
    assert check_session(child) == 7


@pytest.mark.parametrize("row,fmt", [(0, "jsonl"), (1, "csv"), (2, "parquet"), (3, "mcap")])
def test_export_from_the_tui(session, row, fmt):
    app = replay_app(session)

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await press(pilot, "right", "a", "enter", "enter")      # one annotation
            await press(pilot, "e", *["down"] * row, "enter")

    run(go())
    out = [p for p in session.parent.iterdir() if p.suffix == f".{fmt}"
           and p not in (annotations_path(session), session)]
    assert len(out) == 1
    if fmt == "csv":
        rows = list(csv.DictReader(out[0].open()))
        assert [(r["step"], r["emc"]) for r in rows] == [("1", "correct")]
    assert out[0].stat().st_size > 0


def test_corrupted_session_is_one_line_and_untouched(tmp_path, capsys, session):
    bad = tmp_path / "bad.jsonl"
    lines = session.read_bytes().split(b"\n")
    lines[2] = b'{"type": "step", "index": 1, "event": {"kind": '   # damaged in the middle
    bad.write_bytes(b"\n".join(lines))
    before = bad.read_bytes()
    assert main(["replay", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hecg-tui: error: ") and "line 3" in err[0]
    assert bad.read_bytes() == before
    assert main(["replay", str(tmp_path / "missing.jsonl")]) == 2
    assert "no such session file" in capsys.readouterr().err


def test_bad_options_are_one_line(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--fault-rate", "7"])
    assert e.value.code == 2
    assert capsys.readouterr().err.count("\n") == 1
    assert main(["--task", "no_such_task"]) == 2
    assert "unknown task id" in capsys.readouterr().err


def test_corrupted_annotation_file_is_reported_in_the_tui(session):
    ann = annotations_path(session)
    ann.write_bytes(b"this is not json\n")
    before_ann, before_session = ann.read_bytes(), session.read_bytes()
    app = replay_app(session)
    messages = []

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            app.notify = lambda msg, **kw: messages.append(msg)   # keep what the user sees
            app.screen.notify = app.notify
            await pilot.pause()
            await press(pilot, "a", "enter", "enter")
            assert "annotation file unreadable" in widget_text(app.screen.query_one("#status"))

    run(go())
    assert any("not saved" in m and "line 1: invalid JSON" in m for m in messages)
    assert ann.read_bytes() == before_ann and session.read_bytes() == before_session


def test_torn_session_replays_to_the_last_complete_step(tmp_path, session):
    torn = tmp_path / "torn.jsonl"
    shutil.copy(session, torn)
    data = torn.read_bytes()
    cut = data.rfind(b"\n", 0, len(data) - 1)
    cut = data.rfind(b"\n", 0, cut)                 # drop the footer, tear the last step
    torn.write_bytes(data[: cut + 20])
    app = replay_app(torn)

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await press(pilot, "end")
            status = widget_text(app.screen.query_one("#status"))
            assert "interrupted" in status and app.screen.driver.problem is None

    run(go())
