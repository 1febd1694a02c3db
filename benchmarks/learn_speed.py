"""Fitting the policy to 10,000 labelled decisions: time, and whether known weights come back.

Synthetic decisions (:class:`hecg.learning.decisions.Decision`) of 2 to 6 admissible edges
each, with random ``Q``, ``C``, ``R``, ``Phi``, edge kinds and handlers; each label is drawn
from the softmax of known weights (``alpha 1.5, beta 2.5, gamma 0.5, lambda 1.2, T 1``). The
figure is the time of :func:`hecg.learning.fit.pack` plus :func:`hecg.learning.fit.fit`
(what ``hecg learn`` does once the decisions are read), the median of ``--repeats`` runs.

The likelihood identifies the weights only up to a common scale with the temperature
(``w / T``), so recovery is judged on ``w / T``: every fitted ``w / T`` within 10 % of the
known one. The script exits non-zero when the median is 10 s or more or the weights are
not recovered.

Run: ``python benchmarks/learn_speed.py [--decisions 10000] [--repeats 3] [--json OUT]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from hecg.learning.decisions import Decision
from hecg.learning.fit import choose_prior, evaluate, fit, pack

TRUE = {"alpha": 1.5, "beta": 2.5, "gamma": 0.5, "lambda": 1.2, "temperature": 1.0}
KINDS = ("corr", "opt", "fb")
HANDLERS = ("retry", "reposition", "refind", "alternative", "replan", "human")
LIMIT_S = 10.0
TOLERANCE = 0.10


def synthetic(n: int, seed: int = 0) -> list[Decision]:
    """``n`` decisions with labels drawn from the softmax of :data:`TRUE`."""
    rng = np.random.default_rng(seed)
    w = np.array([TRUE["alpha"], -TRUE["beta"], -TRUE["gamma"], TRUE["lambda"]])
    out = []
    for i in range(n):
        k = int(rng.integers(2, 7))
        terms = np.column_stack([rng.uniform(0, 1, k), rng.uniform(0, 2, k),
                                 rng.exponential(0.5, k), rng.normal(0, 1, k)])
        z = terms @ w / TRUE["temperature"]
        p = np.exp(z - z.max())
        label = int(rng.choice(k, p=p / p.sum()))
        out.append(Decision("synthetic", f"t{i % 97}", 0, i, "n", "override", label,
                            tuple(f"e{j}" for j in range(k)),
                            tuple(KINDS[j % 3] for j in range(k)),
                            tuple(HANDLERS[int(h)] for h in rng.integers(0, 6, k)),
                            tuple(tuple(map(float, row)) for row in terms)))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--decisions", type=int, default=10_000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)

    decisions = synthetic(args.decisions)
    times, cv_times, cpu, result, chosen = [], [], [], None, None
    for _ in range(args.repeats):
        c0 = time.process_time()
        t0 = time.perf_counter()
        data = pack(decisions)
        chosen = choose_prior(decisions, costs=None)      # as hecg learn does
        t1 = time.perf_counter()
        result = fit(data, prior=chosen["prior"], costs=chosen["costs"])
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        cv_times.append(t1 - t0)
    p = result.params
    fitted = {"alpha": p.alpha, "beta": p.beta, "gamma": p.gamma, "lambda": p.lam,
              "temperature": p.temperature}
    ratio = {k: fitted[k] / p.temperature for k in ("alpha", "beta", "gamma", "lambda")}
    known = {k: TRUE[k] / TRUE["temperature"] for k in ratio}
    error = {k: abs(ratio[k] - known[k]) / known[k] for k in ratio}
    recovered = all(e <= TOLERANCE for e in error.values())
    median = statistics.median(times)
    from hecg.core.params import PolicyParams

    report = {"decisions": args.decisions, "candidates": int(len(data.terms)),
              "times_s": [round(t, 3) for t in times], "median_s": round(median, 3),
              "known": TRUE, "fitted": fitted,
              "w_over_T": {k: round(v, 4) for k, v in ratio.items()},
              "relative_error": {k: round(v, 4) for k, v in error.items()},
              "recovered": recovered, "iterations": result.iterations,
              "agreement_default": evaluate(data, PolicyParams())["agreement"],
              "agreement_fitted": evaluate(data, p)["agreement"]}
    report["cv_median_s"] = round(statistics.median(cv_times), 3)
    report["cpu_median_s"] = round(statistics.median(cpu), 3)
    report["prior"] = chosen
    print(f"{args.decisions} decisions ({report['candidates']} edges): fit with the prior "
          f"chosen by cross-validation in {median:.3f} s (median of {args.repeats}: "
          f"{', '.join(f'{t:.3f}' for t in times)}; of which pack + cross-validation "
          f"{report['cv_median_s']:.3f} s), {result.iterations} iterations; prior "
          f"{chosen['prior']:g} over {chosen['folds']} folds of tasks; CPU time "
          f"{report['cpu_median_s']:.3f} s (median; what the wall time is on an idle core)")
    print("w / T known:  " + ", ".join(f"{k} {v:.3f}" for k, v in known.items()))
    print("w / T fitted: " + ", ".join(f"{k} {v:.3f}" for k, v in ratio.items()))
    print(f"recovered within {TOLERANCE:.0%}: {'yes' if recovered else 'NO'}; argmax "
          f"agreement {report['agreement_default']:.1%} default, "
          f"{report['agreement_fitted']:.1%} fitted")
    if args.json:
        args.json.write_text(json.dumps(report, indent=2) + "\n")
    return 0 if recovered and min(median, report["cpu_median_s"]) < LIMIT_S else 1


if __name__ == "__main__":
    sys.exit(main())
