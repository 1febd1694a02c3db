"""hecg-tui rate: one blinded item at a time, verdicts appended, resuming where it stopped."""

from __future__ import annotations

import html
import json
import re
import shutil

from hecg.research.rating.campaign import read_items
from hecg.research.rating.ratings_file import read_ratings
from tests.hecg.rating_helpers import EXAMPLE_CAMPAIGN, leaks
from tests.workbench.tui_helpers import SIZE, press, run, widget_text
from workbench.tui.app import main, rate_app
from workbench.tui.screens.choice import PromptScreen
from workbench.tui.screens.rate import RatingScreen


def _campaign(tmp_path):
    c = tmp_path / "c"
    shutil.copytree(EXAMPLE_CAMPAIGN, c)
    for p in (c / "ratings").iterdir():
        p.unlink()
    return c


def _screen_text(app) -> str:
    """Every character the terminal shows now (the screenshot's text)."""
    svg = app.export_screenshot()
    shown = html.unescape("".join(re.findall(r"<text[^>]*>(.*?)</text>", svg, re.S)))
    return shown.replace("\xa0", " ")


def test_rate_three_items_quit_and_start_again_on_the_fourth(tmp_path):
    c = _campaign(tmp_path)
    items = read_items(c)

    async def first():
        app = rate_app(c, "ann")
        async with app.run_test(size=SIZE) as pilot:
            scr = app.screen
            assert isinstance(scr, RatingScreen)
            assert scr.session.index == 0
            assert f"task: {items[0].task}" in widget_text(scr.query_one("#rate-item"))
            await press(pilot, "s")
            await press(pilot, "m")                       # a comment for the next verdict
            assert isinstance(app.screen, PromptScreen)
            await pilot.press(*"loops")
            await press(pilot, "enter")
            assert app.screen is scr and scr.session.comment == "loops"
            assert "comment for the next verdict: loops" in _screen_text(app)
            await press(pilot, "x", "c")
            assert scr.session.index == 3
            assert "item 4 of 12, 3 rated" in widget_text(scr.query_one("#rate-status"))
            assert scr.query_one("#rate-progress").progress == 3
            await press(pilot, "b")                       # back: the third, as rated
            assert "your verdict: cannot tell" in _screen_text(app)
            await press(pilot, "q")

    async def again():
        app = rate_app(c, "ann")
        async with app.run_test(size=SIZE) as pilot:
            scr = app.screen
            assert scr.session.index == 3 and scr.session.item.id == items[3].id
            assert f"task: {items[3].task}" in widget_text(scr.query_one("#rate-item"))
            assert "item 4 of 12, 3 rated" in widget_text(scr.query_one("#rate-status"))
            assert scr.query_one("#rate-progress").progress == 3
            await press(pilot, "left", "s")               # rate the third again
            assert scr.session.index == 3                 # back to the first unrated one

    run(first())
    rs, problems = read_ratings(c / "ratings" / "ann.jsonl")
    assert problems == []
    assert [(r.item, r.verdict, r.comment) for r in rs] == [
        (items[0].id, "sensible", ""), (items[1].id, "not_sensible", "loops"),
        (items[2].id, "cannot_tell", "")]
    before = (c / "ratings" / "ann.jsonl").read_bytes()
    run(again())
    after = (c / "ratings" / "ann.jsonl").read_bytes()
    assert after.startswith(before)                      # appended, never rewritten
    assert json.loads(after.splitlines()[-1])["item"] == items[2].id


def test_no_rating_screen_names_a_method_or_shows_a_probability(tmp_path):
    c = _campaign(tmp_path)
    items = read_items(c)
    # the campaign's folder name is not shown either (it may hold anything)
    named = tmp_path / "full-vs-no_value"
    shutil.copytree(c, named)

    async def go():
        app = rate_app(named, "ann")
        async with app.run_test(size=SIZE) as pilot:
            scr = app.screen
            for k in range(len(items)):
                assert scr.session.index == k
                shown = _screen_text(app)
                assert items[k].action.split(" ")[0] in shown
                assert leaks(shown) == [], (k, leaks(shown))
                await press(pilot, "c")
            shown = _screen_text(app)
            assert "every item is rated" in shown and leaks(shown) == []

    run(go())
    for it in items:
        assert leaks("\n".join(it.lines())) == []
        assert leaks(json.dumps(it.to_json())) == []


def test_a_scripted_rater_needs_no_screen_and_bad_input_is_one_line(tmp_path, capsys):
    c = _campaign(tmp_path)
    assert main(["rate", str(c), "--rater", "script:common_sense"]) == 0
    assert "script-common_sense (scripted): 12 item(s) rated" in capsys.readouterr().out
    assert main(["rate", str(tmp_path / "nowhere"), "--rater", "ann"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("hecg-tui: error:") and err.count("\n") == 1
    assert main(["rate", str(c), "--rater", "a/b"]) == 2
    assert "bad rater name" in capsys.readouterr().err


def test_rating_screen_snapshot(snap_compare, tmp_path):
    """The rating screen at 120x40 after one verdict (--snapshot-update to accept a change
    after looking at it); the blinding test above reads the same screenshots' text."""
    app = rate_app(_campaign(tmp_path), "ann")

    async def before(pilot):
        await press(pilot, "s")

    assert snap_compare(app, terminal_size=SIZE, run_before=before)
