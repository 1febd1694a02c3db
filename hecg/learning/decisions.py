"""Labelled decisions: the points of recorded sessions where a person chose the edge.

Every action step logs the policy's terms of each outgoing edge (``Q``, ``C``, ``R``,
``Phi``, :class:`~hecg.core.policy.EdgeScore`), so a decision a person made is a labelled choice
among the logged admissible edges, and fitting the policy needs no re-execution. Three
kinds of step give a label:

``override``
    an action step followed by an ``override`` step at the same node: the label is the
    override's edge.
``operator``
    in a session whose configuration names a simulated operator (``config.operator``: it is
    consulted at every failed decision), a failed action step with a decision that no
    override follows: the operator agreed, the label is the policy's own edge.
``answer``
    an L4 answer (``human`` step) of kind ``alternative`` (its edge) or ``replan`` (the
    failed node's ``fb/replan`` edge), over the scores of the last action step at the
    escalation's node; it replaces any other label of that step.

A label that is not among the admissible edges, and a decision with a single admissible
edge (it tells nothing), are left out and counted in :attr:`Harvest.skipped`. Only
sessions of variant ``full`` are used (another variant logs other terms: ``no_value``'s
``Q`` is still logged but its weight was zero, and ``flat`` has no choice at all).

Examples
--------
>>> d = Decision("s.jsonl", "27_2", 1, 4, "n2", "override", 1, ("a", "b"), ("corr", "fb"),
...              ("retry", "replan"), ((1.0, 0.2, 0.0, 0.0), (0.3, 1.5, 0.0, 0.0)))
>>> d.chosen, len(d.keys)
('b', 2)
>>> heldout_task("27_2") in (True, False)
True
"""

from __future__ import annotations

import hashlib
import math
import os
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hecg.core.events import StepEvent
from hecg.core.graph import FB
from hecg.exceptions import ConfigError, SessionError
from hecg.io import safeio
from hecg.records.session import FORMAT as SESSION_FORMAT
from hecg.records.session import read_session
from hecg.vocab import AnswerKind, Handler, StepKind

#: the share of task ids the split by task holds out
HELDOUT_SHARE = 0.3

SOURCES = ("override", "operator", "answer")


@dataclass(frozen=True)
class Decision:
    """One labelled choice among the admissible edges of an action step.

    Attributes
    ----------
    session, task_id, seed : where it was recorded.
    step : the index of the action step in its session.
    node : the node decided at.
    source : ``override``, ``operator`` or ``answer`` (see the module notes).
    label : the index of the chosen edge in :attr:`keys`.
    keys, kinds, handlers : the admissible edges, in the logged order.
    terms : ``(Q, C, R, Phi)`` of each admissible edge, as logged.
    error_type : the report's error type at the decision.
    """

    session: str
    task_id: str
    seed: int
    step: int
    node: str
    source: str
    label: int
    keys: tuple[str, ...]
    kinds: tuple[str, ...]
    handlers: tuple[str, ...]
    terms: tuple[tuple[float, float, float, float], ...]
    #: the error matrix's most likely type at the decision (``""`` where not known)
    error_type: str = ""

    @property
    def chosen(self) -> str:
        """The key of the chosen edge."""
        return self.keys[self.label]


@dataclass
class SessionSource:
    """One session read: its path, content hash and what it gave."""

    path: str
    sha256: str
    session_id: str
    task_id: str
    seed: int | None
    variant: str
    decisions: int = 0

    def to_json(self) -> dict[str, Any]:
        return dict(vars(self))


@dataclass
class Harvest:
    """The labelled decisions of a set of sessions, with where they came from."""

    decisions: list[Decision] = field(default_factory=list)
    sessions: list[SessionSource] = field(default_factory=list)
    skipped: Counter = field(default_factory=Counter)

    def by_source(self) -> dict[str, int]:
        """How many decisions each kind of label gave."""
        n = Counter(d.source for d in self.decisions)
        return {s: n.get(s, 0) for s in SOURCES}


def heldout_task(task_id: str, share: float = HELDOUT_SHARE) -> bool:
    """Whether the split by task holds ``task_id`` out: a stable hash of the id (the same on
    every machine and run), ``share`` of the ids.

    >>> [heldout_task(t) for t in ("a", "a")] in ([[True, True], [False, False]])
    True
    """
    h = int.from_bytes(hashlib.sha256(task_id.encode("utf-8")).digest()[:8], "big")
    return h % 10_000 < share * 10_000


# -- finding the sessions ---------------------------------------------------------------------
def session_paths(inputs: list[str | os.PathLike[str]]) -> list[Path]:
    """The session files that ``inputs`` name: session files, folders of them (their
    sub-folders too) and results files (``bench --results`` or ``--json``: the sessions
    their rows name).

    Raises
    ------
    ConfigError
        No input, a missing path, a folder with no session, a file that is neither a
        session nor a results file naming sessions.
    """
    from hecg.records.sessions_index import session_files

    if not inputs:
        raise ConfigError("no input: give session files or folders of them")
    out: list[Path] = []
    for item in inputs:
        p = Path(item)
        if p.is_dir():
            found = session_files(p)
            if not found:
                raise ConfigError(f"{p}: no session files (*.jsonl) in this folder")
            out.extend(found)
        elif not p.exists():
            raise ConfigError(f"no such file or folder: {p}")
        elif _is_session(p):
            out.append(p)
        else:
            out.extend(_results_sessions(p))
    seen: set[Path] = set()
    unique = []
    for p in out:
        key = p.resolve()
        if key not in seen:
            seen.add(key)
            unique.append(p)
    return unique


def _is_session(path: Path) -> bool:
    try:
        with safeio.open_regular(path, error=ConfigError) as f:
            first = f.readline(65536)
    except OSError as exc:
        raise ConfigError(f"cannot read {path}: {exc.strerror or exc}") from None
    return SESSION_FORMAT.encode() in first


def _results_sessions(path: Path) -> list[Path]:
    from hecg.records.results import episode_rows

    rows, _ = episode_rows(path)
    named = [r.get("session") for r in rows if isinstance(r.get("session"), str)]
    if not named:
        raise ConfigError(f"{path}: a results file that names no session")
    out = []
    for s in named:
        p = Path(s)
        if not p.is_absolute() and not p.exists():
            p = path.parent / s
        if not p.is_file():
            raise ConfigError(f"{path}: the session {s} it names is missing")
        out.append(p)
    return out


# -- reading the decisions --------------------------------------------------------------------
def harvest(paths: list[str | os.PathLike[str]], variant: str = "full") -> Harvest:
    """Every labelled decision of the sessions ``paths`` of ``variant`` (sessions of other
    variants are counted in ``skipped["variant"]``).

    Raises
    ------
    SessionError
        A session that cannot be read, or whose steps are damaged (the message names the
        file and the step).
    """
    out = Harvest()
    for p in paths:
        path = Path(p)
        data = safeio.read_bytes(path, kind="session", error=SessionError)
        session = read_session(path)
        head = session.header
        src = SessionSource(str(path), hashlib.sha256(data).hexdigest(), session.session_id,
                            str(head.get("task_id", "")), _int(head.get("seed")),
                            str(head.get("variant", "")))
        out.sessions.append(src)
        if src.variant != variant:
            out.skipped["variant"] += 1
            continue
        events = _events(session)
        operator = bool((head.get("config") or {}).get("operator")) \
            if isinstance(head.get("config"), dict) else False
        found = session_decisions(events, operator, out.skipped)
        for step, source, label in found:
            d = _decision(src, events[step], step, source, label, out.skipped)
            if d is not None:
                out.decisions.append(d)
                src.decisions += 1
    return out


def _int(x: Any) -> int | None:
    return x if isinstance(x, int) and not isinstance(x, bool) else None


def _events(session) -> list[StepEvent]:
    """The session's step events, checked as replay checks them."""
    from hecg.records.step_records import step_events

    return step_events(session)


def session_decisions(events: list[StepEvent], operator: bool = False,
                      skipped: Counter | None = None) -> list[tuple[int, str, str]]:
    """The labelled action steps of one session's events: ``(step, source, edge key)`` in
    step order (see the module notes for the three sources).

    >>> from hecg.core.policy import EdgeScore
    >>> s = [EdgeScore("a", "corr", "n1", "retry", True, ""),
    ...      EdgeScore("b", "fb", "fb.replan", "replan", True, "")]
    >>> evs = [StepEvent(0, "action", "n1", e=1.0, eps=0.1, scores=s, chosen="a"),
    ...        StepEvent(1, "override", "n1", chosen="b", chosen_by="human")]
    >>> session_decisions(evs)
    [(0, 'override', 'b')]
    >>> session_decisions(evs[:1], operator=True)
    [(0, 'operator', 'a')]
    """
    skipped = Counter() if skipped is None else skipped
    labels: dict[int, tuple[str, str]] = {}
    last_action: dict[str, int] = {}
    escalated: str | None = None
    for i, ev in enumerate(events):
        if ev.kind == StepKind.ACTION:
            last_action[ev.node] = i
        elif ev.kind == StepKind.OVERRIDE:
            prev = events[i - 1] if i > 0 else None
            if prev is not None and prev.kind == StepKind.ACTION and prev.node == ev.node \
                    and ev.chosen:
                labels[i - 1] = (StepKind.OVERRIDE.value, ev.chosen)
            else:
                skipped["override without its decision"] += 1
        elif ev.kind == StepKind.ESCALATE:
            escalated = ev.escalation.node if ev.escalation else None
        elif ev.kind == StepKind.HUMAN and ev.answer is not None and \
                ev.answer.kind in (AnswerKind.ALTERNATIVE, AnswerKind.REPLAN):
            j = last_action.get(escalated) if escalated else None
            if j is None:
                skipped["answer without its decision"] += 1
                continue
            key = ev.answer.edge if ev.answer.kind == AnswerKind.ALTERNATIVE else next(
                (s.key for s in events[j].scores
                 if s.kind == FB and s.handler == Handler.REPLAN), None)
            if key is None:
                skipped["no replan edge"] += 1
                continue
            labels[j] = ("answer", key)
    if operator:
        for i, ev in enumerate(events):
            if ev.kind == StepKind.ACTION and ev.failed and ev.chosen and i not in labels:
                labels[i] = ("operator", ev.chosen)
    return [(i, src, key) for i, (src, key) in sorted(labels.items())]


def _decision(src: SessionSource, ev: StepEvent, step: int, source: str, key: str,
              skipped: Counter) -> Decision | None:
    cands = [s for s in ev.scores if s.admissible]
    keys = tuple(s.key for s in cands)
    if key not in keys:
        skipped["label not admissible"] += 1
        return None
    if len(cands) < 2:
        skipped["single admissible edge"] += 1
        return None
    terms = tuple((float(s.Q), float(s.C), float(s.R), float(s.Phi)) for s in cands)
    if not all(math.isfinite(x) for t in terms for x in t):
        skipped["terms not finite"] += 1
        return None
    return Decision(src.path, src.task_id, src.seed if src.seed is not None else 0, step,
                    ev.node, source, keys.index(key), keys, tuple(s.kind for s in cands),
                    tuple(s.handler for s in cands), terms,
                    str(getattr(ev.report, "type", "") or ""))


def task_folds(tasks: list[str], n_folds: int) -> dict[str, int]:
    """Each task's fold of a group k-fold split: the tasks in the order of a stable hash
    of their ids, dealt out in turn (``min(n_folds, tasks)`` folds).

    >>> f = task_folds(["a", "b", "c", "d"], 2)
    >>> sorted(f.values())
    [0, 0, 1, 1]
    """
    order = sorted(set(tasks), key=lambda t: hashlib.sha256(t.encode()).hexdigest())
    n = max(1, min(n_folds, len(order)))
    return {t: i % n for i, t in enumerate(order)}


def split_by_task(decisions: list[Decision], share: float = HELDOUT_SHARE
                  ) -> tuple[list[Decision], list[Decision]]:
    """``(train, heldout)``: the decisions of the tasks :func:`heldout_task` holds out are
    held out."""
    train = [d for d in decisions if not heldout_task(d.task_id, share)]
    held = [d for d in decisions if heldout_task(d.task_id, share)]
    return train, held


__all__ = ["Decision", "Harvest", "SessionSource", "harvest", "session_paths",
           "session_decisions", "split_by_task", "task_folds", "heldout_task", "HELDOUT_SHARE", "SOURCES"]
