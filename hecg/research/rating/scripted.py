"""A scripted rater: verdicts by rules stated in a commented TOML file.

A scripted rater reads only what a person rating the campaign sees (the item: never the
key), so its figures are those of a rater with stated, checkable common sense: a first
figure and a test bench, never a stand-in for human raters. Every rating it writes is
marked ``scripted``, with its rules file's name and hash, and the report says so in every
output.

The file has a ``[rater]`` table (``description``, ``default`` verdict for an item no rule
matches) and ``[[rule]]`` tables, read in order; the first rule whose conditions all hold
gives its ``verdict`` (``sensible``, ``not_sensible`` or ``cannot_tell``) and ``why``
(written as the rating's comment). Conditions (each optional; lists match any member):

``kind``
    ``decision`` (a failed step's recovery) or ``answer`` (an L4 answer).
``taken``
    what the option taken does: a handler (``retry``, ``wait_retry``, ``reposition``,
    ``refind``, ``reroute``, ``alternative``, ``repair_precondition``, ``replan``,
    ``human``, ``nominal``) or an answer (``retry``, ``skip``, ``alternative``, ``replan``,
    ``abort``).
``error`` / ``severity``
    the error matrix's type (``Timeout``, ``HardwareFault``...) / severity (``low``...).
``repeats_at_least`` / ``repeats_at_most``
    how many times the action had already failed the same way at this step.
``observed_has``
    words of what was observed (any of them, ignoring case).
``offered``
    handlers of which at least one is among the options not taken.

Examples
--------
>>> from hecg.research.rating.items import Item
>>> rules = parse_rules('''
... [rater]
... default = "cannot_tell"
... [[rule]]
... why = "a third try of the same failure"
... taken = ["retry"]
... repeats_at_least = 2
... verdict = "not_sensible"
... ''', "t.toml")
>>> it = Item("i1", "decision", "t", [], "[GRAB] <cup> (1)", "status failed",
...           "Timeout (severity low, correction level L1)",
...           [{"option": "A", "text": "try the same action again", "handler": "retry"}],
...           "A", repeats=2)
>>> rules.rate(it)
('not_sensible', 'a third try of the same failure')
"""

from __future__ import annotations

import hashlib
import os
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hecg.exceptions import CampaignError
from hecg.io import safeio
from hecg.io.records import short
from hecg.research.rating.items import KINDS, Item
from hecg.research.rating.ratings_file import VERDICTS, Rating, check_rater

PREFIX = "script:"
SHIPPED = Path(__file__).resolve().parents[2] / "data" / "raters"
LISTS = ("kind", "taken", "error", "severity", "observed_has", "offered")
INTS = ("repeats_at_least", "repeats_at_most")
_CLASS = re.compile(r"^(?P<type>\S+)(?: \(severity (?P<severity>[^,]+),)?")


@dataclass
class Rule:
    """One stated rule: conditions, a verdict and why."""

    verdict: str
    why: str
    when: dict[str, Any] = field(default_factory=dict)

    def holds(self, item: Item) -> bool:
        m = _CLASS.match(item.error_class)
        error = m.group("type") if m else item.error_class
        severity = (m.group("severity") if m else None) or ""
        taken = item.taken_option.get("handler", "")
        others = {o.get("handler", "") for o in item.options if o["option"] != item.taken}
        w = self.when
        checks = [
            ("kind", lambda v: item.kind in v),
            ("taken", lambda v: taken in v),
            ("error", lambda v: error in v),
            ("severity", lambda v: severity in v),
            ("observed_has", lambda v: any(s.lower() in item.observed.lower() for s in v)),
            ("offered", lambda v: bool(others & set(v))),
            ("repeats_at_least", lambda v: item.repeats >= v),
            ("repeats_at_most", lambda v: item.repeats <= v),
        ]
        return all(test(w[name]) for name, test in checks if name in w)


@dataclass
class Rules:
    """A scripted rater's rules file, read."""

    name: str
    path: Path
    sha256: str
    description: str
    default: str
    rules: list[Rule]

    @property
    def rater(self) -> str:
        """The rater's name: ``script-<file stem>``."""
        return check_rater(f"script-{self.name}")

    @property
    def stamp(self) -> str:
        """What each rating records of the rules: file name and hash."""
        return f"{self.path.name} sha256:{self.sha256[:16]}"

    def rate(self, item: Item) -> tuple[str, str]:
        """``(verdict, why)`` of the first rule that holds (the default when none)."""
        for r in self.rules:
            if r.holds(item):
                return r.verdict, r.why
        return self.default, "no rule applies"

    def rating(self, item: Item) -> Rating:
        verdict, why = self.rate(item)
        return Rating(item.id, verdict, comment=why, rater=self.rater, scripted=True,
                      rules=self.stamp)


def _verdict(v: Any, where: str) -> str:
    if v not in VERDICTS:
        raise CampaignError(f"{where}: verdict must be one of {', '.join(VERDICTS)}, not "
                            f"{short(repr(v))}")
    return v


def parse_rules(text: str, path: str | os.PathLike[str]) -> Rules:
    """Read a rules file's text (``path`` names it in messages and gives the rater's name).

    Raises
    ------
    CampaignError
        Not TOML, an unknown condition, a condition of the wrong kind, an unknown verdict.
    """
    path = Path(path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CampaignError(f"{path}: not a TOML file ({exc})") from None
    head = data.get("rater", {})
    if not isinstance(head, dict):
        raise CampaignError(f"{path}: [rater] must be a table")
    unknown = [k for k in data if k not in ("rater", "rule")]
    if unknown:
        raise CampaignError(f"{path}: unknown table {short(unknown[0])!r} (use [rater] and "
                            "[[rule]])")
    default = _verdict(head.get("default", "cannot_tell"), f"{path}: [rater] default")
    raw = data.get("rule", [])
    if not isinstance(raw, list):
        raise CampaignError(f"{path}: rules are [[rule]] tables")
    rules = []
    for n, r in enumerate(raw, start=1):
        where = f"{path}: rule {n}"
        if not isinstance(r, dict):
            raise CampaignError(f"{where}: must be a table")
        when: dict[str, Any] = {}
        for k, v in r.items():
            if k in ("verdict", "why"):
                continue
            if k in LISTS:
                v = [v] if isinstance(v, str) else v
                if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
                    raise CampaignError(f"{where}: {k} must be a text or a list of texts")
                if k == "kind" and any(x not in KINDS for x in v):
                    raise CampaignError(f"{where}: kind must be among {', '.join(KINDS)}")
            elif k in INTS:
                if not isinstance(v, int) or isinstance(v, bool) or v < 0:
                    raise CampaignError(f"{where}: {k} must be a whole number >= 0")
            else:
                raise CampaignError(f"{where}: unknown condition {short(k)!r} (known: "
                                    f"{', '.join(LISTS + INTS)})")
            when[k] = v
        why = r.get("why", "")
        if not isinstance(why, str):
            raise CampaignError(f"{where}: why must be a text")
        rules.append(Rule(_verdict(r.get("verdict"), where), why, when))
    desc = head.get("description", "")
    return Rules(path.stem, path, hashlib.sha256(text.encode("utf-8")).hexdigest(),
                 desc if isinstance(desc, str) else "", default, rules)


def load_rules(spec: str) -> Rules:
    """The rules of ``script:FILE.toml`` (or of ``FILE.toml``); a bare name (``script:
    common_sense``) is a shipped file of ``hecg/data/raters``."""
    name = spec.removeprefix(PREFIX)
    path = Path(name)
    if not path.exists() and not path.suffix and (SHIPPED / f"{name}.toml").is_file():
        path = SHIPPED / f"{name}.toml"
    if not path.is_file():
        raise CampaignError(f"no such rules file: {path}")
    text = safeio.read_text(path, kind="rater rules", error=CampaignError)
    return parse_rules(text, path)


def is_scripted(rater: str) -> bool:
    return rater.startswith(PREFIX)


def rate_campaign(folder: str | os.PathLike[str], spec: str) -> tuple[str, int]:
    """Rate every item of the campaign in ``folder`` that this scripted rater has not rated
    yet (so a second run adds nothing); return the rater's name and how many it rated."""
    from hecg.research.rating.campaign import RATINGS, read_items
    from hecg.research.rating.ratings_file import append_rating, ratings_path, read_ratings

    rules = load_rules(spec)
    items = read_items(folder)
    ratings_dir = Path(folder) / RATINGS
    path = ratings_path(ratings_dir, rules.rater)
    done = {r.item for r in read_ratings(path)[0]} if path.exists() else set()
    n = 0
    for item in items:
        if item.id not in done:
            append_rating(ratings_dir, rules.rating(item))
            n += 1
    return rules.rater, n


__all__ = ["PREFIX", "Rule", "Rules", "is_scripted", "load_rules", "parse_rules",
           "rate_campaign"]
