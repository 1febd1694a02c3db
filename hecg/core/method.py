"""The seat of a recovery method: what happens after an action's outcome is measured.

The executor (:mod:`hecg.core.executor`) executes a node's action, measures its error and
classifies it with the error matrix; what comes next is the recovery method's. A method is
anything that answers :class:`RecoveryMethod`:

- :meth:`~RecoveryMethod.decide` at a node: every outgoing edge with whether it is
  admissible and why (the reason the edge table shows), and the edge chosen, with the rule
  that chose it (a :class:`~hecg.core.policy.Decision`);
- :meth:`~RecoveryMethod.check` before an action runs (assertion-style methods): the
  preconditions that do not hold on the observed state, each with the action that
  establishes it; the executor runs those first, then the action;
- :meth:`~RecoveryMethod.explain` at a failure: an explanation from the executed history
  (shown in the step's record), or ``None``;
- :meth:`~RecoveryMethod.replan_request`: what goes into a replan request (L3).

HECG's softmax policy (:class:`~hecg.core.policy.TransitionPolicy`) is one method, its
ablations ``flat`` and ``no_transition`` two more (:mod:`hecg.core.ablations`); the peers
of :mod:`hecg.methods` and any method registered under the ``hecg.methods`` entry point
group (:mod:`hecg.methods.registry`) are the others. Whatever the method, the plan, the
world, the faults, the replanner (L3) and the human (L4) stay the episode's.

:class:`Method` is a base with every optional hook left as it is; a method needs only
``name`` and :meth:`~Method.decide`. :class:`MethodSpec` is what a method is made from.

Examples
--------
>>> from hecg.core.emc import ErrorReport
>>> from hecg.core.graph import CORR, MAIN, Edge, Node
>>> from hecg.core.policy import Context
>>> class MainOnly(Method):
...     name = "main_only"
...     def decide(self, ctx, edges, force_fallback=False):
...         return self.pick(edges, lambda e: e.kind == MAIN, "main edges only")
>>> m = MainOnly(MethodSpec("main_only"))
>>> ctx = Context(Node("n", eps=0.1), 0.0, ErrorReport(), 0.0, {}, 0)
>>> d = m.decide(ctx, [Edge("n", "m", MAIN), Edge("n", "n", CORR, "retry")])
>>> d.chosen, d.reason, [s.guard for s in d.scores]
('n>m:main', 'main edges only', ['chosen: main edges only', 'not chosen'])
>>> isinstance(m, RecoveryMethod), m.to_json()
(True, {})
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

from hecg.core.environment import Action, Condition
from hecg.core.graph import FB, HUMAN_NODE, MAIN, REPLAN_NODE, Edge, Node
from hecg.core.params import PolicyParams
from hecg.core.policy import Context, Decision, EdgeScore
from hecg.exceptions import ConfigError


@dataclass
class MethodSpec:
    """What a recovery method is made from: its name, the episode's policy parameters,
    the method's own options (``--method-param KEY=VALUE``), and what the softmax policy
    uses (value and risk models, Phi, the threshold scale, sampling, the seed)."""

    name: str
    params: PolicyParams = field(default_factory=PolicyParams)
    options: dict[str, Any] = field(default_factory=dict)
    threshold_scale: float = 1.0
    sample: bool = False
    phi: Any = None
    value: Any = None
    risk: Any = None
    rng_seed: int | str = 0


@runtime_checkable
class RecoveryMethod(Protocol):
    """What the executor asks of a recovery method."""

    name: str
    params: PolicyParams        # the budgets the executor reads (attempts, replans, steps)
    threshold_scale: float
    softmax: bool               # its edge scores carry Q, C, R, Phi, logit and p
    chosen_by: str              # who chose the edge, in the step's event
    no_edge_note: str           # the step's note when it chooses no edge
    asserts: bool               # whether :meth:`check` asserts anything
    local_rules: bool           # a retry applies the error matrix's local rule first

    def thresholds(self, node: Node) -> tuple[float, float]:
        """``(eps, eps_max)`` of a node: whether its action failed is ``e > eps``."""

    def decide(self, ctx: Context, edges: list[Edge], force_fallback: bool = False
               ) -> Decision:
        """Every outgoing edge scored with its reason, and the one chosen (``None``: none)."""

    def check(self, node: Node, env: Any) -> list[tuple[Condition, Action]]:
        """The failed assertions before ``node``'s action and their recovery actions."""

    def explain(self, event: Any, executor: Any) -> dict[str, Any] | None:
        """An explanation of the failure of ``event``'s step (``None``: none)."""

    def replan_request(self, request: Any, executor: Any) -> Any:
        """The :class:`~hecg.core.replanning.ReplanRequest` that goes to the replanner."""

    def to_json(self) -> dict[str, Any]:
        """The method's own parameters (the session header's ``method.params``)."""


class Method:
    """A base for recovery methods: the options, the thresholds and no optional hook.

    Subclasses set ``name``, ``OPTIONS`` (option -> default; the options a spec may set)
    and :meth:`decide`. :meth:`pick` scores the edges for a rule that chooses one.
    """

    name = "method"
    OPTIONS: dict[str, Any] = {}
    softmax = False
    chosen_by = "policy"
    no_edge_note = "nothing left to try"
    asserts = False
    local_rules = False     # a retry is the bare action again (no error matrix's rule)

    def __init__(self, spec: MethodSpec | None = None):
        spec = spec or MethodSpec(self.name)
        unknown = sorted(set(spec.options) - set(self.OPTIONS))
        if unknown:
            known = ", ".join(self.OPTIONS) or "none"
            raise ConfigError(f"method {self.name!r} has no parameter {unknown[0]!r} "
                              f"(its parameters: {known})")
        self.spec = spec
        self.params = spec.params
        self.threshold_scale = spec.threshold_scale
        self.options = {**self.OPTIONS, **spec.options}
        for k, default in self.OPTIONS.items():
            self.options[k] = _option(self.name, k, self.options[k], default)

    def thresholds(self, node: Node) -> tuple[float, float]:
        return node.eps * self.threshold_scale, node.eps_max * self.threshold_scale

    def decide(self, ctx: Context, edges: list[Edge], force_fallback: bool = False
               ) -> Decision:
        """The edge to take at a node (every method defines its own)."""
        raise NotImplementedError(f"{type(self).__name__} does not define decide()")

    def check(self, node: Node, env: Any) -> list[tuple[Condition, Action]]:
        return []

    def explain(self, event: Any, executor: Any) -> dict[str, Any] | None:
        return None

    def replan_request(self, request: Any, executor: Any) -> Any:
        return request

    def to_json(self) -> dict[str, Any]:
        return {k: self.options[k] for k in self.OPTIONS}

    # -- helpers for rules ------------------------------------------------------------------
    @staticmethod
    def pick(edges: list[Edge], wanted: Callable[[Edge], bool], rule: str) -> Decision:
        """The first edge ``wanted`` accepts, chosen by ``rule``; every edge's reason says
        whether the rule chose it."""
        chosen = next((e for e in edges if wanted(e)), None)
        scores = [EdgeScore(e.key, e.kind, e.target, e.handler, e is chosen,
                            f"chosen: {rule}" if e is chosen else "not chosen",
                            p=1.0 if e is chosen else 0.0) for e in edges]
        return Decision(scores, chosen.key if chosen else None,
                        rule if chosen else f"{rule}: no such edge")

    @staticmethod
    def failed(ctx: Context, eps: float) -> bool:
        return ctx.e > eps


def is_main(edge: Edge) -> bool:
    return edge.kind == MAIN


def is_replan(edge: Edge) -> bool:
    """A fallback to the replanning node (L3)."""
    return edge.kind == FB and edge.target == REPLAN_NODE


def is_human(edge: Edge) -> bool:
    """A fallback to the human node (L4)."""
    return edge.kind == FB and edge.target == HUMAN_NODE


def _option(method: str, key: str, value: Any, default: Any) -> Any:
    """``value`` as the kind of ``default`` (a ``--method-param`` gives text)."""
    kind = type(default)
    try:
        if kind is bool and isinstance(value, str):
            if value.lower() not in ("true", "false", "1", "0", "yes", "no"):
                raise ValueError(value)
            return value.lower() in ("true", "1", "yes")
        out = kind(value)
    except (TypeError, ValueError):
        raise ConfigError(f"method {method!r}: parameter {key!r} must be "
                          f"{kind.__name__}, got {value!r}") from None
    if isinstance(out, int | float) and not isinstance(out, bool) and out < 0:
        raise ConfigError(f"method {method!r}: parameter {key!r} must not be negative")
    return out


__all__ = ["RecoveryMethod", "Method", "MethodSpec", "is_main", "is_replan", "is_human"]
