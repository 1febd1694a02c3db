"""The notebook's RatingWidget: the same items and verdicts as hecg-tui rate, blinded."""

from __future__ import annotations

import html
import re
import shutil

from hecg.research.rating.campaign import read_items
from hecg.research.rating.ratings_file import read_ratings
from tests.hecg.rating_helpers import EXAMPLE_CAMPAIGN, leaks
from workbench.notebook import RatingWidget


def widget_text_of(rw: RatingWidget) -> str:
    """The text the widget shows: its HTML parts and its buttons' labels."""
    parts = [rw.status.value, rw.item.value, rw.verdict.value, rw.message.value,
             *(b.description for b in rw.buttons.values()), rw.back_button.description,
             rw.next_button.description, rw.comment.description, rw.progress.description]
    return html.unescape(re.sub(r"<[^>]+>", "", "\n".join(parts)))


def test_the_widget_rates_resumes_and_shows_nothing_of_the_method(tmp_path):
    c = tmp_path / "c"
    shutil.copytree(EXAMPLE_CAMPAIGN, c)
    for p in (c / "ratings").iterdir():
        p.unlink()
    items = read_items(c)
    rw = RatingWidget(c, "ann")
    for k, verdict in enumerate(("sensible", "not_sensible")):
        shown = widget_text_of(rw)
        assert f"task: {items[k].task}" in shown and leaks(shown) == []
        rw.buttons[verdict].click()
    assert rw.progress.value == 2 and rw.session.index == 2
    rw.back_button.click()
    assert "your verdict: not sensible" in widget_text_of(rw)
    again = RatingWidget(c, "ann")                      # a new widget resumes
    assert again.session.index == 2 and again.progress.value == 2
    rs, problems = read_ratings(c / "ratings" / "ann.jsonl")
    assert [r.verdict for r in rs] == ["sensible", "not_sensible"] and problems == []
