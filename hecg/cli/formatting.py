"""How a step reads as text, the same in ``hecg run``, the TUI and the notebook widgets.

Every number goes through :func:`num` (three decimals, ``inf`` / ``-inf`` / ``nan`` spelled
out, ``-`` for nothing); :func:`verdict` is the policy's own guard; :func:`step_line` is the
event log's line of a step and :func:`step_report` the lines ``hecg run`` and ``hecg replay``
print. What is returned is plain text as logged: whoever shows it makes it safe for its
screen (:mod:`hecg.io.termtext` on a terminal, HTML escaping in a notebook).

Examples
--------
>>> from hecg.core.events import StepEvent
>>> ev = StepEvent(4, "action", "n4", "[TURNTO] <washing_machine> (1001)", e=1.0, eps=0.1,
...                eps_max=1.0, chosen="n4>n4:corr/retry")
>>> step_line(ev)
'#4   action   n4 [TURNTO] <washing_machine> (1001) e=1.000 FAIL via n4>n4:corr/retry'
>>> verdict(ev.e, ev.eps, ev.eps_max)
'eps < e <= eps_max'
"""

from __future__ import annotations

import math
from typing import Any

from hecg.core.events import StepEvent
from hecg.core.graph import CORR
from hecg.core.policy import guard
from hecg.io.termtext import pad
from hecg.vocab import Level, StepKind

#: a piece of a printed line: text, or ``(text, style)`` (a Rich style name)
Segment = str | tuple[str, str]


def num(x: Any, digits: int = 3) -> str:
    """The one number format of every front end.

    Examples
    --------
    >>> num(0.78041), num(float("inf")), num("-inf"), num(None), num(2)
    ('0.780', 'inf', '-inf', '-', '2.000')
    """
    if x is None:
        return "-"
    if isinstance(x, str):
        try:
            x = float(x)
        except ValueError:
            return x
    x = float(x)
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.{digits}f}"


def level_counts(counts: dict[str, Any]) -> str:
    """Corrections per level as text: ``L1=4 L2=0 L3=1 L4=0`` (the run summary's).

    >>> level_counts({"L1": 4, "L2": 0, "L3": 1, "L4": 0})
    'L1=4 L2=0 L3=1 L4=0'
    >>> level_counts({})
    'none'
    """
    return " ".join(f"{k}={v}" for k, v in counts.items()) or "none"


def as_event(ev: StepEvent | dict[str, Any]) -> StepEvent:
    """A :class:`StepEvent` from an event, its JSON, or a session ``step`` record."""
    if isinstance(ev, StepEvent):
        return ev
    if "event" in ev and isinstance(ev["event"], dict):
        ev = ev["event"]
    return StepEvent.from_json(ev)


def verdict(e: float, eps: float, eps_max: float) -> str:
    """Where the error falls against the node's thresholds: the guard of a correction edge
    (:func:`hecg.core.policy.guard`), which is ``eps < e <= eps_max``.

    >>> verdict(0.0, 0.1, 1.0), verdict(0.5, 0.1, 1.0), verdict(float("inf"), 0.1, 1.0)
    ('e <= eps', 'eps < e <= eps_max', 'e > eps_max')
    """
    return guard(CORR, e, eps, eps_max)[1]


def answered(ev: StepEvent) -> str:
    """`` answered KIND (BY)`` of an escalation that holds its answer (session version 1
    folded a batch run's answer into it), else ``""``."""
    return f" answered {ev.answer.kind} ({ev.answer.by})" if ev.answer else ""


def step_line(ev: StepEvent | dict[str, Any]) -> str:
    """One line of the event log for a step."""
    ev = as_event(ev)
    head = f"#{ev.index:<3} {ev.kind:<8} {ev.node}"
    if ev.kind == StepKind.ACTION:
        ok = "FAIL" if ev.failed else "ok"
        line = f"{head} {ev.action} e={num(ev.e)} {ok}"
        if ev.report.type != "None":
            line += f" {ev.report.type} -> {ev.report.level}"
        if ev.chosen:
            line += f" via {ev.chosen}"
        return line
    if ev.kind == StepKind.REPLAN:
        return f"{head} L3 {ev.note}"
    if ev.kind == StepKind.ESCALATE:
        ans = answered(ev) or " awaiting a human"
        return f"{head} L4 {ev.escalation.reason if ev.escalation else ''}{ans}"
    if ev.kind == StepKind.HUMAN:
        hint = f" hint={ev.answer.hint!r}" if ev.answer and ev.answer.hint else ""
        return f"{head} answer {ev.answer.kind if ev.answer else '?'}{hint} {ev.note}".rstrip()
    if ev.kind == StepKind.OVERRIDE:
        return f"{head} override -> {ev.chosen} ({ev.chosen_by})"
    return f"{head} {ev.note}"


def handler_gap(ev: StepEvent | dict[str, Any]) -> tuple[str, str] | None:
    """``(why, edge)`` where the edge a failed step took carries out another handler than
    the error matrix named: why the matrix's was not available (``"not available: no edge
    of n5 carries it"``) and the edge taken (``"corr/retry"``); else ``None``."""
    ev = as_event(ev)
    r = ev.report
    taken = next((s for s in ev.scores if s.key == ev.chosen), None) if ev.chosen else None
    if taken is None or r.handler in ("", "-") or (ev.handler or taken.handler) == r.handler:
        return None
    same = [s for s in ev.scores if s.handler == r.handler]
    open_ = [s for s in same if s.admissible]
    if not same:
        why = f"not available: no edge of {ev.node} carries it"
    elif not open_:
        why = f"not available: its edge is not admissible ({same[0].guard or 'guard'})"
    else:
        best = max(open_, key=lambda s: s.p)
        why = f"not chosen: p={num(best.p)} against p={num(taken.p)}"
    return why, f"{taken.kind}/{taken.handler or '-'}"


def handler_note(ev: StepEvent | dict[str, Any]) -> str:
    """:func:`handler_gap` as the end of the EMC line (``", not available: ...; taken
    corr/retry"``), or ``""``."""
    gap = handler_gap(ev)
    return f", {gap[0]}; taken {gap[1]}" if gap else ""


def emc_outcome(ev: StepEvent | dict[str, Any]) -> str:
    """The end of a failed step's EMC line: the correction level and handler the error
    matrix names, then, where the edge taken carries out another handler, why the matrix's
    was not available and which edge was taken (:func:`handler_note`).

    >>> from hecg.core.policy import EdgeScore
    >>> retry = EdgeScore("n5>n5:corr/retry", "corr", "n5", "retry", True, "", p=1.0)
    >>> ev = StepEvent(6, "action", "n5", "[FIND] <soap> (1002)", e=1.0, eps=0.1,
    ...                eps_max=1.0, chosen=retry.key, handler="retry", scores=[retry])
    >>> ev.report.level, ev.report.handler = "L1", "reinit_sensors"
    >>> emc_outcome(ev)
    'L1 reinit_sensors, not available: no edge of n5 carries it; taken corr/retry'
    >>> ev.report.handler = "retry"
    >>> emc_outcome(ev)
    'L1 retry'
    """
    ev = as_event(ev)
    return f"{ev.report.level} {ev.report.handler}".rstrip() + handler_note(ev)


def step_report(ev: StepEvent | dict[str, Any]) -> list[list[Segment]]:
    """The lines ``hecg run`` / ``hecg replay`` print for a step, as styled segments: the
    step, then (at a failure) the admissible edges by probability.

    >>> from hecg.core.policy import EdgeScore
    >>> ev = StepEvent(0, "action", "n0", "[WALK] <kitchen> (1)", e=1.0, eps=0.1,
    ...                eps_max=1.0, chosen="n0>n0:corr/retry",
    ...                scores=[EdgeScore("n0>n0:corr/retry", "corr", "n0", "retry", True,
    ...                                  "eps < e <= eps_max", p=0.9)])
    >>> ["".join(s if isinstance(s, str) else s[0] for s in ln) for ln in step_report(ev)]
    ... # doctest: +NORMALIZE_WHITESPACE
    ['#0   action   n0               [WALK] <kitchen> (1)  e=1.000 (eps 0.100, max 1.000) FAIL',
     '      edges: *corr/retry->n0 p=0.900']
    """
    ev = as_event(ev)
    head: list[Segment] = [("#" + pad(ev.index, 3), "bold"),
                           f" {pad(ev.kind, 8)} {pad(ev.node, 16)}"]
    if ev.kind == StepKind.ACTION:
        ok = ("ok", "green") if not ev.failed else ("FAIL", "red")
        parts = [*head, f" {ev.action}  e={num(ev.e)} (eps {num(ev.eps)}, "
                        f"max {num(ev.eps_max)}) ", ok]
        r = ev.report
        if r.type != "None":
            parts.append(f"  EMC {r.type} / {r.source} / {r.severity} -> {emc_outcome(ev)}")
        lines = [parts]
        shown = [s for s in ev.scores if s.admissible]
        if ev.failed and shown:
            edges = [f"{'*' if s.key == ev.chosen else ' '}{s.kind}/{s.handler or '-'}"
                     f"->{s.target} p={num(s.p)}" for s in sorted(shown, key=lambda s: -s.p)]
            lines.append(["      edges: " + "  ".join(edges)])
        if ev.failed and ev.rule and not any(math.isfinite(s.logit) for s in shown
                                             if isinstance(s.logit, float)):
            lines.append([f"      rule: {ev.rule}"])     # a method that chose by a rule
        if ev.explanation:
            lines.append([f"      explained: {ev.explanation.get('text', '')}"])
        return lines
    if ev.kind == StepKind.REPLAN:
        return [[*head, " ", (Level.L3, "yellow"), f" {ev.note}"]]
    if ev.kind == StepKind.ESCALATE:
        reason = ev.escalation.reason if ev.escalation else ""
        return [[*head, " ", (Level.L4, "magenta"), f" {reason}{answered(ev)}"]]
    if ev.kind in (StepKind.HUMAN, StepKind.OVERRIDE):
        what = ev.answer.kind if ev.answer else ev.chosen
        return [[*head, f" human: {what} {ev.note}"]]
    if ev.kind == StepKind.ASSERT:
        return [[*head, f" {ev.action}  ", (Level.L1, "cyan"), f" {ev.note}"]]
    return [[*head, f" {ev.note}"]]


__all__ = ["Segment", "answered", "as_event", "emc_outcome", "handler_gap", "handler_note", "level_counts", "num", "step_line", "step_report", "verdict"]
