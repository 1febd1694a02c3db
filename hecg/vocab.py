"""One vocabulary: the names that the plan graph, the executor, the error matrix, sessions and
the front ends share, as string enums.

Each member *is* its string (``enum.StrEnum``): it compares and hashes equal to it, formats
as it, and JSON writes it as the plain string, so session files, the EMC tables
(``hecg/data/*.tsv``) and results read and write exactly as before, and a string read from
a file can be compared with a member directly. Its ``repr`` is the string's too, so printed
values, messages and examples read as they did with plain strings.

====================  ======================================================================
enum                  members
====================  ======================================================================
:class:`EdgeKind`     the edge kinds of the plan graph: ``main``, ``opt``, ``corr``, ``fb``
:class:`Level`        the correction levels of the paper: ``L1`` local correction, ``L2``
                      option switch, ``L3`` replanning, ``L4`` human
:class:`Handler`      the handler of an edge (``""`` for a main edge's nominal step)
:class:`StepKind`     what one executor step was: an ``action``, a ``replan``, an
                      ``escalate``, the ``human``'s answer, an ``override``
:class:`Status`       the executor's status: ``RUNNING``, ``AWAITING_HUMAN``, ``DONE``,
                      ``FAILED``
:class:`AnswerKind`   the answers to an L4 escalation: ``retry``, ``skip``, ``alternative``,
                      ``replan``, ``abort``
====================  ======================================================================

Examples
--------
>>> import json
>>> Level.L3 == "L3", Handler("wait_retry") is Handler.WAIT_RETRY, f"{StepKind.REPLAN}"
(True, True, 'replan')
>>> json.dumps({Level.L1: [Handler.RETRY, Status.DONE]}, sort_keys=True)
'{"L1": ["retry", "DONE"]}'
>>> ", ".join(LEVELS), [EdgeKind.CORR, Handler.RETRY]
('L1, L2, L3, L4', ['corr', 'retry'])
"""

from __future__ import annotations

from enum import StrEnum


class Term(StrEnum):
    """A word of the vocabulary: a string enum whose ``repr`` is its string's."""

    def __repr__(self) -> str:
        return str.__repr__(self.value)


class EdgeKind(Term):
    """The kind of a plan-graph edge (paper section 3.1)."""

    MAIN = "main"        # the plan's next step
    OPT = "opt"          # an option: another way to the same subgoal
    CORR = "corr"        # a correction: back to the node, or to a repair step
    FB = "fb"            # a fallback: replanning or the human


class Level(Term):
    """The correction level the error matrix assigns to a failure (paper section 3.3)."""

    L1 = "L1"            # local correction (retry, reposition, ...)
    L2 = "L2"            # option switch (an alternative object, a reroute)
    L3 = "L3"            # replanning
    L4 = "L4"            # the human


LEVELS: tuple[Level, ...] = tuple(Level)
"""The correction levels in order."""


class Handler(Term):
    """The handler of an edge: what the correction does (the error matrix's ``handler``)."""

    NOMINAL = ""                            # a main edge: one nominal step
    RETRY = "retry"
    WAIT_RETRY = "wait_retry"
    REINIT_SENSORS = "reinit_sensors"
    RECALIBRATE = "recalibrate"
    REPOSITION = "reposition"
    REFIND = "refind"
    REPAIR_PRECONDITION = "repair_precondition"
    REPAIR_NAME = "repair_name"
    REROUTE = "reroute"
    ALTERNATIVE = "alternative"
    REPLAN = "replan"
    HUMAN = "human"
    CLEAR = "clear"                         # the tabletop: push the obstacle out of the way


class StepKind(Term):
    """What one executor step was (a ``StepEvent``'s ``kind``)."""

    ACTION = "action"        # an action executed in the environment
    REPLAN = "replan"        # the planner asked for the rest of the plan (L3)
    ESCALATE = "escalate"    # the executor waits for a human (L4)
    HUMAN = "human"          # the human's answer to an escalation
    OVERRIDE = "override"    # a human chose the edge instead of the policy
    ASSERT = "assert"        # an assertion before an action failed: its recovery comes first


class Status(Term):
    """The executor's status."""

    RUNNING = "RUNNING"
    AWAITING_HUMAN = "AWAITING_HUMAN"
    DONE = "DONE"
    FAILED = "FAILED"


class AnswerKind(Term):
    """A human's answer to an L4 escalation (a ``HumanAnswer``'s ``kind``)."""

    RETRY = "retry"              # after the human fixed the situation
    SKIP = "skip"                # the node is done
    ALTERNATIVE = "alternative"  # take another edge (the answer names it)
    REPLAN = "replan"            # replan, with the human's hint
    ABORT = "abort"              # stop the episode


class EndReason(Term):
    """Why an episode ended (``EpisodeResult.end_reason``)."""

    GOALS_MET = "goals_met"          # the goals hold at the end
    PLAN_DONE = "plan_done"          # the plan ran to its end (or was skipped to it), goals unmet
    BUDGET = "budget"                # the robot-time budget is spent
    IRREVERSIBLE = "irreversible"    # a consequence that cannot be undone (a broken object)
    UNRECOVERABLE = "unrecoverable"  # no admissible edge left
    ABORTED = "aborted"              # a human aborted it
    MAX_STEPS = "max_steps"          # the decision budget is spent
    AWAITING_HUMAN = "awaiting_human"  # stopped at an escalation nobody answered
    METHOD_ERROR = "method_error"    # the recovery method raised an error


__all__ = ["Term", "EdgeKind", "Level", "LEVELS", "Handler", "StepKind", "Status", "AnswerKind",
           "EndReason"]
