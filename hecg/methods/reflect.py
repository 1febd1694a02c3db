"""``reflect``: explain the failure from the executed history, then correct it, as in
REFLECT (Liu et al. 2023).

Liu, Z., Bahety, A. and Song, S., "REFLECT: Summarizing Robot Experiences for Failure
Explanation and Correction", CoRL 2023. A hierarchical summary of the robot's past
experience is searched for the cause of a failure; the explanation goes to the planner,
which corrects the plan from where things went wrong.

Kept: at a failure an explanation built from the executed history: the earliest executed
step whose effect the failure contradicts (one of its expected conditions, on an object of
the failed action, no longer holds on the observed state), or the failed precondition when
no step is contradicted; the explanation is in the step's record (``explanation``) and the
workbench; the replan (the episode's replanner, the one HECG's L3 gets) starts from the
explained step rather than the failed one, and is given the explanation. The human (L4) when
replanning fails or its budget is spent.

Replaced: the sensory summary and the language model's reasoning over it by the executed
steps' expected conditions checked against the observed state; no retry, no error type,
no typed edge.

Examples
--------
>>> from hecg.core.emc import ErrorReport
>>> from hecg.core.graph import CORR, FB, MAIN, Edge, Node
>>> from hecg.core.policy import Context
>>> edges = [Edge("n", "m", MAIN), Edge("n", "fb.replan", FB, "replan")]
>>> Reflect().decide(Context(Node("n", eps=0.1), 1.0, ErrorReport(), 0.0, {}, 1),
...                  edges).reason
'a failure, explained: replan from the explained step'
"""

from __future__ import annotations

from typing import Any

from hecg.core.method import Method, MethodSpec
from hecg.methods.rules import decide_by, is_human, is_replan, next_step
from hecg.vocab import StepKind


class Reflect(Method):
    """Explain a failure from the executed history; replan from the explained step."""

    name = "reflect"
    local_rules = False

    def decide(self, ctx, edges, force_fallback=False):
        eps, _ = self.thresholds(ctx.node)
        if ctx.e <= eps:
            return next_step(edges)
        return decide_by(edges, _RULES, _WHY_NOT)

    def explain(self, event: Any, executor: Any) -> dict[str, Any]:
        """The earliest executed step whose effect the failure of ``event`` contradicts, else
        the failed precondition (see the module text)."""
        env, graph = executor.env, executor.graph
        node = graph.node(event.node)
        ids = set(node.action.object_ids) if node.action is not None else set()
        # a node met again reads the same expected conditions on the same state: each node
        # is looked at once, at its first step that succeeded
        seen: set[str] = set()
        action = StepKind.ACTION
        for past in executor.events if ids else ():
            if past.kind != action or past.node in seen or past.e > past.eps:
                continue        # (``past.failed``, spelled out: this loop reads every step)
            seen.add(past.node)
            if not graph.has_node(past.node):
                continue
            for c in graph.node(past.node).o_hat:
                if (c.from_id in ids or c.to_id in ids) and env.holds(c) is False:
                    text = (f"{event.action} failed because {c.describe()}, the effect of "
                            f"step {past.index} ({past.action}), no longer holds")
                    return {"step": past.index, "node": past.node, "action": past.action,
                            "contradicted": c.describe(), "failed_step": event.index,
                            "text": text}
        obs = event.observation or {}
        missing = list(obs.get("missing_preconditions") or [])
        if not missing:
            missing = [c.describe() for c in node.o_hat if env.holds(c) is False]
        why = ", ".join(missing[:3]) or event.report.type
        return {"step": event.index, "node": event.node, "action": event.action,
                "precondition": why, "failed_step": event.index,
                "text": f"{event.action} failed: {why} (no earlier step is contradicted)"}

    def replan_request(self, request: Any, executor: Any) -> Any:
        """The request from the explained step on, with the explanation."""
        why = executor.memory.explanation
        if why and executor.graph.has_node(why["node"]):
            request.failed_node = why["node"]
            request.explanation = why["text"]
        return request


_RULES = ((is_replan, "a failure, explained: replan from the explained step"),
          (is_human, "no replanning edge: ask a human"))
_WHY_NOT = {"main": "the action failed", "corr": "the correction is a replan",
            "opt": "the correction is a replan"}

__all__ = ["Reflect", "MethodSpec"]
