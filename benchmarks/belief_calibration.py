"""How far a calibration map fitted on some tasks and seeds brings the belief's ECE down on
others (realistic world): evidence for calibrating the belief, not yet part of the EMC.

    python benchmarks/belief_calibration.py [--seeds 3] [--bins 10]

Runs ``full`` on every other dev task (the 1st, 3rd, ...) x seeds 1..N to fit and on the
other tasks x seeds 6..5+N to judge, in the realistic world, not recorded. The population is
the steps the belief judged (``emc_pairs`` and ``emc_confidence`` of each episode, as
:func:`hecg.research.stats.emc_ece` counts them). The map is isotonic regression of whether
the belief's type was right on its confidence (pool-adjacent-violators, non-decreasing),
fitted on the first split and applied to the second; it keeps the type the belief chose, so
the macro accuracy over the same steps cannot change. Prints ECE before and after on both
splits, the macro accuracy, and the reliability table (confidence bins, accuracy, count).
"""

from __future__ import annotations

import argparse
import bisect
import sys
from pathlib import Path

from hecg.episodes.episode import EpisodeConfig, run_episode
from hecg.records.episode_result import label
from hecg.research.metrics import emc_macro_accuracy
from hecg.research.stats import episode_confidences, expected_calibration_error

TASKS = Path(__file__).with_name("dev_tasks.txt")


def dev_tasks() -> list[str]:
    return [ln.split()[0] for ln in TASKS.read_text().splitlines()
            if ln.strip() and not ln.startswith("#")]


def judged(tasks: list[str], seeds: range) -> tuple[list[tuple], list[float]]:
    pairs, conf = [], []
    for t in tasks:
        for s in seeds:
            r = run_episode(EpisodeConfig(t, "full", s, world="realistic"), record=False)
            pairs += list(r.emc_pairs)
            conf += episode_confidences(r)
    return pairs, conf


def isotonic(x: list[float], y: list[float]) -> tuple[list[float], list[float]]:
    """Pool-adjacent-violators: the knots (upper confidence of each block) and values."""
    tied: dict[float, list[float]] = {}     # equal confidences are one point
    for xi, yi in zip(x, y, strict=True):
        tied.setdefault(xi, []).append(yi)
    blocks: list[list[float]] = []          # [sum y, count, max x]
    for xi in sorted(tied):
        blocks.append([sum(tied[xi]), float(len(tied[xi])), xi])
        while len(blocks) > 1 and blocks[-2][0] / blocks[-2][1] > blocks[-1][0] / blocks[-1][1]:
            s, n, hi = blocks.pop()
            blocks[-1][0] += s
            blocks[-1][1] += n
            blocks[-1][2] = hi
    return [b[2] for b in blocks], [b[0] / b[1] for b in blocks]


def apply(knots: list[float], values: list[float], c: float) -> float:
    i = min(bisect.bisect_left(knots, c), len(values) - 1)
    return values[i]


def reliability(pairs, conf, bins: int) -> list[tuple[str, float | None, int]]:
    rows = []
    for b in range(bins):
        lo, hi = b / bins, (b + 1) / bins
        got = [label(t) == label(p) for (t, p), c in zip(pairs, conf, strict=True)
               if lo <= c < hi or (b == bins - 1 and c == 1.0)]
        rows.append((f"{lo:.1f}-{hi:.1f}", sum(got) / len(got) if got else None, len(got)))
    return rows


def _show(a: float | None, n: int) -> str:
    return "-" if a is None else f"{a:.3f} ({n})"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--bins", type=int, default=10)
    args = ap.parse_args()
    tasks = dev_tasks()
    fit_pairs, fit_conf = judged(tasks[0::2], range(1, 1 + args.seeds))
    test_pairs, test_conf = judged(tasks[1::2], range(6, 6 + args.seeds))
    right = [float(label(t) == label(p)) for t, p in fit_pairs]
    knots, values = isotonic(fit_conf, right)
    cal_fit = [apply(knots, values, c) for c in fit_conf]
    cal_test = [apply(knots, values, c) for c in test_conf]
    print(f"fit: {len(fit_pairs)} judged steps ({len(tasks[0::2])} tasks x seeds 1-"
          f"{args.seeds}); judged on: {len(test_pairs)} steps ({len(tasks[1::2])} other tasks "
          f"x seeds 6-{5 + args.seeds})")
    for name, pairs, before, after in (("fit", fit_pairs, fit_conf, cal_fit),
                                       ("held out", test_pairs, test_conf, cal_test)):
        print(f"{name}: ECE {expected_calibration_error(pairs, before, args.bins):.4f} before, "
              f"{expected_calibration_error(pairs, after, args.bins):.4f} after; macro accuracy "
              f"{emc_macro_accuracy(pairs):.4f} (the same types, so the same after)")
    print("\n| confidence | held-out accuracy before (n) | after (n) |")
    print("|---|---|---|")
    for (b, a0, n0), (_, a1, n1) in zip(reliability(test_pairs, test_conf, args.bins),
                                        reliability(test_pairs, cal_test, args.bins),
                                        strict=True):
        print(f"| {b} | {_show(a0, n0)} | {_show(a1, n1)} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
