"""What the ``realistic`` world profile costs per executor step, against ``ideal``.

Whole episodes of the development tasks (``benchmarks/dev_tasks.txt``), gold plans,
variant ``full``, ``--seeds`` seeds, are run under ``ideal`` and under ``realistic`` in the
same process, the two worlds interleaved task by task. As in ``benchmarks/overhead.py``
every scene is loaded once before the timing (the per-process scene cache), so the scene
load is counted on neither side; an episode is timed from its set-up (environment with
faults and world mechanisms, plan graph, policy, executor) to its result, not recorded.

A run's figure for a world is its wall time over its executor steps (a realistic episode
takes more steps: retries, searches, replans; some end early on their budget), so the
ratio realistic / ideal is per step. ``--repeats`` runs are made; the medians of the
per-step times and of the per-run ratios are printed (the acceptance bound is 1.3).

Run: ``python benchmarks/world_overhead.py [--repeats 5] [--seeds 0-2] [--limit N]``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import markdown_table, run  # noqa: E402

from hecg.cli.main import seed_list  # noqa: E402
from hecg.envs.world import WorldProfile, resolve_world  # noqa: E402
from hecg.episodes.episode import EpisodeConfig, start_episode  # noqa: E402
from hecg.research.bench import check_tasks, read_task_file  # noqa: E402

DEV_TASKS = Path(__file__).resolve().parent / "dev_tasks.txt"
BOUND = 1.3


def timed_episode(task_id: str, seed: int, world: WorldProfile) -> tuple[float, int]:
    """Seconds of one whole episode (set-up to result) and its executor steps."""
    t0 = time.perf_counter()
    ep = start_episode(EpisodeConfig(task_id, "full", seed=seed, world=world), record=False)
    ep.run()
    ep.close()
    return time.perf_counter() - t0, len(ep.executor.events)


def one_run(tasks: list[str], seeds: list[int], worlds: dict[str, WorldProfile]
            ) -> dict[str, tuple[float, int]]:
    """Total seconds and steps of every (task, seed) episode, by world."""
    total = {name: [0.0, 0] for name in worlds}
    for t in tasks:
        for s in seeds:
            for name, world in worlds.items():
                sec, steps = timed_episode(t, s, world)
                total[name][0] += sec
                total[name][1] += steps
    return {name: (sec, steps) for name, (sec, steps) in total.items()}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5, help="runs (medians over them)")
    ap.add_argument("--seeds", type=seed_list, default=[0, 1, 2],
                    help="comma list or range (default 0-2)")
    ap.add_argument("--limit", type=int, default=None, help="only the first N dev tasks")
    ap.add_argument("--tasks", type=Path, default=DEV_TASKS, help="task file (default: dev)")
    args = ap.parse_args()
    if args.repeats < 1 or (args.limit is not None and args.limit < 1):
        ap.error("--repeats and --limit must be at least 1")
    tasks = check_tasks(read_task_file(args.tasks))[: args.limit]
    worlds = {"ideal": resolve_world("ideal"), "realistic": resolve_world("realistic")}
    one_run(tasks, args.seeds[:1], worlds)        # load every scene, warm the caches
    per_step: dict[str, list[float]] = {name: [] for name in worlds}
    steps: dict[str, int] = {}
    ratios = []
    for _ in range(args.repeats):
        r = one_run(tasks, args.seeds, worlds)
        for name, (sec, n) in r.items():
            per_step[name].append(sec / max(n, 1))
            steps[name] = n
        ratios.append(per_step["realistic"][-1] / per_step["ideal"][-1])
    rows = {name: {"episodes": len(tasks) * len(args.seeds), "steps": steps[name],
                   "ms/step": statistics.median(per_step[name]) * 1000}
            for name in worlds}
    ratio = statistics.median(ratios)
    print(f"tasks: {len(tasks)}, seeds: {','.join(map(str, args.seeds))}, "
          f"repeats: {args.repeats}, variant full, gold plans")
    print(markdown_table("world", rows, ["episodes", "steps", "ms/step"], digits=3))
    print(f"ratio realistic / ideal per step: median {ratio:.3f} "
          f"(runs: {', '.join(f'{x:.3f}' for x in ratios)}); bound {BOUND}: "
          f"{'within' if ratio <= BOUND else 'OVER'}")
    return 0


if __name__ == "__main__":
    run(main)
