"""Retrieval latency at scale: CCGR's index against a scan of every case.

``hecg bench-ccgr --nodes N --queries Q --json OUT`` (or ``python -m hecg.research.ccgr_bench``)
builds an experience graph of at least ``N`` nodes from real episodes, runs ``Q`` queries
drawn from real failure contexts through :class:`~hecg.ccgr.CCGR` and through
:func:`~hecg.ccgr.brute_force_retrieve`, checks that both return the same results, and
prints the median and 95th-percentile latency of each, the speed-up and the memory used.

The graph is built into an experience store (:mod:`hecg.ccgr.store`, ``--store PATH`` to
keep it), episode by episode, and the figures are those of the store: the time to open it
until a query can run (``load_s``), the median time to add one episode durably, in a
transaction of its own (``add_episode_ms``, over ``--adds`` additions), and the resident
memory of the process that queried it (``rss_mb``).

The graph: one real episode per task (``--real`` of them, VirtualHome scene 1, the full
variant, fault rate 0.2, seeds from 1), executed and recorded event by event; then, until
the graph has ``N`` nodes, copies of those episodes with the task renamed (one word of its
name swapped for a word of another task) and object classes shuffled (each class replaced
by another class of the scene with probability 1/2). The queries are the retrieval contexts
the executor produced at the failures of the real episodes.

Examples
--------
>>> percentile_ms([0.001, 0.002, 0.003], 50)
2.0
"""

from __future__ import annotations

import argparse
import json
import random
import re
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from hecg.ccgr import CCGR, ExperienceGraph, PrevTracker, brute_force_retrieve, tokens
from hecg.exceptions import ConfigError, HECGError

_CLASS = re.compile(r"<([^>]+)>")


def percentile_ms(seconds: list[float], q: float) -> float:
    """The ``q``-th percentile of durations in seconds, in milliseconds (3 decimals)."""
    return round(float(np.percentile(np.asarray(seconds) * 1000.0, q)), 3)


def memory_mb() -> dict[str, float]:
    """Resident memory now and at its peak, in MB, from ``/proc/self/status``.

    Returns an empty dict where that file does not exist.
    """
    out: dict[str, float] = {}
    try:
        text = Path("/proc/self/status").read_text()
    except OSError:
        return out
    for line in text.splitlines():
        key, _, val = line.partition(":")
        if key in ("VmRSS", "VmHWM"):
            out["rss_mb" if key == "VmRSS" else "peak_rss_mb"] = round(
                int(val.split()[0]) / 1024.0, 1)
    return out


class ContextRecorder(PrevTracker):
    """A retriever that keeps every failure context it is asked about and returns nothing."""

    def __init__(self):
        self.contexts: list[dict[str, Any]] = []

    def retrieve(self, context: dict[str, Any], k: int) -> list[dict[str, Any]]:
        ctx = dict(context)
        if self._prev is not None:
            ctx["prev_action"], ctx["prev_error"] = self._prev[1], self._prev[2]
        self.contexts.append(ctx)
        return []


def _compact(ev) -> dict[str, Any]:
    """The fields of a StepEvent that the experience graph reads."""
    r = ev.report
    return {"kind": ev.kind, "node": ev.node, "action": ev.action, "e": ev.e, "eps": ev.eps,
            "report": {"type": r.type, "level": r.level, "handler": r.handler,
                       "severity": r.severity},
            "chosen": ev.chosen, "handler": ev.handler, "correction": ev.correction,
            "answer": ev.answer.to_json() if ev.answer else None, "injected": ev.injected,
            "new_plan": list(ev.new_plan)}


def perturb(events: list[dict[str, Any]], task: str, rng: random.Random, classes: list[str],
            words: list[str], tag: str) -> tuple[list[dict[str, Any]], str]:
    """A copy of an episode with its task renamed and its object classes shuffled."""
    seen = sorted({c for ev in events if ev.get("action") for c in _CLASS.findall(ev["action"])})
    mapping = {c: (rng.choice(classes) if rng.random() < 0.5 else c) for c in seen}
    parts = task.split()
    head, name = (parts[0], parts[1:]) if parts else ("", [])
    if name:
        name[rng.randrange(len(name))] = rng.choice(words)
    new_task = " ".join([f"{head}.{tag}", *name])
    out = []
    for ev in events:
        if ev.get("action"):
            ev = dict(ev)
            ev["action"] = _CLASS.sub(lambda m: f"<{mapping.get(m.group(1), m.group(1))}>",
                                      ev["action"])
        out.append(ev)
    return out, new_task


def build(nodes: int, real: int = 342, fault_rate: float = 0.2, seed: int = 0,
          progress: Any = None) -> tuple[ExperienceGraph, list[dict[str, Any]], dict[str, Any]]:
    """An experience graph of at least ``nodes`` nodes, the real failure contexts, and how it
    was built (``real_episodes, perturbed_episodes, episodes_s, build_s``)."""
    t0 = time.perf_counter()
    xg = ExperienceGraph()
    bar = progress.add_task("real episodes", total=nodes) if progress is not None else None

    def advance(_i: int | None = None) -> None:
        if progress is not None:
            progress.update(bar, completed=min(xg.n_nodes, nodes))

    from hecg.envs.virtualhome import task_ids

    eps, contexts = [], []
    tasks = task_ids()
    for i in range(max(real, 1)):
        if xg.n_nodes >= nodes and i > 0:
            break
        one, ctx = _one_real(tasks[i % len(tasks)], 1 + i // len(tasks), fault_rate)
        eps.append(one)
        contexts.extend(ctx)
        xg.add_episode(one[1], one[0], one[2])
        advance()
    t_real = time.perf_counter() - t0
    rng = random.Random(seed)
    classes, words = _vocabulary(eps)
    if progress is not None:
        progress.update(bar, description="perturbed copies")
    copies = 0
    while xg.n_nodes < nodes:
        task, events, ok = eps[copies % len(eps)]
        evs, name = perturb(events, task, rng, classes, words, f"v{copies // len(eps) + 1}")
        xg.add_episode(evs, name, ok)
        copies += 1
        if copies % 50 == 0:
            advance()
    advance()
    info = {"real_episodes": len(eps), "perturbed_episodes": copies,
            "episodes_s": round(t_real, 3), "build_s": round(time.perf_counter() - t0, 3)}
    return xg, contexts, info


def _vocabulary(eps) -> tuple[list[str], list[str]]:
    """The object classes and task-name words of the real episodes, that the perturbed
    copies draw from."""
    classes = sorted({c for _, evs, _ in eps for ev in evs if ev.get("action")
                      for c in _CLASS.findall(ev["action"])})
    words = sorted({w for task, _, _ in eps for w in tokens(task) if not w[0].isdigit()})
    return classes, words


def _one_real(task_id: str, seed: int, fault_rate: float):
    """One real episode: ``((task, compact events, success), its failure contexts)``."""
    from hecg.episodes.episode import EpisodeConfig, start_episode

    ep = start_episode(EpisodeConfig(task_id, "full", seed, fault_rate=fault_rate), record=False)
    rec = ContextRecorder()
    ep.executor.retriever = rec
    ep.executor.observers.append(rec)
    ep.run()
    one = (ep.executor.graph.task, [_compact(e) for e in ep.executor.events],
           ep.executor.goal_report().success)
    return one, rec.contexts


def build_store(path: str | Path, nodes: int, real: int = 342, fault_rate: float = 0.2,
                seed: int = 0, progress: Any = None, batch: int = 500
                ) -> tuple[list[dict[str, Any]], list[tuple[str, list, bool]], dict[str, Any]]:
    """The graph of :func:`build`, written episode by episode into the store at ``path``
    (``batch`` episodes per transaction), never held in memory whole; returns the real
    failure contexts, the real episodes and how it was built."""
    from hecg.ccgr.store import ExperienceStore
    from hecg.envs.virtualhome import task_ids

    t0 = time.perf_counter()
    xs = ExperienceStore(path)
    bar = progress.add_task("real episodes", total=nodes) if progress is not None else None
    eps: list[tuple[str, list, bool]] = []
    contexts: list[dict[str, Any]] = []
    tasks = task_ids()
    try:
        size = xs.n_nodes
        with xs.transaction():
            for i in range(max(real, 1)):
                if size >= nodes and i > 0:
                    break
                one, ctx = _one_real(tasks[i % len(tasks)], 1 + i // len(tasks), fault_rate)
                eps.append(one)
                contexts.extend(ctx)
                xs.add_episode(one[1], one[0], one[2])
                size = xs.n_nodes
                if progress is not None:
                    progress.update(bar, completed=min(size, nodes))
        t_real = time.perf_counter() - t0
        rng = random.Random(seed)
        classes, words = _vocabulary(eps)
        if progress is not None:
            progress.update(bar, description="perturbed copies")
        copies = 0
        while size < nodes:
            with xs.transaction():
                for _ in range(batch):
                    if size >= nodes:
                        break
                    task, events, ok = eps[copies % len(eps)]
                    evs, name = perturb(events, task, rng, classes, words,
                                        f"v{copies // len(eps) + 1}")
                    xs.add_episode(evs, name, ok)
                    copies += 1
                    size = xs.n_nodes
            if progress is not None:
                progress.update(bar, completed=min(size, nodes))
    finally:
        xs.close()
    info = {"real_episodes": len(eps), "perturbed_episodes": copies,
            "episodes_s": round(t_real, 3), "build_s": round(time.perf_counter() - t0, 3)}
    return contexts, eps, info


def run(nodes: int, queries: int, k: int = 3, seed: int = 0, real: int = 342,
        fault_rate: float = 0.2, progress: Any = None, store: str | Path | None = None,
        adds: int = 20) -> dict[str, Any]:
    """Build the graph into a store, open it, time ``queries`` retrievals both ways and
    ``adds`` durable additions of one episode (twice: to an open store, and opening it each
    time); the figures as a dict.

    ``store``: the store's file (it must not exist yet; default: a temporary file, removed
    afterwards).

    Keys: ``nodes, edges, cases, episodes, real_episodes, perturbed_episodes, queries, k,
    ccgr_p50_ms, ccgr_p95_ms, brute_p50_ms, brute_p95_ms, speedup`` (median brute force over
    median CCGR), ``agree`` (fraction of queries where both returned identical results),
    ``load_s`` (opening the store until the first query can run: cases read, index built),
    ``index_s`` (the index part of it), ``add_episode_ms`` (median of the durable adds to
    an open store), ``add_episode_p95_ms``, ``learn_ms`` (median of as many adds that each
    open the store first, as ``hecg run --learn`` does), ``store_mb`` (the file), ``build_s, episodes_s, rss_mb,
    peak_rss_mb``.
    """
    import shutil
    import tempfile

    if nodes < 1 or queries < 1:
        raise ConfigError("--nodes and --queries must be at least 1")
    folder = None
    if store is None:
        folder = Path(tempfile.mkdtemp(prefix="hecg-bench-ccgr-"))
        path = folder / "experience.sqlite"
    else:
        path = Path(store)
        if path.exists():
            raise ConfigError(f"--store {path} exists already; give a new file name")
    try:
        return _measure(path, nodes, queries, k, seed, real, fault_rate, progress, adds)
    finally:
        if folder is not None:
            shutil.rmtree(folder, ignore_errors=True)


def _measure(path, nodes, queries, k, seed, real, fault_rate, progress, adds):
    from hecg.ccgr.store import ExperienceStore as store_cls
    from hecg.ccgr.store import updating

    contexts, eps, info = build_store(path, nodes, real, fault_rate, seed, progress)
    if not contexts:
        raise ConfigError("the real episodes produced no failure to query with; "
                          "raise --real or --fault-rate")
    t0 = time.perf_counter()
    xs = store_cls(path, readonly=True)
    _ = xs.cases        # read them now: opening ends when a query can run
    t1 = time.perf_counter()
    ccgr = CCGR(xs)
    t2 = time.perf_counter()
    rng = random.Random(seed + 1)
    qs = [rng.choice(contexts) for _ in range(queries)]
    for ctx in qs[:5]:   # warm caches on both sides
        ccgr.retrieve(ctx, k)
        brute_force_retrieve(xs, ctx, k)
    t_ccgr, t_brute, agree = [], [], 0
    bar = progress.add_task("queries", total=queries) if progress is not None else None
    for ctx in qs:
        a = time.perf_counter()
        r1 = ccgr.retrieve(ctx, k)
        b = time.perf_counter()
        r2 = brute_force_retrieve(xs, ctx, k)
        c = time.perf_counter()
        t_ccgr.append(b - a)
        t_brute.append(c - b)
        agree += r1 == r2
        if progress is not None:
            progress.advance(bar)
    figures = {"nodes": xs.n_nodes, "edges": xs.n_edges, "cases": len(xs.cases),
               "episodes": len(xs.episodes)}
    xs.close()
    t_add = []
    writer = store_cls(path)       # a learner of its own: one transaction per episode
    try:
        for i in range(max(adds, 1)):
            task, events, ok = eps[i % len(eps)]
            a = time.perf_counter()
            writer.add_episode(events, task, ok)
            t_add.append(time.perf_counter() - a)
    finally:
        writer.close()
    t_learn = []
    for i in range(max(adds, 1)):  # as `hecg run --learn` does it: open, add, commit, close
        task, events, ok = eps[i % len(eps)]
        a = time.perf_counter()
        with updating(path) as xs:
            xs.add_episode(events, task, ok)
        t_learn.append(time.perf_counter() - a)
    p50, b50 = percentile_ms(t_ccgr, 50), percentile_ms(t_brute, 50)
    out = {**figures, **{k_: info[k_] for k_ in ("real_episodes", "perturbed_episodes")},
           "queries": queries, "k": k,
           "ccgr_p50_ms": p50, "ccgr_p95_ms": percentile_ms(t_ccgr, 95),
           "brute_p50_ms": b50, "brute_p95_ms": percentile_ms(t_brute, 95),
           "speedup": round(b50 / p50, 1) if p50 > 0 else None,
           "agree": round(agree / queries, 4), "load_s": round(t2 - t0, 3),
           "index_s": round(t2 - t1, 3), "add_episode_ms": percentile_ms(t_add, 50),
           "add_episode_p95_ms": percentile_ms(t_add, 95),
           "learn_ms": percentile_ms(t_learn, 50),
           "store_mb": round(path.stat().st_size / 1e6, 1),
           "build_s": info["build_s"], "episodes_s": info["episodes_s"], **memory_mb()}
    out["rss_mb"] = out.get("rss_mb", 0.0)
    return out


def add_options(p: argparse.ArgumentParser) -> None:
    """The options of ``hecg bench-ccgr``, each with its description and default (the same
    in ``hecg bench-ccgr --help`` and ``python -m hecg.research.ccgr_bench --help``)."""
    p.add_argument("--nodes", type=int, default=100_000, metavar="N",
                   help="experience graph size in nodes, at least 1 (default %(default)s)")
    p.add_argument("--queries", type=int, default=200, metavar="Q",
                   help="queries to time, at least 1 (default %(default)s)")
    p.add_argument("--k", type=int, default=3, metavar="K",
                   help="results per query, at least 1 (default %(default)s)")
    p.add_argument("--real", type=int, default=342, metavar="N",
                   help="real episodes to run before copying (one per task, then the next "
                        "seed), at least 1 (default %(default)s)")
    p.add_argument("--fault-rate", type=float, default=0.2, metavar="R",
                   help="fault rate of the real episodes, within 0..1 (default %(default)s)")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the copies and of the query draw (default %(default)s)")
    p.add_argument("--json", type=Path, default=None, metavar="OUT",
                   help="write the figures here (default: print them only)")
    p.add_argument("--store", type=Path, default=None, metavar="PATH.sqlite",
                   help="build the experience store here (a new .sqlite file; default: a "
                        "temporary one, removed afterwards)")
    p.add_argument("--adds", type=int, default=20, metavar="N",
                   help="durable one-episode additions to time (add_episode_ms: median), at "
                        "least 1 (default %(default)s)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="hecg bench-ccgr", description=__doc__.split("\n\n")[0])
    add_options(p)
    return p


def main(argv: list[str] | None = None) -> int:
    """``hecg bench-ccgr``: print the figures (and write them with ``--json``); exit 0."""
    return run_parsed(_parser().parse_args(argv))


def run_parsed(args: argparse.Namespace) -> int:
    """Run the benchmark of parsed options (:func:`add_options`); a bad value is one error
    line and a non-zero exit."""
    try:
        return _main(args)
    except HECGError as exc:
        from hecg.io.termtext import visible

        sys.stderr.write(f"hecg: error: {visible(exc)}\n")
        return exc.exit_code


def _refuse_recorded(path) -> None:
    from hecg.io.safeio import output_path

    output_path("--json", path, error=ConfigError)


def _main(args) -> int:
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn
    from rich.table import Table

    for option in ("nodes", "queries", "k", "real", "adds"):
        if getattr(args, option) < 1:
            raise ConfigError(f"--{option} must be at least 1, got {getattr(args, option)}")
    if args.store is not None:
        from hecg.ccgr.store import is_store

        if args.store.exists() or not is_store(args.store):
            raise ConfigError(f"--store {args.store} must be a new file named *.sqlite or *.db")
        if not args.store.parent.exists():
            raise ConfigError(f"folder of --store does not exist: {args.store.parent}")
    if not 0.0 <= args.fault_rate <= 1.0:
        raise ConfigError(f"--fault-rate must be within 0..1, got {args.fault_rate}")
    if args.json is not None:
        _refuse_recorded(args.json)
    err = Console(stderr=True)
    if args.no_progress:
        res = run(args.nodes, args.queries, args.k, args.seed, args.real, args.fault_rate,
                  store=args.store, adds=args.adds)
    else:
        with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                      console=err, transient=True) as prog:
            res = run(args.nodes, args.queries, args.k, args.seed, args.real, args.fault_rate,
                      progress=prog, store=args.store, adds=args.adds)
    out = Console(highlight=False, width=None if sys.stdout.isatty() else 120)
    t = Table(title=f"CCGR retrieval, {res['nodes']} nodes, {res['cases']} cases, "
                    f"{res['queries']} queries (k={res['k']})")
    for col in ("", "p50 ms", "p95 ms"):
        t.add_column(col, justify="right" if col else "left")
    t.add_row("CCGR (index)", f"{res['ccgr_p50_ms']:.3f}", f"{res['ccgr_p95_ms']:.3f}")
    t.add_row("brute force", f"{res['brute_p50_ms']:.3f}", f"{res['brute_p95_ms']:.3f}")
    out.print(t)
    out.print(f"speed-up {res['speedup']}x (median); identical results on "
              f"{res['agree'] * 100:.1f}% of queries; RSS {res.get('rss_mb')} MB "
              f"(peak {res.get('peak_rss_mb')} MB); built in {res['build_s']} s "
              f"({res['real_episodes']} real + {res['perturbed_episodes']} copied episodes)")
    out.print(f"store: opened in {res['load_s']} s (load_s, index {res['index_s']} s), one "
              f"episode added durably in {res['add_episode_ms']} ms (add_episode_ms, median; "
              f"p95 {res['add_episode_p95_ms']} ms; opening the store too: {res['learn_ms']} "
              f"ms), {res['store_mb']} MB on disk")
    if args.json is not None:
        from hecg.io.safeio import atomic_write  # renamed into place; never over a session

        atomic_write(args.json, json.dumps(res, indent=1) + "\n", error=ConfigError)
        from hecg.io.termtext import line

        out.print(line(f"figures: {args.json}"))   # a file name is not markup
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
