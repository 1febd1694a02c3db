"""Overhead of HECG over the bare simulator (no faults).

For every task: the bare simulator loads the scene with EAI's loader and runs the gold
program (``benchmarks/bare_sim.py``); HECG full sets the same episode up (environment, plan
graph with derived edges, policy, executor) and runs it. Both are timed in the same process,
interleaved, ``--repeats`` times; a figure is the median over tasks of the per-task median
ratio. Two ratios are printed:

- *whole episode*: HECG full (its scene comes from the per-process cache) against the bare
  simulator's load + steps;
- *same loaded scene*: HECG full against the bare simulator's steps alone, i.e. everything
  HECG adds (plan graph, measuring, classification, policy, bookkeeping) is counted while
  the scene load is counted on neither side. This is the stricter figure.

Run: ``python benchmarks/overhead.py [--limit N] [--repeats 3] [--sessions]``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bare_sim import bare_episode  # noqa: E402
from common import run  # noqa: E402

from hecg.envs.virtualhome import task_ids  # noqa: E402
from hecg.episodes.episode import EpisodeConfig, start_episode  # noqa: E402

COLD = False


def hecg_episode(task_id: str, session_dir: str | None) -> float:
    if COLD:  # load the scene from disk, as the bare simulator does
        from hecg.envs.virtualhome import load_task

        load_task.cache_clear()
    t0 = time.perf_counter()
    ep = start_episode(EpisodeConfig(task_id, "full"), session_dir=session_dir,
                       record=session_dir is not None)
    ep.run()
    ep.close()
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--limit", type=int, default=None)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--sessions", action="store_true", help="also time with session recording")
    ap.add_argument("--cold", action="store_true",
                    help="HECG loads its scene from disk every episode (no per-process cache)")
    args = ap.parse_args()
    global COLD
    COLD = args.cold
    tasks = task_ids()[: args.limit]
    tmp = tempfile.mkdtemp() if args.sessions else None
    for t in tasks[:5]:  # warm the caches of both paths
        bare_episode(t)
        hecg_episode(t, None)
    ratios, strict, ratios_rec, bare_med, steps_med, hecg_med = [], [], [], [], [], []
    for t in tasks:
        # one untimed episode of each first: the task's scene enters HECG's per-process cache
        # (it holds 64 scenes, fewer than the tasks), so no timed HECG episode loads it
        bare_episode(t)
        hecg_episode(t, None)
        b, bs, h, r = [], [], [], []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            _, step_times = bare_episode(t)
            b.append(time.perf_counter() - t0)
            bs.append(sum(step_times))
            h.append(hecg_episode(t, None))
            if tmp:
                r.append(hecg_episode(t, tmp))
        bm, bsm, hm = statistics.median(b), statistics.median(bs), statistics.median(h)
        bare_med.append(bm)
        steps_med.append(bsm)
        hecg_med.append(hm)
        ratios.append(hm / bm)
        strict.append(hm / bsm)
        if tmp:
            ratios_rec.append(statistics.median(r) / bsm)
    print(f"tasks: {len(tasks)}, repeats: {args.repeats}"
          + (", HECG scene loaded from disk every episode" if args.cold else ""))
    def p90(xs):
        return sorted(xs)[int(0.9 * (len(xs) - 1))]

    print(f"bare simulator episode (EAI load + steps): median "
          f"{statistics.median(bare_med) * 1000:.2f} ms; steps alone "
          f"{statistics.median(steps_med) * 1000:.2f} ms")
    print(f"HECG full episode:                         median "
          f"{statistics.median(hecg_med) * 1000:.2f} ms")
    print(f"ratio HECG / bare whole episode:     median {statistics.median(ratios):.3f}, "
          f"p90 {p90(ratios):.3f}")
    print(f"ratio HECG / bare same loaded scene: median {statistics.median(strict):.3f}, "
          f"p90 {p90(strict):.3f}")
    if tmp:
        print(f"same loaded scene, with session recording (fsync per step): median "
              f"{statistics.median(ratios_rec):.3f}")


if __name__ == "__main__":
    run(main)
