"""One rater going through a campaign: what the rating screen and the rating widget share.

:class:`RatingSession` holds the campaign's items (never its key), the rater's latest
verdicts and the item shown. A verdict is appended to ``CAMPAIGN/ratings/<rater>.jsonl``
at once (flushed and fsynced) and the next item is shown; *back* shows the previous one
(rating it again supersedes the earlier verdict). A new session starts at the first item
the rater has not rated, so quitting and starting again resumes there.
"""

from __future__ import annotations

import os
from pathlib import Path

from hecg.research.rating.campaign import RATINGS, read_items
from hecg.research.rating.items import Item
from hecg.research.rating.ratings_file import (
    VERDICT_TEXT,
    Rating,
    append_rating,
    check_rater,
    first_unrated,
    latest,
    ratings_path,
    read_ratings,
)


class RatingSession:
    """A rater's place in a campaign.

    Parameters
    ----------
    campaign : the campaign folder.
    rater : the rater's name (letters, digits, ``.``, ``_``, ``-``).
    """

    def __init__(self, campaign: str | os.PathLike[str], rater: str):
        self.folder = Path(campaign)
        self.rater = check_rater(rater)
        self.items: list[Item] = read_items(self.folder)
        self.ratings_dir = self.folder / RATINGS
        self.path = ratings_path(self.ratings_dir, self.rater)
        self.problems: list[str] = []
        ratings: list[Rating] = []
        if self.path.exists():
            ratings, self.problems = read_ratings(self.path, {i.id for i in self.items})
        self.verdicts: dict[str, Rating] = latest(ratings)
        self.index = first_unrated([i.id for i in self.items], ratings)
        if self.index >= len(self.items):
            self.index = len(self.items) - 1
        self.comment = ""

    # -- where we are -------------------------------------------------------------------------
    @property
    def item(self) -> Item:
        return self.items[self.index]

    @property
    def rated(self) -> int:
        return sum(1 for i in self.items if i.id in self.verdicts)

    @property
    def done(self) -> bool:
        return self.rated == len(self.items)

    def position(self) -> str:
        """``item 4 of 90, 3 rated``."""
        return f"item {self.index + 1} of {len(self.items)}, {self.rated} rated"

    def verdict_line(self) -> str:
        r = self.verdicts.get(self.item.id)
        if r is None:
            return "your verdict: (not rated yet)"
        note = f" - {r.comment}" if r.comment else ""
        return f"your verdict: {VERDICT_TEXT[r.verdict]}{note}"

    # -- what the rater does ------------------------------------------------------------------
    def rate(self, verdict: str, comment: str | None = None) -> Rating:
        """Record ``verdict`` on the item shown (with the pending comment, or ``comment``),
        then show the next item: the next unrated one after it, else the first unrated."""
        text = self.comment if comment is None else comment
        r = Rating(self.item.id, verdict, comment=text.strip(), rater=self.rater)
        append_rating(self.ratings_dir, r)
        self.verdicts[r.item] = r
        self.comment = ""
        self._advance()
        return r

    def _advance(self) -> None:
        n = len(self.items)
        for k in list(range(self.index + 1, n)) + list(range(0, self.index + 1)):
            if self.items[k].id not in self.verdicts:
                self.index = k
                return
        self.index = min(self.index + 1, n - 1)

    def back(self) -> None:
        self.index = max(0, self.index - 1)
        self.comment = ""

    def forward(self) -> None:
        self.index = min(len(self.items) - 1, self.index + 1)
        self.comment = ""


__all__ = ["RatingSession"]
