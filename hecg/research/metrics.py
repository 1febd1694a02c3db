"""The paper's evaluation metrics (section 4), over the bench's per-episode results.

Every metric is a plain function of a list of :class:`~hecg.records.episode_result.EpisodeResult` (or, for the EMC
metrics, of ``(truth, predicted)`` pairs). Conventions:

* Rates averaged over episodes (``tsr``, ``er``, ``aa``, ``efficiency``, ``goal_sr``,
  ``exec_sr``, ``cv``, ``goal_compliance``, ``summarize``) raise ``ValueError`` on an empty
  list. Rates over a *subset* of episodes (``tsr_r``, ``tsr_c``) are ``0.0`` when the subset
  is empty. ``error_ratios`` is all zeros when there are no errors.
* Action sequences are compared as exact strings (``Action.script()`` lines), matched in
  order with the longest common subsequence (LCS).
* "Success" of an episode means goal success (every node / edge / action goal met in the
  final state), unless the name says ``exec``.
"""

from __future__ import annotations

import math
import statistics
from collections import Counter, defaultdict
from collections.abc import Iterable, Sequence
from typing import Any

from hecg.error_types import ErrorType, EvalCategory
from hecg.exceptions import ConfigError
from hecg.records.episode_result import EpisodeResult, label
from hecg.research.stats import emc_ece
from hecg.vocab import LEVELS, Level, Status

STATES = (Status.DONE, Status.FAILED, Status.AWAITING_HUMAN, Status.RUNNING)


# ---------------------------------------------------------------------------------------------
# helpers


def lcs_length(a: Sequence[Any], b: Sequence[Any]) -> int:
    """Length of the longest common subsequence of two sequences.

    Examples
    --------
    >>> lcs_length(["a", "b", "c", "d"], ["a", "c", "d", "e"])
    3
    """
    if not a or not b:
        return 0
    prev = [0] * (len(b) + 1)
    for x in a:
        cur = [0]
        for j, y in enumerate(b, start=1):
            cur.append(prev[j - 1] + 1 if x == y else max(prev[j], cur[j - 1]))
        prev = cur
    return prev[-1]


def _need(results: Sequence[EpisodeResult], name: str) -> None:
    if len(results) == 0:
        raise ValueError(f"{name} needs at least one episode result")


def mean(values: Iterable[float]) -> float:
    """The mean, summed exactly (``math.fsum``); an empty sequence raises ``ZeroDivisionError``.

    >>> mean([0.1] * 10)
    0.1
    """
    values = list(values)
    return math.fsum(values) / len(values)


# ---------------------------------------------------------------------------------------------
# task success


def tsr(results: Sequence[EpisodeResult]) -> float:
    r"""Task success rate: the mean goal-completion ratio.

    .. math:: \mathrm{TSR} = \frac{1}{N}\sum_{i=1}^{N} \frac{N^i_{success}}{N^i_{total}}

    with :math:`N^i_{success}` the goals (node, edge and action goals together) met in the
    final state of episode :math:`i` and :math:`N^i_{total}` its goals.

    Examples
    --------
    >>> rs = [EpisodeResult("t", "v", 0, 0.0, {"ratio": 1.0, "success": True}, "DONE"),
    ...       EpisodeResult("t", "v", 1, 0.0, {"ratio": 0.5, "success": False}, "FAILED")]
    >>> tsr(rs)
    0.75
    """
    _need(results, "tsr")
    return mean(r.goal_ratio for r in results)


def tsr_r(results: Sequence[EpisodeResult]) -> float:
    r"""Recovery (replan) success rate: the mean goal ratio over episodes that failed.

    .. math:: \mathrm{TSR_R} = \frac{1}{|F|}\sum_{i \in F} \frac{N^i_{success}}{N^i_{total}},
       \qquad F = \{i : \mathrm{failures}_i \ge 1\}

    It measures how much of the goal the system still reached once execution had gone wrong
    at least once (a step's error exceeded its node's threshold). ``0.0`` when no episode
    failed.

    Examples
    --------
    >>> rs = [EpisodeResult("t", "v", 0, 0.1, {"ratio": 1.0}, "DONE", failures=2),
    ...       EpisodeResult("t", "v", 1, 0.1, {"ratio": 0.5}, "FAILED", failures=1),
    ...       EpisodeResult("t", "v", 2, 0.1, {"ratio": 0.0}, "FAILED")]
    >>> tsr_r(rs)
    0.75
    """
    failed = [r for r in results if r.had_failure]
    return mean(r.goal_ratio for r in failed) if failed else 0.0


def _corrected_only(r: EpisodeResult) -> bool:
    c = r.corrections
    return (c.get(Level.L1, 0) + c.get(Level.L2, 0) > 0 and c.get(Level.L3, 0) == 0
            and c.get(Level.L4, 0) == 0 and r.replans == 0 and r.escalations == 0)


def tsr_c(results: Sequence[EpisodeResult]) -> float:
    r"""Corrective success rate: of the recovered episodes, the share recovered by corrections.

    .. math:: \mathrm{TSR_C} = \frac{|\{i \in S : L1_i + L2_i \ge 1,\ L3_i = L4_i = 0\}|}{|S|},
       \qquad S = \{i : \mathrm{failures}_i \ge 1,\ \mathrm{success}_i\}

    An episode of :math:`S` counts when at least one local correction (L1) or optional-action
    switch (L2) was applied and no replan (L3, also ``replans``) or human escalation (L4,
    also ``escalations``) was needed. ``0.0`` when :math:`S` is empty.

    Examples
    --------
    >>> ok = {"ratio": 1.0, "success": True}
    >>> rs = [EpisodeResult("t", "v", 0, 0.1, ok, "DONE", failures=1, corrections={"L1": 1}),
    ...       EpisodeResult("t", "v", 1, 0.1, ok, "DONE", failures=2,
    ...                     corrections={"L1": 1, "L3": 1}, replans=1)]
    >>> tsr_c(rs)
    0.5
    """
    recovered = [r for r in results if r.had_failure and r.goal_success]
    if not recovered:
        return 0.0
    return sum(_corrected_only(r) for r in recovered) / len(recovered)


def er(results: Sequence[EpisodeResult]) -> float:
    r"""Error rate: the fraction of episodes that ended with an unrecoverable failure.

    .. math:: \mathrm{ER} = \frac{|\{i : \mathrm{unrecoverable}_i\}|}{N}

    Examples
    --------
    >>> rs = [EpisodeResult("t", "v", s, 0.1, {}, "FAILED", unrecoverable=s == 0)
    ...       for s in range(4)]
    >>> er(rs)
    0.25
    """
    _need(results, "er")
    return sum(r.unrecoverable for r in results) / len(results)


def goal_sr(results: Sequence[EpisodeResult]) -> float:
    r"""Success rate: the fraction of episodes whose every goal is met.

    .. math:: \mathrm{SR} = \frac{N_{successful\ episodes}}{N_{total\ episodes}}

    Examples
    --------
    >>> rs = [EpisodeResult("t", "v", 0, 0.0, {"ratio": 1.0, "success": True}, "DONE"),
    ...       EpisodeResult("t", "v", 1, 0.0, {"ratio": 0.9, "success": False}, "DONE")]
    >>> goal_sr(rs)
    0.5
    """
    _need(results, "goal_sr")
    return sum(r.goal_success for r in results) / len(results)


def exec_sr(results: Sequence[EpisodeResult]) -> float:
    r"""Executability: the fraction of episodes whose plan ran to its terminal node.

    .. math:: \mathrm{SR_{exec}} = \frac{|\{i : \mathrm{exec\_success}_i\}|}{N}

    Examples
    --------
    >>> rs = [EpisodeResult("t", "v", 0, 0.0, {}, "DONE", exec_success=True),
    ...       EpisodeResult("t", "v", 1, 0.0, {}, "FAILED")]
    >>> exec_sr(rs)
    0.5
    """
    _need(results, "exec_sr")
    return sum(r.exec_success for r in results) / len(results)


def cv(results: Sequence[EpisodeResult]) -> float:
    r"""Stability: coefficient of variation of the per-seed success rates.

    .. math:: \mathrm{CV} = \frac{\sigma_{SR}}{\mu_{SR}}

    :math:`SR_s` is the goal success rate of the episodes run with seed :math:`s`;
    :math:`\sigma` is the population standard deviation over seeds. ``0.0`` when
    :math:`\mu_{SR} = 0` (and with a single seed).

    Examples
    --------
    >>> ok, bad = {"success": True}, {"success": False}
    >>> rs = [EpisodeResult("a", "v", 0, 0.0, ok, "DONE"),
    ...       EpisodeResult("b", "v", 0, 0.0, ok, "DONE"),
    ...       EpisodeResult("a", "v", 1, 0.0, ok, "DONE"),
    ...       EpisodeResult("b", "v", 1, 0.0, bad, "FAILED")]
    >>> round(cv(rs), 4)  # seed rates 1.0 and 0.5
    0.3333
    """
    _need(results, "cv")
    by_seed: dict[int, list[bool]] = defaultdict(list)
    for r in results:
        by_seed[r.seed].append(r.goal_success)
    rates = [sum(v) / len(v) for v in by_seed.values()]
    mu = mean(rates)
    if mu == 0:
        return 0.0
    return statistics.pstdev(rates) / mu


# ---------------------------------------------------------------------------------------------
# actions


def _aa_one(r: EpisodeResult) -> float:
    if not r.executed:
        return 1.0 if not r.gold else 0.0
    return lcs_length(r.executed, r.gold) / len(r.executed)


def aa(results: Sequence[EpisodeResult]) -> float:
    r"""Action accuracy: the share of executed actions that match the reference program.

    .. math:: \mathrm{AA} = \frac{1}{N}\sum_{i=1}^{N}
       \frac{\mathrm{LCS}(\mathrm{executed}_i, \mathrm{gold}_i)}{|\mathrm{executed}_i|}

    An action is correct when it is part of the longest in-order match with the gold
    program. An episode that executed nothing scores 1.0 if its gold program is empty,
    else 0.0.

    Examples
    --------
    >>> r = EpisodeResult("t", "v", 0, 0.0, {}, "DONE",
    ...                   executed=["a", "x", "b", "c"], gold=["a", "b", "c"])
    >>> aa([r])
    0.75
    """
    _need(results, "aa")
    return mean(_aa_one(r) for r in results)


def _efficiency_one(r: EpisodeResult) -> float:
    if not r.executed and not r.gold:
        return 1.0
    return min(1.0, len(r.gold) / max(len(r.executed), 1))


def efficiency(results: Sequence[EpisodeResult]) -> float:
    r"""Efficiency: reference plan length over executed actions, capped at 1.

    .. math:: \mathrm{Efficiency} = \frac{1}{N}\sum_{i=1}^{N}
       \min\!\left(1, \frac{|\mathrm{gold}_i|}{\max(|\mathrm{executed}_i|, 1)}\right)

    An episode with an empty gold program that executed nothing scores 1.0.

    Examples
    --------
    >>> r1 = EpisodeResult("t", "v", 0, 0.0, {}, "DONE", executed=["a"] * 4, gold=["a"] * 2)
    >>> r2 = EpisodeResult("t", "v", 1, 0.0, {}, "DONE", executed=["a"], gold=["a"] * 2)
    >>> efficiency([r1, r2])
    0.75
    """
    _need(results, "efficiency")
    return mean(_efficiency_one(r) for r in results)


# ---------------------------------------------------------------------------------------------
# goal compliance


def episode_goal_compliance(r: EpisodeResult) -> dict[str, float]:
    r"""Goal compliance of one episode (see :func:`goal_compliance`).

    Examples
    --------
    >>> g = {"node_total": 2, "node_met": 1, "edge_total": 1, "edge_met": 1,
    ...      "action_total": 0, "action_met": 0}
    >>> r = EpisodeResult("t", "v", 0, 0.0, g, "FAILED",
    ...                   succeeded=["a", "b", "x", "y"], gold=["a", "b"])
    >>> episode_goal_compliance(r)  # doctest: +NORMALIZE_WHITESPACE
    {'weighted_soft_recall': 0.75, 'soft_precision': 0.5, 'soft_f1': 0.6,
     'size_penalty': 0.5, 'final_score': 0.3}
    """
    kinds = []
    for kind in ("node", "edge", "action"):
        total = int(r.goal.get(f"{kind}_total", 0))
        if total > 0:
            kinds.append(int(r.goal.get(f"{kind}_met", 0)) / total)
    recall = mean(kinds) if kinds else 1.0
    if r.succeeded:
        precision = lcs_length(r.succeeded, r.gold) / len(r.succeeded)
        penalty = min(1.0, len(r.gold) / len(r.succeeded))
    else:
        precision = 1.0 if not r.gold else 0.0
        penalty = 1.0
    f1 = 0.0 if precision + recall == 0 else 2 * precision * recall / (precision + recall)
    return {"weighted_soft_recall": recall, "soft_precision": precision, "soft_f1": f1,
            "size_penalty": penalty, "final_score": f1 * penalty}


def goal_compliance(results: Sequence[EpisodeResult]) -> dict[str, float]:
    r"""Goal compliance scores, each averaged over episodes.

    Per episode, with :math:`K` the goal kinds (node, edge, action) that have at least one
    goal and :math:`S` the actions that ran without error:

    .. math::
       R = \frac{1}{|K|}\sum_{k \in K} \frac{|\{g \in G_k : g \text{ met}\}|}{|G_k|}, \quad
       P = \frac{\mathrm{LCS}(S, \mathrm{gold})}{|S|}, \quad
       F_1 = \frac{2PR}{P + R},

    .. math::
       \mathrm{penalty} = \min\!\left(1, \frac{|\mathrm{gold}|}{|S|}\right), \quad
       \mathrm{score} = F_1 \cdot \mathrm{penalty}

    ``R`` (weighted soft recall) is 1.0 with no goals; with no successful action ``P`` is 1.0
    if gold is empty (else 0.0) and the penalty is 1.0.

    Returns
    -------
    dict
        ``weighted_soft_recall, soft_precision, soft_f1, size_penalty, final_score``.

    Examples
    --------
    >>> g = {"node_total": 1, "node_met": 1}
    >>> rs = [EpisodeResult("t", "v", 0, 0.0, g, "DONE", succeeded=["a"], gold=["a"]),
    ...       EpisodeResult("t", "v", 1, 0.0, g, "DONE", succeeded=["a", "b"], gold=["a"])]
    >>> gc = goal_compliance(rs)
    >>> {k: round(v, 4) for k, v in gc.items()}  # doctest: +NORMALIZE_WHITESPACE
    {'weighted_soft_recall': 1.0, 'soft_precision': 0.75, 'soft_f1': 0.8333,
     'size_penalty': 0.75, 'final_score': 0.6667}
    """
    _need(results, "goal_compliance")
    per = [episode_goal_compliance(r) for r in results]
    return {k: mean(p[k] for p in per) for k in per[0]}


# ---------------------------------------------------------------------------------------------
# errors


def _ratios(counts: Counter[str], keys: Iterable[str] = ()) -> dict[str, float]:
    total = sum(counts.values())
    out = {k: 0.0 for k in keys}
    for k in sorted(counts):
        out[k] = counts[k] / total if total else 0.0
    return out


def error_ratios(results: Sequence[EpisodeResult]) -> dict[str, Any]:
    r"""Share of each error category and of each EMC error type among all errors.

    .. math:: \mathrm{ErrorRatio}_{c} = \frac{N_{errors\ of\ c}}{N_{total\ errors}}

    The category and type shares are computed separately, each over its own total.
    ``by_category`` always lists the four paper categories; ratios are 0.0 with no errors.

    Returns
    -------
    dict
        ``{"by_category": {...}, "by_type": {...}, "n_by_category": int, "n_by_type": int}``.

    Examples
    --------
    >>> r = EpisodeResult("t", "v", 0, 0.1, {}, "DONE",
    ...                   errors_by_category={"grounding": 1, "execution": 3},
    ...                   errors_by_type={"Timeout": 2, "SensorFailure": 2})
    >>> error_ratios([r])["by_category"]
    {'grounding': 0.25, 'precondition': 0.0, 'affordance': 0.0, 'execution': 0.75}
    >>> error_ratios([r])["by_type"]
    {'SensorFailure': 0.5, 'Timeout': 0.5}
    """
    cats: Counter[str] = Counter()
    types: Counter[str] = Counter()
    for r in results:
        for k, n in r.errors_by_category.items():
            cats[label(k)] += int(n)
        for k, n in r.errors_by_type.items():
            types[label(k)] += int(n)
    return {
        "by_category": _ratios(cats, (c.value for c in EvalCategory)),
        "by_type": _ratios(types),
        "n_by_category": sum(cats.values()),
        "n_by_type": sum(types.values()),
    }


def _order_labels(labels: Iterable[str]) -> list[str]:
    order = {t.value: i for i, t in enumerate(ErrorType)}
    return sorted(set(labels), key=lambda s: (order.get(s, len(order)), s))


def emc_confusion(pairs: Iterable[tuple[Any, Any]]) -> dict[str, Any]:
    r"""Confusion matrix of the error matrix classifier against injected ground truth.

    .. math:: M_{ab} = |\{(t, p) : t = a,\ p = b\}|

    Rows are the true types, columns the predicted ones, both over the ``labels`` seen (in
    ``ErrorType`` order, then others alphabetically). ``ErrorType`` members and strings are
    both accepted.

    Examples
    --------
    >>> emc_confusion([("Timeout", "Timeout"), ("Timeout", "CollisionDetected"),
    ...                ("CollisionDetected", "CollisionDetected")])
    {'labels': ['CollisionDetected', 'Timeout'], 'matrix': [[1, 0], [1, 1]]}
    """
    pairs = [(label(t), label(p)) for t, p in pairs]
    labels = _order_labels([t for t, _ in pairs] + [p for _, p in pairs])
    index = {lab: i for i, lab in enumerate(labels)}
    matrix = [[0] * len(labels) for _ in labels]
    for t, p in pairs:
        matrix[index[t]][index[p]] += 1
    return {"labels": labels, "matrix": matrix}


def emc_macro_accuracy(pairs: Iterable[tuple[Any, Any]]) -> float | None:
    r"""Macro-averaged accuracy of the EMC: the mean over true types of per-type recall.

    .. math:: \mathrm{MacroAcc} = \frac{1}{|T|}\sum_{a \in T}
       \frac{|\{(t, p) : t = p = a\}|}{|\{(t, p) : t = a\}|}

    with :math:`T` the true types present. ``None`` when there are no pairs. In a summary
    the pairs are the steps the EMC judged (``EpisodeResult.emc_pairs``: failed steps under
    a fault or a false alarm, whose truth ``"None"`` is then one of the types); faults
    unseen at their step are not among them (:func:`emc_undetected_share`).

    Examples
    --------
    >>> emc_macro_accuracy([("Timeout", "Timeout"), ("Timeout", "CollisionDetected"),
    ...                     ("CollisionDetected", "CollisionDetected")])
    0.75
    >>> emc_macro_accuracy([]) is None
    True
    """
    totals: Counter[str] = Counter()
    hits: Counter[str] = Counter()
    for t, p in pairs:
        t, p = label(t), label(p)
        totals[t] += 1
        hits[t] += t == p
    if not totals:
        return None
    return mean(hits[t] / totals[t] for t in totals)


def emc_undetected_share(results: Sequence[EpisodeResult]) -> float | None:
    r"""The share of injected faults left undetected at their step: faults that acted on an
    action step that did not fail (``emc_undetected``), among those and the judged faults
    (``emc_pairs`` whose truth is not ``"None"``, false alarms left out).

    .. math:: \mathrm{undetected} = \frac{U}{U + |\{(t, p) : t \ne \mathrm{None}\}|}

    ``None`` without injected faults.

    >>> r = EpisodeResult("t", "v", 0, 0.3, {}, "DONE", emc_undetected=1,
    ...                   emc_pairs=[("Timeout", "Timeout"), ("None", "Timeout")])
    >>> emc_undetected_share([r])
    0.5
    """
    unseen = sum(int(r.emc_undetected) for r in results)
    judged = sum(label(t) != "None" for r in results for t, _ in r.emc_pairs)
    return unseen / (unseen + judged) if unseen + judged else None


# ---------------------------------------------------------------------------------------------
# summary


def per_completed(results: Sequence[EpisodeResult]) -> dict[str, Any]:
    """LLM calls, tokens and seconds (LLM and wall-clock) per completed task (goal reached).

    ``None`` where no episode completed.

    Examples
    --------
    >>> ok = EpisodeResult("t", "v", 0, 0.0, {"success": True}, "DONE", llm_calls=3)
    >>> no = EpisodeResult("t", "v", 1, 0.0, {"success": False}, "FAILED", llm_calls=1)
    >>> per_completed([ok, no])["llm_calls_per_completed"]
    4.0
    """
    done = sum(r.goal_success for r in results)
    total = {"llm_calls": sum(r.llm_calls for r in results),
             "llm_tokens": sum(r.llm_tokens for r in results),
             "llm_s": math.fsum(r.llm_s for r in results),
             "s": math.fsum(r.wall_s for r in results)}
    return {"completed": done, **{f"{k}_per_completed": (v / done if done else None)
                                  for k, v in total.items()}}


def autonomous_goal_sr(results: Sequence[EpisodeResult]) -> float:
    r"""Autonomous success rate: the fraction of episodes whose every goal is met with no
    human escalation (L4 answer).

    .. math:: \mathrm{SR_{auto}} = \frac{|\{i : \mathrm{success}_i,\
       \mathrm{escalations}_i = 0\}|}{N}

    Examples
    --------
    >>> ok = {"ratio": 1.0, "success": True}
    >>> rs = [EpisodeResult("t", "v", 0, 0.0, ok, "DONE"),
    ...       EpisodeResult("t", "v", 1, 0.0, ok, "DONE", escalations=1)]
    >>> autonomous_goal_sr(rs)
    0.5
    """
    _need(results, "autonomous_goal_sr")
    return sum(r.goal_success and r.escalations == 0 for r in results) / len(results)


def end_reasons(results: Iterable[EpisodeResult]) -> dict[str, int]:
    """Episodes by why they ended (``EpisodeResult.end_reason``, ``unknown`` where a row
    does not say), most frequent first.

    >>> end_reasons([EpisodeResult("t", "v", s, 0.0, {}, "DONE", end_reason=e)
    ...              for s, e in enumerate(["budget", "goals_met", "budget", ""])])
    {'budget': 2, 'goals_met': 1, 'unknown': 1}
    """
    counts = Counter(label(r.end_reason) or "unknown" for r in results)
    return dict(sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])))


def _seconds(r: EpisodeResult) -> float:
    t = r.robot_time
    if isinstance(t, bool) or not isinstance(t, int | float):
        raise ConfigError(f"episode result {r.task_id}: robot_time {t!r} is not a number")
    return float(t)


def emc_posterior_ece(results: Sequence[EpisodeResult]) -> float | None:
    """Expected calibration error of the belief's posterior (``emc_posterior``, before its
    calibration map) over the steps the EMC judged; ``None`` without judged steps or where
    an episode that has them lacks its posterior (results written before it was kept).

    >>> r = EpisodeResult("t", "v", 0, 0.3, {}, "DONE", emc_pairs=[("Timeout", "Timeout")],
    ...                   emc_confidence=[0.8], emc_posterior=[0.6])
    >>> round(emc_posterior_ece([r]), 3), emc_posterior_ece([EpisodeResult("t", "v", 0, 0.3,
    ...     {}, "DONE", emc_pairs=[("Timeout", "Timeout")], emc_confidence=[0.8])])
    (0.4, None)
    """
    judged = [r for r in results if r.emc_pairs]
    if not judged or any(not isinstance(r.emc_posterior, list)
                         or len(r.emc_posterior) != len(r.emc_pairs) for r in judged):
        return None
    return emc_ece(judged, field="emc_posterior")


def summarize(results: Sequence[EpisodeResult]) -> dict[str, Any]:
    """Every metric of a set of episodes, as one JSON-ready dict.

    Keys: ``n_episodes, n_failed_episodes, tsr, tsr_r, tsr_c, er, aa, efficiency, goal_sr,
    exec_sr, cv, recovery_steps`` (mean), ``llm_calls`` (mean), ``steps`` (mean),
    ``escalations`` (total), ``replans`` (total), ``corrections`` (total by level ``L1..L4``),
    ``error_ratios, goal_compliance, emc_macro_accuracy, emc_confusion, wall_s_median``,
    ``autonomous_goal_sr``, ``end_reasons`` (episodes by end reason), ``robot_time`` (mean
    robot seconds), ``emc_ece`` (expected calibration error of the confidence the EMC
    stated, ``None`` without judged steps), ``emc_ece_posterior`` (the same of the belief's
    posterior before calibration: :func:`emc_posterior_ece`), ``emc_judged`` (steps the EMC judged: the population of its macro
    accuracy, confusion matrix and ECE), ``emc_undetected`` (:func:`emc_undetected_share`).

    Examples
    --------
    >>> r = EpisodeResult("t", "v", 0, 0.0, {"ratio": 1.0, "success": True}, "DONE",
    ...                   executed=["a"], succeeded=["a"], gold=["a"], exec_success=True)
    >>> s = summarize([r])
    >>> s["n_episodes"], s["tsr"], s["aa"], s["emc_macro_accuracy"]
    (1, 1.0, 1.0, None)
    """
    _need(results, "summarize")
    corrections = {lvl: 0 for lvl in LEVELS}
    for r in results:
        for lvl, n in r.corrections.items():
            corrections[lvl] = corrections.get(lvl, 0) + int(n)
    pairs = [p for r in results for p in r.emc_pairs]
    return {
        "n_episodes": len(results),
        "n_failed_episodes": sum(r.had_failure for r in results),
        "tsr": tsr(results),
        "tsr_r": tsr_r(results),
        "tsr_c": tsr_c(results),
        "er": er(results),
        "aa": aa(results),
        "efficiency": efficiency(results),
        "goal_sr": goal_sr(results),
        "exec_sr": exec_sr(results),
        "cv": cv(results),
        "recovery_steps": mean(r.recovery_steps for r in results),
        "llm_calls": mean(r.llm_calls for r in results),
        "llm_calls_total": sum(r.llm_calls for r in results),
        "llm_calls_cached": sum(r.llm_cached for r in results),
        "phi_missing": sum(r.phi_missing for r in results),
        **per_completed(results),
        "steps": mean(r.steps for r in results),
        "escalations": sum(r.escalations for r in results),
        "replans": sum(r.replans for r in results),
        "corrections": corrections,
        "error_ratios": error_ratios(results),
        "goal_compliance": goal_compliance(results),
        "emc_macro_accuracy": emc_macro_accuracy(pairs),
        "emc_confusion": emc_confusion(pairs),
        "wall_s_median": statistics.median(r.wall_s for r in results),
        "autonomous_goal_sr": autonomous_goal_sr(results),
        "end_reasons": end_reasons(results),
        "robot_time": mean(_seconds(r) for r in results),
        "emc_ece": emc_ece(results),
        "emc_ece_posterior": emc_posterior_ece(results),
        "emc_judged": len(pairs),
        "emc_undetected": emc_undetected_share(results),
    }


__all__ = ["EpisodeResult", "LEVELS", "STATES", "mean", "lcs_length", "tsr", "tsr_r", "tsr_c",
           "er", "goal_sr", "exec_sr", "cv", "aa", "efficiency", "episode_goal_compliance",
           "goal_compliance", "error_ratios", "emc_confusion", "emc_macro_accuracy",
           "per_completed", "autonomous_goal_sr", "end_reasons", "emc_ece", "emc_posterior_ece", "emc_undetected_share",
           "summarize"]
