"""Where :meth:`Executor.run <hecg.core.executor.Executor.run>` stops: breakpoints and a pause flag.

``run(until=..., stop=...)`` takes breakpoints as node ids or a predicate of the step just
taken (a :class:`Breakpoints` is one: on reaching a node, on an error type, on a correction
level) and a pause flag (a ``threading.Event`` or a function), so a front end's *run* is one
call.

Examples
--------
>>> from hecg.core.events import StepEvent
>>> bp = Breakpoints()
>>> bp.toggle("level l3")
'breakpoint on level L3'
>>> bp.hit(StepEvent(4, "replan", "fb.replan", correction="L3"), "r1.0")
'breakpoint: level L3 at fb.replan'
>>> as_flag(None)()
False
"""

from __future__ import annotations

from collections.abc import Callable, Collection
from dataclasses import dataclass, field
from typing import Any, Protocol

from hecg.core.events import StepEvent
from hecg.error_types import ErrorType
from hecg.exceptions import ConfigError
from hecg.io.termtext import visible
from hecg.vocab import LEVELS, StepKind


class Position(Protocol):
    """Where a run is, as a breakpoint sees it: an :class:`~hecg.core.executor.Executor`."""

    @property
    def done(self) -> bool: ...

    @property
    def current(self) -> str | None: ...


#: a predicate of the step just taken: true (or the reason, a string) to stop after it
StopAfter = Callable[[StepEvent, Position], "str | bool | None"]
#: what ``run(until=...)`` takes: node ids (stop once the next node is one) or a predicate
Until = Collection[str] | StopAfter


@dataclass
class Breakpoints:
    """Stop on reaching a node, on an error type, on a correction level (a run's ``until``)."""

    nodes: set[str] = field(default_factory=set)
    errors: set[str] = field(default_factory=set)
    levels: set[str] = field(default_factory=set)

    def toggle(self, spec: str) -> str:
        """Add or remove ``node ID``, ``error TYPE`` or ``level L1..L4``; say what changed."""
        kind, _, value = spec.strip().partition(" ")
        value = value.strip()
        if not value:
            raise ConfigError("a breakpoint is 'node ID', 'error TYPE' or 'level L1..L4'")
        if kind == "node":
            target = self.nodes
        elif kind == "error":
            known = {t.value for t in ErrorType}
            if value not in known:
                raise ConfigError(f"unknown error type {value!r}; one of {', '.join(sorted(known))}")
            target = self.errors
        elif kind == "level":
            value = value.upper()
            if value not in LEVELS:
                raise ConfigError(f"a correction level is one of {', '.join(LEVELS)}")
            target = self.levels
        else:
            raise ConfigError(f"unknown breakpoint kind {kind!r}; use node, error or level")
        if value in target:
            target.discard(value)
            return f"breakpoint removed: {kind} {value}"
        target.add(value)
        return f"breakpoint on {kind} {value}"

    def describe(self) -> list[str]:
        return ([f"node {n}" for n in sorted(self.nodes)] + [f"error {e}" for e in
                sorted(self.errors)] + [f"level {x}" for x in sorted(self.levels)])

    def hit(self, ev: StepEvent, next_node: str | None) -> str | None:
        """Why ``ev`` stops a run, or ``None``."""
        if ev.kind == StepKind.ACTION and ev.failed and ev.report.type in self.errors:
            return f"breakpoint: error {ev.report.type} at {ev.node}"
        if ev.correction in self.levels:
            return f"breakpoint: level {ev.correction} at {ev.node}"
        # a node is named as the workbench shows it (its control characters as escapes)
        if next_node is not None and (next_node in self.nodes or visible(next_node) in self.nodes):
            return f"breakpoint: node {next_node} reached"
        return None

    def __call__(self, ev: StepEvent, executor: Position) -> str | None:
        return self.hit(ev, executor.current)


def as_predicate(until: Until | None) -> StopAfter:
    """``until`` of :meth:`~hecg.core.executor.Executor.run` as a predicate.

    >>> class Ex:
    ...     done, current = False, "n3"
    >>> as_predicate({"n3"})(StepEvent(2, "action", "n2"), Ex())
    'breakpoint: node n3 reached'
    """
    if until is None:
        return lambda ev, ex: None
    if callable(until):
        return until
    nodes = frozenset(until)

    def reached(ev: StepEvent, ex: Position) -> str | None:
        nxt = None if ex.done else ex.current
        return f"breakpoint: node {nxt} reached" if nxt in nodes else None

    return reached


def as_flag(stop: Any) -> Callable[[], bool]:
    """``stop`` of :meth:`~hecg.core.executor.Executor.run` (a ``threading.Event``, a function
    or nothing) as a function."""
    if stop is None:
        return lambda: False
    if hasattr(stop, "is_set"):
        return stop.is_set
    return stop


__all__ = ["Breakpoints", "Position", "StopAfter", "Until", "as_flag", "as_predicate"]
