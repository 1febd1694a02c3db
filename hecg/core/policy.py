"""The transition policy of paper section 3.3 (MDTS).

At a node with error ``e_i``, guards decide which outgoing edges are admissible:

============  ===============================================================
kind          admissible when
============  ===============================================================
``main``      ``e_i <= eps_i``
``corr``      ``eps_i < e_i <= eps_max_i``
``opt``       ``eps_i < e_i <= eps_max_i``
``fb``        ``e_i > eps_i`` (and it is the only kind left once ``e_i > eps_max_i``)
============  ===============================================================

The fallback guard is wider than the paper's threshold equation (``fb`` only above
``eps_max``): it lets probability mass move to fallback after repeated failure through the
risk term, as in the paper's mug example, instead of through a hard switch. Above
``eps_max`` the guards are exactly the paper's.

Among admissible edges the policy is
``softmax((alpha Q - beta C - gamma R + lambda Phi) / T)``; every term is kept per edge.
``Q`` and ``R`` come from pluggable models (:class:`ValueModel`, :class:`RiskModel`) so that
experience retrieval can inform them; ``Phi`` from an LLM scorer when one is configured.
When the error matrix gives a belief over two or more error types
(:attr:`~hecg.core.emc.ErrorReport.hypotheses`), ``Q`` and ``R`` are their expectations over it,
``sum_k p_k q(edge, report_k)``, rather than the values of the most likely type alone
(:func:`expected`); the fixed-priority variant keeps to the most likely type.
Every number here (weights, temperature, costs, the value and risk constants) comes from a
:class:`~hecg.core.params.PolicyParams`.
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Protocol

from hecg.core.emc import ErrorReport
from hecg.core.graph import CORR, FB, MAIN, OPT, Edge, Node
from hecg.core.params import PolicyParams
from hecg.exceptions import ConfigError
from hecg.seeding import LazyRandom
from hecg.vocab import Handler, Level

# Handlers that a retry edge carries out (local rules applied before re-executing).
RETRY_FAMILY = frozenset({Handler.RETRY, Handler.WAIT_RETRY, Handler.REINIT_SENSORS,
                          Handler.RECALIBRATE, Handler.REPAIR_NAME})


@dataclass(slots=True)
class EdgeScore:
    """One outgoing edge's terms in the policy."""

    key: str
    kind: str
    target: str
    handler: str
    admissible: bool
    guard: str
    Q: float = 0.0
    C: float = 0.0
    R: float = 0.0
    Phi: float = 0.0
    logit: float = float("-inf")
    p: float = 0.0

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> EdgeScore:
        return cls(**d)


@dataclass
class Decision:
    """What the policy saw and chose at one node."""

    scores: list[EdgeScore]
    chosen: str | None
    reason: str = ""

    def score(self, key: str) -> EdgeScore | None:
        return next((s for s in self.scores if s.key == key), None)


@dataclass
class Context:
    """The belief the policy scores against: progress and the episode's failure history."""

    node: Node
    e: float
    report: ErrorReport
    progress: float                 # fraction of the nominal path done
    edge_failures: dict[str, int]   # edge key -> failures after taking it from this node
    node_failures: int              # failures at this node so far (this one included)
    eps_scale: float = 1.0
    extra: dict[str, Any] = field(default_factory=dict)


class ValueModel(Protocol):
    def q(self, edge: Edge, ctx: Context) -> float: ...


class RiskModel(Protocol):
    def r(self, edge: Edge, ctx: Context) -> float: ...


class ProgressValue:
    """Q from progress and from how well an edge's handler fits the EMC class.

    A main edge moves progress forward (``q_main``, 1). A correction or option edge is worth
    what it is likely to recover: ``q_fit`` (1) when its handler is the one the error matrix
    names, ``q_local_retry`` (0.6) for a plain retry of a local (L1) error, ``q_other`` (0.3)
    otherwise. Fallbacks are worth more as the correction level rises (replanning at L3, a
    human at L4). The numbers are those of ``params`` (default :class:`PolicyParams`).
    """

    def __init__(self, params: PolicyParams | None = None):
        self.params = params or PolicyParams()

    def q(self, edge: Edge, ctx: Context) -> float:
        rep, p = ctx.report, self.params
        if edge.kind == MAIN:
            return p.q_main
        wanted = rep.handler
        if edge.kind == FB:
            if edge.handler == Handler.HUMAN:
                return {Level.L4: p.q_human_l4,
                        Level.L3: p.q_human_l3}.get(rep.level, p.q_human_other)
            return {Level.L3: p.q_replan_l3, Level.L4: p.q_replan_l4,
                    Level.L2: p.q_replan_l2}.get(rep.level, p.q_replan_other)
        retry = edge.handler == Handler.RETRY
        if edge.handler == wanted or (retry and wanted in RETRY_FAMILY):
            return p.q_fit
        if retry and wanted == Handler.REPOSITION and _repositions(ctx.node):
            return p.q_fit  # the node's own action brings the agent close: retrying repositions
        if retry and rep.level == Level.L1:
            return p.q_local_retry
        return p.q_other


class TableValue:
    """Q looked up in a table learned from outcomes, :class:`ProgressValue` where it has no row.

    ``params.value_table`` holds ``(error type, handler, failures bucket, q)`` rows
    (:mod:`hecg.learning.outcomes`); a correction, option or fallback edge whose
    ``(report type, handler, bucket)`` has a row gets its ``q``, the bucket being
    ``min(failures at the node before this one, max bucket in the table)``; a row of type
    ``"*"`` holds for every error type without a row of its own (a value pooled over the
    types). Main edges and edges without a row keep :class:`ProgressValue`'s value.

    >>> from hecg.core.graph import CORR, Node
    >>> table = TableValue(PolicyParams(value_table=(("Timeout", "retry", 0, 0.42),)))
    >>> ctx = Context(Node("n0"), 1.0, ErrorReport("Timeout", level="L1",
    ...               handler="wait_retry"), 0.0, {}, 1)
    >>> table.q(Edge("n0", "n0", CORR, "retry"), ctx), ProgressValue().q(
    ...     Edge("n0", "n0", CORR, "retry"), ctx)
    (0.42, 1.0)
    """

    def __init__(self, params: PolicyParams | None = None):
        self.params = params or PolicyParams()
        self.fallback = ProgressValue(self.params)
        self.table = {(t, h, b): q for t, h, b, q in self.params.value_table}
        self.top_bucket = max((b for _, _, b, _ in self.params.value_table), default=0)

    def q(self, edge: Edge, ctx: Context) -> float:
        if edge.kind != MAIN:
            bucket = min(max(ctx.node_failures - 1, 0), self.top_bucket)
            hit = self.table.get((ctx.report.type, edge.handler, bucket))
            if hit is None:
                hit = self.table.get(("*", edge.handler, bucket))
            if hit is not None:
                return hit
        return self.fallback.q(edge, ctx)


def _repositions(node: Node) -> bool:
    ids = set(node.action.object_ids) if node.action else set()
    return any(c.relation in ("CLOSE", "INSIDE") and c.to_id in ids for c in node.o_hat)


class FailureRisk:
    """R from repeated failures at this node and edge, and from the observed severity.

    ``R = rho * failures after taking this edge here + sigma * failures at the node
    + severity penalty`` (local edges are risky under a critical error): ``risk_edge``,
    ``risk_node`` and ``risk_critical`` of :class:`PolicyParams` (0.8, 0.2, 3).
    """

    def __init__(self, rho: float | None = None, sigma: float | None = None,
                 critical: float | None = None, params: PolicyParams | None = None):
        p = params or PolicyParams()
        self.rho = p.risk_edge if rho is None else rho
        self.sigma = p.risk_node if sigma is None else sigma
        self.critical = p.risk_critical if critical is None else critical

    def r(self, edge: Edge, ctx: Context) -> float:
        if edge.kind == MAIN:
            return 0.0
        r = self.rho * ctx.edge_failures.get(edge.key, 0)
        if edge.kind != FB:
            r += self.sigma * max(ctx.node_failures - 1, 0)
            if ctx.report.severity == "critical":
                r += self.critical
        return r


def expected(f: Callable[[Edge, Context], float], edge: Edge, ctx: Context) -> float:
    """``f(edge, ctx)`` in expectation over the belief of ``ctx.report``: the sum over its
    hypotheses of ``p * f(edge, ctx with that hypothesis' report)``; with fewer than two
    hypotheses, ``f(edge, ctx)`` itself.

    >>> from hecg.core.graph import CORR, Node
    >>> a = ErrorReport("Timeout", level="L1", handler="wait_retry")
    >>> b = ErrorReport("CollisionDetected", level="L2", handler="reroute")
    >>> split = ErrorReport("Timeout", level="L1", handler="wait_retry",
    ...                     hypotheses=[(0.75, a), (0.25, b)])
    >>> ctx = Context(Node("n0"), 1.0, split, 0.0, {}, 1)
    >>> retry = Edge("n0", "n0", CORR, "retry")
    >>> ProgressValue().q(retry, ctx), round(expected(ProgressValue().q, retry, ctx), 6)
    (1.0, 0.825)
    """
    hyps = ctx.report.hypotheses
    if len(hyps) < 2:
        return f(edge, ctx)
    return math.fsum(p * f(edge, replace(ctx, report=rep)) for p, rep in hyps)


VARIANTS = ("flat", "no_transition", "no_value", "no_cost", "no_risk", "no_llm", "full")
# Edge priority of the fixed-priority variant (w/o transition policy).
FIXED_PRIORITY = {MAIN: 0, CORR: 1, OPT: 2, FB: 3}


def guard(kind: str, e: float, eps: float, eps_max: float) -> tuple[bool, str]:
    """Whether an edge kind is admissible at error ``e``, and the guard that decided it.

    The reason is a short formula over ``e``, ``eps`` and ``eps_max`` (their values are in the
    step's event).

    >>> guard("corr", 0.5, 0.1, 1.0)
    (True, 'eps < e <= eps_max')
    >>> guard("main", 0.5, 0.1, 1.0)
    (False, 'e > eps')
    """
    if kind == MAIN:
        return (True, "e <= eps") if e <= eps else (False, "e > eps")
    if kind in (CORR, OPT):
        if e <= eps:
            return False, "e <= eps"
        return (True, "eps < e <= eps_max") if e <= eps_max else (False, "e > eps_max")
    if kind == FB:
        return (True, "e > eps") if e > eps else (False, "e <= eps")
    return False, f"unknown kind {kind}"


_NEG_INF = float("-inf")


def softmax(logits: list[float], temperature: float = 1.0) -> list[float]:
    """Numerically stable softmax; ``-inf`` logits get probability 0.

    >>> [round(p, 3) for p in softmax([0.0, 1.0, float('-inf')])]
    [0.269, 0.731, 0.0]
    """
    finite = [x for x in logits if x != _NEG_INF]
    if not finite:
        return [0.0] * len(logits)
    m = max(finite)
    t = max(temperature, 1e-9)
    ex = [0.0 if x == _NEG_INF else math.exp((x - m) / t) for x in logits]
    s = sum(ex)
    return [x / s for x in ex]


PhiScorer = Callable[[Context, list[Edge]], dict[str, float]]


class TransitionPolicy:
    """HECG's recovery method: scores a node's outgoing edges and picks one by the softmax.

    The paper's policy (a :class:`~hecg.core.method.RecoveryMethod`): the guards of the edge
    kinds, then ``softmax((alpha Q - beta C - gamma R + lambda Phi) / T)`` over the admissible
    edges. Its two ablations of the correction machinery are methods of their own that keep
    its guards and terms (:class:`FlatExecution`, :class:`FixedPriority`): ``TransitionPolicy("flat")`` and
    ``TransitionPolicy("no_transition")`` make them.

    Parameters
    ----------
    variant : one of :data:`VARIANTS`. ``no_value`` / ``no_cost`` / ``no_risk`` /
        ``no_llm`` zero one weight; ``no_transition`` replaces the softmax with a fixed
        edge priority (corr before opt before fb, the EMC's handler first) under the same
        guards; ``flat`` admits main edges only.
    params : the numbers of the policy (default :class:`PolicyParams`); the variant's own
        are ``params.for_variant(variant)`` (:attr:`params`, also :attr:`weights`).
    value, risk : the Q and R models (default :class:`ProgressValue` and
        :class:`FailureRisk` over ``params``).
    threshold_scale : multiplies every node's ``eps`` and ``eps_max`` (sensitivity sweep).
    sample : draw the edge from the softmax (seeded ``rng``) instead of taking its argmax;
        for exploration when experience is being collected.
    rng, rng_seed : the random numbers of ``sample``, or the seed they are made from.
    phi : an LLM scorer returning ``{edge key: Phi}``; without one Phi = 0.

    Examples
    --------
    >>> type(TransitionPolicy("flat")).__name__, TransitionPolicy("flat").name
    ('FlatExecution', 'flat')
    >>> TransitionPolicy("no_risk").softmax, TransitionPolicy("no_transition").softmax
    (True, False)
    """

    #: its edge scores carry the softmax's terms (Q, C, R, Phi, logit, p)
    softmax = True
    #: who chose an edge, in the step's event
    chosen_by = "policy"
    #: the step's note when no edge is admissible
    no_edge_note = "nothing left to try"
    #: whether Q and R are expectations over the error matrix's belief
    expected_terms = True
    #: an assertion before each action (:meth:`check`): none
    asserts = False
    #: a retry edge applies the error matrix's local rule (re-initialise the sensors,
    #: recalibrate, repair the action's name) before re-executing
    local_rules = True

    def __new__(cls, variant: str = "full", *args, **kwargs):
        if cls is TransitionPolicy and variant in ("flat", "no_transition"):
            cls = FlatExecution if variant == "flat" else FixedPriority
        return super().__new__(cls)

    def __init__(self, variant: str = "full", params: PolicyParams | None = None,
                 value: ValueModel | None = None, risk: RiskModel | None = None,
                 phi: PhiScorer | None = None, threshold_scale: float = 1.0,
                 sample: bool = False, rng: random.Random | None = None,
                 rng_seed: int | str = 0):
        if variant not in VARIANTS:
            raise ConfigError(f"unknown variant {variant!r}; choose from {', '.join(VARIANTS)}")
        if threshold_scale <= 0:
            raise ConfigError("threshold scale must be positive")
        self.variant = self.name = variant
        self.params = self.weights = (params or PolicyParams()).for_variant(variant)
        self.value = value or (TableValue(self.params) if self.params.value_table
                               else ProgressValue(self.params))
        self.risk = risk or FailureRisk(params=self.params)
        self.phi = None if variant == "no_llm" or not self.uses_phi else phi
        self.threshold_scale = threshold_scale
        self.sample = sample
        self._rng, self._rng_seed = rng, rng_seed

    #: whether the LLM's Phi term is scored at all
    uses_phi = True

    #: the random numbers of a sampled choice: ``rng``, else seeded by ``rng_seed`` (made on
    #: first use: a policy that does not sample draws none)
    rng = LazyRandom()

    def to_json(self) -> dict[str, Any]:
        """The method's own parameters beyond the policy's numbers (the header's ``"policy"``
        holds those): none."""
        return {}

    def thresholds(self, node: Node) -> tuple[float, float]:
        return node.eps * self.threshold_scale, node.eps_max * self.threshold_scale

    def admit(self, kind: str, e: float, eps: float, eps_max: float, force_fallback: bool,
              ctx: Context) -> tuple[bool, str]:
        """Whether an edge kind is admissible at this node, and why: the kinds' guards
        (:func:`guard`), then the attempt budget (only fallbacks once it is spent)."""
        ok, why = guard(kind, e, eps, eps_max)
        if ok and force_fallback and kind != FB:
            return False, "attempt budget at this node is spent"
        return ok, why

    def decide(self, ctx: Context, edges: list[Edge], force_fallback: bool = False) -> Decision:
        """Score ``edges`` (the node's out-edges) and choose one (``None`` if none admissible).

        ``force_fallback``: the node's attempt budget is spent; only fallback edges remain.
        """
        eps, eps_max = self.thresholds(ctx.node)
        scores: list[EdgeScore] = []
        admissible: list[tuple[EdgeScore, Edge]] = []
        e = ctx.e
        verdicts: dict[str, tuple[bool, str]] = {}     # the guards depend on the kind alone
        for edge in edges:
            kind = edge.kind
            verdict = verdicts.get(kind)
            if verdict is None:
                verdict = verdicts[kind] = self.admit(kind, e, eps, eps_max, force_fallback,
                                                      ctx)
            ok, why = verdict
            score = EdgeScore(edge.key, kind, edge.target, edge.handler, ok, why)
            scores.append(score)
            if ok:
                admissible.append((score, edge))
        if not admissible:
            return Decision(scores, None, "no admissible edge")
        phi = self.phi(ctx, [e for _, e in admissible]) if self.phi else {}
        w = self.weights
        top = not self.expected_terms   # the most likely type only
        for s, e in admissible:
            s.Q = self.value.q(e, ctx) if top else expected(self.value.q, e, ctx)
            s.C = e.cost if e.cost is not None else w.cost(e.handler)
            s.R = self.risk.r(e, ctx) if top else expected(self.risk.r, e, ctx)
            s.Phi = float(phi.get(e.key, 0.0))
            s.logit = w.alpha * s.Q - w.beta * s.C - w.gamma * s.R + w.lam * s.Phi
        return self.choose(ctx, scores, admissible)

    def choose(self, ctx: Context, scores: list[EdgeScore],
               admissible: list[tuple[EdgeScore, Edge]]) -> Decision:
        """Pick among the scored admissible edges: the softmax's argmax (or a draw)."""
        w = self.weights
        if len(admissible) == 1 and not self.sample and math.isfinite(admissible[0][0].logit):
            only = admissible[0][0]     # what the softmax gives one finite logit
            only.p = 1.0
            return Decision(scores, only.key, "argmax of the softmax policy")
        probs = softmax([s.logit for s in scores], w.temperature)
        for s, p in zip(scores, probs, strict=True):
            s.p = p
        if self.sample:
            cands = [s for s, _ in admissible]
            pick = self.rng.choices(cands, weights=[s.p for s in cands])[0]
            return Decision(scores, pick.key, "sampled from the softmax policy")
        best = max((s for s, _ in admissible), key=lambda s: (s.p, -FIXED_PRIORITY[s.kind]))
        return Decision(scores, best.key, "argmax of the softmax policy")

    # the hooks of a recovery method the softmax policy leaves as they are
    def check(self, node: Node, env: Any) -> list:
        """Failed assertions before ``node``'s action: none (see
        :class:`~hecg.core.method.RecoveryMethod`)."""
        return []

    def explain(self, event: Any, executor: Any) -> dict[str, Any] | None:
        """An explanation of a failure: none."""
        return None

    def replan_request(self, request: Any, executor: Any) -> Any:
        """What goes to the replanner: the request as the executor made it."""
        return request


# -- HECG's two ablations of the correction machinery, recovery methods of their own: both
# keep the softmax policy's guards and terms and replace one part of it


class FlatExecution(TransitionPolicy):
    """``flat``: main edges only; a failure has no admissible edge and ends the episode
    (the plan executed open loop, the paper's baseline).

    >>> from hecg.core.graph import Node
    >>> edges = [Edge("n", "m", MAIN), Edge("n", "n", CORR, "retry"),
    ...          Edge("n", "fb.replan", FB, "replan")]
    >>> ctx = Context(Node("n", eps=0.1, eps_max=1.0), 0.5, ErrorReport("Timeout",
    ...               level="L1", handler="wait_retry"), 0.0, {}, 1)
    >>> d = TransitionPolicy("flat").decide(ctx, edges)
    >>> d.chosen, d.score("n>n:corr/retry").guard
    (None, 'flat execution takes main edges only')
    """

    uses_phi = False
    no_edge_note = "stopped at the first failure"

    def admit(self, kind, e, eps, eps_max, force_fallback, ctx):
        if kind != MAIN:
            return False, "flat execution takes main edges only"
        return super().admit(kind, e, eps, eps_max, force_fallback, ctx)


class FixedPriority(TransitionPolicy):
    """``no_transition`` ("w/o transition policy"): the guards of the softmax policy, the
    softmax replaced by a fixed edge priority (corr before opt before fb, the error matrix's
    handler first; a fallback only at L3/L4 while a correction is still admissible).

    >>> from hecg.core.graph import Node
    >>> edges = [Edge("n", "m", MAIN), Edge("n", "n", CORR, "retry"),
    ...          Edge("n", "fb.replan", FB, "replan")]
    >>> ctx = Context(Node("n", eps=0.1, eps_max=1.0), 0.5, ErrorReport("Timeout",
    ...               level="L1", handler="wait_retry"), 0.0, {}, 1)
    >>> d = TransitionPolicy("no_transition").decide(ctx, edges)
    >>> d.chosen, d.reason, d.score("n>fb.replan:fb/replan").guard
    ('n>n:corr/retry', 'fixed edge priority', 'fixed priority: fallback only at L3/L4')
    """

    uses_phi = False
    softmax = False
    chosen_by = "priority"
    expected_terms = False      # the most likely error type only

    def admit(self, kind, e, eps, eps_max, force_fallback, ctx: Context):
        ok, why = super().admit(kind, e, eps, eps_max, force_fallback, ctx)
        if ok and kind == FB and eps < e <= eps_max and not force_fallback and \
                ctx.report.level not in (Level.L3, Level.L4):
            return False, "fixed priority: fallback only at L3/L4"
        return ok, why

    def choose(self, ctx: Context, scores, admissible) -> Decision:
        wanted = ctx.report.handler

        def rank(item):
            s, e = item
            fits = e.handler == wanted or (e.handler == Handler.RETRY and wanted in RETRY_FAMILY)
            tried = ctx.edge_failures.get(e.key, 0)
            exhausted = tried >= self.params.priority_exhausted_after
            return (exhausted, FIXED_PRIORITY[s.kind] if s.kind != FB else 3 +
                    (0 if (e.handler == Handler.HUMAN) == (ctx.report.level == Level.L4) else 1),
                    not fits, s.key)

        best, _ = min(admissible, key=rank)
        for s, _ in admissible:
            s.p = 1.0 if s is best else 0.0
        return Decision(scores, best.key, "fixed edge priority")


def probabilities(scores: list[EdgeScore], params: PolicyParams) -> dict[str, float]:
    """What each edge's probability would be under ``params``, from the logged terms.

    The softmax of ``(alpha Q - beta C - gamma R + lambda Phi) / T`` over the admissible
    scores, with the weights and temperature of ``params`` and each edge's logged ``Q``,
    ``C``, ``R`` and ``Phi`` (the terms are not scored again: a change of the value or risk
    constants or of a handler's cost does not show here). Guarded edges get 0. Pass the
    variant's parameters (``params.for_variant(variant)``) to compare with the logged ``p``.

    >>> s = [EdgeScore("a", CORR, "n0", "retry", True, "", Q=1.0, C=0.2),
    ...      EdgeScore("b", FB, "__replan__", "replan", True, "", Q=0.6, C=1.0),
    ...      EdgeScore("c", MAIN, "n1", "", False, "e > eps")]
    >>> {k: round(p, 3) for k, p in probabilities(s, PolicyParams()).items()}
    {'a': 0.832, 'b': 0.168, 'c': 0.0}
    >>> {k: round(p, 3) for k, p in probabilities(s, PolicyParams(beta=5.0)).items()}
    {'a': 0.992, 'b': 0.008, 'c': 0.0}
    """
    logits = [params.alpha * s.Q - params.beta * s.C - params.gamma * s.R + params.lam * s.Phi
              if s.admissible else float("-inf") for s in scores]
    logits = [x if not math.isnan(x) else float("-inf") for x in logits]
    return {s.key: p for s, p in zip(scores, softmax(logits, params.temperature), strict=True)}
