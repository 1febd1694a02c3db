"""What one decision costs under each recovery method: the executor's step and the method's
own hook, against ``full`` in the same run.

For each method, the same episodes (tasks x seeds, the ideal world, ``--fault-rate``) are
set up once and stepped to the end; every action step's wall time (``StepEvent.wall_s``:
execute, measure, classify, decide, move) and, separately, the method's ``decide`` alone
(timed around the call) are collected. The figures are, over ``--repeats`` runs, the median of the
median action step and of the hooks' time per action step (``decide``, ``check``,
``explain``, ``replan_request`` together: their median call times the calls per step); the ratio is each method's over ``full``'s. The
steps differ in what they execute from method to method (a replan puts other actions on
the path), so the hooks' time is the method's own cost; "same decisions" times each
method's ``decide`` (with ``check`` for an asserting method) on the very decisions
``full``'s episodes took, one pass over them, the median of ``--repeats`` passes.

    python benchmarks/method_cost.py --tasks 27_2,11_1,6_1 --seeds 1-3 --repeats 5
"""

from __future__ import annotations

import argparse
import statistics
import time

from hecg.episodes.episode import EpisodeConfig, start_episode
from hecg.methods.registry import PEERS

METHODS = ("full", "flat", "no_transition", *PEERS)


HOOKS = ("decide", "check", "explain", "replan_request")


def timed(method) -> list[float]:
    """Wrap the method's hooks (``decide``, ``check``, ``explain``, ``replan_request``) to
    record the time of each call; returns the list they append to."""
    spent: list[float] = []

    def wrap(inner):
        def hook(*args, **kw):
            t = time.perf_counter()
            out = inner(*args, **kw)
            spent.append(time.perf_counter() - t)
            return out
        return hook

    for name in HOOKS:
        if getattr(method, name, None) is not None:
            setattr(method, name, wrap(getattr(method, name)))
    return spent


def one_run(method: str, tasks: list[str], seeds: list[int], rate: float) -> tuple[float, float]:
    steps: list[float] = []
    decides: list[float] = []
    n = 0
    for t in tasks:
        for s in seeds:
            ep = start_episode(EpisodeConfig(t, method, s, rate), record=False)
            spent = timed(ep.executor.policy)
            ep.run()
            steps += [e.wall_s for e in ep.executor.events if e.kind == "action"]
            decides += spent
            n += sum(e.kind == "action" for e in ep.executor.events)
    # medians: a loaded machine's pauses stay out of them; the hooks' time per step is the
    # median call times the calls per action step
    calls = len(decides) / max(n, 1)
    return statistics.median(steps), (statistics.median(decides) * calls if decides else 0.0)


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
    med = {}
    for m in METHODS:
        runs = [one_run(m, tasks, seeds, args.fault_rate) for _ in range(args.repeats)]
        med[m] = (statistics.median(r[0] for r in runs), statistics.median(r[1] for r in runs))
    same = same_contexts(tasks, seeds, args.fault_rate, args.repeats)
    base_step, base_decide = med["full"]
    print(f"{'method':<15} {'step (us)':>10} {'ratio':>6} {'hooks (us)':>12} {'ratio':>6} "
          f"{'same decisions (us)':>20} {'ratio':>6}")
    for m, (st, de) in med.items():
        print(f"{m:<15} {st * 1e6:>10.1f} {st / base_step:>6.2f} {de * 1e6:>12.1f} "
              f"{de / base_decide:>6.2f} {same[m] * 1e6:>20.1f} {same[m] / same['full']:>6.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
