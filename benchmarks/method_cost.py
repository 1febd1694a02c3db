"""What one decision costs under each recovery method: the executor's step and the method's
own hooks, against ``full`` in the same run.

For each method, the same episodes (tasks x seeds, the ideal world, ``--fault-rate``) are
set up once and stepped to the end; every action step's wall time (``StepEvent.wall_s``:
execute, measure, classify, decide, move) and, separately, each call of the method's hooks
(``decide``, ``check``, ``explain``, ``replan_request``, timed around the call; the
executor keeps the last two from its method when it is made, and those references are timed
too) are collected. The ``--repeats`` runs go round the methods in turn (each method's run
``r`` beside ``full``'s run ``r``: a load that changes during the benchmark reaches every
method alike). Every figure is the median over the runs; each ratio is the method's figure
over ``full``'s.

Steps. "step" is the median action step of the method's own episodes, and those differ in
what they execute: a peer that retries and replans walks more often and fails more often
than ``full`` (a walk costs the simulator ten times a switch), so that median compares two
mixes of actions as much as two methods. "same steps" compares the very same steps: those
an episode of the method and the same episode of ``full`` took from the same state (every
step before it the same kind, node, action, outcome and chosen edge; the step itself the
same action and outcome, its decision the method's): how many, the method's median step on
them, and the median over them of the method's step over ``full``'s on the same step (a
paired ratio: the two medians of a few dozen steps that range from 0.1 to 6 ms move with
whichever step falls in the middle).

Hooks, the method's own cost. "per step": hook by hook, its median call times its calls
per action step, summed (a hook called at failures only, an explanation, counts at its own
price and as often as the method fails: a method whose episodes fail more often pays it
more often). "success" and "failure": the median, over the action steps that succeeded and
those that failed, of the time of the hooks called in the step (the decision, with an
assertion before it or an explanation after a failure; a replan's request is in the replan
step, in neither), a comparison of decisions of one kind whatever a method's mix of them.
"same decisions" times each method's ``decide`` (with ``check`` for an asserting method) on
the very decisions ``full``'s episodes took, outside any episode, one pass over them, the
median of ``--repeats`` passes.

    python benchmarks/method_cost.py --tasks 27_2,11_1,6_1 --seeds 1-3 --repeats 5
"""

from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import dataclass

from hecg.episodes.episode import EpisodeConfig, start_episode
from hecg.methods.registry import PEERS

METHODS = ("full", "flat", "no_transition", *PEERS)


HOOKS = ("decide", "check", "explain", "replan_request")


def timed(executor) -> tuple[dict[str, list[float]], list[tuple[int, float]]]:
    """Wrap the hooks of the executor's method (``decide``, ``check``, ``explain``,
    ``replan_request``; the executor keeps the last two as it found them when it was made,
    so its own references are wrapped too) to record the time of each call: by hook, and
    as ``(index of the step it was called in, seconds)``."""
    method = executor.policy
    spent: dict[str, list[float]] = {}
    by_step: list[tuple[int, float]] = []

    def wrap(name, inner):
        times = spent.setdefault(name, [])

        def hook(*args, **kw):
            t = time.perf_counter()
            out = inner(*args, **kw)
            dt = time.perf_counter() - t
            times.append(dt)
            by_step.append((len(executor.memory.events), dt))
            return out
        return hook

    for name in HOOKS:
        if getattr(method, name, None) is not None:
            setattr(method, name, wrap(name, getattr(method, name)))
            cached = f"_{name}"
            if getattr(executor, cached, None) is not None:
                setattr(executor, cached, getattr(method, name))
    return spent, by_step


Signature = tuple[str, str, str | None, str | None, str | None]


def signature(ev) -> Signature:
    """What makes two steps the same step: kind, node, action, outcome, and (for the steps
    after it) the edge chosen."""
    return ev.kind, ev.node, ev.action, (ev.observation or {}).get("status"), ev.chosen


@dataclass
class Run:
    """One run of a method over the episodes."""

    step: float             # the median action step
    hooks: float            # the hooks' time per action step, hook by hook
    at_success: float       # the median over the action steps that succeeded of their hooks
    at_failure: float       # the same over the action steps that failed
    episodes: dict[tuple[str, int], list[tuple[Signature, float]]]


def one_run(method: str, tasks: list[str], seeds: list[int], rate: float) -> Run:
    """The figures of one run and every episode's steps (signature, wall time) by task and
    seed."""
    steps: list[float] = []
    hooks: dict[str, list[float]] = {}
    in_step = {True: [], False: []}     # failed -> the hooks' time of each action step
    episodes = {}
    n = 0
    for t in tasks:
        for s in seeds:
            ep = start_episode(EpisodeConfig(t, method, s, rate), record=False)
            spent, by_step = timed(ep.executor)
            ep.run()
            events = ep.executor.events
            steps += [e.wall_s for e in events if e.kind == "action"]
            for name, times in spent.items():
                hooks.setdefault(name, []).extend(times)
            per_event = [0.0] * len(events)
            for i, dt in by_step:
                per_event[i] += dt
            for e, dt in zip(events, per_event, strict=True):
                if e.kind == "action":
                    in_step[e.failed].append(dt)
            n += sum(e.kind == "action" for e in events)
            episodes[t, s] = [(signature(e), e.wall_s) for e in events]
    # medians: a loaded machine's pauses stay out of them; the hooks' time per step is, hook
    # by hook, the median call times the calls per action step

    def median(xs):
        return statistics.median(xs) if xs else float("nan")
    per_step = sum(statistics.median(times) * len(times) / max(n, 1)
                   for times in hooks.values() if times)
    return Run(statistics.median(steps), per_step, median(in_step[False]),
               median(in_step[True]), episodes)


def same_steps(mine: dict, full: dict) -> list[tuple[float, float]]:
    """``(method's wall time, full's wall time)`` of the action steps an episode of the
    method and the same episode of ``full`` took from the same state (see the module
    text)."""
    pairs = []
    for key, events in mine.items():
        for (a, wall), (b, full_wall) in zip(events, full[key], strict=False):
            if a[:4] != b[:4]:
                break
            if a[0] == "action":
                pairs.append((wall, full_wall))
            if a[4] != b[4]:
                break
    return pairs


def same_contexts(tasks: list[str], seeds: list[int], rate: float, repeats: int
                  ) -> dict[str, float]:
    """Each method's ``decide`` (and ``check`` where it asserts) on the very decisions of
    ``full``'s episodes: the median time per decision over ``repeats`` passes."""
    from hecg.core.method import MethodSpec
    from hecg.methods.registry import make_method

    seen = []
    for t in tasks:
        for s in seeds:
            ep = start_episode(EpisodeConfig(t, "full", s, rate), record=False)
            inner = ep.executor.policy.decide

            def decide(ctx, edges, force_fallback=False, inner=inner, env=ep.executor.env):
                seen.append((ctx, list(edges), force_fallback, env))
                return inner(ctx, edges, force_fallback)

            ep.executor.policy.decide = decide
            ep.run()
    out = {}
    for m in METHODS:
        method = make_method(MethodSpec(m))
        asserts = getattr(method, "asserts", False)
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            for ctx, edges, force, env in seen:
                method.decide(ctx, edges, force)
                if asserts:
                    method.check(ctx.node, env)
            times.append((time.perf_counter() - t0) / len(seen))
        out[m] = statistics.median(times)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", default="27_2,11_1,6_1")
    ap.add_argument("--seeds", default="1-3")
    ap.add_argument("--fault-rate", type=float, default=0.15)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    tasks = [t for t in args.tasks.split(",") if t]
    lo, _, hi = args.seeds.partition("-")
    seeds = list(range(int(lo), int(hi or lo) + 1))
    for m in METHODS:       # load the scenes and warm the caches first
        one_run(m, tasks[:1], seeds[:1], args.fault_rate)
    runs: dict[str, list[Run]] = {m: [] for m in METHODS}
    for _ in range(args.repeats):       # the methods in turn, run by run
        for m in METHODS:
            runs[m].append(one_run(m, tasks, seeds, args.fault_rate))
    med = {m: {f: statistics.median(getattr(r, f) for r in rs)
               for f in ("step", "hooks", "at_success", "at_failure")}
           for m, rs in runs.items()}
    shared = {}
    for m in METHODS:
        per_run = [same_steps(mine.episodes, full.episodes)
                   for mine, full in zip(runs[m], runs["full"], strict=True)]
        per_run = [p for p in per_run if p]
        shared[m] = (
            statistics.median(len(p) for p in per_run) if per_run else 0,
            statistics.median(statistics.median(a for a, _ in p) for p in per_run)
            if per_run else float("nan"),
            statistics.median(statistics.median(a / b for a, b in p) for p in per_run)
            if per_run else float("nan"))
    same = same_contexts(tasks, seeds, args.fault_rate, args.repeats)
    base = med["full"]
    print("steps (us)")
    print(f"{'method':<15} {'step':>8} {'ratio':>6}   {'same steps':>10} {'step':>8} "
          f"{'ratio':>6}")
    for m, f in med.items():
        n, us, ratio = shared[m]
        print(f"{m:<15} {f['step'] * 1e6:>8.1f} {f['step'] / base['step']:>6.2f}   "
              f"{n:>10.0f} {us * 1e6:>8.1f} {ratio:>6.2f}")
    print("\nthe method's hooks (us)")
    print(f"{'method':<15} {'per step':>8} {'ratio':>6} {'success':>8} {'ratio':>6} "
          f"{'failure':>8} {'ratio':>6} {'same decisions':>15} {'ratio':>6}")
    for m, f in med.items():
        cells = "".join(f" {f[k] * 1e6:>8.1f} {f[k] / base[k]:>6.2f}"
                        for k in ("hooks", "at_success", "at_failure"))
        print(f"{m:<15}{cells} {same[m] * 1e6:>15.1f} {same[m] / same['full']:>6.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
