"""Batch benchmark: variants x tasks x seeds x fault rates x threshold scales.

>>> out = bench(["27_2"], ["flat", "full"], seeds=[1], fault_rates=[0.3])
>>> sorted(out["variants"]), out["config"]["episodes"]
(['flat', 'full'], 2)
>>> out["variants"]["full"]["tsr"] >= out["variants"]["flat"]["tsr"]
True
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from hecg.core.params import PolicyParams, resolve
from hecg.core.policy import VARIANTS
from hecg.episodes.episode import EpisodeConfig
from hecg.episodes.registry import check_tasks as check_env_tasks
from hecg.exceptions import ConfigError
from hecg.research.metrics import EpisodeResult, summarize


def read_task_file(path: Path) -> list[str]:
    """Task ids, one per line (blank lines and ``#`` comments ignored); a file that is
    missing, over 16 MiB or not UTF-8 is a :class:`ConfigError`."""
    from hecg.io import safeio

    lines = safeio.read_text(path, kind="tasks", error=ConfigError,
                             what=f"task file {path}").splitlines()
    ids = [ln.split("#", 1)[0].strip() for ln in lines]
    ids = [i for i in ids if i]
    if not ids:
        raise ConfigError(f"task file {path} lists no task ids")
    return ids


def check_tasks(ids: Iterable[str], env: str = "virtualhome") -> list[str]:
    """``ids`` when each is a task of ``env`` (see :func:`hecg.episodes.registry.check_tasks`)."""
    return check_env_tasks(env, list(ids))


def parse_variants(text: str) -> list[str]:
    vs = [v.strip() for v in text.split(",") if v.strip()]
    bad = [v for v in vs if v not in VARIANTS]
    if bad or not vs:
        raise ConfigError(f"unknown variant(s) {', '.join(bad) or '(none)'}; "
                          f"choose from {', '.join(VARIANTS)}")
    return vs


def episode_configs(tasks, variants, seeds, fault_rates, threshold_scales=(1.0,), faults=None,
                    hardware_rate=0.0, plans="gold", prompts=None, retrieval="none",
                    experience=None, llm: dict | None = None,
                    env: str = "virtualhome",
                    policy: PolicyParams | str | None = None,
                    world=None, operator: str | None = None) -> list[EpisodeConfig]:
    """The sweep's episodes; ``policy`` (parameters or a policy file, read once) is each
    episode's base parameters, which every variant derives its own from; ``world`` the
    world profile of every episode (read once); ``operator`` the simulated operator of
    every episode (:mod:`hecg.core.operator`; ``None``: none)."""
    from hecg.envs.world import resolve_world

    policy = resolve(policy) if policy is not None else None
    world = resolve_world(world)
    # a task's episodes stay together: its scene is loaded once per worker
    return [EpisodeConfig(t, v, s, fr, dict(faults or {}), hardware_rate, plans, ts,
                          prompts=prompts, retrieval=retrieval, experience=experience,
                          **(llm or {}), env=env, policy=policy, world=world,
                          operator=operator)
            for t in tasks for fr in fault_rates for ts in threshold_scales for v in variants
            for s in seeds]


def default_session_dir() -> Path:
    return Path("sessions") / f"bench-{datetime.now(UTC):%Y%m%d-%H%M%S}"


def sweep_session_dir(sessions: Path | None, no_sessions: bool, results: Path | None,
                      resume: bool) -> Path | None:
    """The session folder of ``hecg bench``: ``--sessions``, else (resuming) the one the
    results file names, else a new ``sessions/bench-<timestamp>/``."""
    if no_sessions:
        return None
    if sessions is not None:
        return sessions
    if resume and results is not None and results.is_file():
        from hecg.records.results import read_results

        recorded = read_results(results).header.get("sessions")
        if recorded:
            return Path(recorded)
    return default_session_dir()


def run_jobs(configs: list[EpisodeConfig], session_dir: Path | None, workers: int = 1,
             on_result: Callable[[dict], None] | None = None) -> list[dict]:
    """Run every episode (in a process pool when ``workers > 1``); rows in config order."""
    from hecg.research.pool import LocalPool
    from hecg.research.sweep import run_sweep

    return run_sweep(configs, LocalPool(workers), session_dir=session_dir, on_result=on_result)


#: the metrics that get a 95 % bootstrap interval over tasks (``<metric>_ci95``)
CI_METRICS = ("tsr", "goal_sr", "recovery_steps")


def summary(results: list[EpisodeResult]) -> dict[str, Any]:
    """:func:`hecg.research.metrics.summarize`, plus ``tsr_ci95``, ``goal_sr_ci95`` and
    ``recovery_steps_ci95``: 95 % bootstrap intervals ``[lo, hi]`` that resample tasks
    (:func:`hecg.research.stats.ci95`)."""
    from hecg.research.stats import ci95, episode_values

    out = summarize(results)
    by_task: dict[str, list[dict[str, float]]] = {}
    for r in results:
        by_task.setdefault(r.task_id, []).append(episode_values(r))
    for m in CI_METRICS:
        out[f"{m}_ci95"] = ci95({t: [v[m] for v in vs] for t, vs in by_task.items()})
    return out


def aggregate(rows: list[dict]) -> dict[str, Any]:
    """Summaries per variant (all rows), and per fault rate and threshold scale (each a
    :func:`summary`); with ``full`` in the run, ``paired``: per fault rate, every other
    variant against ``full`` over the same episodes (:func:`hecg.research.stats.paired`),
    each fault rate's p-values corrected together by Holm (``p_<metric>_holm``,
    :func:`hecg.research.stats.correct_table`; named in ``paired_correction``)."""
    from hecg.research.stats import CORRECTION, PAIRED_TESTS, correct_table, paired

    by_variant: dict[str, list[EpisodeResult]] = {}
    by_rate: dict[str, dict[str, list[EpisodeResult]]] = {}
    by_scale: dict[str, dict[str, list[EpisodeResult]]] = {}
    rows_by_rate: dict[str, dict[str, list[dict]]] = {}
    for d in rows:
        r = EpisodeResult.from_json(d)
        by_variant.setdefault(r.variant, []).append(r)
        by_rate.setdefault(f"{r.fault_rate:g}", {}).setdefault(r.variant, []).append(r)
        by_scale.setdefault(f"{d.get('threshold_scale', 1.0):g}", {}).setdefault(
            r.variant, []).append(r)
        rows_by_rate.setdefault(f"{r.fault_rate:g}", {}).setdefault(r.variant, []).append(d)
    order = [v for v in VARIANTS if v in by_variant]
    out = {
        "variants": {v: summary(by_variant[v]) for v in order},
        "by_fault_rate": {k: {v: summary(rs[v]) for v in order if v in rs}
                          for k, rs in by_rate.items()},
        "by_threshold_scale": {k: {v: summary(rs[v]) for v in order if v in rs}
                               for k, rs in by_scale.items()},
    }
    if "full" in by_variant:
        out["paired"] = {k: {v: paired(rs["full"], rs[v]) for v in order
                             if v != "full" and v in rs}
                         for k, rs in rows_by_rate.items() if "full" in rs}
        for per_variant in out["paired"].values():
            correct_table(per_variant)
        out["paired_tests"] = dict(PAIRED_TESTS)
        out["paired_correction"] = CORRECTION
    return out


def bench(tasks: list[str], variants: list[str], seeds: list[int], fault_rates: list[float],
          threshold_scales: list[float] = (1.0,), faults: dict | None = None,
          hardware_rate: float = 0.0, workers: int = 1, session_dir: Path | None = None,
          on_result: Callable[[dict], None] | None = None, plans: str = "gold",
          prompts: str | None = None, retrieval: str = "none",
          experience: str | None = None, runner=None, results: Path | None = None,
          resume: bool = False, learn: bool = False,
          notes: list[str] | None = None, llm: dict | None = None,
          env: str = "virtualhome", policy: PolicyParams | str | None = None,
          world=None, operator: str | None = None) -> dict[str, Any]:
    """Run the sweep and summarise it.

    ``runner`` (:mod:`hecg.research.pool`; default a local pool of ``workers``), ``results``,
    ``resume`` and ``learn`` are those of :func:`hecg.research.sweep.run_sweep`; ``policy`` the
    base parameters of every episode (default :class:`~hecg.core.params.PolicyParams`);
    ``operator`` the simulated operator of every episode (a name or a TOML file).
    """
    from hecg.envs.world import resolve_world
    from hecg.research.pool import LocalPool, describe
    from hecg.research.sweep import run_sweep

    policy = resolve(policy)
    world = resolve_world(world)
    configs = episode_configs(tasks, variants, seeds, fault_rates, threshold_scales, faults,
                              hardware_rate, plans, prompts, retrieval, experience, llm=llm,
                              env=env, policy=None if policy.default else policy, world=world,
                              operator=operator)
    runner = runner or LocalPool(workers)
    rows = run_sweep(configs, runner, results=results, resume=resume, session_dir=session_dir,
                     learn=learn, on_result=on_result, notes=notes)
    out = aggregate(rows)
    out["config"] = {"tasks": len(tasks), "variants": variants, "seeds": seeds,
                     "fault_rates": fault_rates, "threshold_scales": list(threshold_scales),
                     "faults": faults or {}, "hardware_rate": hardware_rate,
                     "plans": plans, "prompts": prompts, "retrieval": retrieval,
                     "policy": policy.to_json(), "world": world.name,
                     **({"operator": operator} if operator is not None else {}),
                     "episodes": len(rows), "sessions": str(session_dir) if session_dir else None,
                     "runner": describe(runner),
                     "results": str(results) if results else None}
    out["episodes"] = rows
    return out


def fmt(x: Any) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        return "nan" if math.isnan(x) else f"{x:.3f}"
    return str(x)
