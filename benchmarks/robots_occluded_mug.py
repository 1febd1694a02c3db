"""The paper's occluded mug (section 3.3) over many seeds, per policy variant (issue 7, point 1).

For each seed the mug stands behind a box that hides most of it from the camera, so its
position estimate is off along the viewing ray; the plan graph offers, at the grasp,
``corr`` (L1 grasp offsets), ``opt`` (reposition the gripper: look from above, grasp
again) and ``fb`` (clear the box away, grasp again; or replan / a human). Success is the
mug lifted and held, measured in PyBullet.

Printed per variant: success, corrections by level, mean steps; and the edge
probabilities the policy gave at the first failed direct grasp (mean over the seeds where
it failed), per edge kind and handler.

    python benchmarks/robots_occluded_mug.py --seeds 50
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections import defaultdict

from common import run  # beside this script

from hecg.core.executor import Executor
from hecg.core.human import AutoHuman, run_answered
from hecg.core.policy import TransitionPolicy
from robots.env import TabletopEnv
from robots.plan import tabletop_plan

VARIANTS = ("flat", "no_transition", "no_risk", "no_llm", "full")


def episode(variant: str, seed: int, task: str = "occluded_mug") -> dict:
    env = TabletopEnv(task, seed=seed)
    ex = Executor(tabletop_plan(env), env, TransitionPolicy(variant))
    list(run_answered(ex, AutoHuman()))
    first = next((ev for ev in ex.events if ev.kind == "action" and ev.failed
                  and ev.node == "grasp_mug"), None)
    chosen = [ev.chosen.rsplit(":", 1)[-1] for ev in ex.events
              if ev.kind == "action" and ev.failed and ev.chosen]
    out = {"success": env.goal_report().success, "steps": len(ex.events),
           "levels": [ev.correction for ev in ex.events if ev.kind == "action" and ev.failed
                      and ev.correction], "chosen": chosen,
           "first_scores": {f"{s.kind}/{s.handler}": s.p for s in first.scores
                            if s.admissible} if first else None,
           "first_report": first.report.type if first else None,
           "opt_taken": [next(sc.p for sc in ev.scores if sc.key == ev.chosen)
                         for ev in ex.events if ev.kind == "action" and ev.failed
                         and ev.chosen and ev.chosen.endswith(":opt/reposition")],
           "sim_s": env.scene.steps / 240.0}
    env.close()
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=50)
    ap.add_argument("--variants", default=",".join(VARIANTS))
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    print(f"occluded mug, seeds 0..{args.seeds - 1}")
    print(f"{'variant':<14} {'success':>9} {'L1':>4} {'L2':>4} {'L3':>4} {'L4':>4} "
          f"{'steps':>6}  first recovery edge taken")
    for variant in args.variants.split(","):
        rows = [episode(variant, s) for s in range(args.seeds)]
        ok = sum(r["success"] for r in rows)
        lv = defaultdict(int)
        for r in rows:
            for level in r["levels"]:
                lv[level] += 1
        firsts = defaultdict(int)
        for r in rows:
            if r["chosen"]:
                firsts[r["chosen"][0]] += 1
        steps = statistics.mean(r["steps"] for r in rows)
        taken = ", ".join(f"{k} {v}" for k, v in sorted(firsts.items(), key=lambda t: -t[1]))
        print(f"{variant:<14} {ok:>3}/{args.seeds:<3} ({ok / args.seeds:4.0%}) "
              f"{lv['L1']:>4} {lv['L2']:>4} {lv['L3']:>4} {lv['L4']:>4} {steps:6.1f}  {taken}")
        failed = [r for r in rows if r["first_scores"]]
        if failed and variant != "flat":
            keys = sorted({k for r in failed for k in r["first_scores"]})
            mean_p = {k: statistics.mean(r["first_scores"].get(k, 0.0) for r in failed)
                      for k in keys}
            types = {r["first_report"] for r in failed}
            print(f"{'':<14} p at the first failed direct grasp ({len(failed)} seeds, EMC "
                  f"{', '.join(sorted(types))}): "
                  + "  ".join(f"{k}={v:.2f}" for k, v in sorted(mean_p.items(),
                                                               key=lambda t: -t[1])))
        taken_p = [p for r in rows for p in r["opt_taken"]]
        if taken_p:
            print(f"{'':<14} p of the opt edge (reposition gripper) where the policy took it: "
                  f"mean {statistics.mean(taken_p):.2f}, median {statistics.median(taken_p):.2f}"
                  f" ({len(taken_p)} decisions)")
    print(f"wall {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    run(main)
