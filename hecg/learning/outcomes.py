"""Learning from outcomes: a value table from every recovery's result, and the weights refit
on the training sessions (``hecg learn`` from outcomes).

Cases
-----
Every failed action step of a session whose decision took a correction, option or fallback
edge is one *case*: the report's error type, the edge's handler, a failures bucket (the
failures at the node before this one, 0, 1 or 2 for two or more) and its context (action,
object class, world profile), with whether the recovery *succeeded* and the robot time it
took. It succeeded when, within :data:`WINDOW` steps and before an escalation to a human (one
that the edge itself asked for excepted), the node, or a node a replan put in its place,
succeeded; a new failure at the node, an escalation, the window's end or the session's end
make it a failure. Its robot time is the world's durations (``durations`` of the header's
world profile) of the actions run until then, plus ``replan_s`` per replan and ``human_s``
per escalation.

Estimator
---------
Per ``(error type, handler, failures bucket)`` the value is the posterior mean of a
beta-binomial model, ``q = (k q0 + s) / (k + n)``, with ``s`` successes out of ``n`` cases
and a ``Beta(k q0, k (1 - q0))`` prior: ``q0`` is today's value of those edges (the mean
logged ``Q`` of the chosen edges, from :class:`~hecg.core.policy.ProgressValue`, clipped to
0..1), ``k`` (:data:`PRIOR_STRENGTH`) its weight in cases. It was chosen over the raw
success rate because most keys have a handful of cases: the posterior shrinks a key seen
twice toward today's value and lets one seen fifty times speak for itself, it is never 0 or
1 on little evidence, and it needs no tuning beyond ``k``. Over a logistic model of success
on the context it has the merit that each entry can be read, checked and overridden by hand,
and that ``Q`` stays on today's scale (a probability of recovering). The risk side (1 - q)
and the mean robot time of each key are in the report's table; the time enters the policy
through the refit of ``beta`` (the cost weight).

The table becomes ``PolicyParams.value_table`` (:class:`~hecg.core.policy.TableValue`). Then
``alpha``, ``beta`` and ``gamma`` are refit by re-running the training sessions' episodes
(same task, seed, world and faults, not recorded) with each setting of a small grid and the
table: the setting with the fewest recovery steps whose goal ratio (TSR) is at least that of
the sessions' own policy wins (ties: nearest the default weights); when none keeps TSR, the
one with the best TSR. The grid also tries the prior strength (``k`` 5 and 50 by default):
with few cases per key and Q values today that are preferences rather than probabilities
(a fitting correction is worth 1, a replan at L3 too), a table far from today's values can
tip choices toward edges it has no row for; the refit decides from the outcomes how far the
table may move.

Under the realistic world on half the dev tasks x seeds 1-5 (``benchmarks/learn_outcomes.py``)
the learned policy kept the training TSR with fewer recovery steps, but on the other tasks x
seeds 6-10 it took more recovery steps than the defaults (not significantly): learning from
outcomes does not, on that evidence, beat the defaults.
"""

from __future__ import annotations

import contextlib
import itertools
import math
import os
import signal
import threading
from collections import defaultdict
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hecg.core.events import StepEvent
from hecg.core.graph import MAIN
from hecg.core.params import PolicyParams
from hecg.envs.world import resolve_world
from hecg.episodes.episode import EpisodeConfig, run_episode
from hecg.episodes.header import header_world, portable
from hecg.exceptions import ConfigError, HECGError
from hecg.learning.emc_learn import _events, _read
from hecg.records.episode_result import EpisodeResult
from hecg.research.stats import paired
from hecg.vocab import Handler, StepKind

#: cases at which a key's outcomes weigh as much as today's value
PRIOR_STRENGTH = 5.0
#: steps after a decision within which the node must succeed
WINDOW = 6
#: the highest failures bucket (two or more failures before)
TOP_BUCKET = 2
#: the weights tried by default
GRID = {"alpha": (1.0, 2.0, 4.0), "beta": (0.5, 1.0), "gamma": (0.5, 1.0),
        "prior_strength": (PRIOR_STRENGTH, 50.0)}
WEIGHTS = ("alpha", "beta", "gamma", "temperature")
OPTIONS = ("prior_strength", "window", "grid", "refit", "workers")


@dataclass
class Case:
    """One recovery: what failed, what was tried, and how it went."""

    type: str
    handler: str
    bucket: int
    success: bool
    robot_time: float | None
    q0: float
    action: str
    object_class: str
    world: str


def _action(ev: StepEvent) -> tuple[str, str]:
    act = (ev.observation or {}).get("action") or {}
    args = act.get("args") or []
    obj = args[0][0] if args and isinstance(args[0], list | tuple) and args[0] else ""
    return str(act.get("name", "")), str(obj)


def _outcome(events: list[StepEvent], i: int, handler: str, window: int, world) \
        -> tuple[bool, float | None]:
    """Whether the recovery decided at ``events[i]`` succeeded, and its robot time."""
    goal, t = {events[i].node}, 0.0
    for ev in events[i + 1:i + 1 + window]:
        if ev.kind == StepKind.ACTION:
            name, _ = _action(ev)
            t += world.duration(name) if world is not None else 0.0
            if ev.node in goal:
                return not ev.failed, (t if world is not None else None)
        elif ev.kind == StepKind.REPLAN:
            t += float(world.budget.replan_s) if world is not None else 0.0
            goal.update(ev.new_nodes)
        elif ev.kind == StepKind.ESCALATE:
            t += float(world.budget.human_s) if world is not None else 0.0
            if handler != Handler.HUMAN:
                return False, (t if world is not None else None)
    return False, (t if world is not None else None)


def cases(paths: list[Path], window: int = WINDOW) -> list[Case]:
    """The recovery cases of these sessions (see the module notes)."""
    out = []
    for path in paths:
        session = _read(path)
        try:
            block = header_world(session.header, where=f"{path}: line 1", error=ConfigError)
            world = resolve_world(block) if block else None
        except HECGError as exc:
            raise ConfigError(str(exc).splitlines()[0]) from None
        wname = world.name if world is not None else "ideal"
        events = _events(session)
        for i, ev in enumerate(events):
            if not ev.failed or ev.chosen is None:
                continue
            score = next((s for s in ev.scores if s.key == ev.chosen), None)
            if score is None or score.kind == MAIN:
                continue
            ok, t = _outcome(events, i, score.handler, window, world)
            q0 = min(max(float(score.Q), 0.0), 1.0) if math.isfinite(score.Q) else 0.5
            name, obj = _action(ev)
            out.append(Case(ev.report.type, score.handler,
                            min(ev.report.failures_at_node, TOP_BUCKET), ok, t, q0, name, obj,
                            wname))
    return out


def value_table(found: list[Case], k: float = PRIOR_STRENGTH) \
        -> tuple[tuple[tuple[str, str, int, float], ...], list[dict[str, Any]]]:
    """The beta-binomial value table of these cases, and its rows with their counts.

    >>> c = [Case("Timeout", "wait_retry", 0, True, 15.0, 1.0, "WALK", "sofa", "realistic"),
    ...      Case("Timeout", "wait_retry", 0, False, 20.0, 1.0, "WALK", "sofa", "realistic")]
    >>> table, rows = value_table(c, k=2.0)
    >>> table
    (('Timeout', 'wait_retry', 0, 0.75),)
    >>> rows[0]["n"], rows[0]["successes"], rows[0]["mean_time"]
    (2, 1, 17.5)
    """
    groups: dict[tuple[str, str, int], list[Case]] = defaultdict(list)
    for c in found:
        groups[(c.type, c.handler, c.bucket)].append(c)
    table, rows = [], []
    for key in sorted(groups):
        members = groups[key]
        n, s = len(members), sum(c.success for c in members)
        q0 = math.fsum(c.q0 for c in members) / n
        q = round((k * q0 + s) / (k + n), 4)
        times = [c.robot_time for c in members if c.robot_time is not None]
        table.append((*key, q))
        rows.append({"type": key[0], "handler": key[1], "bucket": key[2], "n": n,
                     "successes": s, "prior": round(q0, 4), "q": q, "risk": round(1 - q, 4),
                     "mean_time": round(math.fsum(times) / len(times), 2) if times else None})
    return tuple(table), rows


def session_configs(paths: list[Path]) -> list[tuple[dict[str, Any], PolicyParams]]:
    """Each session's episode configuration (its world included) and policy, to re-run."""
    from hecg.research.replay import session_config

    out = []
    for path in paths:
        session = _read(path)
        config = session.header.get("config")
        if not isinstance(config, dict):
            raise ConfigError(f"{path}: the header records no episode configuration")
        # a re-run opens no file a header names (plans, prompts, experience)
        named = next((k for k in ("plans", "prompts", "experience")
                      if config.get(k) not in (None, "gold")), None)
        if named is not None:
            raise ConfigError(f"{path}: line 1: field 'config.{named}' names a file; an "
                              f"episode re-run from a session opens no file its header names")
        try:     # checked as replay checks it: kinds, ranges, caps, table references
            cfg = session_config(session)
        except HECGError as exc:
            raise ConfigError(str(exc).splitlines()[0]) from None
        config = cfg.to_json()
        config.pop("policy", None)
        out.append((config, cfg.policy))
    return out


#: the most wall-clock seconds one re-run episode may take (the environment variable
#: ``HECG_RERUN_WALL_S`` sets another): a session's header is someone else's, and its
#: episode is re-run within the policy's caps on budgets and this limit
RERUN_WALL_S = 300.0


class _OverTime(BaseException):      # (no "except Exception" in an episode stops it)
    pass


@contextlib.contextmanager
def _wall_clock_limit(seconds: float):
    """Raise :class:`_OverTime` in the block after ``seconds`` (in the main thread)."""
    if threading.current_thread() is not threading.main_thread() or seconds <= 0:
        yield
        return

    def on_alarm(signum, frame):
        raise _OverTime

    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def _rerun_limit() -> float:
    text = os.environ.get("HECG_RERUN_WALL_S")
    try:
        return float(text) if text else RERUN_WALL_S
    except ValueError:
        raise ConfigError(f"HECG_RERUN_WALL_S must be a number of seconds, got "
                          f"{text[:40]!r}") from None


def _run(job: tuple[dict[str, Any], dict[str, Any]]) -> dict[str, Any]:
    config, policy = job
    limit = _rerun_limit()
    try:
        cfg = EpisodeConfig.from_json({**config, "policy": policy})
        with _wall_clock_limit(limit):
            return run_episode(cfg, record=False).to_json()
    except _OverTime:
        raise ConfigError(f"cannot re-run the episode of {_show(config.get('task_id'))} seed "
                          f"{_show(config.get('seed'))}: it ran past the limit of "
                          f"{limit:g} s") from None
    except (TypeError, ValueError, KeyError, AttributeError) as exc:
        raise ConfigError(f"cannot re-run the episode of {_show(config.get('task_id'))}: the "
                          f"header's configuration is damaged ({type(exc).__name__})") from None
    except HECGError as exc:
        raise ConfigError(f"cannot re-run the episode of {_show(config.get('task_id'))} seed "
                          f"{_show(config.get('seed'))}: {str(exc).splitlines()[0]}") from None


def _show(value: Any) -> str:
    """A header's value as an error line quotes it (cut short, any character escaped)."""
    return ascii(value)[:40] if not isinstance(value, str) or not value.isprintable() \
        or len(value) > 40 else value


def evaluate(configs: list[tuple[dict[str, Any], PolicyParams]],
             change: dict[str, Any] | None, workers: int = 1) -> list[dict[str, Any]]:
    """The results of re-running these episodes with each one's policy changed by ``change``
    (``None``: as recorded)."""
    jobs = [(c, (p.replace(**change) if change else p).to_json()) for c, p in configs]
    if workers > 1 and len(jobs) > 1:
        with ProcessPoolExecutor(workers) as pool:
            return list(pool.map(_run, jobs, chunksize=max(1, len(jobs) // (4 * workers))))
    return [_run(j) for j in jobs]


def figures(results: list[dict[str, Any]]) -> dict[str, float | int]:
    """TSR, goal success rate, recovery steps and robot time, means over episodes."""
    rs = [EpisodeResult.from_json(r) for r in results]
    n = max(len(rs), 1)
    return {"episodes": len(rs), "tsr": round(math.fsum(r.goal_ratio for r in rs) / n, 4),
            "goal_sr": round(sum(r.goal_success for r in rs) / n, 4),
            "recovery_steps": round(sum(r.recovery_steps for r in rs) / n, 4),
            "robot_time": round(math.fsum(r.robot_time for r in rs) / n, 2)}


def _options(options: dict | None) -> dict[str, Any]:
    options = dict(options or {})
    bad = sorted(set(options) - set(OPTIONS), key=str)
    if bad:
        raise ConfigError(f"learn from outcomes: unknown option {bad[0]!r}; choose from "
                          f"{', '.join(OPTIONS)}")
    k = options.get("prior_strength", PRIOR_STRENGTH)
    window = options.get("window", WINDOW)
    workers = options.get("workers", 1)
    grid = options.get("grid", GRID)
    if not isinstance(k, int | float) or isinstance(k, bool) or not k > 0:
        raise ConfigError(f"learn from outcomes: prior_strength must be a number above 0, "
                          f"got {k!r}")
    for name, v in (("window", window), ("workers", workers)):
        if not isinstance(v, int) or isinstance(v, bool) or v < 1:
            raise ConfigError(f"learn from outcomes: {name} must be an integer at least 1, "
                              f"got {v!r}")
    if not isinstance(grid, dict) or not grid or any(
            w not in (*WEIGHTS, "prior_strength") or not isinstance(vs, list | tuple)
            or not vs or any(not isinstance(x, int | float) or isinstance(x, bool) or x < 0
                             or (w == "prior_strength" and x == 0) for x in vs)
            for w, vs in grid.items()):
        raise ConfigError("learn from outcomes: grid must map alpha, beta, gamma, "
                          "temperature or prior_strength to lists of numbers at least 0 "
                          "(prior_strength above 0)")
    if "prior_strength" in options:
        grid = {**grid, "prior_strength": [k]}
    return {"k": float(k), "window": window, "workers": workers, "grid": grid,
            "refit": bool(options.get("refit", True))}


def _pick(trials: list[dict[str, Any]], base: dict[str, float]) -> dict[str, Any]:
    """The trial with the fewest recovery steps at no loss of TSR (see the module notes)."""
    default = PolicyParams()

    def distance(t):
        return sum(abs(v - getattr(default, w)) for w, v in t["weights"].items()) \
            - t["prior_strength"] / 1e6     # ties: the stronger prior (nearer today's)

    keep = [t for t in trials if t["train"]["tsr"] >= base["tsr"]]
    if keep:
        return min(keep, key=lambda t: (t["train"]["recovery_steps"], distance(t)))
    return min(trials, key=lambda t: (-t["train"]["tsr"], t["train"]["recovery_steps"],
                                      distance(t)))


def learn_outcomes(train_paths: list[Path], heldout_paths: list[Path],
                   options: dict) -> tuple[PolicyParams, dict]:
    """Learn a value table and refit the weights from the training sessions' outcomes.

    ``options``: ``prior_strength`` (``k``, :data:`PRIOR_STRENGTH`), ``window``
    (:data:`WINDOW`), ``grid`` (weight name to the values tried, :data:`GRID`), ``refit``
    (false: keep the weights, learn the table only), ``workers`` (processes re-running
    episodes). Returns the learned parameters (the first training session's policy with
    ``value_table`` and the chosen weights) and the report: ``cases``, ``table_size``,
    ``table`` (rows with their counts), ``estimator``, ``weights``, ``train`` (figures of
    the sessions' policy, of the table alone and of the learned policy on the training
    episodes), ``grid`` (every setting tried), ``kept_tsr`` and, with held-out sessions,
    ``heldout`` (the same figures and a paired test, learned against the sessions' policy).
    Damaged or unreadable sessions are a one-line :class:`ConfigError`.
    """
    opts = _options(options)
    train_paths, heldout_paths = [Path(p) for p in train_paths], [Path(p) for p in heldout_paths]
    if not train_paths:
        raise ConfigError("learning from outcomes needs at least one training session")
    found = cases(train_paths, opts["window"])
    if not found:
        raise ConfigError("no recovery in the training sessions: no failed step took a "
                          "correction, option or fallback edge")
    strengths = [float(x) for x in opts["grid"].get("prior_strength", [opts["k"]])]
    tables = {k: value_table(found, k) for k in strengths}
    base_params = session_configs(train_paths[:1])[0][1]
    configs = session_configs(train_paths)
    w = opts["workers"]
    base = figures(evaluate(configs, None, w))
    names = [n for n in opts["grid"] if n != "prior_strength"]
    current = {n: float(getattr(base_params, n)) for n in names} if opts["refit"] else {}
    settings = [{n: float(v) for n, v in zip(names, vs, strict=True)}
                for vs in itertools.product(*(opts["grid"][n] for n in names))] \
        if opts["refit"] else []
    if current not in settings:
        settings.insert(0, current)
    trials = []
    for k in strengths:
        for s in settings:
            trials.append({"prior_strength": k, "weights": s, "train": figures(
                evaluate(configs, {"value_table": tables[k][0], **s}, w))})
    best = _pick(trials, base)
    table, rows = tables[best["prior_strength"]]
    # (never a table file's path from an input: the output is passed on as a trusted --policy)
    learned = portable(base_params).replace(value_table=table, **best["weights"])
    table_only = next(t for t in trials if t["weights"] == current
                      and t["prior_strength"] == strengths[0])
    report: dict[str, Any] = {
        "cases": len(found), "table_size": len(table), "table": rows,
        "prior_strength": best["prior_strength"],
        "estimator": f"beta-binomial posterior mean per (error type, handler, failures "
                     f"bucket), prior strength k = {best['prior_strength']:g} toward "
                     f"today's value",
        "weights": {n: getattr(learned, n) for n in WEIGHTS},
        "train": {"sessions": len(train_paths), "recorded_policy": base,
                  "table_only": table_only["train"], "learned": best["train"]},
        "kept_tsr": best["train"]["tsr"] >= base["tsr"],
        "grid": trials,
    }
    if heldout_paths:
        report["heldout"] = compare(session_configs(heldout_paths), learned, w)
    return learned, report


def compare(configs: list[tuple[dict[str, Any], PolicyParams]], learned: PolicyParams,
            workers: int = 1) -> dict[str, Any]:
    """The recorded policy against ``learned`` on these episodes: both one's figures and the
    paired test (:func:`hecg.research.stats.paired`, learned minus recorded)."""
    before = evaluate(configs, None, workers)
    change = {f: getattr(learned, f) for f in ("value_table", "alpha", "beta", "gamma",
                                               "temperature")}
    after = evaluate(configs, change, workers)
    test = paired([EpisodeResult.from_json(r) for r in before],
                  [EpisodeResult.from_json(r) for r in after])
    return {"sessions": len(configs), "recorded_policy": figures(before),
            "learned": figures(after), "paired": test}


__all__ = ["learn_outcomes", "cases", "value_table", "evaluate", "figures", "compare",
           "session_configs", "Case", "PRIOR_STRENGTH", "WINDOW", "GRID"]
