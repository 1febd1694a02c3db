"""Phi_LLM: the semantic feasibility of each admissible edge at a decision point (paper 3.3).

:class:`LLMPhi` is the policy's ``phi`` hook. It asks the model only at a real decision
point (two or more admissible edges), once for all of them, and caches the answer by
(context, candidates): the failed action, its error type and source, and each candidate's
kind, handler and target action. The model rates every option from 0 to 10; ``Phi`` is the
rating / 10. Each call's prompt and raw answer go into the step's ``llm_calls`` (through
``ctx.extra["llm_calls"]``), and the Phi values into its edge scores, so replay serves them
back with :class:`RecordedPhi` and needs no model.

Examples
--------
>>> from hecg.core.graph import Edge
>>> describe_edge(Edge("n1", "fb.replan", "fb", "replan"), None)
'make a new plan for the rest of the task'
"""

from __future__ import annotations

import json
import math
from typing import Any

from hecg.core.graph import FB, Edge, PlanGraph
from hecg.core.policy import Context
from hecg.exceptions import HECGError
from hecg.io import safeio
from hecg.llm.base import LLMBackend
from hecg.vocab import Handler, StepKind

RATINGS = list(range(11))
SYSTEM = ("You judge recovery options of a household robot. Rate how likely each option is "
          "to succeed from 0 (hopeless) to 10 (sure). Answer only with JSON.")

_HANDLER_TEXT = {
    Handler.RETRY: "try the same action again",
    Handler.WAIT_RETRY: "wait, then try the same action again",
    Handler.REINIT_SENSORS: "restart the sensors, then try again",
    Handler.RECALIBRATE: "recalibrate perception, then try again",
    Handler.REPAIR_NAME: "correct the action or object name, then try again",
    Handler.REPLAN: "make a new plan for the rest of the task",
    Handler.HUMAN: "ask a human for help",
}


def describe_edge(edge: Edge, graph: PlanGraph | None) -> str:
    """One line a model can judge: what taking ``edge`` does."""
    if edge.handler in _HANDLER_TEXT and edge.kind in (FB,) or edge.target == edge.source:
        return _HANDLER_TEXT.get(edge.handler, edge.handler)
    target = None
    if graph is not None and graph.has_node(edge.target):
        n = graph.node(edge.target)
        target = n.action.script() if n.action is not None else None
    what = {Handler.REPOSITION: "move to the object again",
            Handler.REFIND: "look for the object again",
            Handler.REROUTE: "go there by another way",
            Handler.ALTERNATIVE: "use another object",
            Handler.REPAIR_PRECONDITION: "first do what the action lacks"}.get(
        edge.handler, edge.handler or edge.kind)
    return f"{what}: {target}" if target else what


class LLMPhi:
    """The policy's ``phi`` hook, backed by a model.

    Parameters
    ----------
    backend : the model.
    graph : the plan graph (to describe where an edge leads); set by the runner.
    task : the task text.
    """

    def __init__(self, backend: LLMBackend, task: str = "", graph: PlanGraph | None = None):
        self.backend = backend
        self.task = task
        self.graph = graph
        self.cache: dict[tuple, dict[str, float]] = {}
        self.calls = 0

    def key(self, ctx: Context, edges: list[Edge]) -> tuple:
        """The decision context: everything the prompt says (the task, the failed action,
        its error type and source, how often the step failed, each candidate's kind,
        handler and target action), so that equal keys mean equal prompts."""
        act = ctx.node.action.script() if ctx.node.action is not None else ctx.node.id
        return (self.task, act, ctx.report.type, ctx.report.source, int(ctx.node_failures),
                tuple((e.kind, e.handler, self._target(e)) for e in edges))

    def _target(self, e: Edge) -> str:
        if self.graph is not None and self.graph.has_node(e.target):
            n = self.graph.node(e.target)
            return n.action.script() if n.action is not None else e.target
        return e.target

    def __call__(self, ctx: Context, edges: list[Edge]) -> dict[str, float]:
        if len(edges) < 2:
            return {}
        key = self.key(ctx, edges)
        if key not in self.cache:
            self.cache[key] = self._ask(ctx, edges, key)
        ratings = self.cache[key]
        return {e.key: ratings.get(f"option{i}", 0.0) for i, e in enumerate(edges, start=1)}

    def _ask(self, ctx: Context, edges: list[Edge], key: tuple) -> dict[str, float]:
        act = ctx.node.action.script() if ctx.node.action is not None else ctx.node.id
        lines = [f"Task: {self.task}", f"The robot did: {act}",
                 f"It failed: {ctx.report.type} ({ctx.report.source}), "
                 f"{ctx.node_failures} time(s) at this step.", "Options:"]
        names = []
        for i, e in enumerate(edges, start=1):
            names.append(f"option{i}")
            lines.append(f"option{i}: {describe_edge(e, self.graph)}")
        lines.append("Rate every option.")
        schema = {"type": "object",
                  "properties": {n: {"type": "integer", "enum": RATINGS} for n in names},
                  "required": names}
        messages = [{"role": "system", "content": SYSTEM},
                    {"role": "user", "content": "\n".join(lines)}]
        res = self.backend.chat(messages, schema, max_tokens=16 * len(names) + 16)
        self.calls += 1
        sink = ctx.extra.get("llm_calls")
        if isinstance(sink, list):
            sink.append(res.exchange("phi", messages, context_json(key)))
        return parse_ratings(res.text, names)


def context_json(key: tuple) -> dict[str, Any]:
    """:meth:`LLMPhi.key` as the JSON object sessions and recorded-Phi files hold.

    >>> context_json(("t", "[WALK] <kitchen> (1)", "E", "S", 1, (("fb", "replan", "n1"),)))
    ... # doctest: +NORMALIZE_WHITESPACE
    {'task': 't', 'action': '[WALK] <kitchen> (1)', 'error': 'E', 'source': 'S',
     'failures': 1, 'options': [['fb', 'replan', 'n1']]}
    """
    task, act, error, source, failures, options = key
    return {"task": task, "action": act, "error": error, "source": source,
            "failures": failures, "options": [list(o) for o in options]}


def context_text(context: dict[str, Any]) -> str:
    """The canonical text of a decision context (what a recorded-Phi file is keyed by)."""
    return json.dumps(context, sort_keys=True, ensure_ascii=False, separators=(",", ":"))


def parse_ratings(text: str, names: list[str]) -> dict[str, float]:
    """``{option: Phi}`` from an answer; a missing or unreadable rating counts 0.

    Any text is read in bounded time (at most one answer's worth of bytes, see
    :data:`hecg.io.safeio.LIMITS`); ratings out of 0..10 (infinities, integers of hundreds of
    digits) are clamped to it, and ``NaN`` counts 0.

    >>> parse_ratings('{"option1": 7, "option2": "x"}', ["option1", "option2"])
    {'option1': 0.7, 'option2': 0.0}
    >>> parse_ratings("nonsense", ["option1"])
    {'option1': 0.0}
    >>> parse_ratings('{"option1": NaN, "option2": 1e999, "option3": -12}',
    ...               ["option1", "option2", "option3"])
    {'option1': 0.0, 'option2': 1.0, 'option3': 0.0}
    """
    d: Any = {}
    if isinstance(text, str | bytes):
        try:
            d = safeio.loads(text, what="the ratings", limit=safeio.LIMITS["answer"])
        except HECGError:
            d = {}
    out = {}
    for n in names:
        v = d.get(n) if isinstance(d, dict) else None
        out[n] = _rating(v) / 10.0
    return out


def _rating(value) -> float:
    """A rating in 0..10 from a JSON value (0 when it is not a finite number)."""
    if not isinstance(value, int | float) or isinstance(value, bool):
        return 0.0
    try:
        x = float(value)
    except OverflowError:             # an integer of hundreds of digits
        x = math.inf if value > 0 else -math.inf
    if math.isnan(x):
        return 0.0
    return min(max(x, 0.0), 10.0)


class RecordedPhi:
    """Serves the Phi values a session recorded, decision by decision (no model needed).

    Decisions are matched to logged action steps in order, by node: the n-th call at node X
    gets the Phi values of the n-th logged decision at X with admissible edges. Past the
    log's end (a fork continuing live) Phi is 0.
    """

    def __init__(self, steps: list[dict[str, Any]]):
        self.queue: list[tuple[str, dict[str, float]]] = []
        for s in steps:
            ev = s.get("event") or {}
            scores = [x for x in ev.get("scores") or [] if x.get("admissible")]
            if ev.get("kind") == StepKind.ACTION and scores:
                self.queue.append((ev.get("node"), {x["key"]: float(x.get("Phi", 0.0))
                                                    for x in scores}))
        self.i = 0

    def __call__(self, ctx: Context, edges: list[Edge]) -> dict[str, float]:
        while self.i < len(self.queue) and self.queue[self.i][0] != ctx.node.id:
            self.i += 1
        if self.i >= len(self.queue):
            return {}   # past the log's end (a fork continuing live): Phi = 0
        _, phi = self.queue[self.i]
        self.i += 1
        return {e.key: phi.get(e.key, 0.0) for e in edges}


__all__ = ["LLMPhi", "RecordedPhi", "describe_edge", "parse_ratings"]
