"""Statistics that tell bench variants apart: bootstrap confidence intervals over tasks,
paired tests of a variant against ``full``, and the calibration of the error matrix
classifier (EMC).

Every test and interval comes from :mod:`scipy.stats` (imported when first needed):

* :func:`ci95` -- a 95 % bootstrap interval (``scipy.stats.bootstrap``) that resamples
  *tasks*: each task's episodes are first averaged over seeds, then the tasks are resampled.
* :func:`paired` -- each episode of a variant matched with the ``full`` episode of the same
  task, seed, fault rate, threshold scale and plan source:

  - goal SR and autonomous goal SR: McNemar's exact test (``scipy.stats.binomtest`` on the
    discordant pairs);
  - TSR (the per-episode goal ratio of :func:`hecg.research.metrics.tsr`): the exact sign test on
    the pairs whose ratios differ (``binomtest`` again; it is McNemar's exact test when the
    ratios are 0 or 1);
  - recovery steps: Wilcoxon's signed-rank test (``scipy.stats.wilcoxon``,
    ``zero_method="zsplit"``).

* :func:`expected_calibration_error` -- the EMC's confidence against its accuracy.

>>> ci95({"a": [1.0, 1.0], "b": [0.0, 1.0], "c": [0.0, 0.0]}, n_resamples=500)[0] < 0.5
True
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

from hecg.records.episode_result import EpisodeResult, label

#: the fields that match an episode with its ``full`` counterpart
PAIR_KEY = ("task_id", "seed", "fault_rate", "threshold_scale", "plan_source")
#: the tests :func:`paired` uses, by metric (what a report names)
PAIRED_TESTS = {"tsr": "exact sign test", "goal_sr": "McNemar exact",
                "autonomous_goal_sr": "McNemar exact",
                "recovery_steps": "Wilcoxon signed-rank (zsplit)"}
#: significance level and power of the minimum detectable differences
ALPHA, POWER = 0.05, 0.8
#: fewest discordant pairs, all one way, that a two-sided exact test at ``ALPHA`` can call
#: significant (2 / 2**6 = 0.031; 2 / 2**5 = 0.0625 is not)
MIN_DISCORDANT = 6


def _mean(x, axis=-1):
    import numpy as np

    return np.mean(x, axis=axis)


# ---------------------------------------------------------------------------------------------
# bootstrap intervals


def task_means(values_by_task: Mapping[Any, Iterable[float]]) -> list[float]:
    """Each task's values averaged (over its seeds); tasks without values are left out.

    >>> task_means({"a": [1, 0], "b": [1], "c": []})
    [0.5, 1.0]
    """
    out = []
    for vals in values_by_task.values():
        vals = [float(v) for v in vals]
        if vals:
            out.append(math.fsum(vals) / len(vals))
    return out


def ci95(values_by_task: Mapping[Any, Iterable[float]],
         statistic: Callable[..., Any] = _mean, seed: int = 0,
         n_resamples: int = 2000) -> list[float]:
    """A 95 % bootstrap confidence interval ``[lo, hi]`` of ``statistic`` over tasks.

    The unit resampled is the task: each task's episode values are averaged first (see
    :func:`task_means`), then ``scipy.stats.bootstrap`` resamples those task means with the
    BCa (bias-corrected and accelerated) method; where BCa gives no finite interval (too few
    distinct tasks for its jackknife), the percentile method is used. A degenerate input --
    a single task, or every task mean equal -- gives ``[x, x]``.

    Parameters
    ----------
    values_by_task : mapping
        task id -> that task's per-episode values (one per seed).
    statistic : callable
        ``statistic(sample, axis)`` as for ``scipy.stats.bootstrap`` (default: the mean).
    seed : int
        Seed of the resampling (the same input gives the same interval).
    n_resamples : int
        Bootstrap resamples.

    Returns
    -------
    list of float
        ``[lo, hi]``; ``[nan, nan]`` when no task has a value.

    Examples
    --------
    >>> ci95({"a": [0.5, 0.5]})
    [0.5, 0.5]
    >>> lo, hi = ci95({t: [float(t % 2)] for t in range(20)}, n_resamples=500)
    >>> 0.2 < lo < 0.5 < hi < 0.8
    True
    """
    import numpy as np
    from scipy import stats

    x = np.asarray(task_means(values_by_task), dtype=float)
    if x.size == 0:
        return [math.nan, math.nan]
    if statistic is _mean:
        point = math.fsum(x.tolist()) / x.size
        point = float(x[0]) if np.all(x == x[0]) else point   # [x, x], not x +- rounding
    else:
        point = float(statistic(x, axis=-1))
    if x.size == 1 or np.all(x == x[0]):
        return [point, point]
    for method in ("BCa", "percentile"):
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            res = stats.bootstrap((x,), statistic, n_resamples=n_resamples,
                                  confidence_level=0.95, method=method,
                                  random_state=np.random.default_rng(seed))
        lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
        if math.isfinite(lo) and math.isfinite(hi):
            return [lo, hi]
    return [point, point]


# ---------------------------------------------------------------------------------------------
# paired comparison against full


def _field(row: Any, name: str, default: Any = None) -> Any:
    if isinstance(row, Mapping):
        return row.get(name, default)
    return getattr(row, name, default)


def pair_key(row: Any) -> tuple:
    """What matches an episode with its ``full`` counterpart (see :data:`PAIR_KEY`); a bench
    row (dict) or an :class:`EpisodeResult` (threshold scale 1.0).

    >>> pair_key({"task_id": "27_2", "seed": 1, "fault_rate": 0.15, "plan_source": "gold"})
    ('27_2', 1, 0.15, 1.0, 'gold')
    """
    return (str(_field(row, "task_id")), _field(row, "seed"),
            float(_field(row, "fault_rate", 0.0)), float(_field(row, "threshold_scale", 1.0)),
            str(_field(row, "plan_source", "gold")))


def _result(row: Any) -> EpisodeResult:
    return row if isinstance(row, EpisodeResult) else EpisodeResult.from_json(row)


def episode_values(row: Any) -> dict[str, float]:
    """One episode's values of the compared metrics: ``tsr`` (its goal ratio, as in
    :func:`hecg.research.metrics.tsr`), ``goal_sr`` (1 when every goal is met), ``autonomous_goal_sr``
    (goals met with no L4 escalation) and ``recovery_steps``.

    >>> episode_values({"task_id": "t", "variant": "v", "seed": 0, "fault_rate": 0.0,
    ...                 "goal": {"ratio": 0.5, "success": False}, "state": "FAILED",
    ...                 "recovery_steps": 3})
    {'tsr': 0.5, 'goal_sr': 0.0, 'autonomous_goal_sr': 0.0, 'recovery_steps': 3.0}
    """
    r = _result(row)
    ok = r.goal_success
    return {"tsr": float(r.goal_ratio), "goal_sr": float(ok),
            "autonomous_goal_sr": float(ok and r.escalations == 0),
            "recovery_steps": float(r.recovery_steps)}


def match_pairs(full_rows: Iterable[Any], other_rows: Iterable[Any]) -> list[tuple[Any, Any]]:
    """``(full, other)`` episodes with the same :func:`pair_key`; a key seen more than once
    (a repeated run) is matched in order, and episodes without a counterpart are left out.

    >>> f = [{"task_id": "a", "seed": s, "fault_rate": 0.1} for s in (1, 2)]
    >>> o = [{"task_id": "a", "seed": s, "fault_rate": 0.1} for s in (2, 3)]
    >>> [(x["seed"], y["seed"]) for x, y in match_pairs(f, o)]
    [(2, 2)]
    """
    by_key: dict[tuple, list[Any]] = {}
    for r in full_rows:
        by_key.setdefault(pair_key(r), []).append(r)
    used: dict[tuple, int] = {}
    out = []
    for r in other_rows:
        k = pair_key(r)
        i = used.get(k, 0)
        if i < len(by_key.get(k, ())):
            out.append((by_key[k][i], r))
            used[k] = i + 1
    return out


def _z_sum() -> float:
    from scipy.stats import norm

    return float(norm.ppf(1 - ALPHA / 2) + norm.ppf(POWER))


def sign_test(diffs: Sequence[float]) -> float:
    """Two-sided exact sign test of paired differences: ``binomtest`` of the positive ones
    among the non-zero ones; with 0/1 values it is McNemar's exact test. ``1.0`` when no
    difference is non-zero.

    >>> sign_test([1] * 10) == 2 / 1024
    True
    >>> sign_test([0, 0, 0])
    1.0
    """
    from scipy.stats import binomtest

    up = sum(d > 0 for d in diffs)
    down = sum(d < 0 for d in diffs)
    if up + down == 0:
        return 1.0
    return min(1.0, float(binomtest(up, up + down, 0.5).pvalue))


def signed_rank_test(diffs: Sequence[float]) -> float:
    """Two-sided Wilcoxon signed-rank test of paired differences (``scipy.stats.wilcoxon``,
    zeros split between the ranks, ``zero_method="zsplit"``). ``1.0`` when every difference
    is 0.

    >>> round(signed_rank_test([1, 2, 3, 4, 5, 6]), 4)
    0.0312
    >>> signed_rank_test([0, 0])
    1.0
    """
    import numpy as np
    from scipy.stats import wilcoxon

    d = np.asarray(diffs, dtype=float)
    if d.size == 0 or np.all(d == 0):
        return 1.0
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        p = float(wilcoxon(d, zero_method="zsplit").pvalue)
    return min(1.0, p) if math.isfinite(p) else 1.0


def mde_mean(diffs: Sequence[float]) -> float | None:
    r"""Minimum detectable mean paired difference at ``ALPHA`` = 0.05 (two-sided) and power
    0.8, from the observed spread:

    .. math:: \mathrm{MDE} = (z_{0.975} + z_{0.8})\,\frac{s_d}{\sqrt{n}}

    with :math:`s_d` the sample standard deviation of the :math:`n` paired differences.
    ``None`` with fewer than two pairs; ``0.0`` when the differences do not vary.

    >>> round(mde_mean([0, 2] * 8), 3)  # s_d = 1.033, n = 16
    0.723
    """
    n = len(diffs)
    if n < 2:
        return None
    m = math.fsum(diffs) / n
    sd = math.sqrt(math.fsum((d - m) ** 2 for d in diffs) / (n - 1))
    return _z_sum() * sd / math.sqrt(n)


def mde_proportion(diffs: Sequence[float]) -> float | None:
    r"""Minimum detectable difference of two paired success rates (McNemar's test) at
    ``ALPHA`` = 0.05 and power 0.8, from the observed discordance:

    .. math:: \mathrm{MDE} = \max\!\left((z_{0.975} + z_{0.8})\sqrt{\frac{p_{disc}}{n}},
       \ \frac{6}{n}\right)

    with :math:`p_{disc}` the share of the :math:`n` pairs that disagree, and at most 1.
    The floor :math:`6/n` is what the exact test needs at the least: six discordant pairs
    all one way (:data:`MIN_DISCORDANT`). ``None`` with fewer than six pairs, where no
    difference can be significant.

    >>> round(mde_proportion([1, -1] + [0] * 98), 3)  # p_disc = 0.02, n = 100
    0.06
    >>> round(mde_proportion([1] * 20 + [0] * 80), 3)
    0.125
    >>> mde_proportion([1, 1, 1, 1, 1, 1]), mde_proportion([1, 1, 1]) is None
    (1.0, True)
    """
    n = len(diffs)
    if n < MIN_DISCORDANT:
        return None
    disc = sum(d != 0 for d in diffs) / n
    return min(1.0, max(_z_sum() * math.sqrt(disc / n), MIN_DISCORDANT / n))


def paired(full_rows: Iterable[Any], other_rows: Iterable[Any]) -> dict[str, Any]:
    """A variant against ``full`` over the episodes they share (see :func:`match_pairs`).

    For each metric ``m`` of ``tsr, goal_sr, autonomous_goal_sr, recovery_steps``:
    ``delta_m`` (mean of other minus full), ``p_m`` (two-sided p-value of the test in
    :data:`PAIRED_TESTS`) and ``mde_m`` (the smallest difference this many pairs could
    detect: :func:`mde_proportion` for the success rates, :func:`mde_mean` for TSR and
    recovery steps; ``None`` where too few pairs); and ``n_pairs``. Without pairs every
    other value is ``None``.

    Parameters
    ----------
    full_rows, other_rows : iterable
        Bench rows (dicts, as in the results file) or :class:`EpisodeResult` objects.

    Examples
    --------
    >>> def row(seed, ok):
    ...     return {"task_id": "t", "variant": "v", "seed": seed, "fault_rate": 0.1,
    ...             "goal": {"ratio": float(ok), "success": ok}, "state": "DONE"}
    >>> p = paired([row(s, True) for s in range(10)], [row(s, False) for s in range(10)])
    >>> p["n_pairs"], p["delta_goal_sr"], p["p_goal_sr"] == 2 / 1024
    (10, -1.0, True)
    """
    pairs = match_pairs(full_rows, other_rows)
    out: dict[str, Any] = {"n_pairs": len(pairs)}
    vals = [(episode_values(f), episode_values(o)) for f, o in pairs]
    for m, test in (("tsr", sign_test), ("goal_sr", sign_test),
                    ("autonomous_goal_sr", sign_test), ("recovery_steps", signed_rank_test)):
        diffs = [o[m] - f[m] for f, o in vals]
        if not diffs:
            out.update({f"delta_{m}": None, f"p_{m}": None, f"mde_{m}": None})
            continue
        mde = mde_proportion if m.endswith("goal_sr") else mde_mean
        out[f"delta_{m}"] = math.fsum(diffs) / len(diffs)
        out[f"p_{m}"] = test(diffs)
        out[f"mde_{m}"] = mde(diffs)
    return out


# ---------------------------------------------------------------------------------------------
# calibration


def expected_calibration_error(pairs: Iterable[tuple[Any, Any]], confidences: Iterable[float],
                               bins: int = 10) -> float | None:
    r"""Expected calibration error of the EMC.

    .. math:: \mathrm{ECE} = \sum_{b=1}^{B} \frac{|b|}{N}\,
       \left|\mathrm{acc}(b) - \mathrm{conf}(b)\right|

    Each ``(truth, predicted)`` pair is put, by its confidence, into one of ``bins``
    equal-width bins of ``[0, 1]`` (a confidence of 1.0 into the last); ``acc(b)`` is the
    share of correct predictions in the bin, ``conf(b)`` the mean confidence. ``None``
    without pairs.

    Raises
    ------
    ValueError
        When there are not as many confidences as pairs, or ``bins < 1``.

    Examples
    --------
    >>> pairs = [("Timeout", "Timeout")] * 3 + [("Timeout", "CollisionDetected")]
    >>> expected_calibration_error(pairs, [1.0] * 4)   # 75 % right, 100 % sure
    0.25
    >>> expected_calibration_error(pairs, [0.75] * 4)
    0.0
    >>> expected_calibration_error([], []) is None
    True
    """
    pairs = [(label(t), label(p)) for t, p in pairs]
    conf = [min(1.0, max(0.0, float(c))) for c in confidences]
    if len(conf) != len(pairs):
        raise ValueError(f"{len(pairs)} EMC pairs but {len(conf)} confidences")
    if bins < 1:
        raise ValueError("bins must be at least 1")
    if not pairs:
        return None
    acc: list[list[float]] = [[] for _ in range(bins)]
    cs: list[list[float]] = [[] for _ in range(bins)]
    for (t, p), c in zip(pairs, conf, strict=True):
        b = min(int(c * bins), bins - 1)
        acc[b].append(float(t == p))
        cs[b].append(c)
    n = len(pairs)
    return math.fsum(len(a) / n * abs(math.fsum(a) / len(a) - math.fsum(c) / len(c))
                     for a, c in zip(acc, cs, strict=True) if a)


def episode_confidences(r: EpisodeResult) -> list[float]:
    """One EMC confidence per ``emc_pairs`` entry of an episode: 1.0 where it gives none
    (or gives something that is not a number).

    >>> r = EpisodeResult("t", "v", 0, 0.3, {}, "DONE", emc_confidence=[0.6, "x"],
    ...                   emc_pairs=[("Timeout", "Timeout")] * 3)
    >>> episode_confidences(r)
    [0.6, 1.0, 1.0]
    """
    given = r.emc_confidence if isinstance(r.emc_confidence, list) else []
    given = [float(c) if isinstance(c, int | float) and not isinstance(c, bool)
             and math.isfinite(c) else 1.0 for c in given]
    return (given + [1.0] * len(r.emc_pairs))[: len(r.emc_pairs)]


def emc_ece(results: Iterable[EpisodeResult], bins: int = 10) -> float | None:
    """Expected calibration error of the EMC over the episodes' injected faults
    (:func:`expected_calibration_error` of ``emc_pairs`` and
    ``emc_confidence``; confidence 1.0 where a row gives none). ``None`` without pairs.

    >>> r = EpisodeResult("t", "v", 0, 0.3, {}, "DONE",
    ...                   emc_pairs=[("Timeout", "Timeout"), ("Timeout", "SensorFailure")])
    >>> emc_ece([r])
    0.5
    """
    results = list(results)
    pairs = [p for r in results for p in r.emc_pairs]
    conf = [c for r in results for c in episode_confidences(r)]
    return expected_calibration_error(pairs, conf, bins)


__all__ = ["PAIR_KEY", "PAIRED_TESTS", "ALPHA", "POWER", "MIN_DISCORDANT", "task_means", "ci95",
           "pair_key", "episode_values", "match_pairs", "sign_test", "signed_rank_test",
           "mde_mean", "mde_proportion", "paired", "expected_calibration_error",
           "episode_confidences", "emc_ece"]
