"""One rater's ratings: ``CAMPAIGN/ratings/<rater>.jsonl``, appended, never rewritten.

Each line is one verdict on one item: ``sensible``, ``not_sensible`` or ``cannot_tell``,
with an optional comment. A line is written whole with one ``write`` on a file opened for
appending, then flushed and fsynced; nothing is ever rewritten, and a later rating of the
same item supersedes an earlier one (as annotations do). A rater that follows stated rules
(:mod:`hecg.research.rating.scripted`) is marked ``scripted`` on every line, with the name
and hash of its rules file.

Reading is line by line: a damaged line (cut short, a field of the wrong type, an item the
campaign does not have) is one problem naming the file and the line, and every other line
is kept.

Examples
--------
>>> import tempfile, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> p = append_rating(d, Rating("item-0001", "sensible", rater="ann"))
>>> _ = append_rating(d, Rating("item-0001", "not_sensible", rater="ann", comment="loops"))
>>> rs, problems = read_ratings(p, {"item-0001"})
>>> [r.verdict for r in rs], latest(rs)["item-0001"].comment, problems
(['sensible', 'not_sensible'], 'loops', [])
"""

from __future__ import annotations

import errno
import json
import os
import re
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from hecg.exceptions import CampaignError, HECGError
from hecg.io import safeio
from hecg.io.records import check, short

FORMAT = "hecg-rating"
VERSION = 1
VERDICTS = ("sensible", "not_sensible", "cannot_tell")
#: how the screens name each verdict
VERDICT_TEXT = {"sensible": "sensible", "not_sensible": "not sensible",
                "cannot_tell": "cannot tell"}
FIELDS = {"item": "str", "verdict": "str", "comment": "str", "rater": "str",
          "scripted": "bool", "rules": "str?", "created": "str"}
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$")


def check_rater(name: Any) -> str:
    """A rater's name, as its file is named: letters, digits, ``.``, ``_``, ``-``.

    >>> check_rater("ann")
    'ann'
    """
    if not isinstance(name, str) or not _NAME.match(name):
        raise CampaignError(f"bad rater name {short(str(name))!r}: use letters, digits, '.', "
                            "'_' and '-' (at most 64), starting with a letter or digit")
    return name


@dataclass
class Rating:
    """A verdict on one item by one rater."""

    item: str
    verdict: str
    comment: str = ""
    rater: str = "anonymous"
    scripted: bool = False
    rules: str | None = None
    created: str = field(default_factory=lambda: datetime.now(UTC).isoformat(
        timespec="milliseconds"))

    def __post_init__(self):
        check(asdict(self), FIELDS, where="rating", error=CampaignError)
        if self.verdict not in VERDICTS:
            raise CampaignError(f"unknown verdict {short(self.verdict)!r}; choose from "
                                f"{', '.join(VERDICTS)}")
        check_rater(self.rater)

    def line(self) -> bytes:
        d = {"format": FORMAT, "version": VERSION, **asdict(self)}
        return json.dumps(d, sort_keys=True, separators=(",", ":")).encode("ascii") + b"\n"


def ratings_path(ratings_dir: str | os.PathLike[str], rater: str) -> Path:
    return Path(ratings_dir) / f"{check_rater(rater)}.jsonl"


def _strerror(exc: OSError) -> str:
    if exc.errno == errno.ENOSPC:
        return "no space left on the device"
    return exc.strerror or str(exc)


def append_rating(ratings_dir: str | os.PathLike[str], rating: Rating) -> Path:
    """Append ``rating`` to its rater's file in ``ratings_dir``; flushed and fsynced.

    A file whose last line was cut short (an interrupted write) is not glued to: the new
    line starts on a line of its own, and the cut one stays as it is (a problem when read).
    """
    path = ratings_path(ratings_dir, rating.rater)
    line = rating.line()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    except OSError as exc:
        raise CampaignError(f"cannot write {path}: {_strerror(exc)}") from None
    try:
        size = os.fstat(fd).st_size
        if size:
            with open(path, "rb") as f:
                f.seek(size - 1)
                if f.read(1) != b"\n":
                    line = b"\n" + line
        try:
            view = memoryview(line)
            while view:
                view = view[os.write(fd, view):]
            os.fsync(fd)
        except OSError as exc:
            try:   # cut a part-written line off again: the file stays as it was
                os.ftruncate(fd, size)
            except OSError:
                pass
            raise CampaignError(f"cannot write {path}: {_strerror(exc)}") from None
    finally:
        os.close(fd)
    return path


def _rating(raw: bytes, where: str, items: set[str] | None) -> Rating:
    d = safeio.loads(raw, error=CampaignError, what=where)
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise CampaignError(f"{where}: not a hecg rating")
    v = d.get("version")
    if not isinstance(v, int) or isinstance(v, bool) or v > VERSION:
        raise CampaignError(f"{where}: rating version {short(repr(v))} is not readable by "
                            f"this hecg (reads up to {VERSION})")
    check(d, FIELDS, where=where, error=CampaignError, what="rating",
          required=("item", "verdict", "rater"))
    try:
        r = Rating(**{k: d[k] for k in FIELDS if k in d})
    except CampaignError as exc:
        raise CampaignError(f"{where}: {exc}") from None
    if items is not None and r.item not in items:
        raise CampaignError(f"{where}: unknown item {short(r.item)!r} (not in this campaign)")
    return r


def read_ratings(path: str | os.PathLike[str], items: set[str] | None = None
                 ) -> tuple[list[Rating], list[str]]:
    """Every readable rating of a file, in the order written, and one problem line
    (``"<file>: line <n>: ..."``) for each line that is not (``items``: the campaign's item
    ids; a rating of any other is a problem).

    Raises
    ------
    CampaignError
        The file cannot be read at all.
    """
    path = Path(path)
    data = safeio.read_bytes(path, kind="ratings", error=CampaignError)
    out, problems = [], []
    lines = data.split(b"\n")
    last = lines.pop()
    if last.strip():
        lines.append(last)      # no newline at its end: a cut line, read (and refused) too
    for n, raw in enumerate(lines, start=1):
        if not raw.strip():
            continue
        try:
            out.append(_rating(raw, f"{path}: line {n}", items))
        except HECGError as exc:
            problems.append(str(exc))
    return out, problems


def rating_files(ratings_dir: str | os.PathLike[str]) -> list[Path]:
    """The raters' files of a campaign's ``ratings/`` folder, by name."""
    d = Path(ratings_dir)
    if not d.is_dir():
        return []
    return sorted(p for p in d.iterdir() if p.suffix == ".jsonl" and not p.name.startswith(".")
                  and p.is_file())


def latest(ratings: list[Rating]) -> dict[str, Rating]:
    """Each item's latest rating (a later one supersedes)."""
    out: dict[str, Rating] = {}
    for r in ratings:
        out[r.item] = r
    return out


def first_unrated(item_ids: list[str], ratings: list[Rating]) -> int:
    """The index of the first item without a rating (``len(item_ids)`` when all are).

    >>> first_unrated(["a", "b", "c"], [Rating("a", "sensible", rater="x")])
    1
    """
    done = {r.item for r in ratings}
    return next((i for i, iid in enumerate(item_ids) if iid not in done), len(item_ids))


__all__ = ["FORMAT", "Rating", "VERDICTS", "VERDICT_TEXT", "append_rating", "check_rater",
           "first_unrated", "latest", "rating_files", "ratings_path", "read_ratings"]
