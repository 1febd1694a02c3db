"""Replay a session from its log alone, check it, and fork it.

Replay rebuilds the environment and the plan graph from the session header, and drives the
executor with what the log recorded: replanned actions (so no planner or LLM is needed),
human answers (through :meth:`~hecg.core.executor.Executor.resume`, as a live run gives them)
and overrides. After every step the step's decision fields (measured error, EMC report, edge
scores and probabilities, chosen edge: :mod:`hecg.research.decision_check`) and the
world-state hash must match the log.

Session version 1 also held a batch run's L4 answer inside its ``escalate`` record, and
counted every ``human`` record against the step budget; both are read as they were written
(:func:`fold_answer`, :func:`answers_in_budget`).
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hecg.core.emc import ErrorMatrix
from hecg.core.environment import Action
from hecg.core.events import HumanAnswer, StepEvent
from hecg.core.executor import Executor
from hecg.core.graph import PlanGraph, validate
from hecg.episodes.episode import (
    EpisodeConfig,
    SessionRecorder,
    make_env,
    make_policy,
)
from hecg.exceptions import (
    HECGError,
    PlanError,
    ReplayMismatchError,
    SessionCorruptError,
    SessionError,
)
from hecg.io.records import check, short
from hecg.records.session import (
    Session,
    append_only_copy,
    new_session_path,
    read_session,
)
from hecg.records.step_records import step_event, step_events  # noqa: F401  (re-exported)
from hecg.research.decision_check import first_difference
from hecg.vocab import StepKind

#: the fields of a session header's ``config`` (an ``EpisodeConfig``) and their kinds
CONFIG_FIELDS = {
    "task_id": "str", "variant": "str", "seed": "int", "fault_rate": "num",
    "faults": "dict[num]", "hardware_rate": "num", "plans": "str", "threshold_scale": "num",
    "temperature": "num", "prompts": "str?", "retrieval": "str", "experience": "str?",
    "sample_policy": "bool", "planner": "str?", "llm": "str?", "model": "str?",
    "ollama_host": "str?", "llm_timeout": "num?", "env": "str", "operator": "str?",
    "llm_cache": "str?", "phi": "str?"}

#: the longest action line a replan step may hold (a recorded action is a few dozen bytes)
MAX_ACTION_LINE = 2000
#: header key of a fork of a version-1 session: how many of its first steps (copied from
#: the parent) were written when a ``human`` record counted against the step budget
ANSWERS_IN_BUDGET = "answers_in_budget"


class RecordedPlanner:
    """Serves the plans a session's replan steps recorded, in order.

    A replan the executor refused is served again as what the log holds of it: no plan
    (``replanner returned no plan``), or the rejected actions its note lists, which the
    executor refuses again.
    """

    def __init__(self, steps: list[dict[str, Any]]):
        self.plans = [p for s in steps if s["event"].get("kind") == StepKind.REPLAN
                      and (p := _answered_plan(s["event"])) is not None]
        self.i = 0

    def replan(self, request):
        if self.i >= len(self.plans):
            raise SessionError("replay needs a replan the log does not hold")
        plan = []
        for a in self.plans[self.i]:
            if len(a) > MAX_ACTION_LINE:
                raise SessionCorruptError(f"a logged replan holds an action line of {len(a):,} "
                                          f"characters (at most {MAX_ACTION_LINE})")
            try:
                plan.append(Action.from_script(a))
            except (PlanError, ValueError):
                raise SessionCorruptError(
                    f"a logged replan holds an unreadable action {short(a)!r}") from None
        self.i += 1
        return plan, []


REFUSED_REPEATS = "new plan repeats rejected actions: "
REFUSED_EMPTY = "replanner returned no plan"


def _answered_plan(ev: dict[str, Any]) -> list[str] | None:
    """What the planner answered at a logged replan step (``None``: it was not asked)."""
    if ev.get("new_nodes"):
        return ev.get("new_plan") or []
    note = ev.get("note") or ""
    if not isinstance(note, str):
        return None
    if note.startswith(REFUSED_EMPTY):
        return []
    if note.startswith(REFUSED_REPEATS):
        return re.findall(r"\[\w+\][^\[;]*?(?=, \[|;|$)", note[len(REFUSED_REPEATS):])
    return None


class RecordedRetriever:
    """Serves the subgraphs a session's failure steps retrieved, in order (no experience file
    needed, and a later change to it cannot change the replay)."""

    def __init__(self, steps: list[dict[str, Any]]):
        self.results = [s["event"].get("retrieved") or [] for s in steps
                        if s["event"].get("kind") == StepKind.ACTION and _failed(s["event"])]
        self.i = 0

    def retrieve(self, context, k):
        if self.i >= len(self.results):
            raise SessionError("replay needs a retrieval the log does not hold")
        r = self.results[self.i]
        self.i += 1
        return r


def _failed(ev: dict[str, Any]) -> bool:
    e, eps = ev.get("e", 0.0), ev.get("eps", 0.0)
    e = float(e) if isinstance(e, str) else e
    eps = float(eps) if isinstance(eps, str) else eps
    return e > eps


@dataclass
class SessionReplayer:
    """Re-executes a session step by step (an executor driven by its log).

    Examples
    --------
    >>> r = SessionReplayer.open("sessions/examples/27_2-full-s3-faults0.3.jsonl")
    >>> [ev.kind for ev in r.events(upto=2)], r.executor.current
    (['action', 'action'], 'n2')
    """

    session: Session
    executor: Executor

    def __post_init__(self):
        self._answers_in_budget = answers_in_budget(self.session)

    @classmethod
    def open(cls, path: str | Path, observers: list | None = None) -> SessionReplayer:
        s = read_session(path)
        return cls.from_session(s, observers)

    @classmethod
    def from_session(cls, s: Session, observers: list | None = None) -> SessionReplayer:
        cfg = session_config(s)
        graph = session_graph(s)
        for n in range(len(s.steps)):
            step_event(s, n, required=("index", "kind", "node"))
        try:
            env = make_env(cfg)
        except (ValueError, TypeError, OverflowError) as exc:   # values no run would have
            raise SessionCorruptError(f"{s.path}: line 1: config: cannot set the environment "
                                      f"up ({type(exc).__name__}: {short(str(exc))})") from None
        retriever = RecordedRetriever(s.steps) if cfg.retrieval != "none" else None
        from hecg.llm.phi import RecordedPhi  # Phi as the log holds it: no model needed

        ex = Executor(graph, env, make_policy(cfg, RecordedPhi(s.steps)),
                      planner=RecordedPlanner(s.steps),
                      observers=observers, hash_states=True, retriever=retriever,
                      emc=ErrorMatrix.for_params(cfg.policy,
                                                 likelihoods=cfg.world.emc.likelihoods or None))
        return cls(s, ex)

    def events(self, check: bool = True, upto: int | None = None) -> Iterator[StepEvent]:
        """Re-execute the logged steps (the first ``upto``), yielding each new event."""
        steps = self.session.steps if upto is None else self.session.steps[:upto]
        for rec in steps:
            ev = self.replay_one(rec, check)
            yield ev

    def replay_one(self, rec: dict[str, Any], check: bool = True) -> StepEvent:
        logged = rec["event"]
        kind = logged.get("kind")
        ex = self.executor
        answer = chosen = None
        try:
            if kind == StepKind.HUMAN or (kind == StepKind.ESCALATE
                                         and logged.get("answer")):
                answer = HumanAnswer.from_json(logged["answer"])
            chosen = str(logged["chosen"]) if kind == StepKind.OVERRIDE else None
        except (KeyError, TypeError, HECGError) as exc:
            raise SessionCorruptError(f"{self.session.path}: step {rec.get('index')}: "
                                      f"unreadable {kind} record ({exc})") from None
        if kind == StepKind.HUMAN:
            ev = ex.resume(answer)
            if ev.index < self._answers_in_budget:     # written under version 1's budget
                ex.memory.decisions += 1
        elif kind == StepKind.OVERRIDE:
            ev = ex.override(chosen)
        elif answer is not None:            # version 1: the answer inside the escalate record
            ev = fold_answer(ex, ex.step(), answer)
        else:
            ev = ex.step()
        idx = rec.get("index", ev.index)
        if check:
            if ev.kind != kind or ev.node != logged.get("node"):
                raise ReplayMismatchError(idx, f"{kind}@{logged.get('node')}",
                                          f"{ev.kind}@{ev.node}", what="step")
            diff = first_difference(logged, ev.to_json())
            if diff is not None:
                name, was, now = diff
                raise ReplayMismatchError(idx, short(repr(was), 200), short(repr(now), 200),
                                          what=f"logged field {name}")
            if rec.get("state_hash") and ev.state_hash != rec["state_hash"]:
                raise ReplayMismatchError(idx, rec["state_hash"], ev.state_hash or "")
        return ev


def answers_in_budget(s: Session) -> int:
    """How many of the first steps of ``s`` were written when a ``human`` record counted
    against the executor's step budget: every step of a version-1 session, the steps a fork
    copied from one (its header's :data:`ANSWERS_IN_BUDGET`), else none."""
    if s.header.get("version") == 1:
        return len(s.steps)
    n = s.header.get(ANSWERS_IN_BUDGET, 0)
    return n if isinstance(n, int) and not isinstance(n, bool) and n > 0 else 0


def fold_answer(ex: Executor, escalate: StepEvent, answer: HumanAnswer) -> StepEvent:
    """Answer ``escalate`` and fold the answer into it, as session version 1 logged a batch
    run's L4 (one ``escalate`` record holding the answer, no ``human`` record).

    The executor resumes as it always does; its ``human`` event becomes part of the
    ``escalate`` one (its answer, next node, note, state and state hash after the answer).
    """
    sub = ex.resume(answer)
    ex.events.pop()                     # the answer is part of the escalate record
    escalate.answer, escalate.chosen_by = answer, answer.by
    escalate.next_node, escalate.note, escalate.state = sub.next_node, sub.note, sub.state
    escalate.state_hash, escalate.goal = sub.state_hash, sub.goal
    escalate.wall_s += sub.wall_s
    return escalate


def session_config(s: Session) -> EpisodeConfig:
    """The episode configuration of a session's header, its fields checked; its policy
    parameters are the header's ``policy`` (a session without one, version 1 or older,
    replays with the defaults and its configured temperature).

    Raises
    ------
    SessionCorruptError
        No ``config`` in the header, a field of the wrong kind or out of its range.
    """
    from hecg.envs.faults import FAULT_KINDS
    from hecg.exceptions import ConfigError
    from hecg.methods.registry import check_method, method_names

    where = f"{s.path}: line 1"
    if "config" not in s.header:
        raise SessionCorruptError(f"{where}: header lacks 'config'")
    d = check(s.header["config"], CONFIG_FIELDS, where=where, error=SessionCorruptError,
              what="config", prefix="config.", required=("task_id",))

    def bad(name: str, why: str) -> SessionCorruptError:
        return SessionCorruptError(f"{where}: field 'config.{name}' {why}")

    try:
        check_method(d.get("variant", "full"))
    except ConfigError:
        raise bad("variant", f"is not one of {', '.join(method_names())}") from None
    if d.get("retrieval", "none") not in ("none", "ccgr", "flat"):
        raise bad("retrieval", "is not one of none, ccgr, flat")
    if d.get("planner") not in (None, "gold", "recorded", "llm"):
        raise bad("planner", "is not one of gold, recorded, llm")
    for name in ("fault_rate", "hardware_rate"):
        if not 0.0 <= d.get(name, 0.0) <= 1.0:
            raise bad(name, "is not a rate in [0, 1]")
    for kind, rate in d.get("faults", {}).items():
        if kind not in FAULT_KINDS or not 0.0 <= rate <= 1.0:
            raise bad("faults", "holds an unknown fault kind or a rate outside [0, 1]")
    # the operator's choices are in the log: replay needs no operator (nor its file)
    d = {k: v for k, v in d.items() if k not in ("policy", "operator")}
    from hecg.episodes.header import header_policy, header_world

    # the header's table references resolve only to shipped or carried tables
    if s.header.get("policy") is not None:
        d["policy"] = header_policy(s.header, where=where, error=SessionCorruptError)
    method = s.header.get("method")     # the method's name and parameters (none before them)
    if method is not None:
        if not isinstance(method, dict) or not isinstance(method.get("params", {}), dict) \
                or method.get("name", d.get("variant", "full")) != d.get("variant", "full"):
            raise SessionCorruptError(f"{where}: field 'method' is not the method of "
                                      f"'config.variant' with its parameters")
        d["method_params"] = dict(method.get("params") or {})
    if s.header.get("world") is not None:     # the profile as it was, not as a file is now
        from hecg.envs.world import WorldProfile
        from hecg.exceptions import ConfigError

        world = header_world(s.header, where=where, error=SessionCorruptError)
        try:
            d["world"] = WorldProfile.from_json(world, where=f"{where}: world")
        except ConfigError as exc:
            raise SessionCorruptError(str(exc).removeprefix("world profile ")) from None
    return EpisodeConfig.from_json(d)


def session_graph(s: Session) -> PlanGraph:
    """The plan graph of a session's header, read and checked (its structure only).

    Raises
    ------
    SessionCorruptError
        No ``plan_graph`` in the header, or one that is not a readable plan graph.
    """
    where = f"{s.path}: line 1"
    if not isinstance(s.header.get("plan_graph"), dict):
        raise SessionCorruptError(f"{where}: header lacks 'plan_graph'")
    try:
        graph = PlanGraph.from_json(s.header["plan_graph"], where=f"{where}: plan_graph")
    except HECGError as exc:
        raise SessionCorruptError(str(exc)) from None
    problems = validate(graph)
    if problems:
        raise SessionCorruptError(f"{where}: plan_graph: invalid plan graph: "
                                  + "; ".join(short(p, 200) for p in problems[:3])
                                  + (f" (and {len(problems) - 3} more)" if len(problems) > 3
                                     else ""))
    return graph




def check_session(path: str | Path) -> int:
    """Replay a session verifying every state hash; return the number of steps checked."""
    r = SessionReplayer.open(path)
    n = 0
    for _ in r.events(check=True):
        n += 1
    return n


def fork(path: str | Path, step: int, session_dir: str | Path | None = None) -> tuple[Executor, Any]:
    """Replay a session to ``step`` and continue live as a new session linked to its parent.

    Returns the executor (at step ``step``, recording into the new session) and the new
    session's writer. Its escalations wait for :meth:`~hecg.core.executor.Executor.resume`
    (:func:`hecg.core.human.run_answered` answers them in a batch run).
    """
    src = read_session(path)
    r = SessionReplayer.from_session(src)
    for _ in r.events(check=True, upto=step):
        pass
    cfg = EpisodeConfig.from_json(src.header["config"])
    dst = new_session_path(session_dir or Path(path).parent, cfg.task_id, cfg.variant, cfg.seed)
    extra: dict[str, Any] = {"parent": {"session_id": src.session_id, "path": str(path),
                                        "step": step}}
    if min(step, answers_in_budget(src)) > 0:
        extra[ANSWERS_IN_BUDGET] = min(step, answers_in_budget(src))
    writer = append_only_copy(src, dst, step, extra)
    ex = r.executor
    ex.observers.append(SessionRecorder(writer))
    return ex, writer
