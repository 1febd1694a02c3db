"""What a replanner is given at L3 (:class:`ReplanRequest`), and what a replanner is
(:class:`Planner`): the executor's side of replanning with the failure history.
"""

from __future__ import annotations

from typing import Any, Protocol

from hecg.core.environment import Action
from hecg.core.events import LLMExchange


class Planner(Protocol):
    def replan(self, request: ReplanRequest) -> tuple[list[Action], list[LLMExchange]]: ...


class ReplanRequest:
    """What a replanner gets: the failed node, the failure history, rejected actions, a hint."""

    def __init__(self, executor: Any, failed_node: str, hint: str | None):
        self.graph = executor.graph
        self.env = executor.env
        self.failed_node = failed_node
        self.history = list(executor.failure_history)
        self.rejected = sorted(executor.rejected)
        self.executed = [a.script() for a in executor.executed]
        self.hint = hint
        # a recovery method's explanation of the failure (REFLECT-style methods), if any
        self.explanation: str | None = None
        self.task = executor.graph.task
        # what experience retrieval returned at the last failure (candidate actions, known
        # failure modes, recovery patterns), for planners that use it
        last = next((ev for ev in reversed(executor.events) if ev.retrieved), None)
        self.retrieved = list(last.retrieved) if last else []

    def remaining(self) -> list[Action]:
        """The nominal actions from the failed node to the end of the plan."""
        out, cur, seen = [], self.failed_node, set()
        g = self.graph
        while cur and cur not in seen and g.has_node(cur):
            seen.add(cur)
            n = g.node(cur)
            if n.corrects:
                cur = n.corrects
                continue
            if n.action is not None:
                out.append(n.action)
            if n.terminal:
                break
            cur = g.main_successor(cur)
        return out


__all__ = ["Planner", "ReplanRequest"]
