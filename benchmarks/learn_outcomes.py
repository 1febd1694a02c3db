"""Learning from outcomes under the realistic world: the written policy against the defaults
on other tasks and seeds, with paired tests.

    python benchmarks/learn_outcomes.py [--world realistic] [--seeds 3] [--workers 2]
                                        [--json OUT]

Records sessions of ``full`` on every other task of ``benchmarks/dev_tasks.txt`` (the 1st,
3rd, ...) x seeds 1..N into a temporary folder and learns from their outcomes
(:func:`hecg.learning.outcomes.learn_outcomes`: every setting of the grid cross-validated
over the training tasks, the learned parameters written only when the cross-validated effect
is an improvement). It then runs, on the other tasks x seeds 6..5+N (not recorded), the
defaults against (a) the policy written and (b) the setting cross-validation chose, written
or not, and prints both paired tests (:func:`hecg.research.stats.paired`: a sign-flip test
of the mean difference, tasks as units, with the task-level bootstrap interval), whatever
they are. The written policy is never worse beyond noise when (a) shows no TSR loss and no
more recovery steps with p < 0.05.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from hecg.episodes.episode import EpisodeConfig, run_episode
from hecg.learning.outcomes import cases, compare, learn_outcomes, session_configs, value_table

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


def _test(name: str, held: dict) -> str:
    p = held["paired"]
    return (f"{name} (minus defaults, {p['n_pairs']} pairs, {p['n_tasks']} tasks): recovery "
            f"steps {p['delta_recovery_steps']:+.3f} (p = {p['p_recovery_steps']:.3g}); "
            f"TSR {p['delta_tsr']:+.4f} (p = {p['p_tsr']:.3g}); goal SR "
            f"{p['delta_goal_sr']:+.4f} (p = {p['p_goal_sr']:.3g})")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", default="realistic")
    ap.add_argument("--seeds", type=int, default=3, help="seeds per task (train 1..N, "
                                                          "evaluate 6..5+N)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", type=Path, help="write the learning report here")
    args = ap.parse_args()
    tasks = dev_tasks()
    train_tasks, test_tasks = tasks[0::2], tasks[1::2]
    train_seeds, test_seeds = range(1, 1 + args.seeds), range(6, 6 + args.seeds)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        train = record(train_tasks, train_seeds, args.world, folder / "train")
        test = record(test_tasks, test_seeds, args.world, folder / "test")
        t1 = time.perf_counter()
        learned, report = learn_outcomes(train, [], {"workers": args.workers})
        t2 = time.perf_counter()
        held = compare(session_configs(test), learned, args.workers)
        chosen = report["chosen"]
        base = session_configs(train[:1])[0][1]
        table, _ = value_table(cases(train), chosen["prior_strength"], chosen["keys"])
        candidate = base.replace(value_table=table, **chosen["weights"])
        held_candidate = compare(session_configs(test), candidate, args.workers)
    t3 = time.perf_counter()
    report["heldout"], report["heldout_chosen_setting"] = held, held_candidate
    cv = report["cross_validated"]
    e = cv["effect"]
    print(f"world {args.world}: learned from {len(train)} sessions ({len(train_tasks)} tasks x "
          f"seeds {train_seeds.start}-{train_seeds.stop - 1}), evaluated on {len(test)} "
          f"episodes ({len(test_tasks)} other tasks x seeds {test_seeds.start}-"
          f"{test_seeds.stop - 1})")
    print(f"{report['cases']} recovery cases; {report['candidates']} settings, each "
          f"cross-validated over {report['tasks']} tasks in {report['folds']} folds")
    print(f"chosen: {chosen}")
    print(f"cross-validated effect (chosen minus recorded): recovery steps "
          f"{e['delta_recovery_steps']:+.3f} {e['ci_recovery_steps']} p = "
          f"{e['p_recovery_steps']:.3g}; TSR {e['delta_tsr']:+.4f} {e['ci_tsr']} p = "
          f"{e['p_tsr']:.3g}")
    print(f"improved: {report['improved']} ({report['evidence']}); value table written: "
          f"{report['table_size']} rows")
    print("\n| policy | episodes | TSR | goal SR | recovery steps | robot time (s) |")
    print("|---|---|---|---|---|---|")
    print(_row("train: recorded (defaults)", report["train"]["recorded_policy"]))
    print(_row("train, cross-validated: chosen setting", cv["chosen"]))
    print(_row("held-out: defaults", held["recorded_policy"]))
    print(_row("held-out: written policy", held["learned"]))
    print(_row("held-out: chosen setting (written or not)", held_candidate["learned"]))
    print()
    print(_test("written policy", held))
    print(_test("chosen setting", held_candidate))
    p = held["paired"]
    worse = (p["delta_tsr"] < 0 and p["p_tsr"] < 0.05) or \
        (p["delta_recovery_steps"] > 0 and p["p_recovery_steps"] < 0.05)
    print("verdict: the written policy is " + ("WORSE than the defaults beyond noise" if worse
                                               else "not worse than the defaults beyond noise"))
    print(f"time: record {t1 - t0:.1f} s, learn {t2 - t1:.1f} s, evaluate {t3 - t2:.1f} s")
    if args.json:
        args.json.write_text(json.dumps(report, indent=1) + "\n")
    return 1 if worse else 0


if __name__ == "__main__":
    sys.exit(main())
