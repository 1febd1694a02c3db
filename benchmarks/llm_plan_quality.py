"""Plan quality of the packaged embedded models on the dev tasks (picks the default model).

Each model plans each task once (greedy decoding, so once is enough), then the plan runs
flat with no faults: does it read, does it run to its end, how many goals does it reach.
Prints a table and writes JSON.

    python benchmarks/llm_plan_quality.py --limit 10 --json results/llm_plan_quality.json
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

from common import markdown_table, run  # beside this script

from hecg.core.executor import Executor
from hecg.core.policy import TransitionPolicy
from hecg.envs.virtualhome import VirtualHomeEnv
from hecg.exceptions import LLMError
from hecg.llm import embedded
from hecg.planners.llm import LLMPlanner, task_prompt
from hecg.research.bench import read_task_file

DEV = Path(__file__).with_name("dev_tasks.txt")


def one(model: str, task: str, timeout: float) -> dict:
    env = VirtualHomeEnv(task)
    backend = embedded.EmbeddedBackend(model, timeout=timeout)
    planner = LLMPlanner(backend, env, f"{task} {env.task_name}", task_prompt(task))
    t0 = time.perf_counter()
    try:
        reading = planner.generate()
    except LLMError as exc:    # a timeout counts as no plan
        return {"model": model, "task": task, "plan_s": time.perf_counter() - t0, "calls": 0,
                "tokens": 0, "steps": 0, "usable": False, "first_error": "Timeout",
                "plan": [], "error": str(exc), "executable": False, "goal_ratio": 0.0,
                "goal": False}
    plan_s = time.perf_counter() - t0
    row = {"model": model, "task": task, "plan_s": plan_s, "calls": len(planner.initial_calls),
           "tokens": sum(c.tokens_in + c.tokens_out for c in planner.initial_calls),
           "steps": len(reading.actions), "usable": reading.usable,
           "first_error": planner.readings[0]["error_type"],
           "plan": [a.script() for a in reading.actions]}
    if reading.actions:
        ex = Executor(planner.graph(), env, TransitionPolicy("flat"))
        ex.run()
        goal = ex.goal_report()
        row.update(executable=ex.reached_terminal, goal_ratio=goal.ratio, goal=goal.success)
    else:
        row.update(executable=False, goal_ratio=0.0, goal=False)
    return row


def summary(rows: list[dict]) -> dict:
    n = len(rows)
    return {"tasks": n, "usable_%": 100 * sum(r["usable"] for r in rows) / n,
            "clean_first_%": 100 * sum(r["first_error"] is None for r in rows) / n,
            "exec_sr_%": 100 * sum(r["executable"] for r in rows) / n,
            "goal_sr_%": 100 * sum(r["goal"] for r in rows) / n,
            "mean_goal_ratio": statistics.fmean(r["goal_ratio"] for r in rows),
            "median_plan_s": statistics.median(r["plan_s"] for r in rows),
            "mean_steps": statistics.fmean(r["steps"] for r in rows),
            "calls_per_plan": statistics.fmean(r["calls"] for r in rows)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", default=",".join(sorted(embedded.MODELS)))
    ap.add_argument("--tasks", type=Path, default=DEV)
    ap.add_argument("--limit", type=int, default=10)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds per LLM call")
    args = ap.parse_args(argv)
    tasks = read_task_file(args.tasks)[: args.limit]
    models = [m for m in args.models.split(",") if m]
    rows, out = [], {}
    for m in models:
        if not embedded.available(m):
            print(f"{m}: not installed, skipped", file=sys.stderr)
            continue
        mine = []
        for t in tasks:
            r = one(m, t, args.timeout)
            mine.append(r)
            print(f"{m:8} {t:7} usable={r['usable']!s:5} exec={r['executable']!s:5} "
                  f"goal={r['goal_ratio']:.2f} {r['plan_s']:.1f}s {r['steps']} steps",
                  file=sys.stderr)
        rows += mine
        out[m] = summary(mine)
    cols = ["tasks", "usable_%", "clean_first_%", "exec_sr_%", "goal_sr_%", "mean_goal_ratio",
            "median_plan_s", "mean_steps", "calls_per_plan"]
    print(markdown_table("model", out, cols, digits=2))
    if args.json:
        args.json.write_text(json.dumps({"summary": out, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    run(main)
