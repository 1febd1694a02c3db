"""The items of a rating campaign: one decision point of a session, told in words only.

An item is what a rater sees and nothing more: the task, the steps so far in short, the
failed action, what was observed, the error matrix's class, the alternatives in words (as
the LLM term describes them, :func:`hecg.llm.phi.describe_edge`) and the one taken. It never
holds the method or variant, a probability, a logit, a score or the measured error, and the
alternatives are listed in the order of their text (not in the logged order, which could
follow the policy). Two kinds of decision point give items:

``decision``
    a failed action step with two or more admissible edges: the edge the executor took;
``answer``
    an L4 answer: a human's (or a simulated operator's) answer to an escalation.

Examples
--------
>>> from hecg.core.events import StepEvent
>>> from hecg.core.policy import EdgeScore
>>> s = [EdgeScore("n1>n1:corr/retry", "corr", "n1", "retry", True, ""),
...      EdgeScore("n1>fb.replan:fb/replan", "fb", "fb.replan", "replan", True, "")]
>>> ev = StepEvent(0, "action", "n1", action="[GRAB] <cup> (3)", e=1.0, eps=0.1, scores=s,
...                chosen="n1>fb.replan:fb/replan")
>>> [p.step for p in decision_points([ev])]
[0]
>>> it = make_item("x", "Drink", [ev], decision_points([ev])[0], None)
>>> [o["text"] for o in it.options], it.taken
(['make a new plan for the rest of the task', 'try the same action again'], 'A')
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from hecg.core.events import StepEvent
from hecg.core.graph import MAIN, Edge, PlanGraph
from hecg.exceptions import CampaignError
from hecg.io.records import check, short
from hecg.llm.phi import describe_edge
from hecg.vocab import AnswerKind, StepKind

KINDS = ("decision", "answer")
#: how many of the steps before the decision point an item shows
HISTORY = 8

ANSWER_TEXT = {
    AnswerKind.RETRY: "the human fixes the situation, then the robot tries the action again",
    AnswerKind.SKIP: "count this step as done and go on",
    AnswerKind.ALTERNATIVE: "take another recovery option",
    AnswerKind.REPLAN: "make a new plan with the human's hint",
    AnswerKind.ABORT: "stop the task",
}

#: the fields of an item as its file holds them (:mod:`hecg.io.records` kinds)
FIELDS = {"id": "str", "kind": "str", "task": "str", "history": "list", "action": "str",
          "observed": "str", "error_class": "str", "options": "list", "taken": "str",
          "repeats": "int"}


@dataclass
class Point:
    """Where a decision point is in a session's events: ``step`` is the event index (an
    action step for ``decision``, the ``human`` step for ``answer``); ``failed`` the index
    of the failed action step it answers."""

    kind: str
    step: int
    failed: int


@dataclass
class Item:
    """One blinded decision point.

    Attributes
    ----------
    id : the item's name in its campaign (``item-0001``...), given after the shuffle.
    kind : ``decision`` or ``answer``.
    task : the task's name.
    history : the steps before, in short (``"[WALK] <kitchen> (1): ok"``), the last
        :data:`HISTORY` of them.
    action : the failed action.
    observed : what was observed, in words.
    error_class : the error matrix's class (type, severity and correction level).
    options : the alternatives, ``{"option": "A", "text": ..., "handler": ...}``, in the
        order of their text.
    taken : the option taken (its letter).
    repeats : how many times the action had already failed the same way at this step.
    """

    id: str
    kind: str
    task: str
    history: list[str]
    action: str
    observed: str
    error_class: str
    options: list[dict[str, str]]
    taken: str
    repeats: int = 0
    extra: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d.pop("extra")
        return d

    @classmethod
    def from_json(cls, d: Any, where: str) -> Item:
        """An item from its JSON; a missing field or one of the wrong kind is a
        :class:`~hecg.exceptions.CampaignError` naming ``where`` and the field."""
        if not isinstance(d, dict):
            raise CampaignError(f"{where}: an item must be a JSON object")
        check(d, FIELDS, where=where, error=CampaignError, what="item")
        if d["kind"] not in KINDS:
            raise CampaignError(f"{where}: unknown item kind {short(d['kind'])!r}")
        letters = [o.get("option") if isinstance(o, dict) else None for o in d["options"]]
        if d["taken"] not in letters or not all(
                isinstance(o, dict) and isinstance(o.get("text"), str) for o in d["options"]):
            raise CampaignError(f"{where}: the options or the option taken are not readable")
        return cls(**{k: d[k] for k in FIELDS})

    @property
    def taken_option(self) -> dict[str, str]:
        return next(o for o in self.options if o["option"] == self.taken)

    def lines(self) -> list[str]:
        """The item as the rating screens show it, one line each."""
        out = [f"task: {self.task}",
               "situation: " + ("the robot asked a human (L4)" if self.kind == "answer"
                                else "an action failed; the robot chose how to recover"),
               "steps so far:"]
        out += [f"  {h}" for h in self.history] or ["  (none: this was the first step)"]
        again = f" (it had failed the same way {self.repeats} time(s) before)" \
            if self.repeats else ""
        out += [f"failed action: {self.action}{again}", f"observed: {self.observed}",
                f"error class: {self.error_class}", "alternatives:"]
        out += [f"  {o['option']}. {o['text']}" for o in self.options]
        t = self.taken_option
        out.append(f"taken: {t['option']}. {t['text']}")
        return out


# -- finding the decision points --------------------------------------------------------------
def decision_points(events: list[StepEvent]) -> list[Point]:
    """The decision points of one session's events, in step order.

    >>> from hecg.core.events import HumanAnswer, StepEvent
    >>> evs = [StepEvent(0, "action", "n1", e=1.0, eps=0.1),
    ...        StepEvent(1, "human", "fb.human", answer=HumanAnswer("retry"))]
    >>> [(p.kind, p.step, p.failed) for p in decision_points(evs)]
    [('answer', 1, 0)]
    """
    out: list[Point] = []
    last_failed: int | None = None
    for i, ev in enumerate(events):
        if ev.kind == StepKind.ACTION and ev.failed:
            last_failed = i
            if ev.chosen and sum(1 for s in ev.scores if s.admissible) >= 2:
                out.append(Point("decision", i, i))
        elif ev.kind == StepKind.HUMAN and ev.answer is not None and last_failed is not None:
            out.append(Point("answer", i, last_failed))
    return out


# -- telling a point in words ---------------------------------------------------------------
def _edge_text(ev: StepEvent, key: str, graph: PlanGraph | None) -> tuple[str, str]:
    s = next(x for x in ev.scores if x.key == key)
    if s.kind == MAIN:
        target = _action_of(graph, s.target)
        return "go on with the plan" + (f": {target}" if target else ""), "nominal"
    return describe_edge(Edge(ev.node, s.target, s.kind, s.handler), graph), s.handler


def _action_of(graph: PlanGraph | None, node: str) -> str | None:
    if graph is not None and graph.has_node(node):
        n = graph.node(node)
        return n.action.script() if n.action is not None else None
    return None


def _history(events: list[StepEvent], upto: int) -> list[str]:
    out = []
    for ev in events[:upto]:
        if ev.kind == StepKind.ACTION:
            what = ev.action or ev.node
            out.append(f"{what}: " + (f"failed ({ev.report.type})" if ev.failed else "ok"))
        elif ev.kind == StepKind.REPLAN:
            out.append("the robot made a new plan")
        elif ev.kind == StepKind.ESCALATE:
            out.append("the robot asked a human")
        elif ev.kind == StepKind.HUMAN and ev.answer is not None:
            out.append(f"the human answered: {ev.answer.kind}")
        elif ev.kind == StepKind.OVERRIDE:
            out.append("a human chose the recovery instead of the robot")
    return out[-HISTORY:]


def _observed(ev: StepEvent) -> str:
    obs = ev.observation or {}
    f = ev.report.features or {}
    parts = [f"status {obs.get('status') or f.get('status') or '?'}"]
    if f.get("sensors") not in (None, "ok"):
        parts.append(f"sensors {f['sensors']}")
    if f.get("perceived") not in (None, "match"):
        parts.append(f"perceived objects {f['perceived']}")
    missing = obs.get("missing_preconditions") or []
    if missing:
        parts.append("missing preconditions: " + ", ".join(str(m) for m in missing[:4]))
    if f.get("sim_error") not in (None, "-"):
        parts.append(f"simulator error {f['sim_error']}")
    msg = obs.get("message") or ""
    if msg:
        parts.append(short(str(msg), 120))
    return "; ".join(parts)


def _class(report) -> str:
    return f"{report.type} (severity {report.severity}, correction level {report.level})"


def _repeats(events: list[StepEvent], failed: int) -> int:
    ev = events[failed]
    return sum(1 for x in events[:failed] if x.kind == StepKind.ACTION and x.failed
               and x.node == ev.node and x.report.type == ev.report.type)


def _lettered(options: list[tuple[str, str, str]], taken_key: str) -> tuple[list[dict], str]:
    options = sorted(options, key=lambda o: (o[1], o[2], o[0]))
    out, taken = [], ""
    for i, (key, txt, handler) in enumerate(options):
        letter = chr(ord("A") + i)
        out.append({"option": letter, "text": txt, "handler": handler})
        if key == taken_key:
            taken = letter
    return out, taken


def make_item(item_id: str, task: str, events: list[StepEvent], point: Point,
              graph: PlanGraph | None) -> Item:
    """The item of ``point`` (see :func:`decision_points`)."""
    failed = events[point.failed]
    ev = events[point.step]
    if point.kind == "decision":
        opts = [(s.key, *_edge_text(ev, s.key, graph)) for s in ev.scores if s.admissible]
        options, taken = _lettered(opts, ev.chosen or "")
        return Item(item_id, "decision", task, _history(events, point.step),
                    failed.action or failed.node, _observed(failed), _class(failed.report),
                    options, taken, _repeats(events, point.failed))
    esc = next((e.escalation for e in reversed(events[:point.step])
                if e.kind == StepKind.ESCALATE and e.escalation is not None), None)
    kinds = list(esc.options) if esc is not None and esc.options else list(ANSWER_TEXT)
    answer = ev.answer
    if answer.kind not in kinds:
        kinds.append(answer.kind)
    opts = [(k, ANSWER_TEXT.get(k, str(k)), str(k)) for k in kinds]
    options, taken = _lettered(opts, answer.kind)
    observed = _observed(failed)
    if esc is not None and esc.reason:
        observed = f"{observed}; the robot asks because: {short(esc.reason, 120)}"
    report = esc.report if esc is not None else failed.report
    return Item(item_id, "answer", task, _history(events, point.step),
                (esc.action if esc is not None and esc.action else failed.action) or
                failed.node, observed, _class(report), options, taken,
                _repeats(events, point.failed))


__all__ = ["ANSWER_TEXT", "HISTORY", "Item", "KINDS", "Point", "decision_points", "make_item"]
