"""The steps that matter in a recorded episode, and jumping between them.

A researcher replaying a session wants the next (or previous) failure, escalation,
override, step whose EMC class disagrees with the injected fault, or annotated step. This
module finds them, with no toolkit: the TUI's replay screen and the notebook's
``ReplayWidget`` both call :func:`next_step`.

=================  ========================================================================
kind               a step of that kind
=================  ========================================================================
``failure``        an action whose error ``e`` exceeds its ``eps`` (the node failed)
``escalation``     an ``escalate`` step (L4: the executor waited for a human)
``override``       an ``override`` step (a human chose the edge instead of the policy)
``emc_mismatch``   an action with an injected fault whose EMC type is not that fault's
                   ground-truth type (:data:`hecg.envs.faults.FAULT_TO_ERROR_TYPE`)
``annotated``      a step with at least one annotation beside the session
=================  ========================================================================

Positions are indices into the steps as listed (a :class:`~workbench.driver.ReplayDriver`'s
``position``, a slider's value), which for a session are its step indices.

Examples
--------
>>> from hecg.records.session import read_session
>>> s = read_session("sessions/examples/27_2-full-s3-faults0.3.jsonl")
>>> jump_targets(s, "failure")
[4, 12, 15, 16]
>>> next_step(s, 4, "failure", +1), next_step(s, 12, "failure", -1), next_step(s, 16, "failure")
(12, 4, None)
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from hecg.core.events import StepEvent
from hecg.envs.faults import FAULT_TO_ERROR_TYPE
from hecg.exceptions import ConfigError, HECGError
from hecg.records.annotations import Annotation, read_annotations
from hecg.records.session import Session
from hecg.research.replay import step_events
from hecg.research.timeline import timeline_point
from hecg.vocab import StepKind

JUMP_KINDS = ("failure", "escalation", "override", "emc_mismatch", "annotated")
#: what each kind is called on a button or in a message
JUMP_LABELS = {"failure": "failure", "escalation": "escalation", "override": "override",
               "emc_mismatch": "EMC mismatch", "annotated": "annotated step"}


def _fields(ev: Any, k: int) -> tuple[int, str, str, bool, str | None, str]:
    """(index, kind, node, failed, injected, EMC type) of a StepEvent or a logged dict."""
    if isinstance(ev, StepEvent):
        return ev.index, ev.kind, ev.node, ev.failed, ev.injected, ev.report.type
    p = timeline_point(ev, k)
    return p.step, p.kind, p.node, p.failed, p.injected, p.emc_type


def emc_disagrees(injected: str | None, emc_type: str) -> bool:
    """Whether an injected fault's ground-truth type differs from the EMC's type (no fault
    injected, or one without a ground-truth type: no).

    >>> emc_disagrees("timeout", "Timeout"), emc_disagrees("timeout", "SensorFailure")
    (False, True)
    >>> emc_disagrees(None, "Timeout")
    False
    """
    truth = FAULT_TO_ERROR_TYPE.get(injected) if injected else None
    return truth is not None and truth.value != emc_type


def _source(source: Any) -> tuple[list[Any], list[Annotation] | None]:
    """The steps of ``source`` and, where it knows them, its annotations."""
    if isinstance(source, Session):
        return step_events(source), _annotations_of(source.path)
    if hasattr(source, "events") and hasattr(source, "annotations"):   # a ReplayDriver
        return list(source.events), _safe(source.annotations)
    steps = list(source)
    if steps and hasattr(steps[0], "event") and not isinstance(steps[0], dict):   # frames
        steps = [f.event for f in steps]
    return steps, None


def _safe(read) -> list[Annotation]:
    try:
        return list(read())
    except HECGError:      # a damaged annotation file: no step counts as annotated
        return []


def _annotations_of(path: Any) -> list[Annotation]:
    return _safe(lambda: read_annotations(path)) if path else []


def jump_targets(source: Any, kind: str,
                 annotations: Iterable[Annotation] | None = None) -> list[int]:
    """The positions of the steps of ``kind``, in order.

    ``source``: a :class:`~hecg.records.session.Session`, a :class:`~workbench.driver.ReplayDriver`,
    its frames, or a list of step events (StepEvents or logged dicts). ``annotations``: those
    of the session (for ``annotated``; read beside a session or from a driver when left out).

    Raises
    ------
    ConfigError
        An unknown kind.
    """
    if kind not in JUMP_KINDS:
        raise ConfigError(f"unknown jump {kind!r}; choose from {', '.join(JUMP_KINDS)}")
    steps, known = _source(source)
    anns = list(annotations) if annotations is not None else (known or [])
    marked = {(a.step, a.node) for a in anns}
    out = []
    for k, ev in enumerate(steps):
        if ev is None:
            continue
        index, skind, node, failed, injected, emc_type = _fields(ev, k)
        hit = {"failure": failed,
               "escalation": skind == StepKind.ESCALATE,
               "override": skind == StepKind.OVERRIDE,
               "emc_mismatch": skind == StepKind.ACTION and emc_disagrees(injected, emc_type),
               "annotated": (index, node) in marked}[kind]
        if hit:
            out.append(k)
    return out


def next_step(source: Any, k: int, kind: str, direction: int | str = +1,
              annotations: Iterable[Annotation] | None = None) -> int | None:
    """The position of the next (``direction`` > 0 or ``"next"``) or previous (< 0,
    ``"prev"``, ``"previous"``) step of ``kind`` after or before position ``k``; ``None``
    when there is none that way."""
    if isinstance(direction, str):
        if direction not in ("next", "prev", "previous"):
            raise ConfigError(f"direction is next or previous, not {direction!r}")
        direction = 1 if direction == "next" else -1
    targets = jump_targets(source, kind, annotations)
    if direction >= 0:
        return next((t for t in targets if t > k), None)
    return next((t for t in reversed(targets) if t < k), None)


__all__ = ["JUMP_KINDS", "JUMP_LABELS", "emc_disagrees", "jump_targets", "next_step"]
