"""Gold programs against the goals: our checker, and EAI's verdicts beside it.

Runs every task's gold program (no faults) through :class:`VirtualHomeEnv`, counts the
tasks whose final state meets all node, edge and action goals under
:func:`hecg.envs.goals.check_goals`, and lists every task that does not, with the cause
(unmet goals, refused actions and the simulator's message).

For comparison it prints EAI's own verdicts: ``scene_evaluate_wID`` on the dataset's final
graph (EAI's "gold test", which drops a task from its benchmark when it fails) and on the
state the gold program reaches, with EAI's de-duplicated action goals.

Run: ``python benchmarks/gold_check.py [--limit N] [--no-eai]``.
"""

from __future__ import annotations

import argparse
import logging
import time

from common import run  # beside this script
from virtualhome_eval.simulation.evolving_graph import eval_utils

from hecg.core.environment import OK
from hecg.envs.virtualhome import CHARACTER_ID, VirtualHomeEnv, gold_program, task_ids


def check_task(task_id: str, with_eai: bool = True) -> dict:
    """Run one gold program; our goal report, refusals and (optionally) EAI's verdicts."""
    env = VirtualHomeEnv(task_id)
    refused = []
    for action in gold_program(task_id):
        obs = env.execute(action)
        if obs.status != OK:
            refused.append(f"{action.script()}: {obs.status}: {obs.message}")
    result = {"task_id": task_id, "name": env.task_name, "report": env.goal_report(),
              "refused": refused}
    if with_eai:
        task = env.task
        nodes, edges = list(task.node_goals), list(task.edge_goals)
        result["eai_gold_test"] = eval_utils.scene_evaluate_wID(
            task.final_graph, nodes, edges, CHARACTER_ID)[3]
        result["eai_reached"] = eval_utils.scene_evaluate_wID(
            env.sim_state.to_dict(), nodes, edges, CHARACTER_ID,
            action_seq=[a.script() for a in env.executed],
            action_goals=list(set(task.action_goals)))[3]
    return result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--limit", type=int, default=None, help="only the first N tasks")
    ap.add_argument("--no-eai", action="store_true", help="skip EAI's verdicts (faster)")
    args = ap.parse_args()
    logging.disable(logging.CRITICAL)  # EAI logs every goal it checks
    tasks = task_ids()[: args.limit]
    t0 = time.perf_counter()
    results = [check_task(t, with_eai=not args.no_eai) for t in tasks]
    n = len(results)
    ours = [r for r in results if r["report"].success]
    print(f"gold programs reaching all node, edge and action goals (our checker): "
          f"{len(ours)}/{n}")
    totals = {k: sum(getattr(r["report"], k) for r in results)
              for k in ("node_met", "node_total", "edge_met", "edge_total",
                        "action_met", "action_total")}
    print("goals met: node {node_met}/{node_total}, edge {edge_met}/{edge_total}, "
          "action {action_met}/{action_total}".format(**totals))
    for r in results:
        if r["report"].success and not r["refused"]:
            continue
        print(f"  {r['task_id']} ({r['name']}):")
        for line in r["refused"]:
            print(f"    refused {line}")
        for goal in r["report"].unmet:
            print(f"    unmet   {goal}")
    if not args.no_eai:
        gold_test = sum(r["eai_gold_test"] for r in results)
        reached = sum(r["eai_reached"] for r in results)
        print(f"EAI scene_evaluate_wID, dataset final graph (EAI's gold test): {gold_test}/{n}")
        print(f"EAI scene_evaluate_wID, state the gold program reaches:        {reached}/{n}")
        print("EAI action-sequencing score of a plan equal to the gold program: no goal credit "
              "(goal scoring is skipped when the plan equals the gold program)")
        multi = [r for r in results if r["report"].edge_total >= 2]
        print(f"tasks with 2+ edge goals (never all-satisfied under EAI's scorer): {len(multi)}, "
              f"of which EAI passes {sum(r['eai_gold_test'] for r in multi)}")
    print(f"({time.perf_counter() - t0:.1f} s)")


if __name__ == "__main__":
    run(main)
