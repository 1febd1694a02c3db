"""A scripted annotator that knows the truth: EMC verdicts from injected faults.

For benchmarks and tests of :mod:`hecg.learning.emc_learn`: on a seeded share of the
sessions, every failed action step whose fault was injected gets an annotation, as an
annotator who saw the fault would write it: ``emc_correct`` where the error matrix's type is
the fault's (:data:`~hecg.envs.faults.FAULT_TO_ERROR_TYPE`), ``emc_wrong`` with
``right_class`` = the fault's type otherwise. A misread check (``false_alarm``, type
``None``) is annotated too: nothing was wrong. Steps without an injected fault (a plan's own
mistake) are left alone: their truth is not known.

Examples
--------
>>> import tempfile
>>> from hecg.episodes.episode import EpisodeConfig, run_episode
>>> folder = tempfile.mkdtemp()
>>> r = run_episode(EpisodeConfig("3_1", "full", 1, world="realistic"), session_dir=folder)
>>> written = annotate_truth(r.session)
>>> written >= 0
True
>>> annotate_truth(r.session, share=0.0)
0
"""

from __future__ import annotations

import os
import random
from pathlib import Path

from hecg.core.events import StepEvent
from hecg.envs.faults import FAULT_TO_ERROR_TYPE
from hecg.exceptions import ConfigError, HECGError
from hecg.records.annotations import Annotation, append_annotation
from hecg.records.session import read_session

AUTHOR = "annotator:truth"


def chosen(episode: str, share: float, seed: int = 0) -> bool:
    """Whether the episode named ``episode`` (``task:variant:seed``, the same in every
    recording of it) is among the seeded ``share`` annotated.

    >>> chosen("3_1:full:1", 1.0), chosen("3_1:full:1", 0.0)
    (True, False)
    """
    return random.Random(f"{seed}:{episode}").random() < share


def truth(event: StepEvent) -> str | None:
    """The error type of the fault injected at a step (``None``: none was injected).

    >>> truth(StepEvent(0, "action", "n0", injected="timeout"))
    'Timeout'
    """
    if not event.injected or event.injected not in FAULT_TO_ERROR_TYPE:
        return None
    return FAULT_TO_ERROR_TYPE[event.injected].value


def annotate_truth(session_path: str | os.PathLike[str], share: float = 1.0,
                   seed: int = 0) -> int:
    """Annotate a session's failed steps with injected faults, if the seeded ``share`` picks
    it (:func:`chosen`); returns how many annotations were written.

    Raises :class:`ConfigError` in one line for a share outside 0..1 or a session that
    cannot be read.
    """
    if not 0.0 <= share <= 1.0:
        raise ConfigError(f"annotated share must be within 0..1, got {share}")
    try:
        session = read_session(session_path)
    except HECGError as exc:
        raise ConfigError(str(exc)) from None
    h = session.header
    if not chosen(f"{h.get('task_id')}:{h.get('variant')}:{h.get('seed')}", share, seed):
        return 0
    n = 0
    for rec in session.steps:
        event = StepEvent.from_json(rec.get("event") or {})
        right = truth(event) if event.failed else None
        if right is None:
            continue
        wrong = event.report.type != right
        append_annotation(Path(session_path), Annotation(
            session.session_id, event.index, event.node,
            "emc_wrong" if wrong else "emc_correct", right_class=right if wrong else None,
            comment=f"injected {event.injected}", author=AUTHOR))
        n += 1
    return n


__all__ = ["annotate_truth", "chosen", "truth", "AUTHOR"]
