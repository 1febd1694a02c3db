"""Learning from outcomes under the realistic world: defaults against the learned policy on
other tasks and seeds, with a paired test.

    python benchmarks/learn_outcomes.py [--world realistic] [--workers 2] [--json OUT]

Records sessions of ``full`` on every other task of ``benchmarks/dev_tasks.txt`` (the 1st,
3rd, ...) x seeds 1-5 into a temporary folder, learns the value table and the weights from
their outcomes (:func:`hecg.learning.outcomes.learn_outcomes`), then runs the defaults and the
learned policy on the other tasks x seeds 6-10 (not recorded) and prints both figures and
the paired test (:func:`hecg.research.stats.paired`: a sign-flip permutation test of the mean
difference, tasks as units, for TSR, goal success and recovery steps), whatever they are.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from hecg.episodes.episode import EpisodeConfig, run_episode
from hecg.learning.outcomes import compare, learn_outcomes, session_configs

TASKS = Path(__file__).with_name("dev_tasks.txt")


def dev_tasks() -> list[str]:
    return [ln.split()[0] for ln in TASKS.read_text().splitlines()
            if ln.strip() and not ln.startswith("#")]


def record(tasks: list[str], seeds: range, world: str, folder: Path) -> list[Path]:
    return [Path(run_episode(EpisodeConfig(t, "full", s, world=world), session_dir=folder).session)
            for t in tasks for s in seeds]


def _row(name: str, f: dict) -> str:
    return (f"| {name} | {f['episodes']} | {f['tsr']:.4f} | {f['goal_sr']:.4f} | "
            f"{f['recovery_steps']:.3f} | {f['robot_time']:.1f} |")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", default="realistic")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", type=Path, help="write the learning report here")
    args = ap.parse_args()
    tasks = dev_tasks()
    train_tasks, test_tasks = tasks[0::2], tasks[1::2]
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        train = record(train_tasks, range(1, 6), args.world, folder / "train")
        test = record(test_tasks, range(6, 11), args.world, folder / "test")
        t1 = time.perf_counter()
        learned, report = learn_outcomes(train, [], {"workers": args.workers})
        t2 = time.perf_counter()
        held = compare(session_configs(test), learned, args.workers)
    t3 = time.perf_counter()
    report["heldout"] = held
    tr = report["train"]
    print(f"world {args.world}: learned from {len(train)} sessions ({len(train_tasks)} tasks x "
          f"seeds 1-5), evaluated on {len(test)} episodes ({len(test_tasks)} other tasks x "
          f"seeds 6-10)")
    print(f"{report['cases']} recovery cases, value table of {report['table_size']} rows; "
          f"{report['estimator']}")
    print(f"chosen weights {report['weights']}; training TSR kept: {report['kept_tsr']}")
    print("\n| policy | episodes | TSR | goal SR | recovery steps | robot time (s) |")
    print("|---|---|---|---|---|---|")
    print(_row("train: recorded (defaults)", tr["recorded_policy"]))
    print(_row("train: table, default weights", tr["table_only"]))
    print(_row("train: learned", tr["learned"]))
    print(_row("held-out: defaults", held["recorded_policy"]))
    print(_row("held-out: learned", held["learned"]))
    p = held["paired"]
    print(f"\npaired (learned - defaults, {p['n_pairs']} pairs): "
          f"recovery steps {p['delta_recovery_steps']:+.3f} (sign-flip p = "
          f"{p['p_recovery_steps']:.3g}, MDE {p['mde_recovery_steps']:.3f}); "
          f"TSR {p['delta_tsr']:+.4f} (sign-flip p = {p['p_tsr']:.3g}); "
          f"goal SR {p['delta_goal_sr']:+.4f} (sign-flip p = {p['p_goal_sr']:.3g})")
    fewer = p["delta_recovery_steps"] < 0 and p["p_recovery_steps"] < 0.05
    kept = p["delta_tsr"] >= 0 or p["p_tsr"] >= 0.05
    print("verdict: " + ("fewer recovery steps at no loss of TSR" if fewer and kept else
                         "NOT fewer recovery steps at no loss of TSR (see the figures)"))
    print(f"time: record {t1 - t0:.1f} s, learn {t2 - t1:.1f} s, evaluate {t3 - t2:.1f} s")
    if args.json:
        args.json.write_text(json.dumps(report, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
