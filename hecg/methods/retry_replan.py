"""``retry_replan``: closed-loop feedback as in Inner Monologue (Huang et al. 2022).

Huang, W. et al., "Inner Monologue: Embodied Reasoning through Planning with Language
Models", CoRL 2022. A success detector tells the planner whether each step worked; a failed
step is tried again, and the planner, shown the failure as feedback, plans anew.

Kept: success detection (the executor's measured error against the node's threshold, the
same as HECG's), re-executing a failed action, replanning with the failure as feedback (the
episode's replanner, the one HECG's L3 gets, with the failure history), and the human (L4)
when replanning fails or its budget is spent (the executor's rule for every method).

Replaced: the language model's own choice of when to replan by a fixed rule: a failed
action is retried up to ``k`` times (a parameter, default 2), then replanned. No error type
is read, no typed edge is taken (no correction node, option or local rule: a retry is the
bare action again).

Examples
--------
>>> from hecg.core.emc import ErrorReport
>>> from hecg.core.graph import CORR, FB, MAIN, Edge, Node
>>> from hecg.core.policy import Context
>>> m = RetryReplan(MethodSpec("retry_replan", options={"k": 1}))
>>> edges = [Edge("n", "m", MAIN), Edge("n", "n", CORR, "retry"),
...          Edge("n", "fb.replan", FB, "replan")]
>>> node, rep = Node("n", eps=0.1), ErrorReport("Timeout")
>>> m.decide(Context(node, 1.0, rep, 0.0, {}, 1), edges).reason
'failure 1: retry 1 of 1'
>>> m.decide(Context(node, 1.0, rep, 0.0, {}, 2), edges).chosen
'n>fb.replan:fb/replan'
"""

from __future__ import annotations

from hecg.core.method import Method, MethodSpec
from hecg.methods.rules import decide_by, is_human, is_replan, is_retry, next_step


class RetryReplan(Method):
    """Retry a failed action up to ``k`` times, then replan with the failure as feedback."""

    name = "retry_replan"
    OPTIONS = {"k": 2}
    local_rules = False

    def decide(self, ctx, edges, force_fallback=False):
        eps, _ = self.thresholds(ctx.node)
        if ctx.e <= eps:
            return next_step(edges)
        k = self.options["k"]
        n = ctx.node_failures           # failures at this node, this one included
        rules = []
        if n <= k and not force_fallback:
            rules.append((is_retry(ctx.node.id), f"failure {n}: retry {n} of {k}"))
        rules += [(is_replan, f"failure {n}, {k} retries spent: replan with the failure as "
                   "feedback"), (is_human, "no replanning edge: ask a human")]
        return decide_by(edges, rules, {"main": "the action failed",
                                        "opt": "no typed recovery: retry or replan",
                                        "corr": "no typed recovery: a bare retry only"})


__all__ = ["RetryReplan", "MethodSpec"]
