"""Fitting the belief's calibration map (:mod:`hecg.core.calibration`) on judged steps.

A *judged step* is a failed action step the error matrix classified under an injected label
(:func:`hecg.episodes.episode.emc_truth`): whether the report's type was right, the
belief's (uncalibrated) probability of that type, and the failures at the node before it.
The map is fitted by one of :data:`METHODS` -- Platt scaling, or isotonic regression
(pool-adjacent-violators over blocks of at least ``min_block`` steps) read as steps or as
lines through the blocks' means -- optionally one map per condition
(:data:`hecg.core.calibration.CONDITIONS`). Which of them is chosen by cross-validation
over tasks (:func:`cross_validate`): the steps of each fold's tasks are scored by the map
fitted on the other tasks' steps, and the candidate with the lowest pooled expected
calibration error wins (the first listed on a tie: the simpler).

Examples
--------
>>> steps = [JudgedStep("t1", "Timeout", "Timeout", 0.9, 0),
...          JudgedStep("t1", "None", "Timeout", 0.9, 0),
...          JudgedStep("t2", "Timeout", "Timeout", 0.5, 0),
...          JudgedStep("t2", "SensorFailure", "Timeout", 0.5, 1)]
>>> cal = fit(steps, "step", 1, "none")
>>> cal.apply(0.5), cal.apply(0.9)
(0.5, 0.5)
"""

from __future__ import annotations

import math
import random
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from hecg.core.calibration import CONDITIONS, Calibration, condition_key
from hecg.research.stats import expected_calibration_error, reliability_table

#: the candidate maps: (kind, smallest block of isotonic regression, condition)
METHODS: tuple[tuple[str, int, str], ...] = tuple(
    (kind, block, by) for by in ("none", "repeat")
    for kind, block in (("identity", 0), ("platt", 0), ("step", 1), ("step", 10),
                        ("step", 30), ("linear", 10), ("linear", 30)))


@dataclass(frozen=True)
class JudgedStep:
    """One step the belief judged."""

    task: str
    truth: str              # the true error type (``"None"``: a false alarm)
    predicted: str          # the report's type
    p: float                # the belief's probability of the report's type
    failures_at_node: int   # failures at the node before this one

    @property
    def right(self) -> bool:
        """Whether the report's type was the true one (as the EMC's metrics count it)."""
        from hecg.records.episode_result import label

        return label(self.truth) == label(self.predicted)


def judged_steps(task: str, events: Iterable[Any]) -> list[JudgedStep]:
    """The judged steps of an episode's events (:class:`~hecg.core.events.StepEvent`)."""
    from hecg.episodes.episode import emc_truth

    out = []
    for ev in events:
        truth = emc_truth(ev)
        if truth is None:
            continue
        r = ev.report
        p = float(r.belief.get(r.type, 0.0)) if r.belief else 1.0
        out.append(JudgedStep(task, truth, r.type, p, r.failures_at_node))
    return out


def isotonic_blocks(ps: Sequence[float], ys: Sequence[float],
                    min_block: int = 1) -> list[tuple[float, float, float, int]]:
    """Pool-adjacent-violators over ``(p, y)``: blocks ``(largest p, mean p, mean y, n)``
    in increasing ``p``, their ``y`` non-decreasing, each of at least ``min_block`` points
    (equal ``p`` always in one block; a last block too small joins the one before).

    >>> isotonic_blocks([0.2, 0.4, 0.6, 0.8], [1, 0, 1, 1])
    [(0.4, 0.30000000000000004, 0.5, 2), (0.6, 0.6, 1.0, 1), (0.8, 0.8, 1.0, 1)]
    """
    tied: dict[float, list[float]] = {}
    for p, y in zip(ps, ys, strict=True):
        tied.setdefault(float(p), []).append(float(y))
    groups: list[list[float]] = []          # [sum p, sum y, n, max p]
    for p in sorted(tied):
        ys_p = tied[p]
        if groups and groups[-1][2] < max(min_block, 1):
            g = groups[-1]
            g[0] += p * len(ys_p)
            g[1] += sum(ys_p)
            g[2] += len(ys_p)
            g[3] = p
        else:
            groups.append([p * len(ys_p), sum(ys_p), float(len(ys_p)), p])
    if len(groups) > 1 and groups[-1][2] < min_block:
        last = groups.pop()
        groups[-1] = [a + b for a, b in zip(groups[-1][:3], last[:3], strict=True)] + [last[3]]
    blocks: list[list[float]] = []
    for g in groups:
        blocks.append(list(g))
        while len(blocks) > 1 and blocks[-2][1] / blocks[-2][2] > blocks[-1][1] / blocks[-1][2]:
            b = blocks.pop()
            blocks[-1] = [a + c for a, c in zip(blocks[-1][:3], b[:3], strict=True)] + [b[3]]
    return [(b[3], b[0] / b[2], b[1] / b[2], int(b[2])) for b in blocks]


def platt(ps: Sequence[float], ys: Sequence[float], iters: int = 100) -> tuple[float, float]:
    """``(a, b)`` of ``sigmoid(a * logit(p) + b)`` by maximum likelihood (Newton's method
    with a backtracking line search, a small ridge toward ``(1, 0)``); ``a`` at least
    ``1e-3`` (the map stays increasing).

    >>> a, b = platt([0.9] * 10, [1] * 5 + [0] * 5)
    >>> abs(1 / (1 + math.exp(-(a * math.log(9) + b))) - 0.5) < 0.01
    True
    """
    from hecg.core.calibration import _logit

    xs = [_logit(p) for p in ps]
    ridge = 1e-2

    def loss(a: float, b: float) -> float:
        total = 0.5 * ridge * ((a - 1.0) ** 2 + b ** 2)
        for x, y in zip(xs, ys, strict=True):
            z = a * x + b
            # log(1 + e^z) - y z, without overflow
            total += (z if z > 0 else 0.0) + math.log1p(math.exp(-abs(z))) - y * z
        return total

    a, b = 1.0, 0.0
    now = loss(a, b)
    for _ in range(iters):
        ga, gb = ridge * (a - 1.0), ridge * b
        haa, hab, hbb = ridge, 0.0, ridge
        for x, y in zip(xs, ys, strict=True):
            q = _sigmoid(a * x + b)
            ga += (q - y) * x
            gb += q - y
            w = q * (1.0 - q)
            haa += w * x * x
            hab += w * x
            hbb += w
        det = haa * hbb - hab * hab
        da, db = (hbb * ga - hab * gb) / det, (haa * gb - hab * ga) / det
        t = 1.0
        while t > 1e-6 and loss(a - t * da, b - t * db) > now:
            t /= 2
        if t <= 1e-6:
            break
        a, b = a - t * da, b - t * db
        before, now = now, loss(a, b)
        if before - now < 1e-12:
            break
    return max(a, 1e-3), b


def _sigmoid(z: float) -> float:
    if z >= 0:
        return 1.0 / (1.0 + math.exp(-z))
    ez = math.exp(z)
    return ez / (1.0 + ez)


def fit_map(ps: Sequence[float], ys: Sequence[float], kind: str, min_block: int) -> dict:
    """One map of ``kind`` fitted on ``(p, y)`` (the identity without points)."""
    if kind == "identity" or not ps:
        return {"kind": "identity"}
    if kind == "platt":
        a, b = platt(ps, ys)
        return {"kind": "platt", "a": round(a, 6), "b": round(b, 6)}
    blocks = isotonic_blocks(ps, ys, min_block)
    x = [b[0] if kind == "step" else b[1] for b in blocks]
    return {"kind": kind, "x": [round(v, 6) for v in x],
            "y": [round(b[2], 6) for b in blocks], "n": [b[3] for b in blocks]}


def fit(steps: Sequence[JudgedStep], kind: str, min_block: int, by: str,
        header: dict[str, Any] | None = None) -> Calibration:
    """The calibration map of ``kind`` fitted on ``steps``, one map per condition of
    ``by``."""
    maps = {}
    for key in CONDITIONS[by]:
        sel = [s for s in steps if condition_key(by, s.failures_at_node) == key]
        maps[key] = fit_map([s.p for s in sel], [float(s.right) for s in sel], kind,
                            min_block)
    return Calibration.from_json({"header": header or {}, "by": by, "maps": maps})


def ece(steps: Sequence[JudgedStep], confidences: Sequence[float], bins: int = 10) -> float:
    """Expected calibration error of ``confidences`` over ``steps``
    (:func:`hecg.research.stats.expected_calibration_error`)."""
    pairs = [(s.truth, s.predicted) for s in steps]
    return expected_calibration_error(pairs, confidences, bins) or 0.0


def brier(steps: Sequence[JudgedStep], confidences: Sequence[float]) -> float:
    return sum((c - s.right) ** 2 for s, c in zip(steps, confidences, strict=True)) \
        / max(len(steps), 1)


def folds(tasks: Sequence[str], k: int, repeat: int) -> list[list[str]]:
    """``k`` folds of the tasks, dealt in a fixed shuffle (``random.Random(repeat)``)."""
    order = sorted(set(tasks))
    random.Random(repeat).shuffle(order)
    return [order[i::k] for i in range(k)]


def cross_validate(steps: Sequence[JudgedStep], k: int = 5, repeats: int = 3,
                   bins: int = 10) -> list[dict[str, Any]]:
    """Out-of-fold ECE and Brier score of each candidate of :data:`METHODS` (means over
    ``repeats`` dealings of the tasks into ``k`` folds), in :data:`METHODS` order."""
    tasks = [s.task for s in steps]
    out = []
    for kind, block, by in METHODS:
        eces, briers = [], []
        for r in range(repeats):
            held, conf = [], []
            for fold in folds(tasks, k, r):
                inside = set(fold)
                train = [s for s in steps if s.task not in inside]
                test = [s for s in steps if s.task in inside]
                cal = fit(train, kind, block, by)
                held += test
                conf += cal.values([s.p for s in test], [s.failures_at_node for s in test])
            eces.append(ece(held, conf, bins))
            briers.append(brier(held, conf))
        out.append({"kind": kind, "min_block": block, "by": by,
                    "ece": round(sum(eces) / repeats, 4),
                    "brier": round(sum(briers) / repeats, 4)})
    return out


def choose(scores: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The candidate with the lowest cross-validated ECE (the first on a tie)."""
    return min(scores, key=lambda s: s["ece"])


def reliability(steps: Sequence[JudgedStep], confidences: Sequence[float],
                bins: int = 10) -> list[tuple[float, float, float | None, float | None, int]]:
    """The reliability table of ``confidences`` over ``steps``
    (:func:`hecg.research.stats.reliability_table`)."""
    return reliability_table([(s.truth, s.predicted) for s in steps], confidences, bins)


__all__ = ["METHODS", "JudgedStep", "judged_steps", "isotonic_blocks", "platt", "fit_map",
           "fit", "ece", "brier", "folds", "cross_validate", "choose", "reliability"]
