"""Statistics that tell bench variants apart: bootstrap confidence intervals over tasks,
paired tests of a variant against ``full``, and the calibration of the error matrix
classifier (EMC).

Every interval comes from :mod:`scipy.stats` (imported when first needed), every test is a
sign-flip permutation test of the mean difference (:func:`sign_flip_test`, exact where the
differences allow):

* :func:`ci95` -- a 95 % bootstrap interval (``scipy.stats.bootstrap``) that resamples
  *tasks*: each task's episodes are first averaged over seeds, then the tasks are resampled
  (with unequal episode counts, their sums and counts: the estimand stays the mean over
  episodes).
* :func:`paired` -- each episode of a variant matched with the ``full`` episode of the same
  task, seed, fault rate, threshold scale and plan source; for TSR (the per-episode goal
  ratio), goal SR, autonomous goal SR and recovery steps the mean difference and the
  p-value of the sign-flip test of that mean with the *task* as the unit (as the interval
  resamples; the episode-level p beside it), and the smallest difference the test could
  detect. :func:`holm` / :func:`correct_table` correct a table's p-values together.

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
PAIRED_TESTS = {m: "sign-flip permutation test of the mean, tasks as units"
                for m in ("tsr", "goal_sr", "autonomous_goal_sr", "recovery_steps")}
#: the metrics :func:`paired` compares
PAIRED_METRICS = ("tsr", "goal_sr", "autonomous_goal_sr", "recovery_steps")
#: the metrics of a printed table, whose p-values form one family for Holm's correction
TABLE_METRICS = ("tsr", "goal_sr", "recovery_steps")
#: how the p-values of one table are corrected (what a report names)
CORRECTION = "Holm over the tests of a table (its variants x TSR, goal SR, recovery steps)"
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
    BCa (bias-corrected and accelerated) method. Where tasks have unequal episode counts
    (with the default statistic) the estimand is still the mean over episodes, the point
    estimate the bench reports: the tasks are resampled with their sums and counts (a
    ratio estimator), so the point lies in its interval; where BCa gives no finite interval (too few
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
    counts = [len(list(v)) for v in values_by_task.values()]
    counts = [c for c in counts if c]
    if statistic is _mean and len(set(counts)) > 1:
        return _ci95_weighted(values_by_task, seed, n_resamples)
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


def _ratio(sums, counts, axis=-1):
    import numpy as np

    return np.sum(sums, axis=axis) / np.sum(counts, axis=axis)


def _ci95_weighted(values_by_task: Mapping[Any, Iterable[float]], seed: int,
                   n_resamples: int) -> list[float]:
    """The interval of the mean over episodes when tasks have unequal episode counts: the
    tasks are resampled, each with its sum and its count (a ratio estimator), so that the
    interval is of the same estimand as the point estimate (the mean over episodes)."""
    import numpy as np
    from scipy import stats

    rows = [[float(v) for v in vals] for vals in values_by_task.values()]
    rows = [r for r in rows if r]
    sums = np.array([math.fsum(r) for r in rows])
    counts = np.array([float(len(r)) for r in rows])
    point = float(math.fsum(sums.tolist()) / counts.sum())
    if np.all(sums / counts == sums[0] / counts[0]):
        return [point, point]
    for method in ("BCa", "percentile"):
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            res = stats.bootstrap((sums, counts), _ratio, paired=True,
                                  n_resamples=n_resamples, confidence_level=0.95,
                                  method=method, random_state=np.random.default_rng(seed))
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


def _finite(diffs: Sequence[float]):
    import numpy as np

    d = np.asarray(list(diffs), dtype=float)
    if d.size and not np.all(np.isfinite(d)):
        raise ValueError("paired differences must be finite numbers (a NaN or an infinity "
                         "was given)")
    return d


def sign_test(diffs: Sequence[float]) -> float:
    """Two-sided exact sign test of paired differences: ``binomtest`` of the positive ones
    among the non-zero ones; with 0/1 values it is McNemar's exact test. ``1.0`` when no
    difference is non-zero. It counts directions only: it is no test of the mean difference
    (see :func:`sign_flip_test`), and is kept for the counts it reports.

    >>> sign_test([1] * 10) == 2 / 1024
    True
    >>> sign_test([0, 0, 0])
    1.0
    """
    from scipy.stats import binomtest

    d = _finite(diffs)
    up, down = int((d > 0).sum()), int((d < 0).sum())
    if up + down == 0:
        return 1.0
    return min(1.0, float(binomtest(up, up + down, 0.5).pvalue))


#: the largest scale tried to put differences on an integer lattice (exact test by counting)
_LATTICE_MAX = 100_000
#: the largest lattice sum whose distribution is counted exactly
_LATTICE_SUM_MAX = 2_000_000
#: up to this many non-zero differences, every sign pattern is enumerated
_ENUMERATE_MAX = 18
#: sign patterns drawn where the test can be neither counted nor enumerated
SIGN_FLIPS = 100_000


def _lattice(a):
    """The smallest integer ``k`` that makes every ``a * k`` an integer, with the scaled
    values; ``None`` when none up to :data:`_LATTICE_MAX` does, or their sum is too large."""
    import numpy as np

    for lo in range(1, _LATTICE_MAX + 1, 2000):
        ks = np.arange(lo, min(lo + 2000, _LATTICE_MAX + 1), dtype=float)
        x = np.outer(ks, a)
        ok = np.all(np.abs(x - np.rint(x)) < 1e-7, axis=1)
        if ok.any():
            k = ks[int(np.argmax(ok))]
            ints = np.rint(a * k).astype(np.int64)
            return (int(k), ints) if ints.sum() <= _LATTICE_SUM_MAX else None
    return None


def sign_flip_test(diffs: Sequence[float], n_resamples: int = SIGN_FLIPS,
                   seed: int = 0) -> float:
    r"""Two-sided sign-flip permutation test of the mean of paired differences.

    Under the null hypothesis each difference is as likely to have either sign, so the
    observed sum :math:`T = \sum_i d_i` is compared with :math:`\sum_i s_i d_i` over the
    sign patterns :math:`s \in \{-1, 1\}^n`: :math:`p = P(|\sum_i s_i d_i| \ge |T|)`. The
    estimate it tests is the mean difference itself (so estimate and p never disagree in
    what they measure), and zero differences -- most of the pairs in a bench's ablations --
    neither count for nor against (no ``zsplit`` that dilutes the signal, no dropped ranks).
    With ``0/±1`` differences it is McNemar's exact test.

    The p-value is exact where it can be: differences on an integer lattice (counts, goal
    ratios with small denominators, their sums) have the distribution of their signed sum
    counted; up to 18 other non-zero ones are enumerated; otherwise ``n_resamples`` sign
    patterns are drawn (seeded), ``p = (1 + hits) / (1 + n_resamples)``.

    Parameters
    ----------
    diffs : sequence of float
        Paired differences (other minus full), per episode or per task.
    n_resamples, seed : int
        The drawn patterns, where the test is not exact.

    Returns
    -------
    float
        The p-value; ``1.0`` when every difference is 0.

    Raises
    ------
    ValueError
        When a difference is NaN or infinite.

    Examples
    --------
    >>> sign_flip_test([1] * 10 + [0] * 500) == 2 / 1024     # ten ties broken, one way
    True
    >>> sign_flip_test([1, 2, 3, 4, 5, -6]) == 28 / 64       # 28 of 64 patterns as far out
    True
    >>> sign_flip_test([0, 0])
    1.0
    """
    import numpy as np

    d = _finite(diffs)
    d = d[d != 0]
    if d.size == 0:
        return 1.0
    observed = abs(math.fsum(d.tolist()))
    a = np.abs(d)
    lattice = _lattice(a)
    if lattice is not None and lattice[1].size * int(lattice[1].sum()) <= 4e8:
        k, ints = lattice
        total = int(ints.sum())
        dist = np.zeros(total + 1)       # P(sum of the positive |d| = j), j = 0 .. total
        dist[0] = 1.0
        for x in ints.tolist():
            shifted = np.zeros_like(dist)
            shifted[x:] = dist[: total + 1 - x]
            dist = 0.5 * (dist + shifted)
        t = int(round(observed * k))
        signed = np.abs(2 * np.arange(total + 1) - total)     # |sum s_i |d_i|| by j
        return min(1.0, float(dist[signed >= t].sum()))
    tol = 1e-9 * max(1.0, float(a.sum()))
    if d.size <= _ENUMERATE_MAX:
        sums = np.zeros(1)
        for x in a.tolist():
            sums = np.concatenate([sums + x, sums - x])
        return min(1.0, float(np.mean(np.abs(sums) >= observed - tol)))
    rng = np.random.default_rng(seed)
    hits, left = 0, n_resamples
    while left:
        n = min(left, max(1, 2_000_000 // d.size))
        signs = rng.integers(0, 2, size=(n, d.size), dtype=np.int8) * 2 - 1
        hits += int((np.abs(signs @ a) >= observed - tol).sum())
        left -= n
    return (1 + hits) / (1 + n_resamples)


def signed_rank_test(diffs: Sequence[float]) -> float:
    """Two-sided Wilcoxon signed-rank test of paired differences (``scipy.stats.wilcoxon``
    with ``zero_method="wilcox"``: zero differences are dropped before ranking, which fits
    ties at zero; ``zsplit`` would count them half for each side and bias the test toward
    "no difference" when most pairs are equal). ``1.0`` when every difference is 0.

    Not what :func:`paired` uses (a test of the median of the Walsh averages, not of the
    mean difference it reports); kept as a cross-check.

    >>> round(signed_rank_test([1, 2, 3, 4, 5, 6]), 4)
    0.0312
    >>> round(signed_rank_test([1] * 10 + [0] * 500), 4) < 0.01
    True
    >>> signed_rank_test([0, 0])
    1.0

    Raises
    ------
    ValueError
        When a difference is NaN or infinite (not a silent p = 1).
    """
    import numpy as np
    from scipy.stats import wilcoxon

    d = _finite(diffs)
    if d.size == 0 or np.all(d == 0):
        return 1.0
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        p = float(wilcoxon(d, zero_method="wilcox").pvalue)
    if not math.isfinite(p):
        raise ValueError("the signed-rank test gave no p-value for these differences")
    return min(1.0, p)


def mde_mean(diffs: Sequence[float]) -> float | None:
    r"""Minimum detectable mean paired difference at ``ALPHA`` = 0.05 (two-sided) and power
    0.8, from the observed spread:

    .. math:: \mathrm{MDE} = (z_{0.975} + z_{0.8})\,\frac{s_d}{\sqrt{n}}

    with :math:`s_d` the sample standard deviation of the :math:`n` paired differences: the
    normal approximation of the sign-flip test of the mean (:func:`sign_flip_test`).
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


def floor_power(n: int, rate: float) -> float:
    r"""The exact power of the discordance floor: the probability that ``n`` pairs, each
    discordant one way with probability ``rate`` (and never the other way), give at least
    :data:`MIN_DISCORDANT` discordant pairs, the fewest that an exact two-sided test at
    ``ALPHA`` can call significant.

    >>> round(floor_power(510, 6 / 510), 3)      # the old 6 / n floor
    0.555
    """
    from scipy.stats import binom

    return float(binom.sf(MIN_DISCORDANT - 1, n, rate))


def mde_floor(n: int) -> float:
    r"""The smallest difference of two paired success rates that ``n`` pairs detect with
    power :data:`POWER` however little they disagree: the rate ``r`` at which
    :func:`floor_power` ``(n, r)`` is ``POWER`` (about 7.9 / n: 7.88 / n at n = 510; 6 / n, six
    discordant pairs expected, has a power of only 0.555). ``1.0`` where no rate does.

    >>> round(mde_floor(510), 4), round(mde_floor(510) * 510, 2)
    (0.0155, 7.88)
    """
    from scipy.optimize import brentq

    if n < MIN_DISCORDANT:
        return 1.0
    if floor_power(n, 1.0) < POWER:
        return 1.0
    return float(brentq(lambda r: floor_power(n, r) - POWER, 1e-12, 1.0, xtol=1e-12))


def mde_proportion(diffs: Sequence[float]) -> float | None:
    r"""Minimum detectable difference of two paired success rates (McNemar's test) at
    ``ALPHA`` = 0.05 and power 0.8, from the observed discordance:

    .. math:: \mathrm{MDE} = \max\!\left((z_{0.975} + z_{0.8})\sqrt{\frac{p_{disc}}{n}},
       \ r_{floor}(n)\right)

    with :math:`p_{disc}` the share of the :math:`n` pairs that disagree, and at most 1.
    The floor :math:`r_{floor}(n)` (:func:`mde_floor`, about 7.9 / n) is the one-way
    discordance rate at which at least six discordant pairs (:data:`MIN_DISCORDANT`, the
    fewest the exact test can call significant) come with probability 0.8. ``None`` with
    fewer than six pairs, where no difference can be significant.

    >>> round(mde_proportion([1, -1] + [0] * 98), 3)  # p_disc = 0.02, n = 100: the floor
    0.078
    >>> round(mde_proportion([1] * 20 + [0] * 80), 3)
    0.125
    >>> mde_proportion([1, 1, 1, 1, 1, 1]), mde_proportion([1, 1, 1]) is None
    (1.0, True)
    """
    n = len(diffs)
    if n < MIN_DISCORDANT:
        return None
    disc = sum(d != 0 for d in diffs) / n
    return min(1.0, max(_z_sum() * math.sqrt(disc / n), mde_floor(n)))


def task_sums(keys: Sequence[Any], diffs: Sequence[float]) -> list[float]:
    """The paired differences summed per task (``keys[i]`` the task of ``diffs[i]``), in
    order of first appearance: the units that :func:`paired`'s task-level test flips.

    >>> task_sums(["a", "b", "a"], [1.0, -1.0, 2.0])
    [3.0, -1.0]
    """
    out: dict[Any, list[float]] = {}
    for k, d in zip(keys, diffs, strict=True):
        out.setdefault(k, []).append(float(d))
    return [math.fsum(v) for v in out.values()]


def mde_tasks(sums: Sequence[float], n_pairs: int) -> float | None:
    r"""Minimum detectable mean paired difference of the task-level test: the normal
    approximation of the sign-flip test of the task sums :math:`S_t` over :math:`T` tasks,
    in the units of one pair,

    .. math:: \mathrm{MDE} = (z_{0.975} + z_{0.8})\,\frac{\sqrt{T}\,s_S}{N}

    (:math:`N` pairs; with as many pairs in every task it is :func:`mde_mean` of the task
    means). ``None`` with fewer than two tasks.

    >>> round(mde_tasks([0.0, 2.0] * 8, 16), 3) == round(mde_mean([0, 2] * 8), 3)
    True
    """
    t = len(sums)
    if t < 2 or n_pairs < 1:
        return None
    m = math.fsum(sums) / t
    sd = math.sqrt(math.fsum((s - m) ** 2 for s in sums) / (t - 1))
    return _z_sum() * math.sqrt(t) * sd / n_pairs


def holm(pvalues: Mapping[Any, float | None]) -> dict[Any, float | None]:
    r"""Holm's step-down correction of a family of p-values: sorted ascending,
    :math:`p_{(i)}` becomes :math:`\max_{j \le i} \min(1, (m - j + 1)\,p_{(j)})`, with
    :math:`m` the tests given a p (``None`` stays ``None``). It holds the family-wise error
    rate at the level compared with, whatever the dependence between the tests.

    >>> holm({"a": 0.01, "b": 0.04, "c": 0.03, "d": None})
    {'a': 0.03, 'b': 0.06, 'c': 0.06, 'd': None}
    """
    given = sorted(((p, k) for k, p in pvalues.items() if p is not None),
                   key=lambda pk: pk[0])
    m = len(given)
    out: dict[Any, float | None] = dict.fromkeys(pvalues)
    running = 0.0
    for i, (p, k) in enumerate(given):
        running = max(running, min(1.0, (m - i) * p))
        out[k] = round(running, 15)
    return out


def paired(full_rows: Iterable[Any], other_rows: Iterable[Any]) -> dict[str, Any]:
    """A variant against ``full`` over the episodes they share (see :func:`match_pairs`).

    For each metric ``m`` of ``tsr, goal_sr, autonomous_goal_sr, recovery_steps``:

    - ``delta_m``: the mean paired difference (other minus full) over the episodes;
    - ``p_m``: two-sided p-value of the sign-flip test of that mean at the level the
      intervals resample, the task (:func:`sign_flip_test` of the per-task sums of the
      differences, :func:`task_sums`: a task's seeds move together, as in :func:`ci95`);
    - ``p_m_episodes``: the same test with every episode a unit (what treats the seeds of
      a task as independent; for the success rates it is McNemar's exact test);
    - ``mde_m``: the smallest difference the task-level test could detect at ``ALPHA`` and
      power ``POWER`` (:func:`mde_tasks`; for the success rates at least
      :func:`mde_floor` of the pairs; ``None`` with fewer than six tasks, where the
      task-level test can call nothing significant: 2 / 2**5 > 0.05);

    and ``n_pairs``, ``n_tasks``. Without pairs every other value is ``None``. A family of
    these p-values is corrected by :func:`holm` (the bench does so per table).

    Parameters
    ----------
    full_rows, other_rows : iterable
        Bench rows (dicts, as in the results file) or :class:`EpisodeResult` objects.

    Examples
    --------
    >>> def row(task, seed, ok):
    ...     return {"task_id": task, "variant": "v", "seed": seed, "fault_rate": 0.1,
    ...             "goal": {"ratio": float(ok), "success": ok}, "state": "DONE"}
    >>> full = [row(t, s, True) for t in "abcdefgh" for s in (1, 2)]
    >>> p = paired(full, [row(t, s, s == 2) for t in "abcdefgh" for s in (1, 2)])
    >>> p["n_pairs"], p["n_tasks"], p["delta_goal_sr"]
    (16, 8, -0.5)
    >>> p["p_goal_sr"] == 2 / 2 ** 8, p["p_goal_sr_episodes"] == 2 / 2 ** 8
    (True, True)
    """
    pairs = match_pairs(full_rows, other_rows)
    tasks = sorted({pair_key(f)[0] for f, _ in pairs})
    out: dict[str, Any] = {"n_pairs": len(pairs), "n_tasks": len(tasks)}
    keys = [pair_key(f)[0] for f, _ in pairs]
    vals = [(episode_values(f), episode_values(o)) for f, o in pairs]
    for m in PAIRED_METRICS:
        diffs = [o[m] - f[m] for f, o in vals]
        if not diffs:
            out.update({f"delta_{m}": None, f"p_{m}": None, f"p_{m}_episodes": None,
                        f"mde_{m}": None})
            continue
        sums = task_sums(keys, diffs)
        out[f"delta_{m}"] = math.fsum(diffs) / len(diffs)
        out[f"p_{m}"] = sign_flip_test(sums)
        out[f"p_{m}_episodes"] = sign_flip_test(diffs)
        mde = mde_tasks(sums, len(diffs)) if len(sums) >= MIN_DISCORDANT else None
        if m.endswith("goal_sr") and mde is not None:
            mde = min(1.0, max(mde, mde_floor(len(diffs))))
        out[f"mde_{m}"] = mde
    return out


def correct_table(per_variant: Mapping[str, dict[str, Any]],
                  metrics: Sequence[str] = TABLE_METRICS) -> None:
    """Add ``p_m_holm`` to every variant's :func:`paired` result: Holm's correction
    (:func:`holm`) over the family of the task-level p-values of ``metrics`` of every
    variant of one table (one plan source and fault rate).

    >>> t = {"a": {"p_tsr": 0.01, "p_goal_sr": 0.02, "p_recovery_steps": 0.5}}
    >>> correct_table(t); t["a"]["p_tsr_holm"], t["a"]["p_goal_sr_holm"]
    (0.03, 0.04)
    """
    family = {(v, m): d.get(f"p_{m}") for v, d in per_variant.items() for m in metrics}
    for (v, m), p in holm(family).items():
        per_variant[v][f"p_{m}_holm"] = p


# ---------------------------------------------------------------------------------------------
# calibration


def _confidence_bins(pairs: Iterable[tuple[Any, Any]], confidences: Iterable[float],
                     bins: int) -> tuple[list[list[float]], list[list[float]]]:
    """Each of ``bins`` equal-width confidence bins: whether each of its steps' type was
    right (1.0 / 0.0), and its confidences (clipped to [0, 1])."""
    pairs = [(label(t), label(p)) for t, p in pairs]
    conf = [min(1.0, max(0.0, float(c))) for c in confidences]
    if len(conf) != len(pairs):
        raise ValueError(f"{len(pairs)} EMC pairs but {len(conf)} confidences")
    if bins < 1:
        raise ValueError("bins must be at least 1")
    acc: list[list[float]] = [[] for _ in range(bins)]
    cs: list[list[float]] = [[] for _ in range(bins)]
    for (t, p), c in zip(pairs, conf, strict=True):
        b = min(int(c * bins), bins - 1)
        acc[b].append(float(t == p))
        cs[b].append(c)
    return acc, cs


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
    acc, cs = _confidence_bins(pairs, confidences, bins)
    n = sum(map(len, acc))
    if not n:
        return None
    return math.fsum(len(a) / n * abs(math.fsum(a) / len(a) - math.fsum(c) / len(c))
                     for a, c in zip(acc, cs, strict=True) if a)


def reliability_table(pairs: Iterable[tuple[Any, Any]], confidences: Iterable[float],
                      bins: int = 10) -> list[tuple[float, float, float | None, float | None,
                                                    int]]:
    """The reliability diagram's numbers: ``(low, high, mean confidence, accuracy, n)`` of
    each of ``bins`` equal-width confidence bins, as :func:`expected_calibration_error`
    bins them (``None`` where a bin is empty).

    >>> pairs = [("Timeout", "Timeout"), ("Timeout", "SensorFailure")]
    >>> reliability_table(pairs, [0.9, 0.95], 2)
    [(0.0, 0.5, None, None, 0), (0.5, 1.0, 0.925, 0.5, 2)]
    """
    acc, cs = _confidence_bins(pairs, confidences, bins)
    return [(b / bins, (b + 1) / bins, sum(cs[b]) / len(cs[b]) if cs[b] else None,
             sum(acc[b]) / len(acc[b]) if acc[b] else None, len(acc[b])) for b in range(bins)]


def episode_confidences(r: EpisodeResult, field: str = "emc_confidence") -> list[float]:
    """One EMC confidence per ``emc_pairs`` entry of an episode: 1.0 where it gives none
    (or gives something that is not a number). ``field``: ``emc_confidence`` (what the
    report stated, calibrated where the likelihood table has a map) or ``emc_posterior``
    (the belief's own probability).

    >>> r = EpisodeResult("t", "v", 0, 0.3, {}, "DONE", emc_confidence=[0.6, "x"],
    ...                   emc_pairs=[("Timeout", "Timeout")] * 3)
    >>> episode_confidences(r)
    [0.6, 1.0, 1.0]
    """
    given = getattr(r, field, None)
    given = given if isinstance(given, list) else []
    given = [float(c) if isinstance(c, int | float) and not isinstance(c, bool)
             and math.isfinite(c) else 1.0 for c in given]
    return (given + [1.0] * len(r.emc_pairs))[: len(r.emc_pairs)]


def emc_ece(results: Iterable[EpisodeResult], bins: int = 10,
            field: str = "emc_confidence") -> float | None:
    """Expected calibration error of the EMC over the steps it judged, of the confidence
    its reports stated (``field="emc_posterior"``: of the belief's own probability, before
    calibration).

    The population is each episode's ``emc_pairs`` (:func:`hecg.episodes.episode.emc_truth`):
    the failed action steps that carry an injected label, a fault (its error type) or a
    false alarm (truth ``"None"``), with the belief's probability of the type it chose
    (``emc_confidence``; 1.0 where a row gives none). Faults unseen at their step are not
    in it -- the belief never judged them -- and are reported apart
    (:func:`hecg.research.metrics.emc_undetected_share`). ``None`` without pairs.

    >>> r = EpisodeResult("t", "v", 0, 0.3, {}, "DONE",
    ...                   emc_pairs=[("Timeout", "Timeout"), ("Timeout", "SensorFailure")])
    >>> emc_ece([r])
    0.5
    """
    results = list(results)
    pairs = [p for r in results for p in r.emc_pairs]
    conf = [c for r in results for c in episode_confidences(r, field)]
    return expected_calibration_error(pairs, conf, bins)


__all__ = ["PAIR_KEY", "PAIRED_TESTS", "PAIRED_METRICS", "TABLE_METRICS", "CORRECTION",
           "ALPHA", "POWER", "MIN_DISCORDANT", "SIGN_FLIPS", "task_means", "ci95",
           "pair_key", "episode_values", "match_pairs", "sign_test", "sign_flip_test",
           "signed_rank_test", "mde_mean", "floor_power", "mde_floor", "mde_proportion",
           "task_sums", "mde_tasks", "holm", "paired", "correct_table", "expected_calibration_error",
           "episode_confidences", "emc_ece", "reliability_table"]
