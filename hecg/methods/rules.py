"""What the peers share: a rule's decision over a node's edges, each edge with its reason.

A peer's decision is a rule, not a score: :func:`decide_by` takes the first edge of the
wanted kind and gives every edge the reason the edge table shows (why the rule takes it or
leaves it). There are no softmax terms (``Q``, ``C``, ``R``, ``Phi`` stay 0).

Examples
--------
>>> from hecg.core.graph import CORR, FB, MAIN, Edge
>>> edges = [Edge("n", "m", MAIN), Edge("n", "n", CORR, "retry"),
...          Edge("n", "fb.replan", FB, "replan")]
>>> d = decide_by(edges, [(is_retry("n"), "retry 1 of 2")], {"main": "the action failed"})
>>> d.chosen, d.reason, [s.guard for s in d.scores]
('n>n:corr/retry', 'retry 1 of 2', ['the action failed', 'chosen: retry 1 of 2', 'not the rule'])
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from hecg.core.graph import CORR, Edge
from hecg.core.method import is_human, is_main, is_replan
from hecg.core.policy import Decision, EdgeScore

Rule = tuple[Callable[[Edge], bool], str]


def is_retry(node_id: str) -> Callable[[Edge], bool]:
    """A correction edge back to ``node_id`` itself: re-executing its action."""
    return lambda e: e.kind == CORR and e.target == node_id


def decide_by(edges: Sequence[Edge], rules: Sequence[Rule],
              why_not: dict[str, str] | None = None) -> Decision:
    """The first edge of the first rule that has one; every edge's reason (``why_not`` by
    edge kind for the edges left, else ``not the rule``)."""
    chosen, rule = None, "no edge the rule can take"
    for wanted, text in rules:
        for e in edges:
            if wanted(e):
                chosen, rule = e, text
                break
        if chosen is not None:
            break
    mine = f"chosen: {rule}"
    why = (why_not or {}).get
    scores = [EdgeScore(e.key, e.kind, e.target, e.handler, True, mine, p=1.0) if e is chosen
              else EdgeScore(e.key, e.kind, e.target, e.handler, False,
                             why(e.kind, "not the rule"))
              for e in edges]
    return Decision(scores, chosen.key if chosen is not None else None, rule)


def next_step(edges: Sequence[Edge]):
    """Every peer's decision after an action that succeeded: the main edge on."""
    return decide_by(edges, _NEXT, _NO_FAILURE)


_NEXT = ((is_main, "the action succeeded: the next step"),)
_NO_FAILURE = {"corr": "no failure", "opt": "no failure", "fb": "no failure"}


__all__ = ["decide_by", "next_step", "is_retry", "is_main", "is_replan", "is_human", "Rule"]
