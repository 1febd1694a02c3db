"""The fields of a session's step records and their kinds, and :func:`step_event`, which checks
every field of a step's event before replay, the workbench or an export reads it."""

from __future__ import annotations

from typing import Any, Protocol

from hecg.core.events import Escalation, HumanAnswer, LLMExchange, StepEvent
from hecg.core.policy import EdgeScore
from hecg.exceptions import HECGError, SessionCorruptError
from hecg.io.records import check, short


class StepSource(Protocol):
    """What :func:`step_event` reads of a session (a :class:`~hecg.records.session.Session`)."""

    steps: list[dict[str, Any]]

    def where(self, step: int) -> str:
        """How messages name step record ``step`` (``"<file>: line <n>: step <step>"``)."""
        ...


#: the fields of a step's ``event`` (``StepEvent.to_json()``) and their kinds
#: (:mod:`hecg.io.records`); a step record is ``{"index", "event", "state_hash"}``
STEP_FIELDS = {"index": "int", "event": "dict", "state_hash": "str?"}
EVENT_FIELDS = {
    "index": "int", "kind": "str", "node": "str", "action": "str?", "observation": "dict?",
    "e": "float", "eps": "float", "eps_max": "float", "report": "dict?",
    "scores": "list[dict]", "chosen": "str?", "chosen_by": "str", "correction": "str?",
    "handler": "str?", "retrieved": "list[dict]", "llm_calls": "list[dict]",
    "injected": "str?", "answer": "dict?", "escalation": "dict?", "new_nodes": "list[str]",
    "new_plan": "list[str]", "state": "str", "next_node": "str?", "state_hash": "str?",
    "goal": "dict?", "note": "str", "wall_s": "float"}
REPORT_FIELDS = {"type": "str", "source": "str", "severity": "str", "category": "str",
                 "level": "str", "handler": "str", "eval_category": "str",
                 "runtime_class": "str?", "e": "float", "failures_at_node": "int"}
SCORE_FIELDS = {"key": "str", "kind": "str", "target": "str", "handler": "str",
                "admissible": "bool", "guard": "str", "Q": "float", "C": "float", "R": "float",
                "Phi": "float", "logit": "float", "p": "float"}
LLM_CALL_FIELDS = {"purpose": "str", "prompt": "any", "response": "any", "model": "str",
                   "latency_s": "float", "tokens_in": "int", "tokens_out": "int",
                   "source": "str", "context": "any"}
ANSWER_FIELDS = {"kind": "str", "edge": "str?", "hint": "str?", "by": "str"}
ESCALATION_FIELDS = {"node": "str", "action": "str?", "report": "dict", "reason": "str",
                     "history": "list[dict]", "options": "list[str]"}
RETRIEVED_FIELDS = {"score": "float?", "semantic": "float?", "structural": "float?",
                    "reason": "any", "task": "any", "recovery": "dict?", "nodes": "list",
                    "edges": "list"}
RECOVERY_FIELDS = {"kind": "str?", "handler": "str?", "n": "float?", "success_rate": "float?",
                   "mean_steps": "float?"}
OBSERVATION_DIFF_FIELDS = {"added": "list[dict]", "removed": "list[dict]", "states": "list"}
GOAL_FIELDS = {"node_total": "int", "node_met": "int", "edge_total": "int", "edge_met": "int",
               "action_total": "int", "action_met": "int", "unmet": "list", "ratio": "float",
               "success": "bool"}


def step_event(session: StepSource, step: int, *, required: tuple[str, ...] = ("kind", "node")
               ) -> dict[str, Any]:
    """The ``event`` of step record ``step``, every field of it checked.

    What replay, the workbench and the exports read of a step is checked here, once:
    the record and its event are objects, each known field has its kind (nested reports,
    edge scores, LLM calls, answers, escalations, retrieved cases included), the
    ``required`` event fields are present.

    Raises
    ------
    SessionCorruptError
        Naming the file, the line, the step and the field.
    """
    def every(cls, spec):   # the record is built with cls(**d): no other field may be there
        return {**dict.fromkeys(cls.__dataclass_fields__, "any"), **spec}

    rec = session.steps[step]
    where = session.where(step)

    def part(value, spec, name, what, **kw):
        return check(value, spec, where=where, error=SessionCorruptError, what=what,
                     prefix=f"{name}.", **kw)

    check(rec, STEP_FIELDS, where=where, error=SessionCorruptError, what="step record")
    ev = rec.get("event")
    if ev is None:
        raise SessionCorruptError(f"{where}: no event with a kind")
    part(ev, EVENT_FIELDS, "event", "event", required=required)
    if ev.get("report") is not None:
        part(ev["report"], REPORT_FIELDS, "event.report", "report")
    for n, x in enumerate(ev.get("scores") or []):
        part(x, every(EdgeScore, SCORE_FIELDS), f"event.scores[{n}]", "edge score", closed=True,
             required=("key", "kind", "target", "handler", "admissible", "guard"))
    for n, x in enumerate(ev.get("llm_calls") or []):
        part(x, every(LLMExchange, LLM_CALL_FIELDS), f"event.llm_calls[{n}]", "LLM call",
             closed=True, required=("purpose", "prompt", "response"))
    if ev.get("answer"):
        part(ev["answer"], every(HumanAnswer, ANSWER_FIELDS), "event.answer", "answer",
             closed=True, required=("kind",))
    if ev.get("escalation"):
        esc = part(ev["escalation"], every(Escalation, ESCALATION_FIELDS), "event.escalation",
                   "escalation", closed=True, required=tuple(ESCALATION_FIELDS))
        part(esc["report"], REPORT_FIELDS, "event.escalation.report", "report")
    for n, x in enumerate(ev.get("retrieved") or []):
        part(x, RETRIEVED_FIELDS, f"event.retrieved[{n}]", "retrieved case")
        if x.get("recovery"):
            part(x["recovery"], RECOVERY_FIELDS, f"event.retrieved[{n}].recovery", "recovery")
    diff = (ev.get("observation") or {}).get("diff")
    if diff is not None:
        part(diff, OBSERVATION_DIFF_FIELDS, "event.observation.diff", "state diff")
    if ev.get("goal") is not None:
        part(ev["goal"], GOAL_FIELDS, "event.goal", "goal")
    return ev


def step_events(s: StepSource) -> list[StepEvent]:
    """The logged events of a session, every step record checked by :func:`step_event`:
    the one reader of step records for replay, the workbench, the exports and learning.

    Raises
    ------
    SessionCorruptError
        A step record that cannot be read, naming the file, the line, the step and the field.
    """
    out = []
    for n in range(len(s.steps)):
        ev = step_event(s, n, required=("index", "kind", "node"))
        try:
            out.append(StepEvent.from_json(ev))
        except (KeyError, TypeError, ValueError, AttributeError, OverflowError,
                HECGError) as exc:
            raise SessionCorruptError(f"{s.where(n)}: unreadable step record "
                                      f"({type(exc).__name__}: {short(str(exc))})") from None
    return out
