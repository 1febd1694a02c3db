"""The report of a rating campaign: each method's semantic consistency, and agreement.

Semantic consistency (paper section 4, Tables 4-5: "whether the selected transitions align
with commonsense expectations as judged by human evaluators") is the share of a method's
items judged sensible. The item is the unit: an item's score is the share of the raters who
judged it (said *sensible* or *not sensible*; *cannot tell* is no judgement) that said
*sensible*, each rater's latest verdict counting; a method's consistency is the mean score
of its judged items.

Interval
    Wilson's 95 % score interval (``statsmodels.stats.proportion.proportion_confint``,
    ``method="wilson"``) of the mean item score over the judged items. With one rater the
    scores are 0 or 1 and this is Wilson's interval itself; with several, a score is a
    share in [0, 1] whose variance is at most p (1 - p), so the interval is conservative.

Difference from ``full``
    The items of two methods are different decision points of different sessions: nothing
    pairs them, so the test is unpaired. It is a two-sided permutation test of the
    difference of the mean item scores (``scipy.stats.permutation_test``,
    ``permutation_type="independent"``, 9999 resamples, a fixed random state so a report is
    reproducible): it exchanges items between the two methods under the null hypothesis that
    the method does not matter, so it keeps the item as the unit (the verdicts of several
    raters on one item are not independent), needs no normal approximation at a few dozen
    items, and reads shares as well as 0/1 scores, where a two-proportion z test would
    need one 0/1 outcome per item.

Every output names each rater and marks the scripted ones (:mod:`~hecg.research.rating.scripted`);
a figure from scripted raters only is labelled so.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hecg.core.policy import VARIANTS
from hecg.research.rating.agreement import agreement, pairwise
from hecg.research.rating.campaign import RATINGS, Campaign, read_campaign
from hecg.research.rating.ratings_file import Rating, latest, rating_files, read_ratings

FORMAT = "hecg-ratings-report"
VERSION = 1
BASELINE = "full"
N_RESAMPLES = 9999
TEST = ("two-sided permutation test of the difference of mean item scores (items "
        "unpaired, 9999 resamples)")
INTERVAL = "Wilson 95 % score interval over the judged items"


@dataclass
class RaterInfo:
    name: str
    scripted: bool
    rules: str | None
    ratings: int = 0
    items: int = 0

    @property
    def label(self) -> str:
        return f"{self.name} (scripted)" if self.scripted else self.name


@dataclass
class Ratings:
    """Every rater's readable ratings of a campaign and the problems of the unreadable."""

    by_rater: dict[str, list[Rating]] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)


def collect(campaign: Campaign) -> Ratings:
    """Read ``CAMPAIGN/ratings/*.jsonl``: each file one rater (named by the file), each
    damaged line one problem, every other line kept."""
    out = Ratings()
    ids = {i.id for i in campaign.items}
    for path in rating_files(campaign.folder / RATINGS):
        rs, problems = read_ratings(path, ids)
        keep = []
        for n, r in enumerate(rs):
            if r.rater != path.stem:
                out.problems.append(f"{path}: rating {n + 1}: rater {r.rater!r} in the file "
                                    f"of {path.stem!r} (left out)")
            else:
                keep.append(r)
        out.problems.extend(problems)
        if keep:
            out.by_rater[path.stem] = keep
    return out


def _wilson(total: float, n: int) -> tuple[float, float] | None:
    from statsmodels.stats.proportion import proportion_confint

    if n == 0:
        return None
    lo, hi = proportion_confint(total, n, alpha=0.05, method="wilson")
    return float(lo), float(hi)


def permutation_p(a: list[float], b: list[float]) -> float | None:
    """Two-sided permutation p-value of ``mean(a) - mean(b)`` (unpaired).

    >>> permutation_p([1.0] * 30, [0.0] * 30) < 0.001
    True
    >>> permutation_p([1.0, 0.0], [1.0, 0.0])
    1.0
    """
    import numpy as np
    from scipy.stats import permutation_test

    if len(a) < 2 or len(b) < 2:    # too few items to exchange
        return None
    if len(set(a) | set(b)) == 1:
        return 1.0
    res = permutation_test((np.asarray(a), np.asarray(b)),
                           lambda x, y, axis: np.mean(x, axis=axis) - np.mean(y, axis=axis),
                           permutation_type="independent", vectorized=True,
                           n_resamples=N_RESAMPLES, alternative="two-sided", random_state=0)
    return float(min(1.0, res.pvalue))


def _order(methods: Iterable[str]) -> list[str]:
    ms = set(methods)
    known = [v for v in ("full", *VARIANTS) if v in ms]
    return list(dict.fromkeys(known + sorted(ms - set(known))))


def report(folder: str | Path) -> dict[str, Any]:
    """The report of the campaign in ``folder`` as a JSON-ready dict (see the module)."""
    campaign = read_campaign(folder)
    got = collect(campaign)
    last = {r: latest(rs) for r, rs in got.by_rater.items()}
    raters = []
    for name, rs in sorted(got.by_rater.items()):
        scripted = any(r.scripted for r in rs)
        rules = next((r.rules for r in reversed(rs) if r.rules), None)
        raters.append(RaterInfo(name, scripted, rules, len(rs), len(last[name])))
    scripted = {r.name for r in raters if r.scripted}
    scores: dict[str, list[float]] = {}
    methods: dict[str, dict[str, Any]] = {}
    for m in _order(campaign.key.values()):
        ids = [i.id for i in campaign.items if campaign.key[i.id] == m]
        s, who, cannot = [], set(), 0
        for iid in ids:
            vs = [(r, last[r][iid].verdict) for r in last if iid in last[r]]
            who |= {r for r, _ in vs}
            judged = [v for _, v in vs if v != "cannot_tell"]
            cannot += sum(1 for _, v in vs if v == "cannot_tell")
            if judged:
                s.append(sum(v == "sensible" for v in judged) / len(judged))
        scores[m] = s
        ci = _wilson(sum(s), len(s))
        methods[m] = {"items": len(ids), "judged_items": len(s),
                      "consistency": sum(s) / len(s) if s else None,
                      "ci95": list(ci) if ci else None, "cannot_tell": cannot,
                      "raters": sorted(who), "raters_scripted": sorted(who & scripted)}
    for m, row in methods.items():
        if m == BASELINE or BASELINE not in methods or row["consistency"] is None \
                or methods[BASELINE]["consistency"] is None:
            row["diff_vs_full"], row["p_vs_full"] = None, None
            continue
        row["diff_vs_full"] = row["consistency"] - methods[BASELINE]["consistency"]
        row["p_vs_full"] = permutation_p(scores[m], scores[BASELINE])
    verdicts = {r: {i: x.verdict for i, x in d.items()} for r, d in last.items()}
    everyone = agreement(verdicts) if verdicts else None
    pairs = pairwise(verdicts)
    all_scripted = bool(raters) and len(scripted) == len(raters)
    return {"format": FORMAT, "version": VERSION, "campaign": str(campaign.folder),
            "items": len(campaign.items), "baseline": BASELINE, "interval": INTERVAL,
            "test": TEST, "methods": methods,
            "raters": [{"name": r.name, "scripted": r.scripted, "rules": r.rules,
                        "ratings": r.ratings, "items": r.items} for r in raters],
            "scripted": bool(scripted), "all_scripted": all_scripted,
            "label": label(all_scripted, bool(scripted)),
            "agreement": everyone, "pairs": pairs, "problems": got.problems}


def load_report(path: str | Path) -> dict[str, Any]:
    """A report written by ``hecg rate report --json`` (what ``hecg bench --ratings`` reads).

    Raises
    ------
    CampaignError
        Not such a report, or one whose methods are not readable.
    """
    from hecg.exceptions import CampaignError
    from hecg.io import safeio

    doc = safeio.load(path, kind="campaign", error=CampaignError)
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise CampaignError(f"{path}: not a ratings report (hecg rate report --json)")
    if not isinstance(doc.get("methods"), dict) or not all(
            isinstance(v, dict) for v in doc["methods"].values()):
        raise CampaignError(f"{path}: the report's methods are not readable")
    return doc


def label(all_scripted: bool, any_scripted: bool) -> str:
    """How a figure from these raters is labelled.

    >>> label(True, True), label(False, True), label(False, False)
    ('scripted raters', 'human and scripted raters', 'human raters')
    """
    if all_scripted:
        return "scripted raters"
    return "human and scripted raters" if any_scripted else "human raters"


# -- rendering ---------------------------------------------------------------------------------
def _num(x: Any, fmt: str = ".3f") -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return format(x, fmt)


def tables(rep: dict[str, Any]) -> list:
    """The report as rich tables: consistency per method, agreement, and raters."""
    from rich.table import Table

    from hecg.io.termtext import text

    lab = rep["label"]
    t = Table(title=f"Semantic consistency by method ({lab})",
              caption=f"{rep['interval']}; vs {rep['baseline']}: {rep['test']}")
    for h in ("method", "items", "judged", "consistency", "95% CI", f"diff vs {rep['baseline']}",
              "p", "cannot tell", "raters"):
        t.add_column(h, justify="left" if h in ("method", "raters") else "right")
    scripted = {r["name"] for r in rep["raters"] if r["scripted"]}
    for m, row in rep["methods"].items():
        ci = row["ci95"]
        who = ", ".join(f"{r} (scripted)" if r in scripted else r for r in row["raters"])
        t.add_row(text(m), str(row["items"]), str(row["judged_items"]),
                  _num(row["consistency"]), f"[{_num(ci[0])}, {_num(ci[1])}]" if ci else "-",
                  _num(row.get("diff_vs_full"), "+.3f"), _num(row.get("p_vs_full")),
                  str(row["cannot_tell"]), text(f"{len(row['raters'])}: {who}"))
    g = Table(title=f"Agreement between raters ({lab}; nominal: sensible, not sensible, "
                    "cannot tell)")
    for h in ("raters", "Krippendorff's alpha", "items", "Fleiss' kappa", "items"):
        g.add_column(h, justify="left" if h == "raters" else "right")
    rows = ([rep["agreement"]] if rep["agreement"] and len(rep["raters"]) > 2 else []) + \
        rep["pairs"]
    for a in rows:
        names = " + ".join(f"{r} (scripted)" if r in scripted else r for r in a["raters"])
        g.add_row(text(names), _num(a["alpha"]), str(a["items_alpha"]), _num(a["kappa"]),
                  str(a["items_kappa"]))
    r = Table(title="Raters")
    for h in ("rater", "kind", "ratings", "items", "rules"):
        r.add_column(h)
    for x in rep["raters"]:
        r.add_row(text(x["name"]), "scripted" if x["scripted"] else "human", str(x["ratings"]),
                  str(x["items"]), text(x["rules"] or "-"))
    return [t, g, r]


__all__ = ["BASELINE", "FORMAT", "Ratings", "collect", "label", "load_report", "permutation_p",
           "report", "tables"]
