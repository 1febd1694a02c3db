"""Does retrieved experience help? CCGR against the flat baseline and no retrieval.

Pass 1 collects experience: the dev tasks under faults, the full policy sampling from its
softmax (so that more than one recovery gets tried), every episode added to an experience
graph. Pass 2 runs the same tasks on other fault seeds three times, read-only on that graph:
without retrieval, with the flat (bag-of-words over episodes) baseline, and with CCGR.
Run: ``python benchmarks/ccgr_passes.py [--tasks benchmarks/dev_tasks.txt] [--fault-rate 0.2]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from common import markdown_table, run  # beside this script

from hecg.ccgr import ExperienceGraph
from hecg.cli.main import seed_list
from hecg.envs.virtualhome import task_ids, task_name
from hecg.episodes.episode import EpisodeConfig, start_episode
from hecg.research.bench import bench, read_task_file


def dev_tasks() -> list[str]:
    """The first two ids of every task name, in `hecg tasks` order."""
    seen: dict[str, int] = {}
    out = []
    for t in task_ids():
        n = task_name(t)
        if seen.get(n, 0) < 2:
            seen[n] = seen.get(n, 0) + 1
            out.append(t)
    return out


def collect(tasks, seeds, fault_rate, faults=None) -> ExperienceGraph:
    xg = ExperienceGraph()
    for t in tasks:
        for s in seeds:
            ep = start_episode(EpisodeConfig(t, "full", s, fault_rate, dict(faults or {}),
                                             sample_policy=True), record=False)
            ep.run()
            xg.add_executor(ep.executor)
    return xg


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--tasks", type=Path, default=None)
    ap.add_argument("--fault-rate", type=float, default=0.2)
    ap.add_argument("--train-seeds", type=seed_list, default=seed_list("1-3"))
    ap.add_argument("--test-seeds", type=seed_list, default=seed_list("11-15"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--faults", default=None, help="KIND=RATE,... instead of --fault-rate")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    from hecg.envs.faults import parse_faults

    faults = parse_faults(args.faults) if args.faults else None
    tasks = read_task_file(args.tasks) if args.tasks else dev_tasks()
    t0 = time.time()
    xg = collect(tasks, args.train_seeds, args.fault_rate, faults)
    xp = Path(tempfile.mkdtemp()) / "experience.json"
    xg.save(xp)
    print(f"pass 1: {len(tasks)} tasks x {len(args.train_seeds)} seeds, faults "
          f"{args.faults or args.fault_rate}: {xg.g.number_of_nodes()} nodes, "
          f"{len(xg.cases)} failure cases "
          f"({time.time() - t0:.0f} s)", file=sys.stderr)
    rows = {}
    for retrieval in ("none", "flat", "ccgr"):
        out = bench(tasks, ["full"], args.test_seeds, [args.fault_rate], faults=faults,
                    workers=args.workers, retrieval=retrieval, experience=str(xp))
        s = out["variants"]["full"]
        rows[retrieval] = {k: s[k] for k in ("n_episodes", "tsr", "goal_sr", "recovery_steps",
                                             "steps", "efficiency", "replans", "escalations")}
    cols = ["n_episodes", "tsr", "goal_sr", "recovery_steps", "steps", "efficiency", "replans",
            "escalations"]
    print(markdown_table("retrieval", rows, cols))
    if args.json:
        args.json.write_text(json.dumps({"tasks": tasks, "rows": rows}, indent=1))


if __name__ == "__main__":
    run(main)
