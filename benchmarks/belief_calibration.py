"""Fit the belief's calibration map on tasks spread over the whole task list and judge it on
the other tasks and unseen seeds (realistic world, ``full``, gold plans).

    python benchmarks/belief_calibration.py [--write hecg/data/likelihoods/realistic.calibration.json]

1. *Fit set*: every other task of the VirtualHome task list in its listed order (the 1st,
   3rd, 5th, ... of the 342: 171 tasks, development tasks included where they fall) x
   seeds 1-10. The likelihood table is derived over all 342 programs, so the map is fitted
   on the population it is used on. The population is the steps the belief judged
   (:func:`hecg.episodes.episode.emc_truth`: failed action steps under an injected label),
   each with the belief's posterior probability of the report's type and the failures at
   the node before it.
2. *Choice by cross-validation over the fit set's tasks only*: every candidate of
   :data:`hecg.learning.belief_fit.METHODS` (the identity, Platt scaling, isotonic regression
   as steps or lines with a smallest block of 1, 10 or 30 steps; each alone or one map per
   first / repeated failure at the node) is scored by its out-of-fold ECE (5 folds of tasks,
   3 dealings); the lowest wins (the identity when nothing beats it). It is refitted on the
   whole fit set; ``--write`` writes it with a header saying what it was fitted on.
3. *Held-out judgement*, run once with the chosen map: the other tasks (the 2nd, 4th, ...:
   171) x seeds 21-25. Prints the ECE (10 bins) and macro accuracy before (the posterior)
   and after (the map), and the reliability table.

``--fit-rule dev --held-seeds 11 15`` repeats the first fit, on the 51 development tasks
(``benchmarks/dev_tasks.txt``) judged on the 291 others. Nothing is recorded; the held-out
figures are printed and never fed back into the choice. ``--held-out-list`` prints the
held-out task ids, for ``hecg bench --tasks`` (which draws the reliability diagram of the
same episodes with ``--plots``).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

from hecg.envs.virtualhome_data import task_ids
from hecg.episodes.episode import EpisodeConfig, run_episode
from hecg.learning.belief_fit import (
    choose,
    cross_validate,
    ece,
    fit,
    judged_steps,
    reliability,
)
from hecg.research.metrics import emc_macro_accuracy

TASKS = Path(__file__).with_name("dev_tasks.txt")
WORLD = "realistic"
VARIANT = "full"


def dev_tasks() -> list[str]:
    return [ln.split()[0] for ln in TASKS.read_text().splitlines()
            if ln.strip() and not ln.startswith("#")]


#: how the task list is split into the fit set and the held-out tasks
RULES = {
    "alternate": "every other task of the VirtualHome task list (the 1st, 3rd, ...)",
    "dev": "benchmarks/dev_tasks.txt",
}


def fit_tasks(rule: str = "alternate") -> list[str]:
    """The fit set's tasks: every other task of the list (``alternate``, the 1st, 3rd, ...)
    or the development tasks (``dev``)."""
    return task_ids()[0::2] if rule == "alternate" else dev_tasks()


def held_out_tasks(rule: str = "alternate") -> list[str]:
    """The tasks of the VirtualHome list not in the fit set, in list order."""
    inside = set(fit_tasks(rule))
    return [t for t in task_ids() if t not in inside]


def collect(tasks: list[str], seeds: range) -> list:
    steps = []
    for t in tasks:
        for s in seeds:
            events: list = []
            run_episode(EpisodeConfig(t, VARIANT, s, world=WORLD), record=False,
                        on_step=lambda ev, _ex, acc=events: acc.append(ev))
            steps += judged_steps(t, events)
    return steps


def commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=True, cwd=TASKS.parent).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def _num(v: float | None) -> str:
    return "-" if v is None else f"{v:.3f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fit-seeds", type=int, nargs=2, default=(1, 10), metavar=("FROM", "TO"))
    ap.add_argument("--fit-rule", choices=sorted(RULES), default="alternate",
                    help="the fit set's tasks: every other task of the list (alternate, the "
                         "default) or the development tasks (dev)")
    ap.add_argument("--held-seeds", type=int, nargs=2, default=(21, 25),
                    metavar=("FROM", "TO"))
    ap.add_argument("--bins", type=int, default=10)
    ap.add_argument("--write", type=Path, default=None, metavar="FILE",
                    help="write the chosen map (with its header) into FILE")
    ap.add_argument("--no-held-out", action="store_true",
                    help="fit and choose only (no held-out judgement)")
    ap.add_argument("--held-out-list", action="store_true",
                    help="print the held-out task ids, one a line (for hecg bench --tasks)")
    args = ap.parse_args(argv)
    if args.held_out_list:
        print("\n".join(held_out_tasks(args.fit_rule)))
        return 0
    fit_seeds = range(args.fit_seeds[0], args.fit_seeds[1] + 1)
    tasks = fit_tasks(args.fit_rule)
    steps = collect(tasks, fit_seeds)
    print(f"fit set: {len(steps)} judged steps ({len(tasks)} tasks, {RULES[args.fit_rule]}, "
          f"x seeds "
          f"{fit_seeds.start}-{fit_seeds.stop - 1}, {WORLD} world, {VARIANT})")
    scores = cross_validate(steps, bins=args.bins)
    print("\n| map | smallest block | conditioned on | CV ECE | CV Brier |\n|---|---|---|---|---|")
    for s in scores:
        print(f"| {s['kind']} | {s['min_block'] or '-'} | {s['by']} | {s['ece']:.4f} "
              f"| {s['brier']:.4f} |")
    best = choose(scores)
    print(f"\nchosen by cross-validation: {best['kind']}, smallest block "
          f"{best['min_block'] or '-'}, conditioned on {best['by']} (CV ECE {best['ece']:.4f})")
    header = {"likelihoods": "realistic.tsv", "world": WORLD, "variant": VARIANT,
              "plans": "gold", "tasks": f"{RULES[args.fit_rule]} ({len(tasks)} tasks)",
              "seeds": f"{fit_seeds.start}-{fit_seeds.stop - 1}", "steps": len(steps),
              "method": f"{best['kind']}" + (f", smallest block {best['min_block']}"
                                             if best["min_block"] else ""),
              "chosen_by": f"5-fold cross-validation over tasks (3 dealings), lowest ECE "
                           f"({args.bins} bins) of {len(scores)} candidates",
              "cv_ece": best["ece"], "commit": commit(),
              "command": " ".join(["python", "benchmarks/belief_calibration.py",
                                   *(sys.argv[1:] if argv is None else argv)])}
    cal = fit(steps, best["kind"], best["min_block"], best["by"], header)
    before_fit = [s.p for s in steps]
    after_fit = cal.values(before_fit, [s.failures_at_node for s in steps])
    print(f"fit set: ECE {ece(steps, before_fit, args.bins):.4f} before, "
          f"{ece(steps, after_fit, args.bins):.4f} after (in-sample)")
    if args.write:
        args.write.write_text(json.dumps(cal.to_json(), indent=1) + "\n", encoding="utf-8")
        print(f"wrote {args.write}")
    if args.no_held_out:
        return 0
    held_seeds = range(args.held_seeds[0], args.held_seeds[1] + 1)
    others = held_out_tasks(args.fit_rule)
    held = collect(others, held_seeds)
    before = [s.p for s in held]
    after = cal.values(before, [s.failures_at_node for s in held])
    pairs = [(s.truth, s.predicted) for s in held]
    print(f"\nheld out: {len(held)} judged steps ({len(others)} tasks not in the fit set "
          f"x seeds {held_seeds.start}-{held_seeds.stop - 1})")
    print(f"held out: ECE {ece(held, before, args.bins):.4f} before, "
          f"{ece(held, after, args.bins):.4f} after; macro accuracy "
          f"{emc_macro_accuracy(pairs):.4f} before and {emc_macro_accuracy(pairs):.4f} after "
          f"(the map keeps every report's type)")
    print("\n| confidence | before: mean confidence | accuracy | n | after: mean confidence "
          "| accuracy | n |\n|---|---|---|---|---|---|---|")
    for (lo, hi, c0, a0, n0), (_, _, c1, a1, n1) in zip(
            reliability(held, before, args.bins), reliability(held, after, args.bins),
            strict=True):
        print(f"| {lo:.1f}-{hi:.1f} | {_num(c0)} | {_num(a0)} | {n0} | {_num(c1)} | "
              f"{_num(a1)} | {n1} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
