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
beta-binomial model, ``q = (k m + s) / (k + n)``, with ``s`` successes out of ``n`` cases:
``m`` is today's value of those edges (the mean logged ``Q`` of the chosen edges, from
:class:`~hecg.core.policy.ProgressValue`, clipped to 0..1) moved by what the pooled
``(handler, bucket)`` row learned over every error type (empirical Bayes shrinkage across
related keys), ``k`` its weight in cases. With ``keys="pooled"`` the table holds the pooled
rows only (type ``"*"``, read by :class:`~hecg.core.policy.TableValue` for every type).
Each entry can be read, checked and overridden by hand, and ``Q`` stays on today's scale
(a probability of recovering). The risk side (1 - q) and the mean robot time of each key are
in the report's table; the time enters the policy through the weights (``beta``).

Choosing by cross-validation
----------------------------
What cannot be known in advance, the prior strength ``k``, which keys to trust (per type
or pooled) and the weights ``alpha``, ``beta``, ``gamma`` (:data:`GRID`), is chosen by a
group k-fold over the training tasks (:data:`FOLDS`): each fold's episodes are re-run (same
task, seed, world and faults, not recorded) with the table learned from the other folds'
cases. The setting with the fewest cross-validated recovery steps at no loss of TSR is
chosen; it is written only when its cross-validated paired effect against the sessions'
policy is fewer recovery steps with a task-level sign-flip p below 0.05 after Bonferroni's
correction over the settings tried, at a mean TSR difference of at least 0 (:func:`improves`).
Otherwise the sessions' own policy (the defaults where they ran with them) is returned and
the report says ``"improved": false`` with the evidence.

Under the realistic world, 26 dev tasks x seeds 1-3 for training and the 25 others x seeds
6-8 to judge (``benchmarks/learn_outcomes.py``), no setting improved beyond noise in
cross-validation, so the defaults were written; the setting chosen, applied anyway, took
+0.11 recovery steps on the other tasks (p 0.32): no lesson from outcomes carried over.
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
from hecg.learning.decisions import task_folds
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
GRID = {"alpha": (2.0, 4.0), "beta": (0.5, 1.0), "gamma": (1.0,),
        "prior_strength": (PRIOR_STRENGTH, 50.0)}
#: which keys of the value table: per error type (shrunk toward the pooled row), or pooled
KEYS = ("type", "pooled")
#: folds of the cross-validation over tasks
FOLDS = 3
WEIGHTS = ("alpha", "beta", "gamma", "temperature")
OPTIONS = ("prior_strength", "window", "grid", "refit", "workers", "keys", "folds")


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


def value_table(found: list[Case], k: float = PRIOR_STRENGTH, keys: str = "type") \
        -> tuple[tuple[tuple[str, str, int, float], ...], list[dict[str, Any]]]:
    """The beta-binomial value table of these cases, and its rows with their counts.

    ``keys="pooled"``: one row per ``(handler, failures bucket)`` over every error type
    (type ``"*"``), ``q = (k q0 + s) / (k + n)``. ``keys="type"``: one row per
    ``(error type, handler, bucket)``, shrunk (empirical Bayes) toward today's value of the
    key moved by what the pooled row learned, ``m = q0 + (q_pooled - q0_pooled)``:
    ``q = (k m + s) / (k + n)``, so that a type seen twice borrows the evidence of the
    handler's other types.

    >>> c = [Case("Timeout", "wait_retry", 0, True, 15.0, 1.0, "WALK", "sofa", "realistic"),
    ...      Case("Timeout", "wait_retry", 0, False, 20.0, 1.0, "WALK", "sofa", "realistic")]
    >>> value_table(c, k=2.0, keys="pooled")[0]
    (('*', 'wait_retry', 0, 0.75),)
    >>> table, rows = value_table(c, k=2.0)
    >>> table
    (('Timeout', 'wait_retry', 0, 0.625),)
    >>> rows[0]["n"], rows[0]["successes"], rows[0]["mean_time"]
    (2, 1, 17.5)
    """
    if keys not in KEYS:
        raise ConfigError(f"learn from outcomes: keys must be one of {', '.join(KEYS)}, "
                          f"got {keys!r}")
    pooled: dict[tuple[str, str, int], list[Case]] = defaultdict(list)
    for c in found:
        pooled[("*", c.handler, c.bucket)].append(c)
    shift = {}
    for key, members in pooled.items():
        n, s = len(members), sum(c.success for c in members)
        q0 = math.fsum(c.q0 for c in members) / n
        shift[key[1:]] = (k * q0 + s) / (k + n) - q0
    groups: dict[tuple[str, str, int], list[Case]] = defaultdict(list)
    if keys == "pooled":
        groups = pooled
    else:
        for c in found:
            groups[(c.type, c.handler, c.bucket)].append(c)
    table, rows = [], []
    for key in sorted(groups):
        members = groups[key]
        n, s = len(members), sum(c.success for c in members)
        q0 = math.fsum(c.q0 for c in members) / n
        m = q0 + shift[key[1:]] if keys == "type" else q0
        m = min(max(m, 0.0), 1.0)
        q = round((k * m + s) / (k + n), 4)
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
    folds = options.get("folds", FOLDS)
    grid = options.get("grid", GRID)
    keys = options.get("keys", KEYS)
    if not isinstance(k, int | float) or isinstance(k, bool) or not k > 0:
        raise ConfigError(f"learn from outcomes: prior_strength must be a number above 0, "
                          f"got {k!r}")
    for name, v, low in (("window", window, 1), ("workers", workers, 1), ("folds", folds, 2)):
        if not isinstance(v, int) or isinstance(v, bool) or v < low:
            raise ConfigError(f"learn from outcomes: {name} must be an integer at least "
                              f"{low}, got {v!r}")
    if isinstance(keys, str):
        keys = [keys]
    if not isinstance(keys, list | tuple) or not keys or any(x not in KEYS for x in keys):
        raise ConfigError(f"learn from outcomes: keys must name {' or '.join(KEYS)}")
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
            "folds": folds, "keys": tuple(dict.fromkeys(keys)),
            "refit": bool(options.get("refit", True))}


def _distance(c: dict[str, Any]) -> float:
    default = PolicyParams()
    return sum(abs(v - getattr(default, w)) for w, v in c["weights"].items()) \
        - c["prior_strength"] / 1e6     # ties: the stronger prior (nearer today's values)


def _effect(base: list[dict[str, Any]], other: list[dict[str, Any]]) -> dict[str, Any]:
    """The paired effect of ``other`` against ``base`` (same episodes, same order): the
    :func:`~hecg.research.stats.paired` test with the 95 % task-level bootstrap interval
    (:func:`~hecg.research.stats.ci95`) of the mean difference of TSR and recovery steps."""
    from hecg.research.stats import ci95, episode_values

    rb = [EpisodeResult.from_json(r) for r in base]
    ro = [EpisodeResult.from_json(r) for r in other]
    out = paired(rb, ro)
    for m in ("tsr", "recovery_steps"):
        by_task: dict[str, list[float]] = defaultdict(list)
        for b, o in zip(rb, ro, strict=True):
            by_task[b.task_id].append(episode_values(o)[m] - episode_values(b)[m])
        out[f"ci_{m}"] = [round(x, 4) for x in ci95(by_task)] if by_task else None
    return out


def improves(effect: dict[str, Any], tried: int = 1, level: float = 0.05) -> bool:
    """Whether a paired effect is an improvement at no TSR loss: fewer recovery steps with
    a task-level p below ``level`` after Bonferroni's correction over the ``tried``
    settings it was chosen from, and a mean TSR difference of at least 0.

    >>> improves({"delta_recovery_steps": -0.5, "p_recovery_steps": 0.001, "delta_tsr": 0.0})
    True
    >>> improves({"delta_recovery_steps": -0.5, "p_recovery_steps": 0.01, "delta_tsr": 0.0},
    ...          tried=10)
    False
    """
    d, p, t = (effect.get(k) for k in ("delta_recovery_steps", "p_recovery_steps",
                                        "delta_tsr"))
    return d is not None and p is not None and t is not None and d < 0 \
        and min(1.0, p * tried) < level and t >= 0


def learn_outcomes(train_paths: list[Path], heldout_paths: list[Path],
                   options: dict) -> tuple[PolicyParams, dict]:
    """Learn a value table and refit the weights from the training sessions' outcomes,
    choosing by cross-validation over tasks, and keep the sessions' policy unless the
    choice is an improvement.

    Every setting (prior strength ``k``, which keys: ``type`` or ``pooled``, the weights of
    the grid) is scored by a group k-fold over the training tasks: the table is learned on
    the cases of the other folds' tasks and the fold's episodes are re-run with it (same
    task, seed, world and faults). Of the settings whose cross-validated TSR is at least the
    sessions' policy's, the one with the fewest recovery steps is chosen (ties: nearest
    the default weights). Its cross-validated paired effect against the sessions' policy
    decides (:func:`improves`, corrected for the number of settings tried): when it
    improves, the table is learned on every case and returned with the weights; otherwise
    the sessions' own policy (the defaults where they ran with them) is returned and the
    report says ``"improved": false`` with the evidence.

    ``options``: ``prior_strength`` (one ``k`` only), ``window`` (:data:`WINDOW`),
    ``grid`` (:data:`GRID`), ``keys`` (:data:`KEYS`), ``folds`` (:data:`FOLDS`),
    ``refit`` (false: the weights stay, the table alone is learned), ``workers``.
    Damaged or unreadable sessions are a one-line :class:`ConfigError`.
    """
    opts = _options(options)
    train_paths, heldout_paths = [Path(p) for p in train_paths], [Path(p) for p in heldout_paths]
    if not train_paths:
        raise ConfigError("learning from outcomes needs at least one training session")
    per_session = [cases([p], opts["window"]) for p in train_paths]
    found = [c for cs in per_session for c in cs]
    if not found:
        raise ConfigError("no recovery in the training sessions: no failed step took a "
                          "correction, option or fallback edge")
    configs = session_configs(train_paths)
    base_params = portable(configs[0][1])   # never a table file's path from an input: the output is passed on as a trusted --policy
    w = opts["workers"]
    base_runs = evaluate(configs, None, w)
    base = figures(base_runs)
    strengths = [float(x) for x in opts["grid"].get("prior_strength", [opts["k"]])]
    names = [n for n in opts["grid"] if n != "prior_strength"]
    current = {n: float(getattr(base_params, n)) for n in names} if opts["refit"] else {}
    settings = [{n: float(v) for n, v in zip(names, vs, strict=True)}
                for vs in itertools.product(*(opts["grid"][n] for n in names))] \
        if opts["refit"] else []
    if current not in settings:
        settings.insert(0, current)
    candidates = [{"prior_strength": k, "keys": keys, "weights": s}
                  for k in strengths for keys in opts["keys"] for s in settings]
    tasks = [str(c.get("task_id", "")) for c, _ in configs]
    fold = task_folds(tasks, opts["folds"])
    n_folds = len(set(fold.values()))
    report: dict[str, Any] = {"cases": len(found), "folds": n_folds,
                              "tasks": len(fold), "candidates": len(candidates)}
    runs: list[list[dict[str, Any] | None]] = [[None] * len(configs) for _ in candidates]
    if n_folds >= 2:
        for f in range(n_folds):
            inside = [i for i, t in enumerate(tasks) if fold[t] == f]
            learn_from = [c for i, cs in enumerate(per_session) if fold[tasks[i]] != f
                          for c in cs]
            tables = {(k, keys): value_table(learn_from, k, keys)[0]
                      for k in strengths for keys in opts["keys"]}
            sub = [configs[i] for i in inside]
            for j, cand in enumerate(candidates):
                got = evaluate(sub, {"value_table": tables[(cand["prior_strength"],
                                                            cand["keys"])],
                                     **cand["weights"]}, w)
                for i, r in zip(inside, got, strict=True):
                    runs[j][i] = r
        trials = []
        for cand, rs in zip(candidates, runs, strict=True):
            trials.append({**cand, "cv": figures(rs), "effect": _effect(base_runs, rs)})
        keep = [t for t in trials if t["cv"]["tsr"] >= base["tsr"]]
        best = min(keep or trials, key=lambda t: (t["cv"]["recovery_steps"], _distance(t))
                   if keep else (-t["cv"]["tsr"], t["cv"]["recovery_steps"], _distance(t)))
        improved = improves(best["effect"], len(candidates))
        why = ("the chosen setting's cross-validated recovery steps are fewer (Bonferroni "
               f"over {len(candidates)} settings) at no TSR loss" if improved else
               "the chosen setting's cross-validated effect is not fewer recovery steps "
               f"beyond noise (Bonferroni over {len(candidates)} settings) at no TSR loss")
    else:
        trials, best, improved = [], None, False
        why = "fewer than two training tasks: nothing to cross-validate over"
    table: tuple = ()
    rows: list[dict[str, Any]] = []
    if best is not None:
        table, rows = value_table(found, best["prior_strength"], best["keys"])
    learned = base_params.replace(value_table=table, **best["weights"]) \
        if improved else base_params
    report.update({
        "improved": improved, "evidence": why,
        "chosen": ({k: best[k] for k in ("prior_strength", "keys", "weights")}
                   if best else None),
        "cross_validated": ({"recorded_policy": base, "chosen": best["cv"],
                             "effect": best["effect"]} if best else None),
        "table_size": len(learned.value_table), "table": rows if improved else [],
        "candidate_table": rows,
        "prior_strength": best["prior_strength"] if best else None,
        "estimator": ("beta-binomial posterior mean per "
                      + ("(error type, handler, failures bucket) shrunk toward the pooled "
                         "(handler, bucket)" if best and best["keys"] == "type" else
                         "(handler, failures bucket) pooled over the error types")
                      + (f", prior strength k = {best['prior_strength']:g} toward today's "
                         "value, chosen by cross-validation over tasks" if best else "")),
        "weights": {n: getattr(learned, n) for n in WEIGHTS},
        "train": {"sessions": len(train_paths), "recorded_policy": base},
        "kept_tsr": bool(best) and best["cv"]["tsr"] >= base["tsr"],
        "grid": [{k: t[k] for k in ("prior_strength", "keys", "weights", "cv")} |
                 {"effect": {m: t["effect"].get(m) for m in (
                     "delta_tsr", "p_tsr", "ci_tsr", "delta_recovery_steps",
                     "p_recovery_steps", "ci_recovery_steps")}} for t in trials],
    })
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
           "session_configs", "task_folds", "improves", "Case", "PRIOR_STRENGTH", "WINDOW",
           "GRID", "KEYS", "FOLDS"]
