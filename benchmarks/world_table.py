"""Markdown tables of `hecg bench --json` runs: every variant with its 95 % intervals and its
paired comparison against full, and the world's mechanisms as the episodes met them.

    python benchmarks/world_table.py results/realistic-gold.json results/realistic-gpt35.json

One table per file (each a run of one plan source), each difference with its p-value raw
and Holm-corrected over the table (``*`` raw p < 0.05, ``**`` Holm's too), then one line per
file with the EMC's macro accuracy and calibration error over the steps it judged and the
share of faults undetected at their step, the retries of lasting and transient faults and how
often they succeeded, and how the episodes ended.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _f(x, digits: int = 3) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def _ci(summary: dict, key: str, digits: int = 3) -> str:
    lo, hi = summary.get(f"{key}_ci95") or (None, None)
    return f"{_f(summary.get(key), digits)} [{_f(lo, digits)}, {_f(hi, digits)}]"


def _p(p) -> str:
    if p is None:
        return "-"
    return "<0.001" if p < 0.001 else f"{p:.3f}"


def _delta(d: dict | None, key: str, digits: int = 3) -> str:
    """``delta (p raw / Holm)``: ``*`` where the raw p < 0.05, ``**`` where the Holm-corrected
    one is too."""
    if not d or d.get(f"delta_{key}") is None:
        return "-"
    p, holm = d.get(f"p_{key}"), d.get(f"p_{key}_holm")
    star = "*" if p is not None and p < 0.05 else ""
    star += "*" if holm is not None and holm < 0.05 else ""
    shown = _p(p) if holm is None else f"{_p(p)} / {_p(holm)}"
    return f"{d[f'delta_{key}']:+.{digits}f} (p {shown}){star}"


def table(run: dict, name: str) -> list[str]:
    """The variants of one bench run as markdown lines."""
    rates = list(run["by_fault_rate"])
    out = []
    for rate in rates:
        per = run["by_fault_rate"][rate]
        paired = (run.get("paired") or {}).get(rate, {})
        n = next(iter(per.values()))["n_episodes"]
        out += [f"**{name}**, fault rate {rate} (plus the world's own), {n} episodes a variant:",
                "",
                "| variant | TSR [95 % CI] | goal SR [95 % CI] | autonomous goal SR | "
                "recovery steps [95 % CI] | Δ TSR vs full (p) | Δ goal SR (p) | "
                "Δ recovery steps (p) | smallest detectable Δ goal SR | ended by budget / "
                "irreversible |",
                "|---|---|---|---|---|---|---|---|---|---|"]
        for v, s in per.items():
            d = paired.get(v)
            ends = s.get("end_reasons", {})
            out.append(
                f"| {v} | {_ci(s, 'tsr')} | {_ci(s, 'goal_sr')} | "
                f"{_f(s.get('autonomous_goal_sr'))} | {_ci(s, 'recovery_steps', 2)} | "
                f"{_delta(d, 'tsr')} | {_delta(d, 'goal_sr')} | "
                f"{_delta(d, 'recovery_steps', 2)} | {_f((d or {}).get('mde_goal_sr'))} | "
                f"{ends.get('budget', 0)} / {ends.get('irreversible', 0)} |")
        out.append("")
    return out


def mechanisms(run: dict, name: str) -> str:
    """One line: EMC figures, retries of lasting against transient faults, end reasons."""
    full = run["variants"].get("full") or next(iter(run["variants"].values()))
    tries = {"lasting": [0, 0], "transient": [0, 0]}
    for ep in run["episodes"]:
        if ep.get("variant") != "full":
            continue
        for k, (n, ok) in (ep.get("retries") or {}).items():
            tries[k][0] += n
            tries[k][1] += ok

    def rate(k: str) -> str:
        n, ok = tries[k]
        return f"{ok}/{n} = {ok / n:.2f}" if n else "none"

    ends = ", ".join(f"{k} {v}" for k, v in full.get("end_reasons", {}).items())
    return (f"- {name} (full): EMC macro accuracy {_f(full.get('emc_macro_accuracy'))}, "
            f"ECE {_f(full.get('emc_ece'))} over the {full.get('emc_judged', '-')} steps it "
            f"judged, faults undetected at their step {_f(full.get('emc_undetected'))}; retries that succeeded: lasting faults "
            f"{rate('lasting')}, transient {rate('transient')}; ended: {ends}; mean robot "
            f"time {_f(full.get('robot_time'), 0)} s")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path, metavar="BENCH.json")
    args = ap.parse_args(argv)
    runs = []
    for path in args.runs:
        try:
            runs.append((json.loads(path.read_text()), path.stem))
        except (OSError, ValueError) as exc:
            print(f"world_table: cannot read {path}: {exc}", file=sys.stderr)
            return 2
        if "by_fault_rate" not in runs[-1][0]:
            print(f"world_table: {path} is not a `hecg bench --json` file", file=sys.stderr)
            return 2
    for run, name in runs:
        print("\n".join(table(run, name)))
    for run, name in runs:
        print(mechanisms(run, name))
    return 0


if __name__ == "__main__":
    sys.exit(main())
