"""Queries and scoring: a failure context as CCGR matches it, the match weights, and a case's
score (semantic: task tokens, objects, action; structural: the rest) in integer micro-units.

The weights and retrieval constants live here, in one place."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from hecg.ccgr.model import Case, attempt_bucket, parse_script, tokens
from hecg.ccgr.schema import NO_ERROR
from hecg.vocab import StepKind

# Match weights (semantic: task tokens, objects, action; structural: the rest).
W_TASK, W_OBJ, W_ACT = 1.0, 1.0, 1.0
W_ERR, W_PREV, W_PATTERN, W_PREV_ERR, W_ATTEMPT = 2.0, 0.5, 1.0, 0.5, 0.5
UNIT = 1_000_000              # scores are summed in integer micro-units (exact, order-free)
POOL = 100                    # best cases kept per recovery handler
BAND = 0.8                    # cases counted in a handler's statistics: score >= BAND * best
EVIDENCE_PRIOR = 5.0          # cases at which retrieved evidence gets half the weight
STEP_DISCOUNT = 0.8           # a recovery's value shrinks by this per extra step it takes


@dataclass(frozen=True)
class MatchWeights:
    """The match weights a query scores with (default: the constants above; an episode's
    are its :class:`~hecg.core.params.PolicyParams` ``ccgr_w_*``)."""

    task: float = W_TASK
    obj: float = W_OBJ
    act: float = W_ACT
    err: float = W_ERR
    prev: float = W_PREV
    pattern: float = W_PATTERN
    prev_err: float = W_PREV_ERR
    attempt: float = W_ATTEMPT


DEFAULT_WEIGHTS = MatchWeights()


def _name(action: str | None) -> str | None:
    """An action's name from its script or its name (``None`` stays ``None``)."""
    if action is None:
        return None
    return parse_script(action)[0] if "[" in action else str(action).upper()


@dataclass(frozen=True)
class Query:
    """A failure context as CCGR matches it, with its integer key weights."""

    tokens: frozenset[str]
    action: str
    objects: frozenset[str]
    error: str
    prev_action: str | None
    prev_error: str | None
    bucket: int
    w_tok: int
    w_obj: int
    w: MatchWeights = DEFAULT_WEIGHTS

    @classmethod
    def of(cls, context: dict[str, Any], prev: tuple[int, str, str] | None = None,
           weights: MatchWeights = DEFAULT_WEIGHTS) -> Query:
        """Read an executor retrieval context (``task, node, action, objects, error,
        history``; optionally ``prev_action``, ``prev_error``, ``step``).

        ``prev`` is ``(step, action name, error)`` of the previous action step as an observer
        saw it; it is used when the context does not name the preceding action.
        """
        name, objs = parse_script(context.get("action"))
        objects = frozenset(context.get("objects") or objs)
        toks = tokens(context.get("task", ""))
        error = str(context.get("error") or NO_ERROR)
        history = [h for h in (context.get("history") or []) if isinstance(h, dict)]
        node = context.get("node")
        step = context.get("step")
        if step is None and history and history[-1].get("node") == node:
            step = history[-1].get("step")
        prev_action = _name(context.get("prev_action"))
        prev_error = context.get("prev_error")
        if prev_action is None and prev is not None and step is not None and prev[0] < step:
            prev_action, prev_error = prev[1], prev[2]
        if prev_action is None and step is not None and len(history) >= 2 and \
                history[-2].get("step") == step - 1:
            prev_action, prev_error = _name(history[-2].get("action")), history[-2].get("type")
        attempt = sum(1 for h in history if node is not None and h.get("node") == node)
        attempt = max(attempt - 1, 0) if history and history[-1].get("node") == node else attempt
        return cls(toks, name, objects, error, prev_action,
                   None if prev_error is None else str(prev_error), attempt_bucket(attempt),
                   round(weights.task * UNIT / len(toks)) if toks else 0,
                   round(weights.obj * UNIT / len(objects)) if objects else 0, weights)

    def weights(self) -> list[tuple[tuple, int]]:
        """Every key this query scores on, with its weight in micro-units."""
        out: list[tuple[tuple, int]] = [(("t", t), self.w_tok) for t in self.tokens]
        out += [(("o", o), self.w_obj) for o in self.objects]
        out += [(("a", self.action), round(self.w.act * UNIT)), (("e", self.error), round(self.w.err * UNIT))]
        if self.prev_action is not None:
            out.append((("p", self.prev_action), round(self.w.prev * UNIT)))
            out.append((("x", self.prev_action, self.action, self.error),
                        round(self.w.pattern * UNIT)))
        if self.prev_error is not None:
            out.append((("pe", self.prev_error), round(self.w.prev_err * UNIT)))
        out.append((("n", self.bucket), round(self.w.attempt * UNIT)))
        return out

    @property
    def max_semantic(self) -> int:
        return (self.w_tok * len(self.tokens) + self.w_obj * len(self.objects)
                + round(self.w.act * UNIT))

    @property
    def max_structural(self) -> int:
        m = round(self.w.err * UNIT) + round(self.w.attempt * UNIT)
        if self.prev_action is not None:
            m += round(self.w.prev * UNIT) + round(self.w.pattern * UNIT)
        if self.prev_error is not None:
            m += round(self.w.prev_err * UNIT)
        return m


def score_parts(q: Query, c: Case) -> tuple[int, int, dict[str, Any]]:
    """``(semantic, structural, what matched)`` of a case, in micro-units."""
    common_t = q.tokens & c.task_tokens
    common_o = q.objects & c.objects
    sem = len(common_t) * q.w_tok + len(common_o) * q.w_obj
    m: dict[str, Any] = {"tokens": sorted(common_t), "objects": sorted(common_o)}
    if q.action == c.action:
        sem += round(q.w.act * UNIT)
        m["action"] = c.action
    st = 0
    if q.error == c.error:
        st += round(q.w.err * UNIT)
        m["error"] = c.error
    if q.prev_action is not None and q.prev_action == c.prev_action:
        st += round(q.w.prev * UNIT)
        m["prev_action"] = c.prev_action
        if q.action == c.action and q.error == c.error:
            st += round(q.w.pattern * UNIT)
            m["pattern"] = (c.prev_action, c.action, c.error)
    if q.prev_error is not None and q.prev_error == c.prev_error:
        st += round(q.w.prev_err * UNIT)
        m["prev_error"] = c.prev_error
    if q.bucket == attempt_bucket(c.attempt):
        st += round(q.w.attempt * UNIT)
        m["attempt"] = c.attempt
    return sem, st, m


def score(q: Query, c: Case) -> int:
    """A case's total score in micro-units (what the index sums key by key)."""
    s = len(q.tokens & c.task_tokens) * q.w_tok + len(q.objects & c.objects) * q.w_obj
    if q.action == c.action:
        s += round(q.w.act * UNIT)
    if q.error == c.error:
        s += round(q.w.err * UNIT)
    if q.prev_action is not None and q.prev_action == c.prev_action:
        s += round(q.w.prev * UNIT)
        if q.action == c.action and q.error == c.error:
            s += round(q.w.pattern * UNIT)
    if q.prev_error is not None and q.prev_error == c.prev_error:
        s += round(q.w.prev_err * UNIT)
    if q.bucket == attempt_bucket(c.attempt):
        s += round(q.w.attempt * UNIT)
    return s


class PrevTracker:
    """An executor observer remembering the previous action step (for structural match)."""

    _prev: tuple[int, str, str] | None = None

    def on_step(self, event, executor=None) -> None:
        if getattr(event, "index", None) == 0:
            self._prev = None
        if getattr(event, "kind", None) == StepKind.ACTION:
            err = event.report.type if event.failed else NO_ERROR
            self._prev = (event.index, parse_script(event.action)[0], err)
