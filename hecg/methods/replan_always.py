"""``replan_always``: the replanning baseline of EAI (Li et al. 2024) and DEPS (Wang et al. 2023).

Li, M. et al., "Embodied Agent Interface: Benchmarking LLMs for Embodied Decision Making",
NeurIPS 2024 (Datasets and Benchmarks); Wang, Z. et al., "Describe, Explain, Plan and
Select: Interactive Planning with Large Language Models Enables Open-World Multi-Task
Agents", NeurIPS 2023. When an action fails, the planner is asked again with what has
failed so far, and execution goes on with the new plan.

Kept: replanning at once at any failure with the failure history (the episode's replanner,
the one HECG's L3 gets), and the human (L4) when replanning fails or its budget is spent.

Replaced: DEPS's explainer and selector (the failure history is the description; the
replanner's plan is taken as it is). No retry, no error type, no typed edge.

Examples
--------
>>> from hecg.core.emc import ErrorReport
>>> from hecg.core.graph import CORR, FB, MAIN, Edge, Node
>>> from hecg.core.policy import Context
>>> edges = [Edge("n", "m", MAIN), Edge("n", "n", CORR, "retry"),
...          Edge("n", "fb.replan", FB, "replan")]
>>> ReplanAlways().decide(Context(Node("n", eps=0.1), 1.0, ErrorReport(), 0.0, {}, 1),
...                       edges).chosen
'n>fb.replan:fb/replan'
"""

from __future__ import annotations

from hecg.core.method import Method, MethodSpec
from hecg.methods.rules import decide_by, is_human, is_replan, next_step


class ReplanAlways(Method):
    """Any failure replans at once with the failure history."""

    name = "replan_always"
    local_rules = False

    def decide(self, ctx, edges, force_fallback=False):
        eps, _ = self.thresholds(ctx.node)
        if ctx.e <= eps:
            return next_step(edges)
        return decide_by(edges, [(is_replan, "a failure: replan at once with the failure "
                                  "history"), (is_human, "no replanning edge: ask a human")],
                         {"main": "the action failed", "corr": "no local recovery: replan",
                          "opt": "no local recovery: replan"})


__all__ = ["ReplanAlways", "MethodSpec"]
