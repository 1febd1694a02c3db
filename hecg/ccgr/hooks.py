"""Policy hooks: retrieved statistics turned into the policy's ``Q`` (:class:`ExperienceValue`)
and ``R`` (:class:`ExperienceRisk`)."""

from __future__ import annotations

from collections.abc import Iterator

from hecg.ccgr.scoring import EVIDENCE_PRIOR, STEP_DISCOUNT
from hecg.core.graph import Edge
from hecg.core.policy import Context, FailureRisk, ProgressValue


def _of_handler(edge: Edge, ctx: Context) -> Iterator[tuple[dict, dict, float]]:
    """``(result, recovery, n)`` of each retrieved result whose recovery has ``edge``'s kind
    and handler, and whose case count ``n`` is not ``<= 0``."""
    for r in (ctx.extra.get("retrieved") or []) if ctx.extra else []:
        rec = r.get("recovery") if isinstance(r, dict) else None
        if not rec or rec.get("handler") != edge.handler or rec.get("kind") != edge.kind:
            continue
        m = float(rec.get("n") or 0)
        if not m <= 0:
            yield r, rec, m


def handler_evidence(edge: Edge, ctx: Context,
                     prior: float = EVIDENCE_PRIOR) -> tuple[float, float] | None:
    """``(success rate, weight)`` the retrieved results give ``edge``'s handler, or ``None``.

    The results whose recovery has the edge's kind and handler are pooled (success rates
    weighted by their case counts ``n``); the weight is ``relevance * n / (n + prior)`` with
    the relevance the best of their scores (0..1).

    >>> from hecg.core.emc import ErrorReport
    >>> from hecg.core.graph import CORR, Node
    >>> ctx = Context(Node("n0"), 1.0, ErrorReport("Timeout"), 0.0, {}, 1, extra={"retrieved": [
    ...     {"score": 1.0, "recovery": {"kind": "corr", "handler": "retry", "success_rate": 0.8,
    ...                                 "n": 5}}]})
    >>> handler_evidence(Edge("n0", "n0", CORR, "retry"), ctx)
    (0.8, 0.5)
    """
    n = acc = 0.0
    rel = 0.0
    for r, rec, m in _of_handler(edge, ctx):
        n += m
        acc += m * float(rec.get("success_rate") or 0.0)
        rel = max(rel, min(max(float(r.get("score") or 0.0), 0.0), 1.0))
    if n <= 0:
        return None
    return acc / n, rel * n / (n + prior)


def handler_steps(edge: Edge, ctx: Context) -> float:
    """Mean steps the retrieved recoveries of ``edge``'s handler took (1 when unknown)."""
    n = acc = 0.0
    for _, rec, m in _of_handler(edge, ctx):
        if m > 0 and rec.get("mean_steps") is not None:
            n += m
            acc += m * float(rec["mean_steps"])
    return acc / n if n else 1.0


class ExperienceValue:
    """``Q`` = the base value blended with the retrieved value of the edge's handler.

    ``Q = (1 - w) Q_base + w * success_rate * d ** (mean_steps - 1)`` with ``w`` from
    :func:`handler_evidence` and ``d`` = :data:`STEP_DISCOUNT`: a recovery that works as often
    but takes more steps is worth less, as in a discounted action value. With nothing
    retrieved for the edge, ``Q = Q_base`` exactly.

    >>> from hecg.core.emc import ErrorReport
    >>> from hecg.core.graph import CORR, Node
    >>> ctx = Context(Node("n0"), 1.0, ErrorReport("Timeout", handler="reposition"), 0.0, {}, 1)
    >>> e = Edge("n0", "n0", CORR, "retry")
    >>> ExperienceValue().q(e, ctx) == ProgressValue().q(e, ctx)
    True
    """

    def __init__(self, base=None, prior: float = EVIDENCE_PRIOR,
                 discount: float = STEP_DISCOUNT):
        self.base = base if base is not None else ProgressValue()
        self.prior = prior
        self.discount = discount

    def q(self, edge: Edge, ctx: Context) -> float:
        base = self.base.q(edge, ctx)
        ev = handler_evidence(edge, ctx, self.prior)
        if ev is None:
            return base
        rate, w = ev
        steps = handler_steps(edge, ctx)
        return (1.0 - w) * base + w * rate * self.discount ** max(steps - 1.0, 0.0)


class ExperienceRisk:
    """``R`` = the base risk plus the retrieved failure rate of the edge's handler.

    ``R = R_base + scale * w * (1 - success_rate)``; with nothing retrieved, ``R = R_base``.

    >>> from hecg.core.emc import ErrorReport
    >>> from hecg.core.graph import CORR, Node
    >>> ctx = Context(Node("n0"), 1.0, ErrorReport("Timeout"), 0.0, {}, 2)
    >>> e = Edge("n0", "n0", CORR, "retry")
    >>> ExperienceRisk().r(e, ctx) == FailureRisk().r(e, ctx)
    True
    """

    def __init__(self, base=None, scale: float = 1.0, prior: float = EVIDENCE_PRIOR):
        self.base = base if base is not None else FailureRisk()
        self.scale = scale
        self.prior = prior

    def r(self, edge: Edge, ctx: Context) -> float:
        base = self.base.r(edge, ctx)
        ev = handler_evidence(edge, ctx, self.prior)
        if ev is None:
            return base
        rate, w = ev
        return base + self.scale * w * (1.0 - rate)
