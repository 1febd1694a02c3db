"""One episode, from a configuration to an :class:`~hecg.records.episode_result.EpisodeResult`.

``hecg run``, ``hecg bench``, replay and the workbench all set episodes up here, so an
episode means the same thing everywhere. The environment family of ``cfg.env``
(:mod:`hecg.episodes.registry`) makes the environment and the plan graph; this module knows
no environment by name. The policy's numbers are ``cfg.policy``
(:class:`~hecg.core.params.PolicyParams`), written into the session header.

Examples
--------
>>> ep = start_episode(EpisodeConfig("27_2", "full", seed=1, fault_rate=0.3), record=False)
>>> _ = ep.run()                       # escalations answered by ep.human (AutoHuman)
>>> res = ep.close()
>>> res.state, res.goal["success"]
('DONE', True)
>>> EpisodeConfig("27_2", policy={"temperature": 0.5}).temperature
0.5
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

from hecg.ccgr.retrieval import RETRIEVALS, experience_models, make_retriever
from hecg.core.emc import ErrorMatrix
from hecg.core.environment import Action
from hecg.core.events import StepEvent
from hecg.core.executor import Executor
from hecg.core.graph import PlanGraph
from hecg.core.human import AutoHuman, Human, run_answered
from hecg.core.method import MethodSpec, RecoveryMethod
from hecg.core.operator import Operator, load_rules
from hecg.core.params import PolicyParams, resolve
from hecg.envs.faults import FAULT_TO_ERROR_TYPE
from hecg.envs.realistic import FALSE_ALARM, LASTING_KINDS
from hecg.envs.world import IDEAL, WorldProfile, resolve_world
from hecg.episodes.llm_setup import check_config, initial_calls, make_phi
from hecg.episodes.registry import BUILTIN, get_env
from hecg.exceptions import ConfigError
from hecg.methods.registry import check_method, make_method
from hecg.records.episode_result import EpisodeResult
from hecg.records.session import SessionWriter, new_session_path
from hecg.vocab import LEVELS, EndReason, Status, StepKind


@dataclass
class EpisodeConfig:
    """Everything that decides an episode (with the seed, it decides it bit for bit)."""

    task_id: str
    variant: str = "full"
    seed: int = 0
    fault_rate: float = 0.0
    faults: dict[str, float] = field(default_factory=dict)
    hardware_rate: float = 0.0
    plans: str = "gold"
    threshold_scale: float = 1.0
    temperature: float = 1.0
    prompts: str | None = None
    retrieval: str = "none"
    experience: str | None = None
    sample_policy: bool = False
    planner: str | None = None      # gold | recorded | llm (unset: from --plans)
    llm: str | None = None          # ollama:MODEL | embedded[:NAME] | none (unset: auto)
    model: str | None = None
    ollama_host: str | None = None
    llm_timeout: float | None = None  # seconds per LLM call (unset: the backend's default)
    # the answer cache of every model call (hecg.llm.cache): a file, "off", unset the
    # per-user default; how an episode is run, not what decides it (not in its key)
    llm_cache: str | None = None
    phi: str | None = None          # a recorded-Phi file (hecg.llm.phi_record): no model
    env: str = BUILTIN              # an environment family (hecg.episodes.registry)
    # the policy's numbers: PolicyParams, a policy file's path or its JSON object (unset:
    # the defaults with ``temperature``); a PolicyParams once constructed, and
    # ``temperature`` is its temperature
    policy: PolicyParams | str | dict | None = None
    # the world profile: ``ideal`` (default), a packaged name, a TOML file or a profile's
    # JSON; a WorldProfile once constructed
    world: WorldProfile | str | dict | None = None
    # a simulated operator (hecg.core.operator): a shipped name or a TOML file; unset: none
    operator: str | None = None
    # the recovery method's own parameters (``variant`` names the method), e.g. {"k": 3}
    method_params: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        self.world = resolve_world(self.world)
        if self.operator is not None:
            load_rules(self.operator)   # checked once here (read once per file)
        if self.policy is None:
            self.policy = _default_policy(type(self.temperature), self.temperature)
        else:
            self.policy = resolve(self.policy)
            self.temperature = self.policy.temperature
        check_method(self.variant)
        for name, rate in [("fault rate", self.fault_rate), ("hardware rate", self.hardware_rate),
                           *self.faults.items()]:
            if not 0.0 <= float(rate) <= 1.0:
                raise ConfigError(f"{name} must be within 0..1, got {rate}")
        if self.threshold_scale <= 0:
            raise ConfigError("threshold scale must be positive")
        if self.plans != "gold" and not Path(self.plans).is_file():
            raise ConfigError(f"--plans must be 'gold' or a recorded outputs file; "
                              f"{self.plans!r} is not a file")
        if self.prompts is not None and not Path(self.prompts).is_file():
            raise ConfigError(f"--prompts {self.prompts!r} is not a file")
        if self.retrieval not in RETRIEVALS:
            raise ConfigError(f"unknown retrieval {self.retrieval!r}; choose from "
                              f"{', '.join(RETRIEVALS)}")
        check_config(self)
        get_env(self.env)       # an unknown name fails here, in one line

    @property
    def plan_source(self) -> str:
        """``gold``, ``llm:<backend spec>``, or the model name of a recorded outputs file."""
        if self.planner == "llm":
            return f"llm:{self.llm or 'auto'}"
        if self.plans == "gold":
            return "gold"
        return Path(self.plans).name.removesuffix(".json").removesuffix("_outputs")

    def to_json(self) -> dict[str, Any]:
        """The configuration as JSON; ``policy`` only when it holds more than the defaults
        with this temperature (so the keys of earlier episodes stay as they were)."""
        d = asdict(self)
        del d["policy"], d["world"]
        if self.operator is None:
            del d["operator"]
        for name in ("llm_cache", "phi"):       # absent when unset: earlier keys stay
            if d[name] is None:
                del d[name]
        if not self.method_params:
            del d["method_params"]
        if self.policy != _default_policy(type(self.temperature), self.temperature):
            d["policy"] = self.policy.to_json()
        if not self.world.ideal:
            d["world"] = self.world.to_json()
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> EpisodeConfig:
        return cls(**{k: v for k, v in d.items() if k in cls.__dataclass_fields__})


@lru_cache(maxsize=64)
def _default_policy(kind: type, temperature: float) -> PolicyParams:
    """The default parameters with this temperature, made once (they are immutable)."""
    return PolicyParams(temperature=temperature)


def make_env(cfg: EpisodeConfig):
    """The episode's environment, made by its family (``get_env(cfg.env).make(cfg)``)."""
    return get_env(cfg.env).make(cfg)


def build_plan(cfg: EpisodeConfig, env) -> tuple[PlanGraph, Any]:
    """The plan graph of an episode and the planner that replans it, made by its family
    (``get_env(cfg.env).build_plan(cfg, env)``; VirtualHome's plan sources are in
    :mod:`hecg.episodes.virtualhome_family`)."""
    return get_env(cfg.env).build_plan(cfg, env)


def make_policy(cfg: EpisodeConfig, phi=None) -> RecoveryMethod:
    """The episode's recovery method (``cfg.variant``, :mod:`hecg.methods.registry`) over
    ``cfg.policy`` and ``cfg.method_params``; with retrieval, the softmax policy's Q and R
    also use the retrieved experience."""
    value = risk = None
    if cfg.retrieval != "none":
        value, risk = experience_models(cfg.policy)
    return make_method(MethodSpec(cfg.variant, cfg.policy, dict(cfg.method_params),
                                  cfg.threshold_scale, cfg.sample_policy, phi, value, risk,
                                  rng_seed=f"policy:{cfg.seed}:{cfg.task_id}"))




class SessionRecorder:
    """An observer that writes every StepEvent to a session file as it happens."""

    wants_hashes = True

    def __init__(self, writer: SessionWriter):
        self.writer = writer

    def on_step(self, event: StepEvent, executor: Executor) -> None:
        self.writer.write_step({"index": event.index, "event": event.to_json(),
                                "state_hash": event.state_hash})


def session_header(cfg: EpisodeConfig, graph: PlanGraph, env, **extra) -> dict[str, Any]:
    """The header of an episode's session: its configuration, its policy parameters
    (``policy``, what replay uses), the plan graph and the initial state's hash."""
    config = cfg.to_json()
    config.pop("policy", None)
    config.pop("world", None)
    config.pop("method_params", None)
    world = {} if cfg.world.ideal else {"world": cfg.world.to_json()}
    method = {"name": cfg.variant, "params": dict(cfg.method_params)}
    from hecg.episodes.header import carried_tables

    tables = carried_tables(cfg.policy, cfg.world.emc.likelihoods or None)
    if tables:      # what replay reads in place of the files, which it never opens
        world["tables"] = tables
    return {"config": config, "task_id": cfg.task_id, "task_name": env.task_name,
            "seed": cfg.seed, "variant": cfg.variant, "policy": cfg.policy.to_json(),
            "method": method, **world,
            "plan_graph": graph.to_json(), "initial_state_hash": env.state_hash(), **extra}


@dataclass
class Episode:
    """A set-up episode: its executor, and the session writer if one records it."""

    cfg: EpisodeConfig
    executor: Executor
    writer: SessionWriter | None
    gold: list[Action] | None
    t0: float
    human: Human | None = None      # answers L4 through resume in run() (batch runs)
    operator: Operator | None = None    # cfg.operator's: answers L4 and overrides

    def run(self) -> list[StepEvent]:
        """Step to the end, each L4 escalation answered by :attr:`human` through
        ``Executor.resume`` (without one, stop at the first escalation); with
        :attr:`operator`, it answers them and overrides the policy."""
        return list(run_answered(self.executor, self.human, self.operator))

    def result(self) -> EpisodeResult:
        if self.gold is None:
            self.gold = get_env(self.cfg.env).reference(self.cfg, self.executor.planner)
        return episode_result(self.cfg, self.executor, self.gold, time.perf_counter() - self.t0,
                              str(self.writer.path) if self.writer else None)

    def close(self) -> EpisodeResult:
        res = self.result()
        if self.writer is not None and not self.writer.closed:
            self.writer.close({"status": self.executor.state, "result": res.to_json()})
        return res


def start_episode(cfg: EpisodeConfig, session_dir: str | Path | None = None, record: bool = True,
                  human=None, observers: list | None = None, auto_human: bool = True,
                  session_path: str | Path | None = None) -> Episode:
    """Set an episode up: environment with faults, plan graph, policy, executor, recorder."""
    t0 = time.perf_counter()
    env = make_env(cfg)
    graph, planner = build_plan(cfg, env)
    llm = {"llm_calls": [c.to_json() for c in initial_calls(planner)]} if cfg.planner == "llm" \
        else {}
    writer = None
    obs = list(observers or [])
    if record:
        path = Path(session_path) if session_path else new_session_path(
            session_dir, cfg.task_id, cfg.variant, cfg.seed)
        writer = SessionWriter(path, session_header(cfg, graph, env, **llm))
        obs.insert(0, SessionRecorder(writer))
    if human is None and auto_human:
        human = AutoHuman()
    retriever, _ = make_retriever(cfg) if cfg.retrieval != "none" else (None, None)
    ex = Executor(graph, env, make_policy(cfg, make_phi(cfg, graph, graph.task)),
                  planner=planner, observers=obs, retriever=retriever,
                  emc=ErrorMatrix.for_params(cfg.policy,
                                             likelihoods=cfg.world.emc.likelihoods or None))
    # the reference program for the metrics (AA, efficiency); recorded plans are scored
    # against it afterwards and never see it
    operator = Operator.load(cfg.operator) if cfg.operator is not None else None
    return Episode(cfg, ex, writer, get_env(cfg.env).reference(cfg, planner), t0, human,
                   operator)


def run_episode(cfg: EpisodeConfig, session_dir: str | Path | None = None,
                record: bool = True, on_step=None,
                session_path: str | Path | None = None) -> EpisodeResult:
    """Run one episode to its end with the automatic L4 handler."""
    ep = start_episode(cfg, session_dir, record, session_path=session_path)
    try:
        for ev in run_answered(ep.executor, ep.human, ep.operator):
            if on_step is not None:
                on_step(ev, ep.executor)
    except BaseException:
        if ep.writer is not None and not ep.writer.closed:
            ep.writer.close({"status": "aborted"})
        raise
    return ep.close()


def episode_result(cfg: EpisodeConfig, ex: Executor, gold: list[Action], wall_s: float,
                   session: str | None) -> EpisodeResult:
    goal = ex.goal_report()
    errors_by_type: dict[str, int] = {}
    errors_by_cat: dict[str, int] = {}
    corrections = {lvl: 0 for lvl in LEVELS}
    emc_pairs = []
    confidence: list[float] = []
    posterior: list[float] = []
    undetected = 0
    failures = recovery = steps = 0
    in_recovery = False
    transitions: dict[str, int] = {}
    calls = initial_calls(ex.planner)
    for ev in ex.events:
        if ev.llm_calls:
            calls += ev.llm_calls
        if ev.chosen and ev.kind in (StepKind.ACTION, StepKind.OVERRIDE):
            kind = ev.chosen.rsplit(":", 1)[-1].split("/", 1)[0]
            transitions[kind] = transitions.get(kind, 0) + 1
        judged = emc_truth(ev)
        if judged is not None:
            emc_pairs.append((judged, ev.report.type))
            belief = ev.report.belief     # no belief: the one type, with certainty
            prob = float(belief.get(ev.report.type, 0.0)) if belief else 1.0
            posterior.append(prob)
            stated = ev.report.confidence
            confidence.append(float(stated) if belief and stated is not None else prob)
        elif ev.kind == StepKind.ACTION and ev.injected and ev.injected != FALSE_ALARM:
            undetected += 1               # a fault that acted, unseen at its step
        if ev.kind == StepKind.ACTION and ev.failed:
            failures += 1
            errors_by_type[ev.report.type] = errors_by_type.get(ev.report.type, 0) + 1
            cat = ev.report.eval_category
            errors_by_cat[cat] = errors_by_cat.get(cat, 0) + 1
            if ev.correction in corrections:
                corrections[ev.correction] += 1
            in_recovery = True
        elif ev.kind == StepKind.ACTION and in_recovery and \
                ex.graph.has_node(ev.node) and ex.graph.node(ev.node).origin != "correction":
            in_recovery = False   # back on a nominal node, which succeeded
        steps += 1                          # every logged event is a step (docs/steps.md)
        if ev.kind != StepKind.HUMAN:       # a human's answer takes no decision
            recovery += in_recovery
    exec_success = ex.state == Status.DONE and ex.reached_terminal
    end = end_reason(ex, goal.success)
    clock = ex.clock
    return EpisodeResult(
        task_id=cfg.task_id, variant=cfg.variant, seed=cfg.seed, fault_rate=cfg.fault_rate,
        goal=goal.to_json(), state=ex.state,
        steps=steps,
        executed=[a.script() for a in ex.attempted], succeeded=[a.script() for a in ex.executed],
        gold=[a.script() for a in gold], failures=failures, errors_by_type=errors_by_type,
        errors_by_category=errors_by_cat, corrections=corrections, replans=ex.replans,
        escalations=ex.escalations, recovery_steps=recovery,
        llm_calls=len(calls), llm_tokens=sum(c.tokens_in + c.tokens_out for c in calls),
        llm_cached=sum(c.source == "cache" for c in calls),
        phi_missing=int(getattr(getattr(ex.policy, "phi", None), "missing", 0) or 0),
        llm_s=sum(c.latency_s for c in calls), emc_pairs=emc_pairs,
        wall_s=wall_s, unrecoverable=not goal.success and ex.state == Status.FAILED,
        exec_success=exec_success, session=session, transitions=transitions,
        plan_source=cfg.plan_source, end_reason=end, emc_confidence=confidence,
        emc_posterior=posterior,
        world=cfg.world.name, robot_time=round(clock.clock_s(), 3) if clock else 0.0,
        retries=retry_outcomes(ex.events), emc_undetected=undetected,
        method_error=ex.memory.method_error)


def emc_truth(ev: StepEvent) -> str | None:
    """The true error type of a step the error matrix judged, ``None`` for a step it did not.

    The belief is used where a step failed: those steps are scored. A failed step under an
    injected fault has that fault's type; a failed step under a false alarm (a misread
    check, nothing wrong) has truth ``"None"``. A fault that acted on a step that did not
    fail (unseen at its step: a slip, a stop short, a reversion, a stale reading) was never
    judged and is counted apart (``EpisodeResult.emc_undetected``), as is a failed step
    that no injected label explains (its truth is not known).

    >>> from hecg.core.emc import ErrorReport
    >>> def ev(failed, injected):
    ...     return StepEvent(1, StepKind.ACTION, "n1", e=1.0 if failed else 0.0, eps=0.5,
    ...                      report=ErrorReport(type="Timeout"), injected=injected)
    >>> emc_truth(ev(True, "timeout")), emc_truth(ev(True, "false_alarm"))
    ('Timeout', 'None')
    >>> emc_truth(ev(False, "grasp_slip")) is None, emc_truth(ev(True, None)) is None
    (True, True)
    """
    if ev.kind != StepKind.ACTION or not ev.failed or not ev.injected:
        return None
    if ev.injected == FALSE_ALARM:
        return "None"
    return FAULT_TO_ERROR_TYPE[ev.injected].value


def retry_outcomes(events: list[StepEvent]) -> dict[str, list[int]]:
    """Retries of a node that failed under a fault, along its own retry edge:
    ``{"lasting": [tries, successes], "transient": [tries, successes]}`` (a lasting cause
    of the realistic world, :data:`hecg.envs.realistic.LASTING_KINDS`, or any other fault;
    false alarms are left out).

    >>> retry_outcomes([])
    {'lasting': [0, 0], 'transient': [0, 0]}
    """
    out = {"lasting": [0, 0], "transient": [0, 0]}
    actions = [e for e in events if e.kind == StepKind.ACTION]
    for ev, nxt in zip(actions, actions[1:], strict=False):
        if ev.failed and ev.injected and ev.injected != FALSE_ALARM and nxt.node == ev.node \
                and ev.chosen == f"{ev.node}>{ev.node}:corr/retry":
            key = "lasting" if ev.injected in LASTING_KINDS else "transient"
            out[key][0] += 1
            out[key][1] += not nxt.failed
    return out


def end_reason(ex: Executor, goals_met: bool) -> str:
    """Why an episode ended (an :class:`~hecg.vocab.EndReason`).

    Goals that hold at the end are ``goals_met`` however the episode got there, unless the
    world ended it first (``budget``, ``irreversible``).
    """
    if ex.state == Status.AWAITING_HUMAN:
        return EndReason.AWAITING_HUMAN
    why = ex.memory.end_reason
    if why in (EndReason.BUDGET, EndReason.IRREVERSIBLE):
        return why
    if goals_met and ex.state == Status.DONE:
        return EndReason.GOALS_MET
    return why or (EndReason.PLAN_DONE if ex.state == Status.DONE else EndReason.UNRECOVERABLE)


__all__ = ["EpisodeConfig", "Episode", "start_episode", "run_episode", "make_env",
           "build_plan", "make_policy", "make_retriever", "session_header", "SessionRecorder",
           "episode_result", "emc_truth", "end_reason", "retry_outcomes", "RETRIEVALS", "IDEAL"]
