"""The error-driven traversal of paper section 3.4, one decision at a time.

Examples
--------
>>> from hecg.episodes.episode import EpisodeConfig, build_plan, make_env, make_policy
>>> cfg = EpisodeConfig("27_2", "full", seed=1, faults={"timeout": 0.3})
>>> env = make_env(cfg)
>>> graph, planner = build_plan(cfg, env)
>>> ex = Executor(graph, env, make_policy(cfg), planner=planner)
>>> ev = ex.step()                         # one decision -> StepEvent
>>> ev.node, ev.chosen
('n0', 'n0>n1:main')
>>> _ = ex.run(until={"n3"})               # step to a breakpoint (node n3 reached)
>>> ex.current, ex.stop_reason
('n3', 'breakpoint: node n3 reached')
>>> _ = ex.run()                           # step until DONE / FAILED / AWAITING_HUMAN
>>> ex.state, ex.goal_report().success
('DONE', True)

An L4 escalation leaves the executor ``AWAITING_HUMAN``; ``ex.resume(HumanAnswer("retry"))``
continues it (the executor never calls anyone: batch runs answer through
:func:`hecg.core.human.run_answered`). ``ex.override(edge_key)`` takes another outgoing edge of
the node decided last (:attr:`Executor.last_decided`). Everything a run changes is one
:class:`~hecg.core.executor_state.ExecutorState` (:attr:`Executor.memory`); a snapshot is the
environment's snapshot and a copy of it.

Each :meth:`Executor.step` executes the current node's action, measures the error
``e_i = delta(o_t, o_hat_i)``, classifies it with the error matrix, scores the outgoing
edges with the transition policy and moves along the chosen edge:

- a ``corr`` edge is an L1 local correction (a retry after the node's local rule, or a
  correction node that re-walks / re-finds and returns);
- an ``opt`` edge is an L2 option switch (reroute, or another instance of the object);
- ``fb`` to the replanning node is L3: the planner replans with the failure history and the
  new plan is spliced into the graph; ``fb`` to the human node is L4.

Observers (e.g. the session recorder) see every StepEvent and never steer.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext
from dataclasses import replace
from typing import Any, Protocol

from hecg.core.breakpoints import Until, as_flag, as_predicate
from hecg.core.build import add_fallbacks, from_actions, make_node
from hecg.core.emc import ErrorMatrix, ErrorReport
from hecg.core.environment import (
    OK,
    Action,
    Clocked,
    Environment,
    Observation,
    measures_error,
)
from hecg.core.events import (
    AWAITING_HUMAN,
    DONE,
    FAILED,
    RUNNING,
    Escalation,
    HashingObserver,
    HumanAnswer,
    StepEvent,
)
from hecg.core.executor_state import ExecutorState, Snapshot, StateField
from hecg.core.graph import CORR, FB, HUMAN, HUMAN_NODE, MAIN, OPT, REPLAN, REPLAN_NODE, PlanGraph
from hecg.core.grounding import repair_action
from hecg.core.measure import PARSE_ERROR_STATUS, measure
from hecg.core.policy import Context, TransitionPolicy
from hecg.core.repair import repair_actions
from hecg.core.replanning import Planner, ReplanRequest
from hecg.exceptions import ExecutorStateError, HECGError
from hecg.vocab import AnswerKind, EndReason, Handler, Level, StepKind

LEVEL_OF_KIND = {CORR: Level.L1, OPT: Level.L2}
LOCAL_RULE_ACTIONS = {Handler.REINIT_SENSORS, Handler.RECALIBRATE}


class Observer(Protocol):
    def on_step(self, event: StepEvent, executor: Executor) -> None: ...


class Retriever(Protocol):
    """Experience retrieval at decision points (CCGR plugs in here)."""

    def retrieve(self, context: dict[str, Any], k: int) -> list[dict[str, Any]]: ...


class Executor:
    """Runs a plan graph in an environment, one decision per :meth:`step`.

    Parameters
    ----------
    graph : the plan graph; the executor splices replans and object substitutions into it
        (pass ``graph.copy()`` to keep the original).
    env : the environment.
    policy : the recovery method (:class:`~hecg.core.method.RecoveryMethod`): HECG's
        transition policy (its variant decides flat / fixed priority / softmax), a peer of
        :mod:`hecg.methods` or a plugin's. A method that raises ends the episode ``FAILED``
        (``end_reason`` ``method_error``, the error in the step's note).
    emc : the error matrix (default: the one the policy's parameters name).
    retriever : experience retrieval, called at decision points only.
    planner : the replanner for L3 (without one, L3 escalates to a human).
    observers : see every StepEvent (the session recorder is one).
    max_node_attempts : failures at one node after which only fallback edges remain.
    max_replans : replans after which L3 turns into L4.
    max_steps : decision budget (default: 6 per planned node + 20); a human's answer is
        not a decision and does not count.
    retrieve_k : subgraphs retrieved at a failure.

    The budgets and ``retrieve_k`` default to those of the policy's parameters
    (:class:`~hecg.core.params.PolicyParams`: 8, 3, 6 per planned node + 20, 3).

    Attributes
    ----------
    memory : the :class:`~hecg.core.executor_state.ExecutorState`, everything a run changes;
        ``graph``, ``state`` (its ``status``), ``current``, ``events``, ``executed``,
        ``attempted``, ``failure_history``, ``rejected``, ``node_failures``,
        ``edge_failures``, ``replans``, ``escalations``, ``reached_terminal``,
        ``last_decided`` and ``stop_reason`` are its fields.
    """

    graph = StateField()
    state = StateField("status")
    current = StateField()
    events = StateField()
    executed = StateField()
    attempted = StateField()
    failure_history = StateField()
    rejected = StateField()
    node_failures = StateField()
    edge_failures = StateField()
    pattern_failures = StateField()
    replans = StateField()
    escalations = StateField()
    reached_terminal = StateField()
    last_decided = StateField()
    stop_reason = StateField()

    def __init__(self, graph: PlanGraph, env: Environment, policy: TransitionPolicy,
                 emc: ErrorMatrix | None = None, retriever: Retriever | None = None,
                 planner: Planner | None = None, observers: list[Observer] | None = None,
                 max_node_attempts: int | None = None, max_replans: int | None = None,
                 max_steps: int | None = None, hash_states: bool = False,
                 track_goals: bool = False, retrieve_k: int | None = None):
        p = policy.params
        self.env = env
        self.policy = policy
        self.emc = emc or ErrorMatrix.for_params(p)
        self.retriever = retriever
        self.planner = planner
        self.observers = list(observers or [])
        self.max_node_attempts = max_node_attempts or p.max_node_attempts
        self.max_replans = p.max_replans if max_replans is None else max_replans
        self.max_steps = max_steps or p.step_budget(graph.plan_size())
        self.hash_states = hash_states or any(isinstance(o, HashingObserver) and o.wants_hashes
                                              for o in self.observers)
        self.track_goals = track_goals
        self.retrieve_k = retrieve_k or p.retrieve_k
        # a world with a robot-time budget and irreversible consequences (a world profile)
        self.clock: Clocked | None = env if hasattr(env, "time_left") and isinstance(
            env, Clocked) else None     # (a protocol check is slow: most worlds have no clock)
        self._measures = (env, measures_error(env))     # asked once, not per step
        # the recovery method's optional hooks, asked once (a plugin may leave them out)
        self._local_rules = getattr(policy, "local_rules", True)
        self._asserts = getattr(policy, "asserts", False) and hasattr(policy, "check")
        self._explain = getattr(policy, "explain", None)
        self._replan_request = getattr(policy, "replan_request", None)
        self.memory = ExecutorState(graph, current=graph.root,
                                    status=RUNNING if graph.root else DONE)

    # -- public API -------------------------------------------------------------------------
    @property
    def done(self) -> bool:
        return self.memory.status in (DONE, FAILED)

    def step(self) -> StepEvent:
        """Take one decision and return its event."""
        m = self.memory
        if m.status == AWAITING_HUMAN:
            raise ExecutorStateError("waiting for a human answer: call resume(answer)")
        if m.status in (DONE, FAILED):
            raise ExecutorStateError(f"the episode is over ({m.status})")
        t0 = time.perf_counter()
        node = m.graph.node(m.current)
        if m.decisions >= self.max_steps:
            ev = StepEvent(len(m.events), "budget", node.id, note="step budget spent")
            m.status = FAILED
            m.end_reason = EndReason.MAX_STEPS
        elif node.kind == REPLAN:
            ev = self._replan_step()
        elif node.kind == HUMAN:
            ev = self._escalate_step()
        else:
            ev = self._action_step(node)
        return self._emit(ev, t0)

    def run(self, until: Until | None = None, stop: Any = None,
            max_steps: int | None = None, on_step: Callable[[StepEvent], None] | None = None,
            lock: AbstractContextManager | None = None) -> list[StepEvent]:
        """Step until the episode ends, an escalation waits, a breakpoint, or ``stop``.

        Parameters
        ----------
        until : breakpoints: node ids (stop once the next node is one of them) or a
            predicate ``until(event, executor)`` of the step just taken, true (or the
            reason, a string) to stop after it (:class:`hecg.core.breakpoints.Breakpoints`).
        stop : a pause flag, checked before every step: a ``threading.Event`` (stop once it
            is set) or a function returning true to stop.
        max_steps : at most this many steps in this call.
        on_step : called with each step's event, outside ``lock``, unless that step ended
            the run (a breakpoint hit, the episode over: the caller shows that one).
        lock : held around each step and the checks before it, released between steps
            (a front end's other calls into the environment run there).

        Returns
        -------
        The events of the steps taken; :attr:`stop_reason` says why it stopped.
        """
        hit = as_predicate(until)
        paused = as_flag(stop)
        out: list[StepEvent] = []
        while True:
            with lock if lock is not None else nullcontext():
                reason = self._why_not_step(paused)
                if reason is None and max_steps is not None and len(out) >= max_steps:
                    reason = f"stopped after {len(out)} steps"
                if reason is None:
                    ev = self.step()
                    out.append(ev)
                    why = hit(ev, self)
                    if why or self.done:
                        reason = why if isinstance(why, str) else (
                            f"breakpoint at {ev.node}" if why else f"episode over: {self.state}")
            if reason is not None:
                self.stop_reason = reason
                return out
            if on_step is not None:
                on_step(ev)

    def _why_not_step(self, paused: Callable[[], bool]) -> str | None:
        if self.done:
            return f"episode over: {self.state}"
        if self.state == AWAITING_HUMAN:
            return "L4 escalation: waiting for an answer"
        if paused():
            return "paused"
        return None

    def resume(self, answer: HumanAnswer) -> StepEvent:
        """Answer the pending L4 escalation (the next event is its ``human`` record)."""
        if self.state != AWAITING_HUMAN or self.memory.escalation is None:
            raise ExecutorStateError("no escalation is waiting for an answer")
        t0 = time.perf_counter()
        ev = self._apply_answer(answer)
        return self._emit(ev, t0)

    def override(self, edge_key: str, by: str | None = None) -> StepEvent:
        """Take another outgoing edge of the node decided last (recorded as an override;
        ``by`` names who chose it in the event's note)."""
        if self.done:
            raise ExecutorStateError(f"the episode is over ({self.state})")
        src = self.last_decided
        if src is None:
            raise ExecutorStateError("nothing decided yet: step first")
        keys = {e.key: e for e in self.graph.out_edges(src)}
        if edge_key not in keys:
            raise ExecutorStateError(f"{edge_key!r} is not an outgoing edge of {src!r}; "
                                     f"choose from {', '.join(keys)}")
        t0 = time.perf_counter()
        if self.state == AWAITING_HUMAN:
            self.memory.escalation = None
        self.state = RUNNING
        edge = keys[edge_key]
        ev = StepEvent(len(self.events), StepKind.OVERRIDE, src, chosen=edge_key, chosen_by="human",
                       correction=self._level_of(edge), handler=edge.handler,
                       note=f"override by {by}" if by else "")
        self._take(src, edge, None)
        return self._emit(ev, t0)

    def pending_escalation(self) -> Escalation | None:
        """The escalation waiting for :meth:`resume`, if one is."""
        m = self.memory
        return m.escalation if m.status == AWAITING_HUMAN else None

    def goal_report(self):
        return self.env.goal_report(self.executed)

    def snapshot(self) -> Snapshot:
        """The environment's snapshot and a copy of the executor's state, to come back to
        with :meth:`restore`."""
        return Snapshot(self.env.snapshot(), copy.deepcopy(self.memory))

    def restore(self, snap: Snapshot) -> None:
        """Go back to a :meth:`snapshot` (it stays usable: it is copied again)."""
        self.env.restore(snap.env)
        self.memory = copy.deepcopy(snap.state)

    # -- steps ------------------------------------------------------------------------------
    def _action_step(self, node) -> StepEvent:
        action = node.action
        m = self.memory
        if self._asserts and node.parse_error is None:
            ev = self._assert_step(node)
            if ev is not None:
                return ev
        rule = m.pending_rule.pop(node.id, None)
        if rule in LOCAL_RULE_ACTIONS:
            self.env.reinit_sensors()
        elif rule == Handler.REPAIR_NAME:
            repaired = repair_action(action, self.env)
            if repaired is not None and repaired != action:
                node = replace(node, action=repaired, o_hat=self.env.expected_outcome(repaired))
                m.graph.replace_node(node)
                action = repaired
        unobserved = m.unobserved.pop(node.id, False)
        if node.parse_error is not None:
            obs = Observation(action, status=PARSE_ERROR_STATUS, message=node.parse_error,
                              diff=None)
        elif unobserved and node.o_hat and all(self.env.holds(c) for c in node.o_hat):
            # the action ran but the sensors could not tell: verify instead of repeating it
            obs = Observation(action, message="expected outcome already holds; not re-executed")
        else:
            obs = self.env.execute(action)
            m.attempted.append(action)
            if obs.status == OK:
                m.executed.append(obs.action)
        if self._measures[0] is not self.env:       # the environment was swapped: ask again
            self._measures = (self.env, measures_error(self.env))
        e, unmet, sensors_ok = measure(obs, node.o_hat, self.env, self._measures[1])
        eps, eps_max = self.policy.thresholds(node)
        failed = e > eps
        pattern = " ".join(self.emc.features(obs, unmet, sensors_ok).values())
        report = self.emc.classify(obs, e, unmet, m.node_failures[node.id], sensors_ok,
                                   failed=failed,
                                   repeats=m.pattern_failures[node.id][pattern])
        if failed and not sensors_ok and obs.status == OK:
            m.unobserved[node.id] = True
        if failed:
            m.last_report = report
            m.node_failures[node.id] += 1
            m.pattern_failures[node.id][pattern] += 1
            via = m.via.get(node.id)
            if via:
                m.edge_failures[node.id][via] += 1
            m.failure_history.append({
                "step": len(m.events), "node": node.id, "action": action.script(),
                "type": report.type, "source": report.source, "level": report.level,
                "message": obs.message})
            if report.type == "ActionExecutionError.unrecoverable":
                m.rejected.add(action.script())
        ev = StepEvent(len(m.events), StepKind.ACTION, node.id, action.script(), obs, e,
                       eps, eps_max, report, injected=obs.injected)
        if failed and report.handler == Handler.REPAIR_PRECONDITION and obs.missing_preconditions:
            added = self._add_repair(node, obs.missing_preconditions)
            ev.new_nodes = added
        if node.terminal and not failed:
            m.reached_terminal = True
            self.state = DONE
            self.memory.end_reason = EndReason.PLAN_DONE
            ev.note = "terminal node reached"
            m.last_decided = node.id
            return ev
        if failed and self.retriever is not None:
            ev.retrieved = self.retriever.retrieve(self._retrieval_context(node, report),
                                                   self.retrieve_k)
        ctx = Context(node, e, report, self._progress(node), dict(m.edge_failures[node.id]),
                      m.node_failures[node.id], self.policy.threshold_scale,
                      extra={"retrieved": ev.retrieved, "llm_calls": ev.llm_calls})
        edges = m.graph.out_edges(node.id)
        force_fb = failed and m.node_failures[node.id] >= self.max_node_attempts
        method = self.policy
        m.last_decided = node.id
        try:
            if failed and self._explain is not None:
                ev.explanation = self._explain(ev, self)
                m.explanation = ev.explanation
            decision = method.decide(ctx, edges, force_fallback=force_fb)
            edge = None if decision.chosen is None else next(
                x for x in edges if x.key == decision.chosen)
        except HECGError:
            raise
        except Exception as exc:     # a method that raises ends the episode, recorded
            return self._method_failed(ev, exc)
        ev.scores, ev.rule = decision.scores, decision.reason
        if edge is None:
            self.state = FAILED
            self.memory.end_reason = EndReason.UNRECOVERABLE
            ev.note = "no admissible edge: " + getattr(method, "no_edge_note",
                                                       "nothing left to try")
            return ev
        ev.chosen, ev.chosen_by = edge.key, getattr(method, "chosen_by", "policy")
        if failed:
            ev.correction, ev.handler = self._level_of(edge), edge.handler
        self._take(node.id, edge, report if failed else None)
        return ev

    def _replan_step(self) -> StepEvent:
        m = self.memory
        failed = m.fallback_from
        ev = StepEvent(len(self.events), StepKind.REPLAN, REPLAN_NODE, correction=Level.L3,
                       handler=Handler.REPLAN)
        if self.planner is None or self.replans >= self.max_replans or failed is None:
            ev.note = ("no replanner" if self.planner is None else
                       f"replan budget ({self.max_replans}) spent")
            self.current = HUMAN_NODE
            return ev
        request = ReplanRequest(self, failed, m.hint)
        try:
            if self._replan_request is not None:
                request = self._replan_request(request, self)
        except HECGError:
            raise
        except Exception as exc:
            return self._method_failed(ev, exc)
        actions, calls = self.planner.replan(request)
        if self.clock is not None:
            self.clock.charge("replan")
        ev.llm_calls = list(calls)
        repeated = [a.script() for a in actions if a.script() in self.rejected]
        if not actions or repeated:
            ev.note = ("replanner returned no plan" if not actions else
                       "new plan repeats rejected actions: " + ", ".join(repeated))
            self.current = HUMAN_NODE
            return ev
        self.replans += 1
        m.replan_seq += 1     # node prefixes never repeat, even after a human's replan
        prefix = f"r{m.replan_seq}."
        from_actions(actions, self.env, prefix=prefix, origin="replan", graph=self.graph,
                     eps=self.graph.node(failed).eps, eps_max=self.graph.node(failed).eps_max)
        ev.new_nodes = [f"{prefix}{i}" for i in range(len(actions))]
        ev.new_plan = [a.script() for a in actions]
        ev.next_node = self.current = ev.new_nodes[0]
        ev.note = f"replanned {len(actions)} actions after failures at {failed}"
        m.hint = None
        return ev

    def _escalate_step(self) -> StepEvent:
        """L4: the executor waits for :meth:`resume` (it never asks anyone itself)."""
        m = self.memory
        failed = m.fallback_from
        last = m.last_report or ErrorReport()
        n = self.graph.node(failed) if failed else None
        esc = Escalation(failed or "", n.action.script() if n and n.action else None, last,
                         reason=self._escalation_reason(last, failed),
                         history=self.failure_history[-10:], options=self._answer_options(failed))
        self.escalations += 1
        ev = StepEvent(len(self.events), StepKind.ESCALATE, HUMAN_NODE, correction=Level.L4,
                       handler=Handler.HUMAN, escalation=esc)
        m.escalation = esc
        self.state = AWAITING_HUMAN
        return ev

    def _apply_answer(self, answer: HumanAnswer) -> StepEvent:
        m = self.memory
        esc = m.escalation
        failed = esc.node if esc else None
        ev = StepEvent(len(self.events), StepKind.HUMAN, HUMAN_NODE, answer=answer,
                       chosen_by=answer.by, correction=Level.L4, handler=answer.kind)
        m.escalation = None
        self.state = RUNNING
        if self.clock is not None:
            self.clock.charge("human")
        if answer.kind == AnswerKind.ABORT or not failed:
            self.state = FAILED
            m.end_reason = EndReason.ABORTED
            ev.note = "aborted by the human" if answer.kind == AnswerKind.ABORT else "nothing to resume"
        elif answer.kind == AnswerKind.RETRY:
            self.env.human_reset()
            self.node_failures[failed] = 0
            self.edge_failures[failed].clear()
            self.pattern_failures[failed].clear()
            m.via.pop(failed, None)
            self.current = failed
        elif answer.kind == AnswerKind.SKIP:
            node = self.graph.node(failed)
            nxt = self.graph.main_successor(failed)
            if node.corrects:
                nxt = self.graph.main_successor(node.corrects)
            if nxt is None:
                self.state = DONE
                m.end_reason = EndReason.PLAN_DONE
                ev.note = "skipped the last node"
            else:
                self.current = nxt
        elif answer.kind == AnswerKind.ALTERNATIVE:
            edges = {e.key: e for e in self.graph.out_edges(failed)}
            if answer.edge not in edges:
                raise ExecutorStateError(f"{answer.edge!r} is not an outgoing edge of {failed!r}")
            self._take(failed, edges[answer.edge], None)
        elif answer.kind == AnswerKind.REPLAN:
            m.hint = answer.hint
            self.replans = min(self.replans, self.max_replans - 1)
            m.fallback_from = failed
            self.current = REPLAN_NODE
        ev.next_node = self.current if self.state == RUNNING else None
        return ev

    def _assert_step(self, node) -> StepEvent | None:
        """An assertion-style method's check before ``node``'s action: the recovery actions
        of its failed assertions go in front of the node (then the action runs, once, without
        asserting again); ``None`` when every assertion holds (the action runs now)."""
        m = self.memory
        if node.id in m.asserted:
            m.asserted.discard(node.id)     # asserted on this visit: the action runs now
            return None
        try:
            failed = list(self.policy.check(node, self.env))
        except HECGError:
            raise
        except Exception as exc:
            ev = StepEvent(len(m.events), StepKind.ASSERT, node.id, node.action.script())
            return self._method_failed(ev, exc)
        if not failed:
            return None
        actions: list[Action] = []
        for _, act in failed:
            if act not in actions:
                actions.append(act)
        ids = self._insert_before(node, actions, "assert")
        m.asserted.add(node.id)
        text = "; ".join(f"{c.describe()} -> {a.script()}" for c, a in failed)
        ev = StepEvent(len(m.events), StepKind.ASSERT, node.id, node.action.script(),
                       correction=Level.L1, handler=Handler.REPAIR_PRECONDITION,
                       new_nodes=ids, chosen=f"{node.id}>{ids[0]}:corr/assert",
                       note=f"assertion failed: {text}", rule="a failed assertion runs "
                       "its recovery action, then the action")
        m.last_decided = node.id
        m.current = ids[0]
        return ev

    def _method_failed(self, ev: StepEvent, exc: Exception) -> StepEvent:
        """The recovery method raised: the episode ends FAILED, the error in its step."""
        self.state = FAILED
        self.memory.end_reason = EndReason.METHOD_ERROR
        self.memory.method_error = f"{type(exc).__name__}: {exc}"[:500]
        ev.note = f"method {self.policy.name!r} raised {self.memory.method_error}"
        return ev

    # -- helpers ----------------------------------------------------------------------------
    def _take(self, src: str, edge, report: ErrorReport | None) -> None:
        m = self.memory
        m.last_report = report or m.last_report
        if edge.kind == MAIN:
            m.via.pop(src, None)
        elif edge.kind in (CORR, OPT):
            m.via[src] = edge.key
            if edge.target == src and report is not None and self._local_rules:
                m.pending_rule[src] = report.handler
            if edge.substitute:
                self._substitute(edge.target, dict(edge.substitute))
        elif edge.kind == FB:
            m.via[src] = edge.key
            m.fallback_from = src
        m.current = edge.target

    def _add_repair(self, node, missing: list[str]) -> list[str]:
        """Insert the steps that establish ``missing`` preconditions in front of ``node``."""
        m = self.memory
        if m.class_of is None:
            m.class_of = {o.id: o.class_name for o in self.env.objects()}
        actions = repair_actions(missing, m.class_of.get)
        key = tuple(a.script() for a in actions)
        done = m.repairs.setdefault(node.id, set())
        if not actions or key in done:
            return []
        done.add(key)
        ids = self._insert_before(node, actions, f"repair{len(done)}")
        self.graph.add_edge(node.id, ids[0], CORR, Handler.REPAIR_PRECONDITION)
        return ids

    def _insert_before(self, node, actions: list[Action], tag: str) -> list[str]:
        """Correction nodes for ``actions`` in a chain in front of ``node`` (main edges on
        to it, a retry and the fallbacks at each); their ids."""
        n = 1
        while tag == "assert" and self.graph.has_node(f"{node.id}.assert{n}.0"):
            n += 1
        if tag == "assert":
            tag = f"assert{n}"
        prefix = f"{node.id}.{tag}."
        ids = [f"{prefix}{j}" for j in range(len(actions))]
        for j, act in enumerate(actions):
            self.graph.add_node(make_node(ids[j], act, self.env, origin="correction",
                                          eps=node.eps, eps_max=node.eps_max, corrects=node.id))
        for j in range(len(ids)):
            self.graph.add_edge(ids[j], ids[j + 1] if j + 1 < len(ids) else node.id, MAIN)
            self.graph.add_edge(ids[j], ids[j], CORR, Handler.RETRY)
            add_fallbacks(self.graph, ids[j])
        return ids

    def _substitute(self, start: str, mapping: dict[int, int]) -> None:
        """After switching to another object instance, the rest of the plan uses it."""
        cur, seen = self.graph.main_successor(start), set()
        while cur and cur not in seen:
            seen.add(cur)
            n = self.graph.node(cur)
            if n.action is not None and any(i in mapping for i in n.action.object_ids):
                args = tuple((c, mapping.get(i, i)) for c, i in n.action.args)
                act = Action(n.action.name, args)
                self.graph.replace_node(replace(n, action=act, o_hat=self.env.expected_outcome(act)))
            if n.terminal:
                break
            cur = self.graph.main_successor(cur)

    @staticmethod
    def _level_of(edge) -> str:
        if edge.kind == FB:
            return Level.L4 if edge.handler == Handler.HUMAN or edge.target == HUMAN_NODE else Level.L3
        return LEVEL_OF_KIND.get(edge.kind, "-") if edge.kind != MAIN else "-"

    def _progress(self, node) -> float:
        return (node.index or 0) / max(1, self.memory.graph.plan_size())

    def _retrieval_context(self, node, report: ErrorReport) -> dict[str, Any]:
        prev = next((ev for ev in reversed(self.events) if ev.kind == StepKind.ACTION), None)
        return {"task": self.graph.task, "node": node.id, "action": node.action.script(),
                "objects": [c for c, _ in node.objects], "error": report.type,
                "history": self.failure_history[-5:], "step": len(self.events),
                "prev_action": prev.action if prev else None,
                "prev_error": (prev.report.type if prev.failed else "None") if prev else None}

    def _escalation_reason(self, report: ErrorReport, failed: str | None) -> str:
        if report.type == "HardwareFault":
            return "hardware fault: the robot stopped and needs a human"
        n = self.node_failures.get(failed or "", 0)
        return f"{report.type} at {failed} after {n} failed attempt(s); {report.severity} severity"

    def _answer_options(self, failed: str | None) -> list[str]:
        opts = [AnswerKind.RETRY, AnswerKind.SKIP, AnswerKind.REPLAN, AnswerKind.ABORT]
        if failed and any(e.kind in (OPT, CORR) for e in self.graph.out_edges(failed)):
            opts.insert(2, AnswerKind.ALTERNATIVE)
        return opts

    def _world_ends(self, ev: StepEvent) -> None:
        """End the episode when the world says so: an irreversible consequence, or the
        robot-time budget spent (checked after every step)."""
        clock = self.clock
        why = clock.irreversible
        if why:
            reason, note = EndReason.IRREVERSIBLE, f"irreversible: {why}"
        else:
            left = clock.time_left()
            if left is None or left > 0:
                return
            reason = EndReason.BUDGET
            note = f"time budget spent ({clock.clock_s():.0f} robot s)"
        self.state = FAILED
        self.memory.end_reason = reason
        self.memory.escalation = None
        ev.note = f"{ev.note}; {note}" if ev.note else note
        ev.next_node = None

    def _emit(self, ev: StepEvent, t0: float) -> StepEvent:
        m = self.memory
        if self.clock is not None and m.status in (RUNNING, AWAITING_HUMAN):
            self._world_ends(ev)
        if ev.next_node is None and m.status == RUNNING:
            ev.next_node = m.current
        ev.state = m.status
        if ev.kind != StepKind.HUMAN:
            m.decisions += 1      # a human's answer is not a decision
        if self.hash_states:
            ev.state_hash = self.env.state_hash()
        if self.track_goals:
            ev.goal = self.goal_report().to_json()
        ev.wall_s = time.perf_counter() - t0
        m.events.append(ev)
        for obs in self.observers:
            obs.on_step(ev, self)
        return ev


__all__ = ["Executor", "ReplanRequest", "measure", "HumanAnswer",
           "StepEvent", "RUNNING", "AWAITING_HUMAN", "DONE", "FAILED", "HUMAN", "REPLAN"]
