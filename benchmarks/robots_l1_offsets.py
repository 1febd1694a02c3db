"""L1 grasp-offset correction against flat execution at 1.5 cm pose noise (issue 7, point 2).

For every seed, the ``noisy_mug`` task (the camera's estimate of the mug is off by a
Gaussian of 1.5 cm std per axis) runs flat. Where flat fails with a PositioningError at
the grasp (a pose-noise failure), the same seed runs again with the plan graph cut down to
its main and L1 (``corr``) edges: the direct grasp, then grasp offsets around the updated
belief. The figure is the share of flat's pose-noise failures that L1 alone recovers
(success = the mug lifted and held, measured in PyBullet).

    python benchmarks/robots_l1_offsets.py --seeds 100
"""

from __future__ import annotations

import argparse
import statistics
import time

from common import run  # beside this script

from hecg.core.executor import Executor
from hecg.core.graph import CORR, MAIN, PlanGraph
from hecg.core.human import AutoHuman, run_answered
from hecg.core.policy import TransitionPolicy
from robots.env import TabletopEnv
from robots.plan import tabletop_plan


def l1_only(graph: PlanGraph) -> PlanGraph:
    """The plan graph with its main and L1 (corr) edges only."""
    g = graph.copy()
    for e in list(g.edges()):
        if e.kind not in (MAIN, CORR):
            g.remove_edge(e.key)
    return g


def episode(task: str, seed: int, variant: str, cut=None, noise: float | None = None):
    env = TabletopEnv(task, seed=seed, pose_noise=noise)
    graph = tabletop_plan(env)
    if cut is not None:
        graph = cut(graph)
    ex = Executor(graph, env, TransitionPolicy(variant))
    list(run_answered(ex, AutoHuman()))
    ok = env.goal_report().success
    grasp_attempts = sum(1 for ev in ex.events if ev.kind == "action" and "GRASP" in ev.action)
    first_fail = next((ev for ev in ex.events if ev.kind == "action" and ev.failed), None)
    env.close()
    return ok, first_fail, grasp_attempts


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--noise", type=float, default=0.015, help="pose noise std (m)")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    flat_ok = failures = recovered = 0
    attempts = []
    for seed in range(args.seeds):
        ok, first, _ = episode("noisy_mug", seed, "flat", noise=args.noise)
        flat_ok += ok
        if ok or first is None or first.report.type != "PositioningError" or \
                not first.node.startswith("grasp"):
            continue
        failures += 1
        ok1, _, n = episode("noisy_mug", seed, "full", cut=l1_only, noise=args.noise)
        recovered += ok1
        if ok1:
            attempts.append(n)
    print(f"pose noise {100 * args.noise:.1f} cm, {args.seeds} seeds")
    print(f"flat success: {flat_ok}/{args.seeds} ({flat_ok / args.seeds:.0%})")
    print(f"flat pose-noise failures at the grasp: {failures}")
    share = recovered / failures if failures else float('nan')
    print(f"recovered by L1 grasp offsets alone: {recovered}/{failures} ({share:.1%})")
    if attempts:
        print(f"grasp attempts in a recovered episode: median {statistics.median(attempts)}, "
              f"max {max(attempts)}")
    print(f"wall {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    run(main)
