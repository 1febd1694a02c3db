"""L4 answers given by code: :class:`AutoHuman`, and the loop that answers through ``resume``.

The executor never asks anyone: an escalation leaves it ``AWAITING_HUMAN`` and
:meth:`~hecg.core.executor.Executor.resume` continues it with an answer, as LangGraph's
interrupt and resume. A front end answers with what a person chose; a batch run (``hecg
run`` without a terminal, ``hecg bench``) with a function of the escalation, through
:func:`run_answered`. Either way the log reads ``escalate``, then ``human``.

Examples
--------
>>> from hecg.episodes.episode import EpisodeConfig, start_episode
>>> ep = start_episode(EpisodeConfig("27_2", seed=1, hardware_rate=0.15), record=False,
...                    auto_human=False)
>>> kinds = [ev.kind for ev in run_answered(ep.executor, AutoHuman())]
>>> kinds[kinds.index("escalate") + 1], ep.executor.state
('human', 'DONE')
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Protocol

from hecg.core.events import Escalation, HumanAnswer, StepEvent
from hecg.vocab import AnswerKind

if TYPE_CHECKING:
    from hecg.core.operator import Operator

#: what answers an escalation: a function of it
Human = Callable[[Escalation], HumanAnswer]


class Resumable(Protocol):
    """What :func:`run_answered` drives: an :class:`~hecg.core.executor.Executor`."""

    @property
    def done(self) -> bool: ...

    def step(self) -> StepEvent: ...

    def resume(self, answer: HumanAnswer) -> StepEvent: ...

    def pending_escalation(self) -> Escalation | None: ...

    def override(self, edge_key: str, by: str | None = None) -> StepEvent: ...


class AutoHuman:
    """The automatic L4 handler of batch runs.

    A hardware fault is fixed and the node retried; any other escalation is retried once
    per node (the human clears the situation), then the node is skipped.

    >>> from hecg.core.emc import ErrorReport
    >>> h = AutoHuman()
    >>> esc = Escalation("n3", None, ErrorReport(type="Timeout"), "", [], ["retry", "skip"])
    >>> h(esc).kind, h(esc).kind, h(esc).by
    ('retry', 'skip', 'auto')
    """

    def __init__(self):
        self.retried: set[str] = set()

    def __call__(self, esc: Escalation) -> HumanAnswer:
        if esc.report.type == "HardwareFault" or esc.node not in self.retried:
            self.retried.add(esc.node)
            return HumanAnswer(AnswerKind.RETRY, by="auto")
        return HumanAnswer(AnswerKind.SKIP, by="auto")


def run_answered(executor: Resumable, human: Human | None,
                 operator: Operator | None = None) -> Iterator[StepEvent]:
    """Step ``executor`` to the end, answering each escalation with ``human`` through
    :meth:`~hecg.core.executor.Executor.resume`; yield every event as it happens.

    Without ``human`` it stops at the first escalation (the executor ``AWAITING_HUMAN``).
    With an ``operator`` (:class:`hecg.core.operator.Operator`), it answers the escalations
    instead of ``human``, and after each failed action step it may take another edge
    through :meth:`~hecg.core.executor.Executor.override` (logged as a human's choice).
    """
    while not executor.done:
        esc = executor.pending_escalation()
        if esc is None:
            ev = executor.step()
            yield ev
            key = operator.decide(ev, executor) if operator is not None else None
            if key is not None:
                yield executor.override(key, by=operator.by)
        elif operator is not None:
            yield executor.resume(operator.answer(esc, executor))
        elif human is None:
            return
        else:
            yield executor.resume(human(esc))


__all__ = ["AutoHuman", "Human", "Resumable", "run_answered"]
