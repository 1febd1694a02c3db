"""Everything an :class:`~hecg.core.executor.Executor` changes as it runs, as one dataclass.

The executor's configuration (environment, policy, error matrix, planner, budgets) is fixed
when it is made; what a run changes lives in one :class:`ExecutorState`. A snapshot is the
environment's own snapshot and a copy of this state (:class:`Snapshot`), so a front end (or
a test) can go back to any step and continue from there.

Examples
--------
>>> from hecg.core.graph import PlanGraph
>>> st = ExecutorState(PlanGraph(task="t"), current="n0")
>>> st.status, st.current, st.decisions
('RUNNING', 'n0', 0)
>>> st.node_failures["n0"] += 1
>>> st.edge_failures["n0"]["n0>n0:corr/retry"] += 1
>>> import copy
>>> copy.deepcopy(st).edge_failures["n0"]["n0>n0:corr/retry"]
1
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any, NamedTuple

from hecg.core.emc import ErrorReport
from hecg.core.environment import Action
from hecg.core.events import RUNNING, Escalation, StepEvent
from hecg.core.graph import PlanGraph


def _counts() -> defaultdict[str, int]:
    return defaultdict(int)


def _counts_per_node() -> defaultdict[str, defaultdict[str, int]]:
    return defaultdict(_counts)


@dataclass
class ExecutorState:
    """The mutable state of one episode's traversal of its plan graph.

    Attributes
    ----------
    graph : PlanGraph
        The plan graph as the executor has grown it: replans spliced in (L3), missing-step
        repairs inserted, object substitutions made along option edges (L2).
    current : str or None
        The node the next step executes (an action node, or the framework's replan / human
        node); ``None`` once nothing is left to execute.
    status : str
        ``RUNNING``, ``AWAITING_HUMAN`` (an L4 escalation waits for
        :meth:`~hecg.core.executor.Executor.resume`), ``DONE`` or ``FAILED``; the executor's
        ``state``.
    events : list of StepEvent
        Every step so far, in order (an event's ``index`` is its place here).
    executed : list of Action
        The actions the environment carried out (status ``ok``), for the goal report.
    attempted : list of Action
        Every action sent to the environment, carried out or not.
    failure_history : list of dict
        One entry per failed step (step, node, action, error type, source, level, message):
        what a replanner and an escalation are shown.
    rejected : set of str
        Actions (as scripts) that failed unrecoverably; a new plan may not repeat them.
    node_failures : defaultdict of str to int
        Failures at each node so far (reset when a human answers *retry*).
    edge_failures : defaultdict of str to defaultdict of str to int
        Per node, the failures after taking each recovery edge out of it (the risk term R).
    pattern_failures : defaultdict of str to defaultdict of str to int
        Per node, the failures so far of each observation pattern (the EMC's five features
        joined by spaces): how often the error matrix's belief takes the cause of a failure
        to have failed the node already (its ``again ** k``); reset with ``node_failures``.
    via : dict of str to str
        Per node, the recovery edge last taken out of it (a later failure there is charged
        to that edge).
    pending_rule : dict of str to str
        Per node, the local rule a retry edge applies before re-executing it (re-initialise
        the sensors, recalibrate, repair the action's name).
    unobserved : dict of str to bool
        Nodes whose action ran but whose outcome the sensors could not read: the next visit
        verifies the outcome before executing the action again.
    repairs : dict of str to set of tuple of str
        Per node, the missing-step repairs already inserted (never the same one twice).
    class_of : dict of int to str or None
        The scene's object classes (object id to class name), read once, for repairs.
    fallback_from : str or None
        The node the last fallback edge left: what L3 replans from and L4 escalates about.
    hint : str or None
        A human's hint for the next replan (an L4 *replan* answer).
    escalation : Escalation or None
        The escalation waiting for an answer (while ``status`` is ``AWAITING_HUMAN``).
    last_decided : str or None
        The node whose outgoing edges were scored last: the node an override takes another
        edge out of.
    last_report : ErrorReport or None
        The EMC report of the last failure, shown with an escalation.
    replans : int
        Successful L3 replans (against the replan budget).
    replan_seq : int
        Replans ever spliced in, human-requested ones included: the prefix of the next
        replan's node ids (``r1.``, ``r2.``...), never reused.
    escalations : int
        L4 escalations so far.
    decisions : int
        Steps counted against the step budget: every event but a human's answer.
    reached_terminal : bool
        Whether the episode ended by executing its terminal node.
    stop_reason : str
        Why the last :meth:`~hecg.core.executor.Executor.run` returned (``""`` before any).
    asserted : set of str
        Nodes whose preconditions an assertion-style method found failing on this visit:
        their recovery actions run first, then the action, without asserting again.
    explanation : dict or None
        The recovery method's explanation of the last failure (what a replan request may
        start from).
    method_error : str or None
        The error a recovery method raised (the episode ended ``FAILED``).
    end_reason : str
        Why the episode ended (a :class:`~hecg.vocab.EndReason`; ``""`` while it runs).
    """

    graph: PlanGraph
    current: str | None = None
    status: str = RUNNING
    events: list[StepEvent] = field(default_factory=list)
    executed: list[Action] = field(default_factory=list)
    attempted: list[Action] = field(default_factory=list)
    failure_history: list[dict[str, Any]] = field(default_factory=list)
    rejected: set[str] = field(default_factory=set)
    node_failures: defaultdict[str, int] = field(default_factory=_counts)
    edge_failures: defaultdict[str, defaultdict[str, int]] = field(
        default_factory=_counts_per_node)
    pattern_failures: defaultdict[str, defaultdict[str, int]] = field(
        default_factory=_counts_per_node)
    via: dict[str, str] = field(default_factory=dict)
    pending_rule: dict[str, str] = field(default_factory=dict)
    unobserved: dict[str, bool] = field(default_factory=dict)
    repairs: dict[str, set[tuple[str, ...]]] = field(default_factory=dict)
    class_of: dict[int, str] | None = None
    fallback_from: str | None = None
    hint: str | None = None
    escalation: Escalation | None = None
    last_decided: str | None = None
    last_report: ErrorReport | None = None
    replans: int = 0
    replan_seq: int = 0
    escalations: int = 0
    decisions: int = 0
    reached_terminal: bool = False
    stop_reason: str = ""
    end_reason: str = ""
    asserted: set[str] = field(default_factory=set)
    explanation: dict[str, Any] | None = None
    method_error: str | None = None


class Snapshot(NamedTuple):
    """What :meth:`~hecg.core.executor.Executor.snapshot` returns: the environment's snapshot and
    a copy of the executor's state."""

    env: Any
    state: ExecutorState


class StateField:
    """An executor attribute that is a field of its :class:`ExecutorState`.

    ``executor.current`` reads (and writes) ``executor.memory.current``; ``name`` picks
    another field (``state`` is the field ``status``).

    >>> class Demo:
    ...     current = StateField()
    ...     state = StateField("status")
    ...     def __init__(self):
    ...         self.memory = ExecutorState(None, current="n0")
    >>> d = Demo()
    >>> d.current, d.state
    ('n0', 'RUNNING')
    >>> d.current = "n1"
    >>> d.memory.current
    'n1'
    """

    def __init__(self, name: str | None = None):
        self.name = name

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = self.name or name

    def __get__(self, obj: Any, owner: type | None = None) -> Any:
        if obj is None:
            return self
        return getattr(obj.memory, self.name)

    def __set__(self, obj: Any, value: Any) -> None:
        setattr(obj.memory, self.name, value)


__all__ = ["ExecutorState", "Snapshot", "StateField"]
