"""Agreement between raters: Krippendorff's alpha and Fleiss' kappa, from their libraries.

The verdicts are nominal: ``sensible``, ``not_sensible`` and ``cannot_tell`` are three
categories (saying *cannot tell* where another rater judged is a disagreement). Each rater's
latest verdict on an item counts.

* Krippendorff's alpha (the ``krippendorff`` package, ``level_of_measurement="nominal"``)
  reads every item that at least two of the raters judged: missing verdicts are allowed.
* Fleiss' kappa (``statsmodels.stats.inter_rater.fleiss_kappa`` over
  ``aggregate_raters``) needs the same number of verdicts on every item: it reads the items
  that every one of the raters judged.

Both are given for all raters together and for each pair of raters. A figure that is not
defined (fewer than two raters or items, or a single category used by everyone: no variance
to agree on) is ``None`` with the reason.

Examples
--------
>>> r = {"a": {"1": "sensible", "2": "not_sensible", "3": "sensible", "4": "sensible"},
...      "b": {"1": "sensible", "2": "not_sensible", "3": "not_sensible", "4": "sensible"}}
>>> g = agreement(r)
>>> round(g["alpha"], 4), round(g["kappa"], 4), g["items_alpha"], g["items_kappa"]
(0.5333, 0.4667, 4, 4)
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Mapping
from typing import Any

from hecg.research.rating.ratings_file import VERDICTS

CODES = {v: i for i, v in enumerate(VERDICTS)}


def _alpha(by_rater: Mapping[str, Mapping[str, str]], raters: list[str]
           ) -> tuple[float | None, int, str | None]:
    import krippendorff
    import numpy as np

    items = sorted({i for r in raters for i in by_rater[r]})
    items = [i for i in items if sum(i in by_rater[r] for r in raters) >= 2]
    if len(raters) < 2 or not items:
        return None, len(items), "needs two raters judging the same items"
    data = np.full((len(raters), len(items)), np.nan)
    for a, r in enumerate(raters):
        for b, i in enumerate(items):
            v = by_rater[r].get(i)
            if v is not None:
                data[a, b] = CODES[v]
    if len(set(data[~np.isnan(data)].tolist())) < 2:
        return None, len(items), "every verdict is the same (no variance to agree on)"
    return float(krippendorff.alpha(reliability_data=data, level_of_measurement="nominal")), \
        len(items), None


def _kappa(by_rater: Mapping[str, Mapping[str, str]], raters: list[str]
           ) -> tuple[float | None, int, str | None]:
    import numpy as np
    from statsmodels.stats.inter_rater import aggregate_raters, fleiss_kappa

    items = sorted(set.intersection(*(set(by_rater[r]) for r in raters))) if raters else []
    if len(raters) < 2 or not items:
        return None, len(items), "needs two raters judging the same items"
    data = np.array([[CODES[by_rater[r][i]] for r in raters] for i in items], dtype=int)
    table, _ = aggregate_raters(data, n_cat=len(VERDICTS))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        k = float(fleiss_kappa(table, method="fleiss"))
    if not math.isfinite(k):
        return None, len(items), "every verdict is the same (no variance to agree on)"
    return k, len(items), None


def agreement(by_rater: Mapping[str, Mapping[str, str]],
              raters: list[str] | None = None) -> dict[str, Any]:
    """Alpha and kappa of ``raters`` (default: all) over their latest verdicts
    (``by_rater``: rater -> item -> verdict)."""
    raters = sorted(by_rater) if raters is None else list(raters)
    alpha, n_a, why_a = _alpha(by_rater, raters)
    kappa, n_k, why_k = _kappa(by_rater, raters)
    out: dict[str, Any] = {"raters": raters, "alpha": alpha, "items_alpha": n_a,
                           "kappa": kappa, "items_kappa": n_k}
    notes = [f"alpha: {why_a}"] * (why_a is not None) + [f"kappa: {why_k}"] * (why_k is not None)
    if notes:
        out["notes"] = notes
    return out


def pairwise(by_rater: Mapping[str, Mapping[str, str]]) -> list[dict[str, Any]]:
    """:func:`agreement` of every pair of raters."""
    return [agreement(by_rater, list(p)) for p in itertools.combinations(sorted(by_rater), 2)]


__all__ = ["CODES", "agreement", "pairwise"]
