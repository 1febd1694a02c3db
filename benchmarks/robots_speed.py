"""IK solve time and simulation speed against real time (issue 7, point 3).

IK: damped least squares from the home configuration to random top-down tool poses over
the tabletop workspace (and, as a second set, to the poses of random configurations near
home); the median and the 95th percentile per solve, over several rounds.

Simulation: the occluded-mug and pick-and-place episodes under the full policy; simulated
seconds (240 Hz physics steps) against the wall-clock seconds of the whole episode (IK,
control, sensing, the executor), and against the physics stepping alone.

    python benchmarks/robots_speed.py
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import pinocchio as pin
from common import run  # beside this script

from hecg.core.executor import Executor
from hecg.core.human import AutoHuman, run_answered
from hecg.core.policy import TransitionPolicy
from robots.env import TabletopEnv
from robots.kinematics import PandaKinematics, top_down
from robots.plan import tabletop_plan


def ik_times(kin: PandaKinematics, targets: list[pin.SE3]) -> tuple[list[float], int]:
    out, ok = [], 0
    for t in targets:
        t0 = time.perf_counter()
        sol = kin.ik(t, kin.q_home)
        out.append(time.perf_counter() - t0)
        ok += sol.converged
    return out, ok


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--targets", type=int, default=500)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--episodes", type=int, default=6)
    args = ap.parse_args(argv)
    kin = PandaKinematics()
    rng = np.random.default_rng(0)
    work = [pin.SE3(top_down(rng.uniform(-1.5, 1.5)),
                    rng.uniform([0.35, -0.25, 0.04], [0.65, 0.25, 0.40]))
            for _ in range(args.targets)]
    near = [kin.fk(np.clip(kin.q_home + rng.uniform(-0.5, 0.5, 7), kin.lower, kin.upper))
            for _ in range(args.targets)]
    for name, targets in (("tabletop workspace", work), ("random configurations", near)):
        medians, p95s, conv = [], [], 0
        for _ in range(args.rounds):
            ts, ok = ik_times(kin, targets)
            medians.append(statistics.median(ts))
            p95s.append(float(np.percentile(ts, 95)))
            conv = ok
        print(f"IK ({name}, {len(targets)} targets x {args.rounds} rounds): median "
              f"{1e3 * statistics.median(medians):.3f} ms per solve, p95 "
              f"{1e3 * statistics.median(p95s):.3f} ms, converged {conv}/{len(targets)}")

    ratios, physics = [], []
    for k in range(args.episodes):
        task = ("occluded_mug", "pick_place")[k % 2]
        env = TabletopEnv(task, seed=k)
        ex = Executor(tabletop_plan(env), env, TransitionPolicy("full"))
        steps0, t0 = env.scene.steps, time.perf_counter()
        list(run_answered(ex, AutoHuman()))
        wall = time.perf_counter() - t0
        sim = (env.scene.steps - steps0) / 240.0
        ratios.append(sim / wall)
        t1 = time.perf_counter()
        for _ in range(480):
            env.scene.c.stepSimulation()
        physics.append(2.0 / (time.perf_counter() - t1))
        env.close()
    print(f"simulation ({args.episodes} episodes, whole episode): median "
          f"{statistics.median(ratios):.1f}x real time (min {min(ratios):.1f}x)")
    print(f"physics stepping alone: median {statistics.median(physics):.1f}x real time")
    return 0


if __name__ == "__main__":
    run(main)
